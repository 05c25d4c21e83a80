"""Who may move the shaker: the exciter's managed (lifecycle) states, ROS-free.

A managed node is brought up in steps (ROS 2's node lifecycle, as for ros2_control's hardware components):

- ``unconfigured``: nothing loaded; a start is refused.
- configure: the shaker's limits and the planned test are loaded and checked (a test beyond the limits is
  refused here, with the reason, and the node stays unconfigured): ``inactive``.
- activate: the shaker is armed: ``active``, the only state in which a start is accepted.
- deactivate, cleanup, shutdown and every error: the shaker is commanded to its safe state first (released),
  whatever test was running is aborted, and the node is disarmed.

:class:`Arming` holds that state and says why a start is refused; the node (``pantomon_ros.exciter``) maps the
lifecycle callbacks onto it and sends the safe command it asks for.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, fields
from typing import Any

from pantomon_core.errors import PantomonError
from pantomon_core.model.params import PantographParams, load_params
from pantomon_core.rig.plan import DEFAULT_SETTLE_S, TestPlan, parse_options
from pantomon_core.rig.shaker import ShakerLimits, make_excitation

UNCONFIGURED, INACTIVE, ACTIVE, FINALIZED = "unconfigured", "inactive", "active", "finalized"


@dataclass(frozen=True)
class Transition:
    """The outcome of a lifecycle transition: whether it succeeded, what to log, and whether the shaker must be
    put in its safe state (before anything else)."""

    ok: bool
    message: str
    safe_state: bool = False


def is_plan_setting(name: str) -> bool:
    """Whether a setting is one that configure loads (the test and the shaker's limits)."""
    return name.startswith(("excitation.", "limits.")) or name in ("duration_s", "params_file")


def plan_from_settings(settings: Mapping[str, Any]) -> TestPlan:
    """The configured test from the exciter's settings by their parameter names (``excitation.*``, ``limits.*``,
    ``duration_s``, ``params_file``; ``excitation.releases`` and ``excitation.settle_s`` for a test of several
    releases), checked against the limits (a settle too short for the response to die out included), and what a
    start runs loaded now.

    Raises:
        ShakerLimitError: beyond the shaker's limits.
        PantomonError: a bad parameter file or excitation option.
    """
    limits = ShakerLimits(**{f.name: float(settings[f"limits.{f.name}"]) for f in fields(ShakerLimits)})
    params_file = str(settings["params_file"])
    params = load_params(params_file) if params_file else PantographParams()
    kind = str(settings["excitation.kind"])
    options = parse_options([str(o) for o in settings["excitation.options"] if str(o).strip()])
    if kind == "release":
        options.setdefault("amplitude_m", float(settings["excitation.amplitude_m"]))
        options.setdefault("hold_s", float(settings["excitation.hold_s"]))
    approach_s = float(settings["excitation.approach_s"]) if kind == "release" else 0.0
    releases = int(settings.get("excitation.releases", 1))
    if releases > 1 and kind != "release":
        raise PantomonError(f"excitation.releases {releases}: only a release test has several releases")
    settle_s = float(settings.get("excitation.settle_s", DEFAULT_SETTLE_S))
    plan = TestPlan(make_excitation(kind, **options), approach_s, float(settings["duration_s"]), params,
                    limits=limits, releases=releases if kind == "release" else 1, settle_s=settle_s)
    plan.check()
    for tau_s in (0.0, 0.5 * plan.approach_s, plan.approach_s + 0.1):
        plan.command_at(tau_s)
    return plan


class Arming:
    """The exciter's managed state; see the module docstring. ``load_plan`` builds and checks the configured test
    (raising :class:`PantomonError`, e.g. ``ShakerLimitError``, for one that must be refused)."""

    def __init__(self, load_plan: Callable[[], TestPlan]) -> None:
        self.load_plan = load_plan
        self.state = UNCONFIGURED
        self.plan: TestPlan | None = None
        self.refused: str | None = None  # why the last configure failed

    def configure(self) -> Transition:
        try:
            plan = self.load_plan()
        except PantomonError as exc:
            self.refused = " ".join(str(exc).split())
            self.plan = None
            return Transition(False, f"configure refused: {self.refused}")
        self.plan, self.refused, self.state = plan, None, INACTIVE
        return Transition(True, f"configured: {plan.describe()}")

    def activate(self) -> Transition:
        self.state = ACTIVE
        return Transition(True, "active: the shaker is armed, ~/start runs the configured test")

    def deactivate(self) -> Transition:
        self.state = INACTIVE
        return Transition(True, "inactive: shaker in its safe state, disarmed", safe_state=True)

    def cleanup(self) -> Transition:
        self.state, self.plan = UNCONFIGURED, None
        return Transition(True, "unconfigured: shaker in its safe state, test plan unloaded", safe_state=True)

    def shutdown(self) -> Transition:
        self.state, self.plan = FINALIZED, None
        return Transition(True, "shut down: shaker in its safe state", safe_state=True)

    def error(self, what: str) -> Transition:
        self.state, self.plan = UNCONFIGURED, None
        return Transition(True, f"error ({what}): shaker in its safe state, back to unconfigured", safe_state=True)

    def start_refusal(self, node: str = "/exciter") -> str | None:
        """Why a start is refused now (None: it may start); ``node``: the exciter's full name, for the advice."""
        if self.state == ACTIVE:
            return None
        if self.state == INACTIVE:
            return f"refused: the exciter is inactive (not armed): activate it first (ros2 lifecycle set {node} " \
                   "activate)"
        if self.state == UNCONFIGURED:
            why = f" (the last configure was refused: {self.refused})" if self.refused else ""
            return f"refused: the exciter is unconfigured{why}: configure and activate it first (ros2 lifecycle " \
                   f"set {node} configure, then activate)"
        return f"refused: the exciter is {self.state}"

    def parameter_refusal(self, names: Iterable[str] = ("excitation.kind",), running_test: str | None = None
                          ) -> str | None:
        """Why a change of the settings ``names`` is refused now: none while a test runs; and an armed exciter
        keeps the test and limits it was configured with (deactivate and configure again to load others)."""
        if running_test is not None:
            return f"test {running_test} is running (abort it first)"
        if self.state == ACTIVE and any(is_plan_setting(n) for n in names):
            return "the exciter is active (armed): deactivate it, change the parameter, then configure again"
        return None
