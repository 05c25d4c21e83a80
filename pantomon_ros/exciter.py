"""The exciter node: runs a shaker test.

- ``~/start`` (std_srvs/Trigger): checks the configured excitation against the shaker limits with the core
  (``pantomon_core.simulation.check_excitation``), refuses a test beyond them with the reason in the
  response (never clips), else runs it: commands on ``/shaker_controller/commands``
  (std_msgs/Float64MultiArray ``[mode, position, velocity, effort]``, a ros2_control
  MultiInterfaceForwardCommandController's input) at ``command_rate_hz``, and the test events start,
  release, end (JSON, ``msgs_json/test_event.schema.json``) on ``/pantomon/test_events``.
- ``~/abort`` (std_srvs/Trigger): the shaker in its safe state (released) at once; an ``abort`` event.
- watchdog: either accelerometer topic silent for ``watchdog_timeout_s`` (steady clock, so a stalled
  ``/clock`` is caught too) during a test -> abort, with the reason in the event.

A release test starts from the frame at rest at equilibrium: the exciter first brings the frame to the
preload along a smooth (raised-cosine) approach of ``excitation.approach_s`` seconds, then holds and
releases as the core profile says. The approach is part of the test (between ``start`` and ``release``).
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import rclpy
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String
from std_srvs.srv import Trigger

from pantomon_core import messages
from pantomon_core.errors import PantomonError, ShakerLimitError
from pantomon_core.faults import PlantModel
from pantomon_core.params import PantographParams, load_params
from pantomon_core.shaker import (
    EXCITATIONS,
    SAFE_COMMAND,
    Excitation,
    Release,
    ShakerCommand,
    ShakerCoupling,
    ShakerLimits,
    ShakerMode,
    make_excitation,
)
from pantomon_core.simulation import SimulationConfig, check_excitation
from pantomon_core.topics import (
    FRAME_ACCEL_TOPIC,
    HEAD_ACCEL_TOPIC,
    SHAKER_COMMAND_LAYOUT,
    SHAKER_COMMAND_TOPIC,
    TEST_EVENTS_TOPIC,
)
from pantomon_ros import rosutil

NODE_NAME = "exciter"


@dataclass
class _Test:
    test_id: str
    excitation: Excitation
    t0_s: float            # ROS time of the start
    approach_s: float      # approach before the profile's own t = 0
    duration_s: float      # from the start
    release_announced: bool = False


def approach_command(excitation: Release, coupling: ShakerCoupling, k_p: float, tau_s: float,
                     approach_s: float) -> ShakerCommand:
    """Position command of the smooth approach to a release test's preload at ``tau_s`` in [0, approach_s)."""
    target = excitation.hold_command_m(coupling, k_p)
    s = math.pi * tau_s / approach_s
    return ShakerCommand(ShakerMode.POSITION, target * 0.5 * (1.0 - math.cos(s)),
                         target * 0.5 * math.pi / approach_s * math.sin(s), 0.0)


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


def command_message(cmd: ShakerCommand) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=",".join(SHAKER_COMMAND_LAYOUT), size=4, stride=4)]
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
        self.hold_s = d.declare_float(self, "excitation.hold_s", 2.0, 0.0, 600.0,
                                      "release test: hold at the preload before the release, s")
        self.approach_s = d.declare_float(self, "excitation.approach_s", 3.0, 0.1, 600.0,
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
        self.watchdog_timeout_s = d.declare_float(
            self, "watchdog_timeout_s", 1.0, 0.0, 600.0,
            "abort a test if an accelerometer topic is silent this long (steady clock), s; 0 disables")
        params_file = d.declare_str(self, "params_file", "",
                                    "model parameter file (YAML/JSON) for predicting the motion against the "
                                    "limits; empty: the paper's operating point")
        self.test_id_prefix = d.declare_str(self, "test_id_prefix", "test", "prefix of the test ids")
        self.params = load_params(params_file) if params_file else PantographParams()
        self.coupling = ShakerCoupling()

        self.cmd_pub = self.create_publisher(Float64MultiArray, SHAKER_COMMAND_TOPIC, rosutil.COMMAND_QOS)
        self.event_pub = self.create_publisher(String, TEST_EVENTS_TOPIC, rosutil.EVENTS_QOS)
        self.last_seen: dict[str, float | None] = {FRAME_ACCEL_TOPIC: None, HEAD_ACCEL_TOPIC: None}
        qos = rosutil.sensor_qos(10)
        self.create_subscription(Imu, FRAME_ACCEL_TOPIC, lambda _m: self._seen(FRAME_ACCEL_TOPIC), qos)
        self.create_subscription(Imu, HEAD_ACCEL_TOPIC, lambda _m: self._seen(HEAD_ACCEL_TOPIC), qos)
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/abort", self._on_abort)
        self.test: _Test | None = None
        self.test_count = 0
        self.command_timer = self.create_timer(1.0 / self.command_rate_hz, self._on_command_tick)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.watchdog_timer = self.create_timer(0.05, self._on_watchdog, clock=steady)
        self.log.info(
            f"ready: excitation {self.kind}, limits stroke {self.limits.stroke_m:g} m, force "
            f"{self.limits.force_n:g} N, velocity {self.limits.velocity_mps:g} m/s, bandwidth "
            f"{self.limits.frequency_hz:g} Hz")

    # --- inputs --------------------------------------------------------------------------------------
    def _seen(self, topic: str) -> None:
        self.last_seen[topic] = time.monotonic()

    def _silent_topic(self) -> tuple[str, float] | None:
        """The first accelerometer topic silent beyond the watchdog timeout, with its silence (s)."""
        if self.watchdog_timeout_s <= 0:
            return None
        now = time.monotonic()
        for topic, seen in self.last_seen.items():
            silence = math.inf if seen is None else now - seen
            if silence > self.watchdog_timeout_s:
                return topic, silence
        return None

    # --- the test ------------------------------------------------------------------------------------
    def build_excitation(self) -> Excitation:
        options = parse_options(self.options)
        if self.kind == "release":
            options.setdefault("amplitude_m", self.amplitude_m)
            options.setdefault("hold_s", self.hold_s)
        return make_excitation(self.kind, **options)

    def _on_start(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        if self.test is not None:
            resp.success = False
            resp.message = f"refused: test {self.test.test_id} is running (abort it first)"
            return resp
        try:
            excitation = self.build_excitation()
            approach = self.approach_s if isinstance(excitation, Release) else 0.0
            profile_s = self.duration_s + (excitation.release_s or 0.0)
            config = SimulationConfig(duration_s=min(profile_s, 3600.0), limits=self.limits,
                                      coupling=self.coupling)
            check_excitation(excitation, PlantModel(self.params), config)
        except PantomonError as exc:
            resp.success = False
            resp.message = f"refused: {exc}"
            self.log.warning(resp.message)
            return resp
        silent = self._silent_topic()
        if silent is not None:
            topic, silence = silent
            resp.success = False
            resp.message = (f"refused: no accelerometer data on {topic} "
                            f"({'never received' if math.isinf(silence) else f'silent for {silence:.2f} s'})")
            self.log.warning(resp.message)
            return resp
        self.test_count += 1
        t0 = rosutil.now_s(self)
        test_id = f"{self.test_id_prefix}-{time.strftime('%Y%m%dT%H%M%S', time.gmtime())}-{self.test_count:04d}"
        self.test = _Test(test_id, excitation, t0, approach, approach + profile_s)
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
        self.cmd_pub.publish(command_message(SAFE_COMMAND))
        if self.test is not None:
            self._event("abort", max(0.0, rosutil.now_s(self)), None, reason)
            self.log.error(f"test {self.test.test_id} aborted: {reason}")
        self.test = None

    def _event(self, name: str, stamp: float, excitation: dict[str, Any] | None = None,
               reason: str | None = None) -> None:
        assert self.test is not None
        msg = messages.test_event(self.test.test_id, name, stamp, excitation, reason)
        self.event_pub.publish(String(data=messages.encode("test_event", msg)))

    def command_at(self, test: _Test, tau_s: float) -> ShakerCommand:
        """The command ``tau_s`` seconds after the test's start."""
        exc = test.excitation
        if tau_s < test.approach_s and isinstance(exc, Release):
            return approach_command(exc, self.coupling, self.params.k_p, tau_s, test.approach_s)
        series = exc.commands(np.array([tau_s - test.approach_s]), self.coupling, self.params.k_p)
        return series.at(0)

    def _on_command_tick(self) -> None:
        test = self.test
        if test is None:
            return
        tau = rosutil.now_s(self) - test.t0_s
        release = test.excitation.release_s
        if release is not None and not test.release_announced and tau >= test.approach_s + release:
            test.release_announced = True
            self._event("release", test.t0_s + test.approach_s + release)
        if tau >= test.duration_s:
            self.cmd_pub.publish(command_message(SAFE_COMMAND))
            self._event("end", test.t0_s + test.duration_s)
            self.log.info(f"test {test.test_id} ended")
            self.test = None
            return
        self.cmd_pub.publish(command_message(self.command_at(test, tau)))

    def _on_watchdog(self) -> None:
        if self.test is None:
            return
        silent = self._silent_topic()
        if silent is not None:
            topic, silence = silent
            self._abort(f"watchdog: no accelerometer data on {topic} for {silence:.2f} s "
                        f"(timeout {self.watchdog_timeout_s:g} s)")


def main(args: Sequence[str] | None = None) -> int:
    ros_args = rosutil.parse_cli(args, "exciter", "pantomon exciter node: runs shaker tests (~/start, ~/abort).")
    rclpy.init(args=ros_args)
    node: Exciter | None = None
    code = rosutil.EXIT_OK
    try:
        node = Exciter()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (PantomonError, ValueError, ParameterException) as exc:
        print(f"exciter: error: {exc}", file=sys.stderr)
        code = rosutil.EXIT_ERROR
    except Exception:
        if rclpy.ok():  # type: ignore[attr-defined]
            raise  # a real failure; otherwise a signal shut the context down mid-callback
    finally:
        if node is not None:
            with contextlib.suppress(Exception):  # the context may be shut down already
                node.cmd_pub.publish(command_message(SAFE_COMMAND))
            node.destroy_node()  # type: ignore[no-untyped-call]
        rclpy.try_shutdown()  # type: ignore[attr-defined]
    return code


if __name__ == "__main__":
    sys.exit(main())
