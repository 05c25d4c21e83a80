"""The health-judge node: one verdict per test, live, by the same core call as ``pantomon analyse``.

Subscribes to the two accelerometer topics (remappable, sensor-data QoS) and the test events, buffers each
test (:mod:`pantomon_ros.segmenter`), and at its end calls :func:`judge_segment` (the core's
``pantomon_core.analysis.analyse_signals`` with the baseline) and publishes the verdict on
``/pantomon/verdict`` (JSON, ``msgs_json/verdict.schema.json``, transient-local). ``/diagnostics``
(``diagnostic_msgs/DiagnosticArray``, 1 Hz): OK (HEALTHY), ERROR (FAULTY), WARN (UNKNOWN or no test yet),
STALE when the accelerometer topics go silent for ``stale_timeout_s``. ``~/reload_baseline``
(std_srvs/Trigger) reloads the baseline from ``baseline_file`` (empty: the model's operating point).
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import Imu
from std_msgs.msg import String
from std_srvs.srv import Trigger

from pantomon_core import messages
from pantomon_core.errors import MessageError, PantomonError
from pantomon_core.params import PantographParams, load_params
from pantomon_core.topics import (
    DIAGNOSTICS_TOPIC,
    FRAME_ACCEL_TOPIC,
    HEAD_ACCEL_TOPIC,
    TEST_EVENTS_TOPIC,
    VERDICT_TOPIC,
)
from pantomon_ros import rosutil
from pantomon_ros.segmenter import Segment, Segmenter

NODE_NAME = "health_judge"
HARDWARE_ID = "pantograph"


def load_baseline(path: str) -> tuple[PantographParams, str]:
    """The baseline to judge against and its description: a parameter file, or the model's defaults."""
    if not path:
        return PantographParams(), "model (paper operating point)"
    return load_params(path), f"model parameters from {path}"


def judge_segment(seg: Segment, baseline: PantographParams, vertical_axis: int = 2) -> dict[str, Any]:
    """The core call: ``verdict``, ``reason`` and the ``analysis`` dict (``pantomon analyse``'s JSON).

    ``pantomon_core.analysis.analyse_signals`` on the test's vertical readings, times from the test's first
    sample (the release on that clock). Isolated here so the plumbing does not depend on the API's details.
    """
    from pantomon_core.analysis import analyse_signals

    t0 = float(seg.t_s[0]) if seg.t_s.size else 0.0
    release = None if seg.release_s is None else seg.release_s - t0
    result = analyse_signals(seg.t_s - t0, seg.frame_xyz[:, vertical_axis], seg.head_xyz[:, vertical_axis],
                             params=baseline, release_time_s=release, source=seg.test_id)
    analysis: dict[str, Any] = result.as_dict()
    out: dict[str, Any] = {"verdict": str(analysis.get("verdict", "UNKNOWN")),
                           "reason": str(analysis.get("reason", "")), "analysis": analysis}
    for key in ("fault", "severity"):
        if key in analysis and (analysis[key] is None or isinstance(analysis[key], (str, int, float))):
            out[key] = analysis[key]
    return out


_LEVELS = {"HEALTHY": DiagnosticStatus.OK, "FAULTY": DiagnosticStatus.ERROR, "UNKNOWN": DiagnosticStatus.WARN}


class HealthJudge(Node):
    """See the module docstring."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.log = self.get_logger()  # type: ignore[no-untyped-call]
        d = rosutil
        self.baseline_file = d.declare_str(self, "baseline_file", "",
                                           "baseline: model parameter file (YAML/JSON); empty: the model", False)
        auto = d.declare_bool(self, "auto_detect", True, "cut tests from the data when no test events arrive")
        threshold = d.declare_float(self, "auto.threshold_mps2", 0.05, 1e-6, 100.0,
                                    "auto-detection: deviation from rest that starts a test, m/s^2")
        quiet = d.declare_float(self, "auto.quiet_s", 10.0, 0.1, 600.0, "auto-detection: rest that ends a test, s")
        pre = d.declare_float(self, "pre_s", 2.0, 0.0, 60.0, "rest kept before an auto-detected start, s")
        max_s = d.declare_float(self, "max_test_s", 900.0, 1.0, 7200.0, "longest test buffered, s")
        self.end_grace_s = d.declare_float(self, "end_grace_s", 2.0, 0.0, 60.0,
                                           "wait this long (steady) for the last samples after an end event, s")
        self.stale_timeout_s = d.declare_float(self, "stale_timeout_s", 1.0, 0.05, 600.0,
                                               "inputs silent this long (steady clock): diagnostics STALE, s")
        depth = d.declare_int(self, "sensor_qos_depth", 1000, 1, 100_000, "Imu subscription queue depth")
        self.vertical_axis = d.declare_int(self, "vertical_axis", 2, 0, 2, "the accelerometers' up axis (2 = z)")
        self.baseline, self.baseline_desc = load_baseline(self.baseline_file)
        self.segmenter = Segmenter(auto, threshold, quiet, pre, max_s)
        self.invalid_messages = 0
        self.last_input: float | None = None
        self.last_verdict: dict[str, Any] | None = None
        self.end_seen_at: float | None = None
        self.verdict_pub = self.create_publisher(String, VERDICT_TOPIC, rosutil.LATCHED_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        qos = rosutil.sensor_qos(depth)
        self.create_subscription(Imu, FRAME_ACCEL_TOPIC, lambda m: self._on_imu("frame", m), qos)
        self.create_subscription(Imu, HEAD_ACCEL_TOPIC, lambda m: self._on_imu("head", m), qos)
        self.create_subscription(String, TEST_EVENTS_TOPIC, self._on_event, rosutil.EVENTS_QOS)
        self.create_service(Trigger, "~/reload_baseline", self._on_reload)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self._on_diagnostics_tick, clock=steady)
        self.create_timer(0.1, self._on_grace_tick, clock=steady)
        self.log.info(f"ready: baseline {self.baseline_desc}")

    # --- inputs --------------------------------------------------------------------------------------
    def _on_imu(self, channel: str, msg: Imu) -> None:
        la = msg.linear_acceleration
        xyz = (float(la.x), float(la.y), float(la.z))
        if not all(math.isfinite(v) for v in xyz):
            self.invalid_messages += 1
            return
        self.last_input = time.monotonic()
        seg = self.segmenter.add(channel, rosutil.stamp_s(msg.header.stamp), xyz)
        if seg is not None:
            self._judge(seg)

    def _on_event(self, msg: String) -> None:
        try:
            event = messages.decode("test_event", msg.data)
        except MessageError as exc:
            self.invalid_messages += 1
            self.log.warning(f"ignored test event ({self.invalid_messages} invalid so far): {exc}")
            return
        if event["event"] == "end":
            self.end_seen_at = time.monotonic()
        seg = self.segmenter.on_event(event)
        if seg is not None:
            self._judge(seg)

    def _on_grace_tick(self) -> None:
        if self.end_seen_at is not None and time.monotonic() - self.end_seen_at > self.end_grace_s:
            seg = self.segmenter.force_complete()
            self.end_seen_at = None
            if seg is not None:
                self._judge(seg)

    def _on_reload(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        path = str(self.get_parameter("baseline_file").value)
        try:
            self.baseline, self.baseline_desc = load_baseline(path)
        except PantomonError as exc:
            resp.success = False
            resp.message = f"baseline not reloaded (the previous one stays): {exc}"
            self.log.error(resp.message)
            return resp
        resp.success = True
        resp.message = f"baseline reloaded: {self.baseline_desc}"
        self.log.info(resp.message)
        return resp

    # --- the verdict ---------------------------------------------------------------------------------
    def _judge(self, seg: Segment) -> None:
        self.end_seen_at = None
        if seg.aborted:
            body: dict[str, Any] = {"verdict": "UNKNOWN", "reason": f"test aborted: {seg.reason}"}
        else:
            try:
                body = judge_segment(seg, self.baseline, self.vertical_axis)
            except PantomonError as exc:
                body = {"verdict": "UNKNOWN", "reason": str(exc)}
            except Exception as exc:  # the analysis must never take the node down; UNKNOWN, never HEALTHY
                body = {"verdict": "UNKNOWN", "reason": f"analysis failed: {type(exc).__name__}: {exc}"}
        msg = {"schema": "pantomon/verdict/1", "test_id": seg.test_id, "stamp_s": max(0.0, rosutil.now_s(self)),
               "status": "final", "baseline": self.baseline_desc, "samples": int(seg.t_s.shape[0]), **body}
        try:
            text = messages.encode("verdict", msg)
        except (MessageError, ValueError) as exc:
            self.invalid_messages += 1
            msg = {k: msg[k] for k in ("schema", "test_id", "stamp_s", "status", "baseline", "samples")}
            msg |= {"verdict": "UNKNOWN", "reason": f"verdict message invalid: {exc}"[:2000]}
            text = messages.encode("verdict", msg)
        self.verdict_pub.publish(String(data=text))
        self.last_verdict = msg
        self.log.info(f"test {seg.test_id}: {msg['verdict']} ({msg['reason']})")
        self._on_diagnostics_tick()

    def diagnostic_status(self) -> DiagnosticStatus:
        st = DiagnosticStatus(name=f"{self.get_name()}: pantograph health", hardware_id=HARDWARE_ID)
        silence = math.inf if self.last_input is None else time.monotonic() - self.last_input
        v = self.last_verdict
        if silence > self.stale_timeout_s:
            st.level = DiagnosticStatus.STALE
            st.message = ("no accelerometer data yet" if math.isinf(silence)
                          else f"accelerometer data silent for {silence:.1f} s")
        elif v is None:
            st.level = DiagnosticStatus.WARN
            st.message = "no test judged yet"
        else:
            st.level = _LEVELS[v["verdict"]]
            st.message = f"{v['verdict']}: {v['reason']}"[:500]
        values = {"baseline": self.baseline_desc, "invalid_messages": str(self.invalid_messages),
                  "recording": str(self.segmenter.recording)}
        if v is not None:
            values |= {"test_id": v["test_id"], "verdict": v["verdict"], "fault": str(v.get("fault"))}
        st.values = [KeyValue(key=k, value=val) for k, val in values.items()]
        return st

    def _on_diagnostics_tick(self) -> None:
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [self.diagnostic_status()]
        self.diag_pub.publish(arr)


def main(args: Sequence[str] | None = None) -> int:
    ros_args = rosutil.parse_cli(args, "health_judge", "pantomon health-judge node: a verdict per test on "
                                 "/pantomon/verdict and /diagnostics.")
    rclpy.init(args=ros_args)
    node: HealthJudge | None = None
    code = rosutil.EXIT_OK
    try:
        node = HealthJudge()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (PantomonError, ValueError, ParameterException) as exc:
        print(f"health_judge: error: {exc}", file=sys.stderr)
        code = rosutil.EXIT_ERROR
    except Exception:
        if rclpy.ok():  # type: ignore[attr-defined]
            raise  # a real failure; otherwise a signal shut the context down mid-callback
    finally:
        if node is not None:
            with contextlib.suppress(Exception):
                node.destroy_node()  # type: ignore[no-untyped-call]
        rclpy.try_shutdown()  # type: ignore[attr-defined]
    return code


if __name__ == "__main__":
    sys.exit(main())
