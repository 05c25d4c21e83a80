"""The exciter's managed states, ROS-free: who may start a test, and when the safe state is commanded."""

from __future__ import annotations

import pytest

from pantomon_core.errors import ShakerLimitError
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.arming import ACTIVE, INACTIVE, UNCONFIGURED, Arming
from pantomon_core.rig.plan import TestPlan
from pantomon_core.rig.shaker import ShakerLimits, make_excitation


def _plan(amplitude_m: float) -> TestPlan:
    plan = TestPlan(make_excitation("release", amplitude_m=amplitude_m, hold_s=1.0), 3.0, 10.0, PantographParams(),
                    limits=ShakerLimits())
    plan.check()
    return plan


def test_only_an_active_exciter_may_start() -> None:
    arming = Arming(lambda: _plan(0.02))
    assert arming.state == UNCONFIGURED and "unconfigured" in (arming.start_refusal() or "")
    assert arming.configure().ok and arming.state == INACTIVE and arming.plan is not None
    assert "inactive" in (arming.start_refusal("/rig/exciter") or "") and "/rig/exciter" in arming.start_refusal(
        "/rig/exciter")  # type: ignore[operator]
    assert arming.parameter_refusal() is None
    assert arming.activate().ok and arming.state == ACTIVE
    assert arming.start_refusal() is None
    assert arming.parameter_refusal() is not None


def test_leaving_the_active_state_always_asks_for_the_safe_state() -> None:
    arming = Arming(lambda: _plan(0.02))
    arming.configure()
    arming.activate()
    for leave in (arming.deactivate, arming.cleanup, arming.shutdown, lambda: arming.error("in activating")):
        assert leave().safe_state
    assert not arming.configure().safe_state and not arming.activate().safe_state
    arming.error("in active")
    assert arming.state == UNCONFIGURED and arming.plan is None


def test_a_plan_beyond_the_limits_is_refused_at_configure_with_the_reason() -> None:
    with pytest.raises(ShakerLimitError):
        _plan(0.08)
    arming = Arming(lambda: _plan(0.08))
    outcome = arming.configure()
    assert not outcome.ok and "stroke" in outcome.message and arming.state == UNCONFIGURED
    refusal = arming.start_refusal() or ""
    assert "stroke" in refusal and "0.08" in refusal


def test_the_plan_from_the_exciters_parameters_and_who_may_change_them() -> None:
    from pantomon_core.rig.arming import is_plan_setting, plan_from_settings
    from pantomon_ros.parameters import EXCITER

    settings = {p.name: p.default for p in EXCITER}
    plan = plan_from_settings(settings)
    assert plan.approach_s == settings["excitation.approach_s"] and plan.response_s == settings["duration_s"]
    with pytest.raises(ShakerLimitError, match="stroke"):
        plan_from_settings(settings | {"excitation.amplitude_m": 0.08})
    assert is_plan_setting("limits.stroke_m") and not is_plan_setting("unit_id")
    arming = Arming(lambda: plan_from_settings(settings))
    arming.configure()
    arming.activate()
    assert arming.parameter_refusal(["unit_id"]) is None
    assert "active" in (arming.parameter_refusal(["excitation.hold_s"]) or "")
    assert "t-1 is running" in (arming.parameter_refusal(["unit_id"], "t-1") or "")


def test_with_the_lifecycles_state_the_rules_keep_no_state_of_their_own() -> None:
    # the node's case: the state is rclpy's (read through state_of), the transitions only load the plan and say
    # what to do; a rule asked in a state answers for that state whatever transitions this object saw
    lifecycle = ["unconfigured"]
    arming = Arming(lambda: _plan(0.02), state_of=lambda: lifecycle[0])
    assert arming.configure().ok and arming.plan is not None
    assert arming.state == UNCONFIGURED  # rclpy moves to inactive only once the callback returns
    lifecycle[0] = INACTIVE
    assert "inactive" in (arming.start_refusal() or "")
    assert arming.activate().ok and arming.state == INACTIVE
    lifecycle[0] = ACTIVE
    assert arming.start_refusal() is None and arming.state == ACTIVE
    assert arming.start_refusal("/exciter", "t-7") == "refused: test t-7 is running (abort it first)"
    assert arming.parameter_refusal({"unit_id": "no spaces"}) is not None  # a unit id that is not one
    assert arming.parameter_refusal({"unit_id": "PX-1"}) is None
    assert arming.deactivate().safe_state and arming.state == ACTIVE  # until rclpy says otherwise
    lifecycle[0] = "activating"
    assert arming.start_refusal() == "refused: the exciter is activating"
