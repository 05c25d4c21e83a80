"""The exciter node: runs shaker tests. A managed (lifecycle) node, since it moves hardware
(:mod:`pantomon_core.rig.arming`): it starts unconfigured; ``configure`` loads and checks the shaker's limits and
the planned test, ``activate`` arms the shaker, and only an active exciter accepts ``~/start``; ``deactivate``,
``cleanup``, ``shutdown`` and every error command the safe state first. The launch file (its ``arm_exciter``,
default true) and the rig's process starter request ``configure`` and ``activate`` once it is up; else an operator
arms it (``ros2 lifecycle set /exciter configure``, then ``activate``). With ``autostart`` (default false; for a
lone ``ros2 run``) it configures and activates itself at start-up. The test's and the limits' parameters may be
changed while it is not active; they are loaded at the next configure.

- ``~/start`` (std_srvs/Trigger): the configured test's plan (:class:`pantomon_core.rig.plan.TestPlan`: a release
  test's smooth approach to the preload, the hold, the release, the response) checked against the shaker's
  limits; a plan beyond them is refused with the reason (never clipped), else it runs: commands on
  ``/shaker_controller/commands`` (std_msgs/Float64MultiArray ``[mode, position, velocity, effort]``, a ros2_control
  MultiInterfaceForwardCommandController's input, stamped with the instant each applies:
  :mod:`pantomon_core.rig.commands`), sent ``command_lead_s`` ahead, and the test events start, release, end on
  ``/pantomon/test_events`` (JSON, ``msgs_json/test_event.schema.json``).
- ``~/abort`` (std_srvs/Trigger): the shaker in its safe state (released) at once (an unstamped command, which a
  controller applies on receipt and which drops anything queued); an ``abort`` event.
- watchdog: either accelerometer topic silent for ``watchdog_timeout_s`` (steady clock, so a stalled ``/clock`` is
  caught too) during a test: abort, with the reason in the event.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String
from std_srvs.srv import Trigger

from pantomon_core.errors import PantomonError
from pantomon_core.io import messages
from pantomon_core.io.events import check_unit_id, run_event
from pantomon_core.io.topics import DIAGNOSTICS_TOPIC, SHAKER_COMMAND_TOPIC, TEST_EVENTS_TOPIC
from pantomon_core.live.watchdog import SilenceWatchdog
from pantomon_core.rig.arming import ACTIVE, Arming, Transition, is_plan_setting, plan_from_settings
from pantomon_core.rig.commands import command_dims
from pantomon_core.rig.plan import TestPlan, TestRun
from pantomon_core.rig.shaker import SAFE_COMMAND, ShakerCommand
from pantomon_ros import diagnostics, qos, runtime
from pantomon_ros.accel_input import AccelInput
from pantomon_ros.parameters import EXCITER, declare

NODE_NAME = "exciter"


def command_message(cmd: ShakerCommand, stamp_ns: int | None = None) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=lb, size=s, stride=st) for lb, s, st in command_dims(stamp_ns)]
    msg.data = cmd.as_array()
    return msg


class Exciter(LifecycleNode):
    """Runs shaker tests on request once configured and active; see the module docstring."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.log = self.get_logger()  # type: ignore[no-untyped-call]
        self.arming = Arming(self.plan)
        self.run: TestRun | None = None
        p = declare(self, EXCITER, refuse=self._refuse_parameters, apply=self._applied_parameters)
        self.p = p
        if p.text("unit_id"):
            check_unit_id(p.text("unit_id"))
        self.lead_ns = round(p.number("command_lead_s") * 1e9)
        self.watchdog = SilenceWatchdog(p.number("watchdog_timeout_s"))
        self.cmd_pub = self.create_publisher(Float64MultiArray, SHAKER_COMMAND_TOPIC, qos.COMMANDS)
        self.event_pub = self.create_publisher(String, TEST_EVENTS_TOPIC, qos.EVENTS)
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self.inputs = AccelInput(self, None, p.text("accel_stream"), depth=5000, poll_s=p.number("input_poll_s"),
                                 reliable=p.flag("sensor_reliable"))
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/abort", self._on_abort)
        self.tests_started = 0
        self.aborts = 0
        messages.test_event("warm-up", "start", 0.0)  # its validator built now, not at the first start
        # the commands go out on their grid whatever the timer's period; with a lead, a few ticks per lead suffice
        rate = p.number("command_rate_hz")
        self.create_timer(max(1.0 / rate, p.number("command_lead_s") / 4.0), self._on_command_tick)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.05, self._on_watchdog, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.log.info(f"ready ({'configuring and activating itself' if p.flag('autostart') else 'unconfigured'}): "
                      f"commands {rate:g} Hz, lead {p.number('command_lead_s'):g} s")
        if p.flag("autostart"):
            self.trigger_configure()  # type: ignore[no-untyped-call]
            if self.arming.plan is not None:
                self.trigger_activate()  # type: ignore[no-untyped-call]

    def plan(self) -> TestPlan:
        """The configured test, from the parameters (:func:`pantomon_core.rig.arming.plan_from_settings`)."""
        return plan_from_settings(self.p.values)

    # --- the lifecycle -------------------------------------------------------------------------------
    def _transition(self, outcome: Transition) -> TransitionCallbackReturn:
        if outcome.safe_state:
            self._abort("the exciter left the active state")  # the safe command, at once; a running test aborted
        runtime.log(self.log, "info" if outcome.ok else "error", outcome.message)
        return TransitionCallbackReturn.SUCCESS if outcome.ok else TransitionCallbackReturn.FAILURE

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition(self.arming.configure())

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition(self.arming.activate())

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition(self.arming.deactivate())

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition(self.arming.cleanup())

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition(self.arming.shutdown())

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition(self.arming.error(f"in {state.label}"))

    def _refuse_parameters(self, changes: dict[str, Any]) -> str | None:
        if changes.get("unit_id"):
            try:
                check_unit_id(str(changes["unit_id"]))
            except PantomonError as exc:
                return str(exc)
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
        refusal = self.arming.start_refusal(self.get_fully_qualified_name())
        if refusal is not None:
            return False, refusal
        if self.run is not None:
            return False, f"refused: test {self.run.test_id} is running (abort it first)"
        plan = self.arming.plan
        if plan is None:  # (an active exciter was configured with its plan)
            return False, "refused: the exciter holds no test plan: configure it again"
        self.inputs.poll()
        silent = self.inputs.silent_channel()
        if silent is not None and self.watchdog.expired(silent[1]):
            topic, silence = silent
            return False, (f"refused: no accelerometer data on {topic} "
                           f"({'never received' if math.isinf(silence) else f'silent for {silence:.2f} s'})")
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
        newest = self.inputs.latest_stamp_ns()
        return now if newest is None else max(now, newest)

    def _on_watchdog(self) -> None:
        if self.run is None:
            return
        self.inputs.poll()  # what is waiting counts: this node may have been descheduled, not the sensors silent
        silent = self.inputs.silent_channel()
        if silent is not None and self.watchdog.expired(silent[1]):
            topic, silence = silent
            what = "never received" if math.isinf(silence) else f"for {silence:.2f} s"
            self._abort(f"watchdog: no accelerometer data on {topic} {what} "
                        f"(timeout {self.watchdog.timeout_s:g} s)")

    def _publish_diagnostics(self) -> None:
        st = diagnostics.input_status(self, "shaker tests", self.inputs, extra={
            "tests_started": self.tests_started, "tests_aborted": self.aborts,
            "command_subscribers": self.cmd_pub.get_subscription_count(),
            "event_subscribers": self.event_pub.get_subscription_count(), "lifecycle_state": self.arming.state})
        st.message = (f"running test {self.run.test_id}" if self.run else
                      "idle" if self.arming.state == ACTIVE else self.arming.state) + f" ({st.message})"
        diagnostics.publish(self, self.diag_pub, st)


def _safe_on_exit(node: Exciter) -> None:
    node.cmd_pub.publish(command_message(SAFE_COMMAND))


def main(args: Sequence[str] | None = None) -> int:
    return runtime.run_node(Exciter, args, NODE_NAME, "pantomon exciter node: runs shaker tests (~/start, ~/abort).",
                            on_exit=_safe_on_exit)


if __name__ == "__main__":
    sys.exit(main())
