"""The phase-space node: each test's phase trajectories and reference points, from two accelerometer topics.

Subscribes to two ``sensor_msgs/Imu`` topics (``/pantograph/accel/frame`` and ``/pantograph/accel/head``,
remappable to any driver's, sensor-data QoS; or the batched stream, :mod:`pantomon_ros.accel_input`) and the
exciter's test events; cuts the streams into tests (:class:`pantomon_core.live.segmenter.Segmenter`: by the events,
or auto-detected without them), and at each test's end publishes on ``/pantomon/phase`` (JSON,
``msgs_json/phase.schema.json``, transient-local) the trajectories decimated for display and the reference points
of both DOFs (:func:`pantomon_core.live.phase.reconstruct_segment`, in a thread of its own, so that the inputs
are taken on time meanwhile; the accelerometers' mounts and delays from ``frame_sensor.*``, ``head_sensor.*``,
``vertical_axis`` and the ``params_file``'s sensors section, each on its own clock or sharing their stamps); during
a test a ``recording`` heartbeat every ``heartbeat_s`` (steady clock), which
the health judge watches.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from std_msgs.msg import String

from pantomon_core.errors import MessageError, PantomonError
from pantomon_core.io import messages
from pantomon_core.io.sensors import node_sensors
from pantomon_core.io.topics import DIAGNOSTICS_TOPIC, PHASE_TOPIC, TEST_EVENTS_TOPIC
from pantomon_core.live.message_builders import phase_message, prepare_schemas
from pantomon_core.live.phase import reconstruct_segment
from pantomon_core.live.segmenter import Segment, Segmenter, warm_up_segment
from pantomon_core.model.params import PantographParams, load_params
from pantomon_ros import diagnostics, qos, runtime
from pantomon_ros.accel_input import AccelInput
from pantomon_ros.parameters import PHASE_SPACE, declare

NODE_NAME = "phase_space"


class PhaseSpace(Node):
    """See the module docstring."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.log = self.get_logger()  # type: ignore[no-untyped-call]
        p = declare(self, PHASE_SPACE)
        self.sensors = node_sensors(p.values, p.text("params_file"))
        self.max_points = p.integer("max_points")
        self.end_grace_s = p.number("end_grace_s")
        self.params = load_params(p.text("params_file")) if p.text("params_file") else PantographParams()
        self.segmenter = Segmenter(p.flag("auto_detect"), p.number("auto.threshold_mps2"), p.number("auto.quiet_s"),
                                   p.number("pre_s"), p.number("max_test_s"))
        self.invalid_messages = 0
        self.published = 0
        self.session = f"{os.getpid()}-{time.time_ns()}"  # this process: the judge tells a restart from a delay
        self.pub = self.create_publisher(String, PHASE_TOPIC, qos.LATCHED)
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self.inputs = AccelInput(self, self._on_block, p.text("accel_stream"), p.integer("sensor_qos_depth"),
                                 poll_s=p.number("input_poll_s"), reliable=p.flag("sensor_reliable"))
        self.events_sub = self.create_subscription(String, TEST_EVENTS_TOPIC, self._on_event, qos.EVENTS)
        self.end_seen_at: float | None = None
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(p.number("heartbeat_s"), self._on_heartbeat, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.pool = ThreadPoolExecutor(1, thread_name_prefix="phase_reconstruction")
        self.pending: list[tuple[Segment, Future[dict[str, Any]]]] = []
        self.create_timer(0.05, self._publish_done, clock=steady)
        started = time.monotonic()
        prepare_schemas("test_event")
        warm_up = warm_up_segment()  # imports, caches, memory before the first test
        messages.encode("phase", self._message_of(warm_up, self.pool.submit(self._body, warm_up)))
        warm_s = time.monotonic() - started
        self.log.info(f"ready: inputs {', '.join(self.inputs.topics)} (warmed up in {warm_s:.1f} s)")

    def _on_block(self, channel: str, t: Any, xyz: Any, _ns: Any) -> None:
        seg = self.segmenter.add_block(channel, t, xyz)
        if seg is not None:
            self._finish(seg)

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
            self._publish(phase_message(test_id=s.test_id, stamp_s=runtime.now_s(self), status="recording",
                                        samples=s.frame.n, session=self.session))

    def _finish(self, seg: Segment) -> None:
        self.end_seen_at = None
        self.pending.append((seg, self.pool.submit(self._body, seg)))

    def _body(self, seg: Segment) -> dict[str, Any]:
        return reconstruct_segment(seg, self.params, self.sensors, self.max_points)

    def _publish_done(self) -> None:
        while self.pending and self.pending[0][1].done():
            seg, future = self.pending.pop(0)
            msg = self._message_of(seg, future)
            self._publish(msg)
            self.log.info(f"test {seg.test_id}: phase {msg['status']}"
                          + (f" ({msg['reason']})" if "reason" in msg else ""))

    def _message_of(self, seg: Segment, future: Future[dict[str, Any]]) -> dict[str, Any]:
        def message(status: str, body: dict[str, Any] | None = None, reason: str | None = None) -> dict[str, Any]:
            return phase_message(test_id=seg.test_id, stamp_s=runtime.now_s(self), status=status,
                                 samples=seg.samples, session=self.session, body=body, reason=reason)

        if seg.aborted:
            return message("failed", reason=f"test aborted: {seg.reason}")
        try:
            return message("final", future.result())
        except PantomonError as exc:
            return message("failed", reason=str(exc))
        except Exception as exc:  # a bug in the reconstruction must not stop the node: the test is reported
            return message("failed", reason=f"reconstruction failed: {type(exc).__name__}: {exc}")

    def _publish(self, msg: dict[str, Any]) -> None:
        try:
            text = messages.encode("phase", msg)
        except MessageError as exc:
            self.invalid_messages += 1
            self.log.error(f"phase message for {msg.get('test_id')} not published: {exc}")
            return
        self.pub.publish(String(data=text))
        self.published += 1

    def destroy_node(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)
        super().destroy_node()  # type: ignore[no-untyped-call]

    def _publish_diagnostics(self) -> None:
        st = diagnostics.input_status(self, "phase reconstruction", self.inputs, self.invalid_messages, {
            "published": self.published, "event_publishers": self.events_sub.get_publisher_count()})
        diagnostics.publish(self, self.diag_pub, st)


def main(args: Sequence[str] | None = None) -> int:
    return runtime.run_node(PhaseSpace, args, NODE_NAME, "pantomon phase-space node: per-test phase trajectories "
                            "and reference points from two Imu topics, on /pantomon/phase.")


if __name__ == "__main__":
    sys.exit(main())
