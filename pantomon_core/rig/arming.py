"""Who may move the shaker: the exciter's managed (lifecycle) states, ROS-free.

A managed node is brought up in steps (ROS 2's node lifecycle, as for ros2_control's hardware components):

- ``unconfigured``: nothing loaded; a start is refused.
- configure: the shaker's limits and the planned test are loaded and checked (a test beyond the limits is
  refused here, with the reason, and the node stays unconfigured): ``inactive``.
- activate: the shaker is armed: ``active``, the only state in which a start is accepted.
- deactivate, cleanup, shutdown and every error: the shaker is commanded to its safe state first (released),
  whatever test was running is aborted, and the node is disarmed.

:class:`Arming` says what each transition does (loads the plan, asks for the safe state) and why a start or a
change of a parameter is refused in the state the lifecycle is in. In the node (``pantomon_ros.exciter``, which maps
the lifecycle callbacks onto these rules and sends the safe command they ask for) that state is rclpy's, read when a
rule is asked, with no copy kept beside it; only without a lifecycle (ROS-free) does :class:`Arming` follow it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, fields
from typing import Any

from pantomon_core.errors import PantomonError
from pantomon_core.io.events import check_unit_id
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
    """The exciter's rules for its managed states; see the module docstring. ``load_plan`` builds and checks the
    configured test (raising :class:`PantomonError`, e.g. ``ShakerLimitError``, for one that must be refused).

    The state is the lifecycle's, not this object's: ``state_of`` reads it (the node: rclpy's state machine, the one
    ``~/get_state`` answers from). Without it (ROS-free: the tests, a driver of its own) the state is followed here
    from the transitions' outcomes. What this object holds is what the lifecycle does not: the loaded plan and why
    the last configure was refused."""

    def __init__(self, load_plan: Callable[[], TestPlan], state_of: Callable[[], str] | None = None) -> None:
        self.load_plan = load_plan
        self.state_of = state_of
        self._followed = UNCONFIGURED
        self.plan: TestPlan | None = None
        self.refused: str | None = None  # why the last configure failed

    @property
    def state(self) -> str:
        """The lifecycle state's label (``unconfigured``, ``inactive``, ``active``, ``finalized``, or a transition's
        while one runs)."""
        return self.state_of() if self.state_of is not None else self._followed

    def _reached(self, state: str) -> None:
        if self.state_of is None:
            self._followed = state

    def configure(self) -> Transition:
        try:
            plan = self.load_plan()
        except PantomonError as exc:
            self.refused = " ".join(str(exc).split())
            self.plan = None
            return Transition(False, f"configure refused: {self.refused}")
        self.plan, self.refused = plan, None
        self._reached(INACTIVE)
        return Transition(True, f"configured: {plan.describe()}")

    def activate(self) -> Transition:
        self._reached(ACTIVE)
        return Transition(True, "active: the shaker is armed, ~/start runs the configured test")

    def deactivate(self) -> Transition:
        self._reached(INACTIVE)
        return Transition(True, "inactive: shaker in its safe state, disarmed", safe_state=True)

    def cleanup(self) -> Transition:
        self.plan = None
        self._reached(UNCONFIGURED)
        return Transition(True, "unconfigured: shaker in its safe state, test plan unloaded", safe_state=True)

    def shutdown(self) -> Transition:
        self.plan = None
        self._reached(FINALIZED)
        return Transition(True, "shut down: shaker in its safe state", safe_state=True)

    def error(self, what: str) -> Transition:
        self.plan = None
        self._reached(UNCONFIGURED)
        return Transition(True, f"error ({what}): shaker in its safe state, back to unconfigured", safe_state=True)

    def start_refusal(self, node: str = "/exciter", running_test: str | None = None) -> str | None:
        """Why a start is refused now (None: it may start); ``node``: the exciter's full name, for the advice;
        ``running_test``: the test running, if one is."""
        if self.state == ACTIVE:
            return None if running_test is None else f"refused: test {running_test} is running (abort it first)"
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
        """Why a change of the settings ``names`` (or of their values: a mapping of them) is refused now: a unit id
        that is not one; none while a test runs; and an armed exciter keeps the test and limits it was configured
        with (deactivate and configure again to load others)."""
        if isinstance(names, Mapping) and names.get("unit_id"):
            try:
                check_unit_id(str(names["unit_id"]))
            except PantomonError as exc:
                return str(exc)
        if running_test is not None:
            return f"test {running_test} is running (abort it first)"
        if self.state == ACTIVE and any(is_plan_setting(n) for n in names):
            return "the exciter is active (armed): deactivate it, change the parameter, then configure again"
        return None
