"""The two accelerometer inputs of a node: raw subscriptions drained in blocks, with counts and latency.

Each input subscribes (sensor-data QoS) to ``sensor_msgs/Imu`` on its topic (remappable), or with
``accel_stream: batch`` to the batched stream on ``<topic>/batch`` (:mod:`pantomon_core.io.imu_codec`), raw (no
message objects). The Imu subscriptions are best effort unless ``reliable`` (a publisher known to offer reliable
delivery, the simulated plant); the batched stream, published only by pantomon's plant, is always reliable.
By default the subscriptions belong to a hidden helper node that no executor spins, and a
steady timer of the node takes every waiting message every ``poll_s`` (the middleware queues them, up to the
QoS depth): the executor wakes ``1 / poll_s`` times a second instead of once per sample, which is most of a
Python node's cost at 1 kHz. With ``poll_s = 0`` the subscriptions are the node's own and each callback takes
the whole burst waiting. The block is decoded with numpy and ``(channel, stamps_s, xyz, stamps_ns)`` handed to
the node.

Counts (received, invalid) and the latency from a sample's stamp to the end of its processing (against the
system clock: meaningful when the stamps are system time, i.e. a real-time graph) are kept for the node's
diagnostics and the benchmarks.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray

from pantomon_core.io.imu_codec import Decoded, ImuSample, batch_topic, decode_batch, decode_imu
from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC
from pantomon_core.signals import median
from pantomon_core.typing import FloatArray
from pantomon_ros import qos as qos_profiles
from pantomon_ros import raw as raw_messages
from pantomon_ros.parameters import STREAMS

Handler = Callable[[str, FloatArray, FloatArray, npt.NDArray[np.int64]], None]


def _imu_fallback(raw: bytes) -> ImuSample:
    m: Any = deserialize_message(raw, Imu)
    la = m.linear_acceleration
    return ImuSample(str(m.header.frame_id), int(m.header.stamp.sec), int(m.header.stamp.nanosec), float(la.x),
                     float(la.y), float(la.z))


@dataclass
class ChannelStats:
    received: int = 0
    invalid: int = 0
    lost: int = 0                        # samples missing between stamps (gaps of the nominal period)
    last_stamp_s: float | None = None
    last_stamp_ns: int | None = None
    period_s: float | None = None
    non_finite: int = 0
    last_wall: float | None = None       # time.monotonic() of the last sample
    latency_sum_s: float = 0.0
    latency_n: int = 0
    latency_max_s: float = 0.0

    def take_latency(self) -> tuple[float, float, int]:
        """Mean and largest latency (s) since the last call, and how many samples."""
        n = self.latency_n
        out = (self.latency_sum_s / n if n else math.nan, self.latency_max_s if n else math.nan, n)
        self.latency_sum_s, self.latency_n, self.latency_max_s = 0.0, 0, 0.0
        return out


class AccelInput:
    """Subscribes to the frame and head accelerometers of ``node``; see the module docstring."""

    def __init__(self, node: Node, handler: Handler | None, stream: str = "imu", depth: int = 1000,
                 frame_topic: str = FRAME_ACCEL_TOPIC, head_topic: str = HEAD_ACCEL_TOPIC,
                 poll_s: float = 0.01, reliable: bool = False) -> None:
        if stream not in STREAMS:
            raise ValueError(f"accel_stream must be one of {', '.join(STREAMS)}, got {stream!r}")
        self.node = node
        self.handler = handler
        self.stream = stream
        self.stats = {"frame": ChannelStats(), "head": ChannelStats()}
        qos = qos_profiles.sensor(depth, reliable=reliable or stream == "batch")
        self.subs: dict[str, Any] = {}
        self.helper: Node | None = None
        msg_type = Imu if stream == "imu" else Float64MultiArray
        if poll_s > 0:
            self.helper = raw_messages.polled_helper(node, "accel_input")
            owner = self.helper
        else:
            owner = node
        for channel, topic in (("frame", frame_topic), ("head", head_topic)):
            name = topic if stream == "imu" else batch_topic(topic)
            if self.helper is not None:
                name = node.resolve_topic_name(name)
            self.subs[channel] = owner.create_subscription(msg_type, name, self._callback(channel), qos, raw=True)
        if self.helper is not None:
            node.create_timer(poll_s, self.poll, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def poll(self) -> None:
        """Take and process everything waiting on both inputs."""
        for channel in self.subs:
            raws = self._take_all(channel, None)
            if raws:
                self._process(channel, raws)

    def close(self) -> None:
        if self.helper is not None:
            self.helper.destroy_node()  # type: ignore[no-untyped-call]
            self.helper = None

    def _callback(self, channel: str) -> Callable[[bytes], None]:
        def on_raw(raw: bytes) -> None:
            self._on_raw(channel, raw)

        return on_raw

    @property
    def topics(self) -> list[str]:
        return [s.topic_name for s in self.subs.values()]

    def latest_stamp_ns(self) -> int | None:
        """The newest sample stamp received on either input (ns), or None."""
        stamps = [st.last_stamp_ns for st in self.stats.values() if st.last_stamp_ns is not None]
        return max(stamps) if stamps else None

    def silence_s(self) -> float:
        """Seconds (steady clock) since the quieter of the two inputs last delivered a sample (inf: never)."""
        now = time.monotonic()
        seen = [s.last_wall for s in self.stats.values()]
        return math.inf if any(w is None for w in seen) else max(now - w for w in seen if w is not None)

    def silent_channel(self) -> tuple[str, float] | None:
        """The topic of the input silent longest and its silence (s), or None if both ever delivered."""
        now = time.monotonic()
        worst: tuple[str, float] | None = None
        for channel, st in self.stats.items():
            silence = math.inf if st.last_wall is None else now - st.last_wall
            if worst is None or silence > worst[1]:
                worst = (self.subs[channel].topic_name, silence)
        return worst

    def _take_all(self, channel: str, first: bytes | None) -> list[bytes]:
        waiting = raw_messages.take_all(self.subs[channel], Imu if self.stream == "imu" else Float64MultiArray)
        return waiting if first is None else [first, *waiting]

    def _decode(self, raws: list[bytes]) -> Decoded:
        if self.stream == "imu":
            return decode_imu(raws, _imu_fallback)
        parts = []
        invalid = 0
        for raw in raws:
            try:
                m: Any = deserialize_message(raw, Float64MultiArray)
                dims = [(d.label, int(d.size), int(d.stride)) for d in m.layout.dim]
                d = decode_batch(dims, m.data)
            except Exception:
                invalid += 1
                continue
            invalid += d.invalid
            if d.stamps_s.size:
                parts.append(d)
        if not parts:
            return Decoded(np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 3)), invalid)
        return Decoded(np.concatenate([p.stamps_s for p in parts]), np.concatenate([p.stamps_ns for p in parts]),
                       np.concatenate([p.xyz for p in parts]), invalid)

    @staticmethod
    def _count_lost(st: ChannelStats, t: FloatArray) -> None:
        """Samples missing in the stamps so far (from the nominal period, the median step of the first block)."""
        stamps = t if st.last_stamp_s is None else np.concatenate([[st.last_stamp_s], t])
        if stamps.size < 2:
            st.last_stamp_s = float(t[-1])
            return
        steps = np.diff(stamps)
        if st.period_s is None:
            positive = steps[steps > 0]
            if positive.size == 0:
                return
            st.period_s = float(median(positive))
        gaps = steps[steps > 1.5 * st.period_s]
        if gaps.size:
            st.lost += int(np.sum(np.round(gaps / st.period_s) - 1))
        st.last_stamp_s = float(max(st.last_stamp_s or -np.inf, float(t.max())))

    def _on_raw(self, channel: str, raw: bytes) -> None:
        self._process(channel, self._take_all(channel, raw))

    def _process(self, channel: str, raws: list[bytes]) -> None:
        decoded = self._decode(raws)
        st = self.stats[channel]
        st.invalid += decoded.invalid
        t, xyz, ns = decoded.stamps_s, decoded.xyz, decoded.stamps_ns
        if t.size == 0:
            return
        finite = np.isfinite(xyz).all(axis=1)
        if not finite.all():
            st.non_finite += int(np.count_nonzero(~finite))
        st.received += int(t.size)
        st.last_wall = time.monotonic()
        self._count_lost(st, t)
        newest = int(ns.max())
        st.last_stamp_ns = newest if st.last_stamp_ns is None else max(st.last_stamp_ns, newest)
        if self.handler is not None:
            self.handler(channel, t, xyz, ns)
        now = time.time()
        lat = now - t
        st.latency_sum_s += float(np.sum(lat))
        st.latency_n += int(lat.size)
        st.latency_max_s = max(st.latency_max_s, float(np.max(lat)))
