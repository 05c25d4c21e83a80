"""The exciter node: runs shaker tests; a managed (lifecycle) node, as ros2/demos' talker (:class:`Exciter`)."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from pantomon_core.io import messages
from pantomon_core.io.events import check_unit_id, run_event
from pantomon_core.io.topics import DIAGNOSTICS_TOPIC, SHAKER_COMMAND_TOPIC, TEST_EVENTS_TOPIC
from pantomon_core.live.watchdog import SilenceWatchdog
from pantomon_core.rig.arming import ACTIVE, Arming, Transition, is_plan_setting, plan_from_settings
from pantomon_core.rig.plan import TestPlan, TestRun
from pantomon_core.rig.rest import RestMonitor
from pantomon_core.rig.shaker import SAFE_COMMAND
from pantomon_ros import diagnostics, qos, runtime
from pantomon_ros.accel_input import AccelInput
from pantomon_ros.parameters import EXCITER, declare
from pantomon_ros.shaker_commands import command_message

NODE_NAME = "exciter"
STEADY = Clock(clock_type=ClockType.STEADY_TIME)


class Exciter(LifecycleNode):
    """Runs shaker tests: a managed node, since it moves hardware (:mod:`pantomon_core.rig.arming` holds the rules
    of each transition and state; the state is rclpy's). ``configure`` loads and checks the limits and the planned
    test (one beyond them refused with the reason, never clipped) and creates what runs a test (the command and
    watchdog timers); ``activate`` arms the shaker and enables the test-event lifecycle publisher; ``deactivate``,
    ``cleanup``, ``shutdown`` and every error command the safe state first (a running test aborted); ``cleanup``,
    ``shutdown`` and an error destroy the timers. Armed by the launch file (``arm_exciter``), the rig's
    starter, an operator (``ros2 lifecycle set /exciter configure``, then ``activate``) or ``autostart``.

    ROS parameters (``pantomon_ros.parameters.EXCITER``): ``excitation.*``, ``duration_s``, ``params_file``,
    ``limits.*`` (changed only while not active, loaded at configure), ``command_rate_hz``, ``command_lead_s``,
    ``start_margin_s``, ``watchdog_timeout_s``, ``rest.window_s``, ``rest.motion_mps2``, ``accel_stream``,
    ``sensor_reliable``, ``input_poll_s``, ``test_id_prefix``, ``unit_id``, ``autostart``.
    Services (std_srvs/Trigger, in every state; and the lifecycle's): ``~/start`` runs the configured test
    (:class:`pantomon_core.rig.plan.TestPlan`), refused with the reason unless active, idle, both accelerometers
    heard and at rest (:mod:`pantomon_core.rig.rest`); ``~/abort``: the safe state at once (unstamped: applied on
    receipt, dropping anything queued) and an ``abort`` event.
    Publishers: ``/shaker_controller/commands`` (:mod:`pantomon_ros.shaker_commands`, sent ``command_lead_s``
    ahead of their stamps), ``/pantomon/test_events`` (std_msgs/String JSON: start, release, end, abort),
    ``/diagnostics``. Subscribes to the two accelerometers in every state (the diagnostics report them, rest is
    measured before arming); the watchdog aborts a test when either is silent for ``watchdog_timeout_s``.
    """

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.log = self.get_logger()  # type: ignore[no-untyped-call]
        self.arming = Arming(self.plan, state_of=self.lifecycle_state)
        self.run: TestRun | None = None
        self.p = p = declare(self, EXCITER, refuse=self._refuse_parameters, apply=self._applied_parameters)
        if p.text("unit_id"):
            check_unit_id(p.text("unit_id"))
        self.lead_ns = round(p.number("command_lead_s") * 1e9)
        self.watchdog = SilenceWatchdog(p.number("watchdog_timeout_s"))
        # unmanaged: the safe command must reach the shaker in every state (a transition, an error, the exit), and the
        # plan's commands share its one publisher, so that no plan command sent before a safe command overtakes it
        self.cmd_pub = self.create_publisher(Float64MultiArray, SHAKER_COMMAND_TOPIC, qos.COMMANDS)
        # created once, so that the judge, the phase-space node and the recorders have matched it before any test (a
        # start event they hear late is a test they cannot judge); a lifecycle publisher: it publishes while active
        self.event_pub: Any = self.create_lifecycle_publisher(  # type: ignore[no-untyped-call]
            String, TEST_EVENTS_TOPIC, qos.EVENTS)
        self.test_timers: list[Any] = []  # the managed timers: created at configure, destroyed at cleanup and shutdown
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self.rest = RestMonitor(p.number("rest.window_s"), p.number("rest.motion_mps2"))
        self.inputs = AccelInput(self, lambda channel, t, xyz, _ns: self.rest.feed(channel, t, xyz),
                                 p.text("accel_stream"), depth=5000, poll_s=p.number("input_poll_s"),
                                 reliable=p.flag("sensor_reliable"))
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/abort", self._on_abort)
        self.tests_started = self.aborts = 0
        messages.test_event("warm-up", "start", 0.0)  # its validator built now, not at the first start
        self.create_timer(1.0, self._publish_diagnostics, clock=STEADY)
        self.log.info(f"ready ({'configuring and activating itself' if p.flag('autostart') else 'unconfigured'}): "
                      f"commands {p.number('command_rate_hz'):g} Hz, lead {p.number('command_lead_s'):g} s")
        if p.flag("autostart"):
            self.trigger_configure()  # type: ignore[no-untyped-call]
            if self.arming.plan is not None:
                self.trigger_activate()  # type: ignore[no-untyped-call]

    def plan(self) -> TestPlan:
        """The configured test, from the parameters (:func:`pantomon_core.rig.arming.plan_from_settings`)."""
        return plan_from_settings(self.p.values)

    def lifecycle_state(self) -> str:
        """The lifecycle state's label, rclpy's (what ``~/get_state`` answers; Jazzy's rclpy has no public getter)."""
        return str(self._state_machine.current_state[1])

    # --- the lifecycle: the rules of rig.arming, then rclpy's own transition of the managed entities -------------
    def _transition(self, outcome: Transition, managed: Callable[[LifecycleState], TransitionCallbackReturn],
                    state: LifecycleState) -> TransitionCallbackReturn:
        if outcome.safe_state:  # the safe command at once, a running test aborted (its event still published)
            self._abort("the exciter left the active state")
        runtime.log(self.log, "info" if outcome.ok else "error", outcome.message)
        result = managed(state)  # super()'s: the managed entities' own (the lifecycle publisher enabled or disabled)
        if self.arming.plan is None:
            self._destroy_test_timers()
        return result if outcome.ok else TransitionCallbackReturn.FAILURE

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        outcome = self.arming.configure()
        if outcome.ok:
            # the commands go out on their grid whatever the timer's period; with a lead, a few ticks per lead do
            period = max(1.0 / self.p.number("command_rate_hz"), self.p.number("command_lead_s") / 4.0)
            self.test_timers = [self.create_timer(period, self._on_command_tick),
                                self.create_timer(0.05, self._on_watchdog, clock=STEADY)]
        return self._transition(outcome, super().on_configure, state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition(self.arming.activate(), super().on_activate, state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition(self.arming.deactivate(), super().on_deactivate, state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition(self.arming.cleanup(), super().on_cleanup, state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition(self.arming.shutdown(), super().on_shutdown, state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition(self.arming.error(f"in {state.label}"), super().on_error, state)

    def _destroy_test_timers(self) -> None:
        for timer in self.test_timers:
            self.destroy_timer(timer)
        self.test_timers = []

    def _refuse_parameters(self, changes: dict[str, Any]) -> str | None:
        return self.arming.parameter_refusal(changes, self.run.test_id if self.run is not None else None)

    def _applied_parameters(self, names: list[str]) -> None:
        if any(map(is_plan_setting, names)) and self.arming.plan is not None:
            self.log.info(f"{', '.join(names)} changed: loaded at the next configure (cleanup, then configure)")

    # --- services ------------------------------------------------------------------------------------
    def _on_start(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        resp.success, resp.message = self._start()
        runtime.log(self.log, "info" if resp.success else "warning", resp.message)
        return resp

    def _start(self) -> tuple[bool, str]:
        refusal = self.arming.start_refusal(self.get_fully_qualified_name(), self.run.test_id if self.run else None)
        if refusal is not None or (plan := self.arming.plan) is None:
            return False, refusal or "refused: no test configured"
        if (silent := self._silence()) is not None:
            return False, f"refused: no accelerometer data on {silent}"
        if (moving := self.rest.refusal({c: sub.topic_name for c, sub in self.inputs.subs.items()})) is not None:
            return False, moving
        self.tests_started += 1
        # the motion starts one lead ahead of the plant's time, so that even its first command arrives before it
        # applies (this node's clock may lag the plant's on a busy machine: the newest sample tells)
        t0 = self._plant_now_ns() + self.lead_ns + round(self.p.number("start_margin_s") * 1e9)
        stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime())
        test_id = f"{self.p.text('test_id_prefix')}-{stamp}-{self.tests_started:04d}"
        self.run = TestRun(test_id, plan, t0, self.p.number("command_rate_hz"), unit_id=self.p.text("unit_id") or None)
        self.cmd_pub.publish(command_message(plan.engage_command(), self._plant_now_ns()))
        self._event(self.run, "start", t0, plan.describe())
        self._on_command_tick()
        self.log.info(f"test {test_id}: {plan.describe()}")
        return True, f"started test {test_id}"

    def _on_abort(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        test = self.run.test_id if self.run is not None else None
        self._abort("abort requested")
        resp.success = True
        resp.message = (f"aborted test {test}" if test else "no test running") + \
            "; shaker put in its safe state (released)"
        return resp

    def _abort(self, reason: str) -> None:
        self.cmd_pub.publish(command_message(SAFE_COMMAND))  # unstamped: at once, and drops the queued plan
        if self.run is not None:
            # the frame let go: to settle, then rest again (the run's plan: an error or shutdown clears the armed one)
            self.rest.released(self._plant_now_ns() * 1e-9, self.run.plan.settle_s)
            self.aborts += 1
            self._event(self.run, "abort", max(0, runtime.now_ns(self)), None, reason)
            self.log.error(f"test {self.run.test_id} aborted: {reason}")
        self.run = None

    def _event(self, run: TestRun, name: str, stamp_ns: int, excitation: dict[str, Any] | None = None,
               reason: str | None = None) -> None:
        msg = run_event(run, name, stamp_ns, excitation, reason)
        self.event_pub.publish(String(data=messages.encode("test_event", msg)))

    # --- timers --------------------------------------------------------------------------------------
    def _on_command_tick(self) -> None:
        run = self.run
        if run is None:
            return
        for stamp, cmd in run.commands_until(self._plant_now_ns() + self.lead_ns):
            self.cmd_pub.publish(command_message(cmd, stamp))
        for name, stamp in run.events_due(runtime.now_ns(self)):
            if name == "end":
                self.cmd_pub.publish(command_message(SAFE_COMMAND, stamp))
            self._event(run, name, stamp)
        if run.ended:
            self.log.info(f"test {run.test_id} ended")
            self.run = None

    def _plant_now_ns(self) -> int:
        """This node's time, or the newest accelerometer stamp if that is later (ns)."""
        now = runtime.now_ns(self)
        return max(now, self.inputs.latest_stamp_ns() or now)

    def _silence(self) -> str | None:
        """The input silent beyond the watchdog's timeout and how, or None."""
        self.inputs.poll()  # what is waiting counts: this node may have been descheduled, not the sensors silent
        silent = self.inputs.silent_channel()
        if silent is None or not self.watchdog.expired(silent[1]):
            return None
        return f"{silent[0]} ({'never received' if math.isinf(silent[1]) else f'silent for {silent[1]:.2f} s'})"

    def _on_watchdog(self) -> None:
        if self.run is not None and (silent := self._silence()) is not None:
            self._abort(f"watchdog: no accelerometer data on {silent} (timeout {self.watchdog.timeout_s:g} s)")

    def _publish_diagnostics(self) -> None:
        st = diagnostics.input_status(self, "shaker tests", self.inputs, extra={
            "tests_started": self.tests_started, "tests_aborted": self.aborts,
            "command_subscribers": self.cmd_pub.get_subscription_count(),
            "event_subscribers": self.event_pub.get_subscription_count(), "lifecycle_state": self.arming.state})
        st.message = (f"running test {self.run.test_id}" if self.run else
                      "idle" if self.arming.state == ACTIVE else self.arming.state) + f" ({st.message})"
        diagnostics.publish(self, self.diag_pub, st)


def main(args: Sequence[str] | None = None) -> int:
    return runtime.run_node(Exciter, args, NODE_NAME, "pantomon exciter node: runs shaker tests (~/start, ~/abort).",
                            on_exit=lambda node: node.cmd_pub.publish(command_message(SAFE_COMMAND)))


if __name__ == "__main__":
    sys.exit(main())
