"""The exciter node: runs a shaker test.

- ``~/start`` (std_srvs/Trigger): checks the configured excitation against the shaker limits with the core
  (``pantomon_core.rig.simulation.check_excitation``, and the approach's velocity), refuses a test beyond them with
  the reason in the response (never clips), else runs it: commands on ``/shaker_controller/commands``
  (std_msgs/Float64MultiArray ``[mode, position, velocity, effort]``, a ros2_control
  MultiInterfaceForwardCommandController's input, stamped with the instant each applies:
  :mod:`pantomon_core.rig.commands`) on a grid of ``command_rate_hz``, sent ``command_lead_s`` ahead, and the test
  events start, release, end (JSON, ``msgs_json/test_event.schema.json``) on ``/pantomon/test_events``.
- ``~/abort`` (std_srvs/Trigger): the shaker in its safe state (released) at once (an unstamped command, which a
  controller applies on receipt and which drops anything queued); an ``abort`` event.
- watchdog: either accelerometer topic silent for ``watchdog_timeout_s`` (steady clock, so a stalled ``/clock``
  is caught too) during a test -> abort, with the reason in the event.

A release test starts from the frame at rest at equilibrium: the exciter first brings the frame to the preload
along a smooth approach of ``excitation.approach_s`` seconds (a smoothstep with five derivatives zero at both
ends, so the undamped pan head is left at rest), holds it for ``excitation.hold_s`` and releases it at an exact
instant, which the ``release`` event carries. The approach is part of the test (between ``start`` and
``release``).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, KeyValue
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String
from std_srvs.srv import Trigger

from pantomon_core.errors import PantomonError, ShakerLimitError
from pantomon_core.io import messages
from pantomon_core.io.topics import DIAGNOSTICS_TOPIC, SHAKER_COMMAND_TOPIC, TEST_EVENTS_TOPIC
from pantomon_core.model.faults import PlantModel
from pantomon_core.model.params import PantographParams, load_params
from pantomon_core.rig.commands import approach_command, command_dims, smoothstep_peak_slope
from pantomon_core.rig.shaker import (
    EXCITATIONS,
    SAFE_COMMAND,
    Excitation,
    Release,
    ShakerCommand,
    ShakerCoupling,
    ShakerLimits,
    make_excitation,
)
from pantomon_core.rig.simulation import SimulationConfig, check_excitation
from pantomon_ros import rosutil
from pantomon_ros.accel_input import STREAMS, AccelInput, input_status

NODE_NAME = "exciter"


@dataclass
class _Test:
    test_id: str
    excitation: Excitation
    t0_ns: int             # ROS time of the start
    approach_s: float      # approach before the profile's own t = 0
    duration_s: float      # from the start
    release_ns: int | None  # the release instant (release tests)
    end_ns: int
    next_k: int = 0        # next grid point to send
    release_sent: bool = False
    release_announced: bool = False
    target_m: float = 0.0


def parse_options(items: Sequence[str]) -> dict[str, float]:
    """``NAME=VALUE`` excitation options (as ``pantomon simulate --set``)."""
    out: dict[str, float] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise ShakerLimitError(f"excitation option {item!r}: expected NAME=VALUE")
        try:
            out[key.strip()] = float(value)
        except ValueError:
            raise ShakerLimitError(f"excitation option {item!r}: {value!r} is not a number") from None
    return out


def command_message(cmd: ShakerCommand, stamp_ns: int | None = None) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=lb, size=s, stride=st) for lb, s, st in command_dims(stamp_ns)]
    msg.data = cmd.as_array()
    return msg


class Exciter(Node):
    """Runs shaker tests on request; see the module docstring."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.log = self.get_logger()  # type: ignore[no-untyped-call]
        d = rosutil
        self.kind = d.declare_str(self, "excitation.kind", "release", "excitation profile",
                                  choices=tuple(EXCITATIONS))
        self.amplitude_m = d.declare_float(self, "excitation.amplitude_m", 0.02, -1.0, 1.0,
                                           "release test: preload of the frame, m")
        self.hold_s = d.declare_float(self, "excitation.hold_s", 3.0, 0.0, 600.0,
                                      "release test: hold at the preload before the release, s")
        self.approach_s = d.declare_float(self, "excitation.approach_s", 5.0, 0.1, 600.0,
                                          "release test: smooth approach from rest to the preload, s")
        self.options = d.declare_str_list(self, "excitation.options",
                                          "other profile options NAME=VALUE, e.g. peak_force_n=40 (impulse)")
        self.duration_s = d.declare_float(self, "duration_s", 75.0, 0.5, 3600.0,
                                          "test length from the release (release) or the start (others), s")
        self.limits = ShakerLimits(
            stroke_m=d.declare_float(self, "limits.stroke_m", 0.05, 1e-6, 10.0, "shaker stroke, m"),
            force_n=d.declare_float(self, "limits.force_n", 200.0, 1e-3, 1e6, "shaker force limit, N"),
            velocity_mps=d.declare_float(self, "limits.velocity_mps", 1.0, 1e-6, 100.0,
                                         "shaker velocity limit, m/s"),
            frequency_hz=d.declare_float(self, "limits.frequency_hz", 50.0, 0.01, 10000.0,
                                         "shaker bandwidth, Hz"),
        )
        self.command_rate_hz = d.declare_float(self, "command_rate_hz", 200.0, 1.0, 5000.0,
                                               "rate of the shaker commands during a test, Hz")
        self.command_lead_s = d.declare_float(
            self, "command_lead_s", 0.0, 0.0, 10.0,
            "send each command this long before it applies (its stamp): 0 for a controller that applies "
            "commands on receipt, > 0 for one that honours the stamps (the simulated plant), s")
        self.start_margin_s = d.declare_float(
            self, "start_margin_s", 0.0, 0.0, 60.0,
            "the motion starts this long after the start request (beyond command_lead_s): room for this node's "
            "view of the plant's clock to lag on a busy machine, s")
        self.watchdog_timeout_s = d.declare_float(
            self, "watchdog_timeout_s", 1.0, 0.0, 600.0,
            "abort a test if an accelerometer topic is silent this long (steady clock), s; 0 disables")
        stream = d.declare_str(self, "accel_stream", "imu", "accelerometer input: imu or batch (<topic>/batch)",
                               choices=STREAMS)
        params_file = d.declare_str(self, "params_file", "",
                                    "model parameter file (YAML/JSON) for predicting the motion against the "
                                    "limits; empty: the paper's operating point")
        self.test_id_prefix = d.declare_str(self, "test_id_prefix", "test", "prefix of the test ids")
        self.params = load_params(params_file) if params_file else PantographParams()
        self.coupling = ShakerCoupling()

        self.cmd_pub = self.create_publisher(Float64MultiArray, SHAKER_COMMAND_TOPIC, rosutil.COMMAND_QOS)
        self.event_pub = self.create_publisher(String, TEST_EVENTS_TOPIC, rosutil.EVENTS_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        poll = d.declare_float(self, "input_poll_s", 0.05, 0.0, 1.0,
                               "take the waiting accelerometer messages this often (steady), s; 0: on arrival")
        self.inputs = AccelInput(self, None, stream, depth=5000, poll_s=poll)
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/abort", self._on_abort)
        self.test: _Test | None = None
        self.test_count = 0
        self.aborts = 0
        # the commands go out on their grid whatever the timer's period; with a lead, a few ticks per lead suffice
        period = max(1.0 / self.command_rate_hz, self.command_lead_s / 4.0)
        self.command_timer = self.create_timer(period, self._on_command_tick)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.watchdog_timer = self.create_timer(0.05, self._on_watchdog, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self._check_configured_test()
        self.log.info(
            f"ready: excitation {self.kind}, limits stroke {self.limits.stroke_m:g} m, force "
            f"{self.limits.force_n:g} N, velocity {self.limits.velocity_mps:g} m/s, bandwidth "
            f"{self.limits.frequency_hz:g} Hz; commands {self.command_rate_hz:g} Hz, lead {self.command_lead_s:g} s")

    # --- the test ------------------------------------------------------------------------------------
    def build_excitation(self) -> Excitation:
        options = parse_options(self.options)
        if self.kind == "release":
            options.setdefault("amplitude_m", self.amplitude_m)
            options.setdefault("hold_s", self.hold_s)
        return make_excitation(self.kind, **options)

    def check(self, excitation: Excitation) -> None:
        """Refuse (ShakerLimitError) a test beyond the shaker's limits, before any motion."""
        profile_s = self.duration_s + (excitation.release_s or 0.0)
        config = SimulationConfig(duration_s=min(profile_s, 3600.0), limits=self.limits, coupling=self.coupling)
        check_excitation(excitation, PlantModel(self.params), config)
        if isinstance(excitation, Release):
            target = excitation.hold_command_m(self.coupling, self.params.k_p)
            v = abs(target) * smoothstep_peak_slope() / self.approach_s
            if v > self.limits.velocity_mps:
                raise ShakerLimitError(f"release: the approach to the preload in {self.approach_s:g} s needs "
                                       f"{v:.4g} m/s, beyond the shaker's velocity limit "
                                       f"{self.limits.velocity_mps:.4g} m/s; approach more slowly")
            if abs(target) > self.limits.stroke_m:
                raise ShakerLimitError(f"release: the hold command {abs(target):.4g} m is beyond the shaker's "
                                       f"stroke {self.limits.stroke_m:.4g} m")

    def _check_configured_test(self) -> None:
        """The configured test checked against the limits once at start-up: a test that would be refused is in
        the log at once, not only at the first request; and what a start runs (the limit check's simulation,
        the commands) is loaded before it, so that the first test's memory and response time are as the rest."""
        try:
            excitation = self.build_excitation()
            self.check(excitation)
        except PantomonError as exc:
            self.log.warning(f"the configured test would be refused at ~/start: {' '.join(str(exc).split())}")
            return
        dry_run = self._plan("check", excitation, 0)
        for tau_s in (0.0, 0.5 * dry_run.approach_s, dry_run.approach_s + 0.1):
            self.command_at(dry_run, tau_s)

    def _plan(self, test_id: str, excitation: Excitation, t0_ns: int) -> _Test:
        """A test of ``excitation`` starting at ``t0_ns`` (ROS time): a release test's approach first."""
        approach = self.approach_s if isinstance(excitation, Release) else 0.0
        profile_s = self.duration_s + (excitation.release_s or 0.0)
        release_ns = None if excitation.release_s is None else t0_ns + round((approach + excitation.release_s) * 1e9)
        target = excitation.hold_command_m(self.coupling, self.params.k_p) if isinstance(excitation, Release) else 0.0
        return _Test(test_id, excitation, t0_ns, approach, approach + profile_s, release_ns,
                     t0_ns + round((approach + profile_s) * 1e9), target_m=target)

    def _on_start(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        if self.test is not None:
            resp.success = False
            resp.message = f"refused: test {self.test.test_id} is running (abort it first)"
            return resp
        try:
            excitation = self.build_excitation()
            self.check(excitation)
        except PantomonError as exc:
            resp.success = False
            resp.message = f"refused: {' '.join(str(exc).split())}"
            self.log.warning(resp.message)
            return resp
        silent = self.inputs.silent_channel()
        if self.watchdog_timeout_s > 0 and silent is not None and silent[1] > self.watchdog_timeout_s:
            topic, silence = silent
            resp.success = False
            resp.message = (f"refused: no accelerometer data on {topic} "
                            f"({'never received' if math.isinf(silence) else f'silent for {silence:.2f} s'})")
            self.log.warning(resp.message)
            return resp
        self.test_count += 1
        # the motion starts one lead ahead of the plant's time, so that even its first command arrives before it
        # applies (this node's clock may lag the plant's on a busy machine: the newest sample tells)
        self.inputs.poll()
        t0 = self._plant_now_ns() + round((self.command_lead_s + self.start_margin_s) * 1e9)
        test_id = f"{self.test_id_prefix}-{time.strftime('%Y%m%dT%H%M%S', time.gmtime())}-{self.test_count:04d}"
        self.test = self._plan(test_id, excitation, t0)
        approach = self.test.approach_s
        self._event("start", t0, excitation.describe() | ({"approach_s": approach} if approach else {}))
        self._on_command_tick()
        resp.success = True
        resp.message = f"started test {test_id}"
        self.log.info(f"{resp.message}: {excitation.describe()}")
        return resp

    def _on_abort(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        self.cmd_pub.publish(command_message(SAFE_COMMAND))
        if self.test is None:
            resp.success = True
            resp.message = "no test running; shaker put in its safe state (released)"
            return resp
        test_id = self.test.test_id
        self._abort("abort requested")
        resp.success = True
        resp.message = f"aborted test {test_id}; shaker put in its safe state (released)"
        return resp

    def _abort(self, reason: str) -> None:
        self.cmd_pub.publish(command_message(SAFE_COMMAND))  # unstamped: at once, and drops the queued plan
        if self.test is not None:
            self.aborts += 1
            self._event("abort", max(0, int(self.get_clock().now().nanoseconds)), None, reason)
            self.log.error(f"test {self.test.test_id} aborted: {reason}")
        self.test = None

    def _event(self, name: str, stamp_ns: int, excitation: dict[str, Any] | None = None,
               reason: str | None = None) -> None:
        assert self.test is not None
        msg = messages.test_event(self.test.test_id, name, stamp_ns * 1e-9, excitation, reason)
        self.event_pub.publish(String(data=messages.encode("test_event", msg)))

    def command_at(self, test: _Test, tau_s: float) -> ShakerCommand:
        """The command ``tau_s`` seconds after the test's start."""
        exc = test.excitation
        if tau_s < test.approach_s and isinstance(exc, Release):
            return approach_command(test.target_m, tau_s, test.approach_s)
        series = exc.commands(np.array([tau_s - test.approach_s]), self.coupling, self.params.k_p)
        return series.at(0)

    def _on_command_tick(self) -> None:
        test = self.test
        if test is None:
            return
        now = int(self.get_clock().now().nanoseconds)
        horizon = min(self._plant_now_ns() + round(self.command_lead_s * 1e9), test.end_ns)
        period_ns = 1e9 / self.command_rate_hz
        # the grid points up to the horizon, and the release at its exact instant
        while True:
            stamp = test.t0_ns + round(test.next_k * period_ns)
            if test.release_ns is not None and not test.release_sent and test.release_ns <= min(stamp, horizon):
                test.release_sent = True
                self._send(test, test.release_ns)
                continue
            if stamp > horizon:
                break
            test.next_k += 1
            if stamp != test.release_ns:
                self._send(test, stamp)
        if test.release_ns is not None and not test.release_announced and now >= test.release_ns:
            test.release_announced = True
            self._event("release", test.release_ns)
        if now >= test.end_ns:
            self.cmd_pub.publish(command_message(SAFE_COMMAND, test.end_ns))
            self._event("end", test.end_ns)
            self.log.info(f"test {test.test_id} ended")
            self.test = None

    def _plant_now_ns(self) -> int:
        """This node's time, or the newest accelerometer stamp if that is later (ns)."""
        now = int(self.get_clock().now().nanoseconds)
        newest = self.inputs.latest_stamp_ns()
        return now if newest is None else max(now, newest)

    def _send(self, test: _Test, stamp_ns: int) -> None:
        tau = (stamp_ns - test.t0_ns) * 1e-9
        self.cmd_pub.publish(command_message(self.command_at(test, tau), stamp_ns))

    def _on_watchdog(self) -> None:
        if self.test is None or self.watchdog_timeout_s <= 0:
            return
        self.inputs.poll()  # what is waiting counts: this node may have been descheduled, not the sensors silent
        silent = self.inputs.silent_channel()
        if silent is not None and silent[1] > self.watchdog_timeout_s:
            topic, silence = silent
            what = "never received" if math.isinf(silence) else f"for {silence:.2f} s"
            self._abort(f"watchdog: no accelerometer data on {topic} {what} (timeout {self.watchdog_timeout_s:g} s)")

    def _publish_diagnostics(self) -> None:
        st = input_status(self, "shaker tests", self.inputs)
        st.message = (f"running test {self.test.test_id}" if self.test else "idle") + f" ({st.message})"
        st.values += [KeyValue(key="tests_started", value=str(self.test_count)),
                      KeyValue(key="tests_aborted", value=str(self.aborts)),
                      KeyValue(key="command_subscribers", value=str(self.cmd_pub.get_subscription_count())),
                      KeyValue(key="event_subscribers", value=str(self.event_pub.get_subscription_count()))]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(arr)


def _safe_on_exit(node: Exciter) -> None:
    node.cmd_pub.publish(command_message(SAFE_COMMAND))


def main(args: Sequence[str] | None = None) -> int:
    return rosutil.run_node(Exciter, args, "exciter", "pantomon exciter node: runs shaker tests (~/start, ~/abort).",
                            on_exit=_safe_on_exit)


if __name__ == "__main__":
    sys.exit(main())
