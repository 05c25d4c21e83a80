"""The phase-space node: reconstructs each test's phase trajectories from two accelerometer topics.

Subscribes to two ``sensor_msgs/Imu`` topics (``/pantograph/accel/frame`` and ``/pantograph/accel/head``,
remappable to any driver's, sensor-data QoS; or the batched stream, :mod:`pantomon_ros.accel_input`) and, when
there are any, to the exciter's test events; cuts the streams into tests (:mod:`pantomon_core.live.segmenter`: by the
events, or auto-detected with no events), and at each test's end publishes on ``/pantomon/phase`` (JSON,
``msgs_json/phase.schema.json``, transient-local) the trajectories decimated for display and the reference
points of both DOFs; during a test a ``recording`` heartbeat every ``heartbeat_s`` (steady clock), which the
health judge watches. The reconstruction is the core's (``pantomon_core.method.reconstruction``), called in
:func:`reconstruct_segment` only.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, KeyValue
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from std_msgs.msg import String

from pantomon_core.errors import MessageError, PantomonError
from pantomon_core.io import messages
from pantomon_core.io.topics import DIAGNOSTICS_TOPIC, PHASE_TOPIC, TEST_EVENTS_TOPIC
from pantomon_core.io.validation import AXES
from pantomon_core.live.segmenter import Segment, Segmenter
from pantomon_ros import rosutil
from pantomon_ros.accel_input import STREAMS, AccelInput, input_status

NODE_NAME = "phase_space"


def reconstruct_segment(seg: Segment, vertical_axis: str, max_points: int) -> dict[str, Any]:
    """The core call: the fields of a ``final`` phase message for one test (raises PantomonError)."""
    from pantomon_core.io.validation import vertical
    from pantomon_core.method.reconstruction import pair_distances, reconstruct, reference_points

    t_s, frame_xyz, head_xyz = seg.aligned()
    if t_s.shape[0] < 10:
        raise PantomonError(f"only {t_s.shape[0]} samples in the test")
    t0 = float(t_s[0])
    release = None if seg.release_s is None else seg.release_s - t0
    rec = reconstruct(t_s - t0, vertical(frame_xyz, vertical_axis), vertical(head_xyz, vertical_axis), release)
    n = rec.frame.t_s.shape[0]
    step = max(1, math.ceil(n / max_points))
    dofs: dict[str, Any] = {}
    for name, traj in (("frame", rec.frame), ("head", rec.head)):
        points = reference_points(traj, name)
        dofs[name] = {
            "trajectory": {"t_s": traj.t_s[::step].tolist(), "x_m": traj.x_m[::step].tolist(),
                           "v_mps": traj.v_mps[::step].tolist()},
            "reference_points": [{"label": p.label, "t_s": p.t_s, "x_m": p.x_m, "v_mps": p.v_mps} for p in points],
            "pair_distances_m": pair_distances(points),
        }
    return {"rate_hz": rec.rate_hz, "release_s": t0 + rec.release_time_s, "release_detected": rec.release_detected,
            "settle_s": max(0.0, rec.settle_s), "decimation": step, "dofs": dofs}


class PhaseSpace(Node):
    """See the module docstring."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.log = self.get_logger()  # type: ignore[no-untyped-call]
        d = rosutil
        self.auto = d.declare_bool(self, "auto_detect", True,
                                   "cut tests from the data when no test events arrive (a driver without exciter)")
        threshold = d.declare_float(self, "auto.threshold_mps2", 0.05, 1e-6, 100.0,
                                    "auto-detection: deviation from rest that starts a test, m/s^2")
        quiet = d.declare_float(self, "auto.quiet_s", 10.0, 0.1, 600.0, "auto-detection: rest that ends a test, s")
        pre = d.declare_float(self, "pre_s", 2.0, 0.0, 60.0, "rest kept before an auto-detected start, s")
        max_s = d.declare_float(self, "max_test_s", 900.0, 1.0, 7200.0, "longest test buffered, s")
        self.end_grace_s = d.declare_float(self, "end_grace_s", 2.0, 0.0, 60.0,
                                           "wait this long (steady) for the last samples after an end event, s")
        self.vertical_axis = d.declare_str(self, "vertical_axis", "+z",
                                           "the accelerometers' up axis and sign (REP 103: +z)", choices=tuple(AXES))
        self.max_points = d.declare_int(self, "max_points", 2000, 10, 1_000_000,
                                        "trajectory points per DOF in a phase message (decimation)")
        heartbeat_s = d.declare_float(self, "heartbeat_s", 0.25, 0.01, 10.0,
                                      "period of the 'recording' heartbeat during a test (steady clock), s")
        stream = d.declare_str(self, "accel_stream", "imu", "accelerometer input: imu or batch (<topic>/batch)",
                               choices=STREAMS)
        depth = d.declare_int(self, "sensor_qos_depth", 5000, 1, 100_000, "Imu subscription queue depth")
        self.segmenter = Segmenter(self.auto, threshold, quiet, pre, max_s)
        self.invalid_messages = 0
        self.published = 0
        self.session = f"{os.getpid()}-{time.time_ns()}"  # this process: the judge tells a restart from a delay
        self.pub = self.create_publisher(String, PHASE_TOPIC, rosutil.LATCHED_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        poll = d.declare_float(self, "input_poll_s", 0.01, 0.0, 1.0,
                               "take the waiting accelerometer messages this often (steady), s; 0: on arrival")
        self.inputs = AccelInput(self, self._on_block, stream, depth, poll_s=poll)
        self.events_sub = self.create_subscription(String, TEST_EVENTS_TOPIC, self._on_event, rosutil.EVENTS_QOS)
        self.end_seen_at: float | None = None
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(heartbeat_s, self._on_heartbeat, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        warm = self._warm_up()
        self.log.info(f"ready: inputs {', '.join(self.inputs.topics)} (warmed up in {warm:.1f} s)")

    def _warm_up(self) -> float:
        """Reconstruct a simulated test once before the first real one (imports, caches, memory); s taken."""
        from pantomon_core.live.segmenter import warm_up_segment

        started = time.monotonic()
        body = reconstruct_segment(warm_up_segment(), "+z", self.max_points)
        messages.encode("phase", {"schema": "pantomon/phase/1", "stamp_s": 0.0, "session": self.session,
                                  "test_id": "warm-up", "samples": 1, "status": "final", **body})
        return time.monotonic() - started

    def _on_block(self, channel: str, t: Any, xyz: Any, _ns: Any) -> None:
        seg = self.segmenter.add_block(channel, t, xyz)
        if seg is not None:
            self._finish(seg)

    def _publish_diagnostics(self) -> None:
        st = input_status(self, "phase reconstruction", self.inputs, self.invalid_messages)
        st.values += [KeyValue(key="published", value=str(self.published)),
                      KeyValue(key="event_publishers", value=str(self.events_sub.get_publisher_count()))]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(arr)

    def _on_event(self, msg: String) -> None:
        try:
            event = messages.decode("test_event", msg.data)
        except MessageError as exc:
            self.invalid_messages += 1
            self.log.warning(f"ignored test event ({self.invalid_messages} invalid so far): {exc}")
            return
        seg = self.segmenter.on_event(event)
        if event["event"] == "end":
            self.end_seen_at = time.monotonic()
        if seg is not None:
            self._finish(seg)

    def _on_heartbeat(self) -> None:
        s = self.segmenter
        if s.end_s is not None and self.end_seen_at is not None and \
                time.monotonic() - self.end_seen_at > self.end_grace_s:
            seg = s.force_complete()
            if seg is not None:
                self._finish(seg)
            return
        if s.recording and s.test_id is not None:
            self._publish({"test_id": s.test_id, "status": "recording", "samples": s.frame.n})

    def _finish(self, seg: Segment) -> None:
        self.end_seen_at = None
        body: dict[str, Any] = {"test_id": seg.test_id, "samples": seg.samples}
        if seg.aborted:
            body |= {"status": "failed", "reason": f"test aborted: {seg.reason}"}
        else:
            try:
                body |= {"status": "final", **reconstruct_segment(seg, self.vertical_axis, self.max_points)}
            except PantomonError as exc:
                body |= {"status": "failed", "reason": str(exc)}
            except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
                body |= {"status": "failed", "reason": f"reconstruction failed: {type(exc).__name__}: {exc}"}
        self._publish(body)
        self.log.info(f"test {seg.test_id}: phase {body['status']}"
                               + (f" ({body['reason']})" if "reason" in body else ""))

    def _publish(self, body: dict[str, Any]) -> None:
        msg = {"schema": "pantomon/phase/1", "stamp_s": max(0.0, rosutil.now_s(self)), "session": self.session,
               **body}
        try:
            text = messages.encode("phase", msg)
        except (MessageError, ValueError) as exc:
            self.invalid_messages += 1
            self.log.error(f"phase message for {body.get('test_id')} not published: {exc}")
            return
        self.pub.publish(String(data=text))
        self.published += 1


def main(args: Sequence[str] | None = None) -> int:
    return rosutil.run_node(PhaseSpace, args, "phase_space", "pantomon phase-space node: per-test phase trajectories "
                            "and reference points from two Imu topics, on /pantomon/phase.")


if __name__ == "__main__":
    sys.exit(main())
