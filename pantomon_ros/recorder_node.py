"""The recorder node: the rig's topics into rosbag2 bags (``pantomon record``, and the demo's and the tests'
recordings), on the shared plumbing: raw subscriptions of a helper node no executor spins, taken in one go every
poll, in the order received, and written as they came by :class:`pantomon_core.io.recorder.Recorder`.

With ``stream="batch"`` the accelerometers are taken from the batched stream (``<topic>/batch``, far fewer
messages to receive) and written to the bag as the same ``sensor_msgs/Imu`` records on the Imu topics: the same
stamps and samples any tool reads. The batched stream is taken reliably (pantomon's plant offers it); the Imu
topics reliably with ``accel_reliable`` (when every publisher offers it: :func:`offered_reliable`), else best
effort, which matches any publisher.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from pantomon_core.io.cdr import IMU_TYPE
from pantomon_core.io.imu_codec import ImuEncoder, batch_topic, decode_batch, decode_float64_multi_array
from pantomon_core.io.recorder import RECORDED_TOPICS, Recorder
from pantomon_core.io.topics import FRAME_ACCEL_FRAME_ID, FRAME_ACCEL_TOPIC, HEAD_ACCEL_FRAME_ID, HEAD_ACCEL_TOPIC
from pantomon_ros import qos, raw

ACCEL_FRAME_IDS = {FRAME_ACCEL_TOPIC: FRAME_ACCEL_FRAME_ID, HEAD_ACCEL_TOPIC: HEAD_ACCEL_FRAME_ID}
MIN_DEPTH = 100_000
"""Queue depth of each subscription at least (messages): a recorder starved of CPU catches up without losing one
(at 2 x 5000 samples a second, 10 s of them)."""


@dataclass
class _Input:
    sub: Any
    msg_class: Any
    topic: str         # where it goes in the bag
    msgtype: str
    encoder: ImuEncoder | None = None  # batched accelerometer stream, written as Imu records
    publishers: int = 0


def offered_reliable(node: Node, topics: list[str], wait_s: float, spin: Callable[[float], None]) -> bool | None:
    """Whether every publisher of ``topics`` offers reliable delivery, after waiting up to ``wait_s`` (spinning
    with ``spin(timeout_s)``) for each topic to have one; None when a topic has none by then."""
    from rclpy.qos import ReliabilityPolicy

    deadline = time.monotonic() + wait_s
    while True:
        infos = [node.get_publishers_info_by_topic(t) for t in topics]
        if all(infos) or time.monotonic() >= deadline:
            break
        spin(0.05)
    if not all(infos):
        return None
    return all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for group in infos for i in group)


class RecorderNode(Node):
    """See the module docstring. ``on_topic(topic)`` is called at each topic's first message."""

    def __init__(self, recorder: Recorder, stream: str = "imu", use_sim_time: bool = False,
                 name: str = "pantomon_record", context: Any = None,
                 on_topic: Callable[[str], None] | None = None, accel_reliable: bool = False) -> None:
        super().__init__(name, context=context, parameter_overrides=[
            Parameter("use_sim_time", Parameter.Type.BOOL, use_sim_time)])  # type: ignore[no-untyped-call]
        self.recorder = recorder
        self.use_sim_time = use_sim_time
        self.on_topic = on_topic
        self.seen: set[str] = set()
        self._helper = raw.polled_helper(self, "inputs")
        self.inputs: list[_Input] = []
        for spec in RECORDED_TOPICS:
            reliable = spec.reliable or (spec.msgtype == IMU_TYPE and (accel_reliable or stream == "batch"))
            profile = qos.profile(max(spec.depth, MIN_DEPTH), reliable, spec.transient_local)
            if spec.msgtype == IMU_TYPE and stream == "batch":
                sub = self._helper.create_subscription(Float64MultiArray, batch_topic(spec.topic), lambda _m: None,
                                                       profile, raw=True)
                self.inputs.append(_Input(sub, Float64MultiArray, spec.topic, spec.msgtype,
                                          ImuEncoder(ACCEL_FRAME_IDS.get(spec.topic, ""))))
            else:
                cls = raw.message_class(spec.msgtype)
                sub = self._helper.create_subscription(cls, spec.topic, lambda _m: None, profile, raw=True)
                self.inputs.append(_Input(sub, cls, spec.topic, spec.msgtype))

    def drain(self) -> int:
        """Write every message waiting, in the order received; how many were taken."""
        now_ns = int(self.get_clock().now().nanoseconds)
        taken: list[tuple[int, int, bytes]] = []
        for k, inp in enumerate(self.inputs):
            for data, received in raw.take_all_with_info(inp.sub, inp.msg_class):
                taken.append((received or now_ns, k, data))
        taken.sort(key=lambda x: (x[0], x[1]))
        for received, k, data in taken:
            inp = self.inputs[k]
            if inp.topic not in self.seen:
                self.seen.add(inp.topic)
                if self.on_topic is not None:
                    self.on_topic(inp.topic)
            stamp = now_ns if self.use_sim_time else received
            if inp.encoder is None:
                self.recorder.write(inp.topic, inp.msgtype, stamp, data)
                continue
            decoded = decode_float64_multi_array(data)
            if decoded is None:
                continue
            samples = decode_batch(*decoded)
            for record in inp.encoder.encode(samples.stamps_ns, samples.xyz):
                self.recorder.write(inp.topic, inp.msgtype, stamp, record)
        return len(taken)

    def publisher_changes(self) -> list[tuple[str, int]]:
        """The topics whose number of matched publishers changed since the last call, with the new number."""
        changes = []
        for inp in self.inputs:
            n = inp.sub.get_publisher_count()
            if n != inp.publishers:
                inp.publishers = n
                changes.append((inp.topic, n))
        return changes

    def accelerometers_matched(self) -> bool:
        """Both accelerometer inputs have a publisher."""
        return all(inp.sub.get_publisher_count() > 0 for inp in self.inputs if inp.msgtype == IMU_TYPE)

    def destroy_node(self) -> None:
        self._helper.destroy_node()  # type: ignore[no-untyped-call]
        super().destroy_node()  # type: ignore[no-untyped-call]
