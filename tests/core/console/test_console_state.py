"""The console's state (ROS-free): a simulated release test fed to it as the node does (events, blocks of
samples, the phase-space node's and the judge's messages, diagnostics), on a clock of the test's own; the live
phase preview against the simulator's true states, the healthy model's curve against scipy's matrix exponential,
the verdict's stages, diagnostics going STALE, what the page says is missing, and the frames."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from scipy.linalg import expm

from pantomon_core.console.preview import LivePhase, held_head_rad_s, model_curves, release_state, rest_level
from pantomon_core.console.protocol import PROTOCOL, Action, ActionResult
from pantomon_core.console.state import ConsoleConfig, ConsoleState, FrameCursor, plan_text
from pantomon_core.model.faults import apply_faults
from pantomon_core.model.lumped import state_matrix
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.plan import TestPlan
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test

T0 = 1000.0  # the test's start, ROS time, s
RELEASE_AFTER_S = 2.0


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture(scope="module")
def recording() -> Any:
    return simulate_test(apply_faults(PantographParams(), []), Release(amplitude_m=0.02, hold_s=RELEASE_AFTER_S),
                         SimulationConfig(rate_hz=1000.0, duration_s=14.0))


def _event(name: str, stamp_s: float, **extra: Any) -> dict[str, Any]:
    return {"schema": "pantomon/test_event/1", "test_id": "t-1", "event": name, "stamp_s": stamp_s, **extra}


def _verdict(status: str, verdict: str, fault: dict[str, Any] | None = None, reason: str = "r") -> dict[str, Any]:
    return {"schema": "pantomon/verdict/1", "test_id": "t-1", "stamp_s": T0 + 9.0, "status": status,
            "verdict": verdict, "reason": reason, "fault": fault, "decided_after_s": None if verdict == "UNKNOWN"
            else 4.5, "unit_id": "PX-7"}


def _feed(state: ConsoleState, rec: Any, clock: Clock, until_s: float, start: int = 0, block: int = 80) -> int:
    """Blocks of ``block`` samples of both accelerometers, stamped from T0, up to ``until_s`` after it."""
    t = T0 + rec.t_s
    stop = int(np.searchsorted(t, T0 + until_s))
    for i in range(start, stop, block):
        sl = slice(i, min(stop, i + block))
        clock.now += 0.08
        state.on_samples("frame", t[sl], rec.frame_specific_force[sl, 2])
        state.on_samples("head", t[sl], rec.head_specific_force[sl, 2])
    return stop


def _started(clock: Clock, rec: Any) -> ConsoleState:
    state = ConsoleState(ConsoleConfig(nodes=("exciter", "health_judge")), clock=clock)
    state.on_exciter_state("active")
    state.on_event(_event("start", T0, unit_id="PX-7",
                          excitation={"kind": "release", "amplitude_m": 0.02, "hold_s": RELEASE_AFTER_S}))
    return state


def test_the_live_phase_curve_follows_the_true_motion_and_the_model_curve_is_the_free_response(recording: Any
                                                                                               ) -> None:
    clock = Clock()
    state = _started(clock, recording)
    n = _feed(state, recording, clock, RELEASE_AFTER_S - 0.5)
    assert len(state.curves["phase_frame"]) == 0  # nothing before the release
    state.on_event(_event("release", T0 + RELEASE_AFTER_S))
    _feed(state, recording, clock, 12.0, start=n)
    for k, dof in enumerate(("frame", "head")):
        live = state.curves[f"phase_{dof}"]
        x, v, t = live.column("x_m"), live.column("v_mps"), live.column("t_s")
        assert len(live) > 400 and np.allclose(np.diff(t), 0.02)  # 10 s at 50 points a second
        assert -0.05 < t[0] <= 0.0  # from the hold's end, just before the release
        # each point is the simulator's state at its instant
        truth = recording.true_states[np.searchsorted(recording.t_s, RELEASE_AFTER_S + t - 1e-6)]
        # noise-free, within 0.1 % of the preload and of the peak velocity (5e-6 and 2e-5 measured)
        assert np.max(np.abs(x - truth[:, k])) < 1e-3 * 0.02
        assert np.max(np.abs(v - truth[:, 2 + k])) < 1e-3 * np.max(np.abs(truth[:, 2 + k]))
        # the healthy model's curve: exp(A t) z0 (scipy's matrix exponential, an independent reference)
        model = state.curves[f"model_phase_{dof}"]
        a = state_matrix(PantographParams())
        z0 = np.array([0.02, 0.02, 0.0, 0.0])
        for i in (0, 25, 100, len(model) - 1):
            ref = expm(a * i / 50.0) @ z0
            assert model.column("x_m")[i] == pytest.approx(ref[k], abs=1e-9)
            assert model.column("v_mps")[i] == pytest.approx(ref[2 + k], abs=1e-9)
        # and beside the trace: the model's acceleration on the hold's gravity level, from the release
        trace = state.curves[f"model_trace_{dof}"]
        assert trace.column("t_s")[0] == pytest.approx(RELEASE_AFTER_S)
        assert trace.column("a_mps2")[-1] == pytest.approx(9.80665, abs=0.01)
    status = state.status()
    assert status["test"]["preview"] == {"frame": "integrating", "head": "integrating"}
    assert status["test"]["stage"] == "response" and status["test"]["elapsed_s"] == pytest.approx(12.0, abs=0.01)


def test_the_rigs_test_after_an_approach_the_head_swinging_in_the_hold() -> None:
    """The approach leaves the pan head swinging on its spring while the frame is held: the level fitted with that
    swing keeps the head's live curve on the true motion, where the hold's mean would walk millimetres away."""
    plan = TestPlan(Release(amplitude_m=0.02, hold_s=2.0), 3.0, 20.0, PantographParams())
    rec = simulate_test(apply_faults(PantographParams(), []), plan, SimulationConfig(rate_hz=500.0, duration_s=25.0))
    clock = Clock()
    state = ConsoleState(clock=clock)
    state.on_event(_event("start", T0, excitation=plan.describe()))
    t = T0 + rec.t_s
    for i in range(0, t.size, 40):
        if i == 2520:  # the release event, heard a little after its instant (5 s)
            state.on_event(_event("release", T0 + 5.0))
        state.on_samples("frame", t[i:i + 40], rec.frame_specific_force[i:i + 40, 2])
        state.on_samples("head", t[i:i + 40], rec.head_specific_force[i:i + 40, 2])
    for k, dof in enumerate(("frame", "head")):
        live = state.curves[f"phase_{dof}"]
        truth = rec.true_states[np.searchsorted(rec.t_s, 5.0 + live.column("t_s") - 1e-6)]
        assert np.max(np.abs(live.column("x_m") - truth[:, k])) < 1e-2 * 0.02  # 2e-3 of it measured (head)
    hold = (rec.t_s > 4.0) & (rec.t_s < 4.98)
    a, tail = rec.head_specific_force[:, 2], rec.head_specific_force[rec.t_s > 24.0, 2].mean()
    level, v_end = rest_level(rec.t_s[hold], a[hold], held_head_rad_s(PantographParams()))
    assert abs(level - tail) < 1e-6 < 1e-5 < abs(float(np.mean(a[hold])) - tail)
    assert v_end == pytest.approx(rec.true_states[np.flatnonzero(hold)[-1], 3], abs=2e-6)


def test_the_model_curve_ends_once_the_response_has_died_out() -> None:
    curves = model_curves(PantographParams(), np.array([0.02, 0.02, 0.0, 0.0]))
    tail = np.max(np.abs(curves.states[-3:, :2]))
    assert tail < 0.02 * 0.01 and 2.0 < curves.t_s[-1] < 60.0
    assert release_state({"kind": "sine", "frequency_hz": 2.0}) is None
    assert release_state({"kind": "release", "amplitude_m": 0.01, "hold_s": 2.0, "head_offset": 0.0}
                         ).tolist() == [0.01, 0.0, 0.0, 0.0]


def test_a_preview_without_a_hold_says_why() -> None:
    phase = LivePhase(0.02)
    phase.released(1.0)
    t = 0.99 + np.arange(500) / 1000.0  # 10 ms before the release: no hold to measure gravity in
    phase.add(t, np.full(t.size, 9.81))
    assert phase.failed == "no rest before the release to measure gravity"


def test_the_traces_span_the_test_and_roll_between_tests(recording: Any) -> None:
    clock = Clock()
    state = ConsoleState(ConsoleConfig(idle_window_s=2.0), clock=clock)
    t = 500.0 + np.arange(5000) / 1000.0
    state.on_samples("frame", t, np.full(t.size, 9.81))
    idle = state.curves["trace_frame"]
    assert idle.meta["mode"] == "idle" and idle.column("t_s")[-1] - idle.column("t_s")[0] <= 2.0
    state = _started(clock, recording)
    _feed(state, recording, clock, 6.0)
    trace = state.curves["trace_frame"]
    assert trace.meta["mode"] == "test" and trace.meta["t0"] == T0
    assert trace.column("t_s")[0] == 0.0 and trace.column("t_s")[-1] == pytest.approx(5.99, abs=0.011)
    assert trace.column("high").max() == pytest.approx(recording.frame_specific_force[:6000, 2].max())


def test_the_verdict_goes_early_then_firm_then_final_and_unknown_says_why(recording: Any) -> None:
    clock = Clock()
    state = _started(clock, recording)
    assert state.status()["verdict"]["stage"] == "early"
    assert "no firm verdict yet" in state.status()["verdict"]["reason"]
    seen = state.changed.generation
    fault = {"type": "dashpot_leak", "severity": 0.9, "uncertainty": 0.04}
    state.on_verdict(_verdict("firm", "FAULTY", fault))
    assert state.changed.wait(seen, 0.0) == seen + 1  # every page's next frame goes at once
    firm = state.status()["verdict"]
    assert firm["stage"] == "firm" and firm["verdict"] == "FAULTY" and firm["severity_text"] == "90.0 % ± 4.0 %"
    state.on_event(_event("end", T0 + 14.0))
    state.on_verdict(_verdict("final", "FAULTY", fault))
    final = state.status()["verdict"]
    assert final["stage"] == "final" and final["firm"]["verdict"] == "FAULTY"
    assert final["fault_text"] == "dashpot_leak 90.0 % +- 4.0 %"
    # a verdict of another test is not this one's
    other = {**_verdict("final", "HEALTHY"), "test_id": "t-0"}
    state.on_verdict(other)
    assert state.status()["verdict"]["verdict"] == "FAULTY"
    # an aborted test: UNKNOWN, with the reason the judge gives
    state.on_event({**_event("start", T0 + 100.0), "test_id": "t-2"})
    state.on_event({**_event("abort", T0 + 103.0, reason="abort requested"), "test_id": "t-2"})
    view = state.status()
    assert view["test"]["stage"] == "aborted" and view["test"]["aborted"] == "abort requested"
    assert "aborted" in view["verdict"]["reason"]
    state.on_verdict({**_verdict("final", "UNKNOWN", reason="test aborted: abort requested"), "test_id": "t-2"})
    assert state.status()["verdict"]["reason"] == "test aborted: abort requested"


def test_diagnostics_go_stale_and_the_page_says_what_is_missing() -> None:
    clock = Clock()
    state = ConsoleState(ConsoleConfig(nodes=("exciter", "phase_space", "health_judge")), clock=clock)
    clock.now = 5.0
    missing = state.missing()
    assert any("exciter (/exciter): not heard" in m for m in missing)
    assert any("no data on /pantograph/accel/frame" in m for m in missing)
    assert any(m.startswith("health_judge: no diagnostics") for m in missing)
    state.on_diagnostics([("exciter: shaker tests", 0, "idle", {"lifecycle_state": "inactive"}),
                          ("health_judge: pantograph health", 2, "FAULTY: leak", {}),
                          ("health_judge: inputs", 0, "receiving", {})])
    state.on_samples("frame", np.array([1.0, 1.001]), np.array([9.8, 9.8]))
    state.on_samples("head", np.array([1.0, 1.001]), np.array([9.8, 9.8]))
    assert state.exciter_state == "inactive" and not state.status()["rig"]["armed"]
    levels = {d["node"]: d["level"] for d in state.status()["diagnostics"]}
    assert levels == {"exciter": "OK", "phase_space": "STALE", "health_judge": "ERROR"}
    assert state.missing() == ["phase_space: no diagnostics heard (not running?)"]
    clock.now += 4.0  # past stale_after_s (3 s) and the accelerometers' 2 s
    levels = {d["node"]: d["level"] for d in state.status()["diagnostics"]}
    assert levels["exciter"] == "STALE" and levels["health_judge"] == "STALE"
    assert "accelerometer frame: /pantograph/accel/frame silent for 4 s" in state.missing()


def test_frames_follow_each_other_and_a_full_one_holds_everything(recording: Any) -> None:
    clock = Clock()
    state = _started(clock, recording)
    _feed(state, recording, clock, 1.0)
    page, other = FrameCursor(), FrameCursor()
    full = state.frame(page)
    assert full["base"] is None and full["seq"] == 1 and full["protocol"] == PROTOCOL
    assert set(full["curves"]) == set(state.curves) and "history" in full
    assert state.full_frame()["curves"] == full["curves"]  # (the snapshot: the same, for no page)
    _feed(state, recording, clock, 1.5, start=1000)
    nxt = state.frame(page)
    assert nxt["base"] == 1 and nxt["seq"] == 2
    assert nxt["curves"]["trace_frame"]["from"] > 0 and "model_phase_frame" not in nxt["curves"]
    assert "history" not in nxt  # unchanged since the last frame
    # another page, opened later, starts from a full frame of everything so far
    late = state.frame(other)
    assert late["base"] is None and late["curves"]["trace_frame"]["from"] == 0
    state.set_history({"unit_id": "PX-7", "tests": []})
    assert state.frame(page)["history"] == {"unit_id": "PX-7", "tests": []}
    assert state.frame(page).get("history", "none") == "none"
    # an answer to an action is in every page's status, a refusal with the exciter's words
    state.action_asked(Action("start"))
    assert state.status()["pending"] == ["start"]
    state.action_done(Action("start"), ActionResult(False, "refused: the exciter is inactive (not armed)"))
    status = state.status()
    assert status["pending"] == [] and status["last_action"]["ok"] is False
    assert "inactive" in status["last_action"]["message"] and status["log"][-1]["level"] == "warning"


def test_the_planned_test_in_words() -> None:
    plan = {"excitation.kind": "release", "excitation.amplitude_m": 0.02, "excitation.approach_s": 5.0,
            "excitation.hold_s": 3.0, "duration_s": 75.0, "excitation.options": [""], "unit_id": "PX-7"}
    assert plan_text(plan) == "release, preload 20 mm, approach 5 s, hold 3 s, 75 s recorded"
    assert plan_text({}) == ""
