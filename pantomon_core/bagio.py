"""Rosbag2 bags (metadata version 9; mcap or sqlite3 storage) through rosbags.

``sensor_msgs/Imu`` records have a fixed layout once the frame id is known, so they are written and
read as numpy arrays of bytes: one template message is serialised by rosbags, and the stamps and
accelerations of every record are patched in (writing) or viewed out (reading) at offsets found in
that template. Other message types go through rosbags' generic (de)serialiser.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from rosbags.interfaces import Connection
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from pantomon_core.errors import BagError

FloatArray = npt.NDArray[np.float64]
IMU_TYPE = "sensor_msgs/msg/Imu"
STRING_TYPE = "std_msgs/msg/String"
FLOAT64_ARRAY_TYPE = "std_msgs/msg/Float64MultiArray"

_SENTINELS = (1.2345678901234567e-300, 2.2345678901234567e-300, 3.2345678901234567e-300)


def typestore() -> Typestore:
    """The Jazzy message definitions."""
    return get_typestore(Stores.ROS2_JAZZY)


@dataclass(frozen=True)
class ImuLayout:
    """Where the stamp and linear acceleration sit in a serialised Imu record of a given frame id."""

    size: int
    template: bytes
    accel_offset: int  # byte offset of linear_acceleration.x in the record (3 float64 follow)

    @classmethod
    def for_frame_id(cls, store: Typestore, frame_id: str, accel_variance: float = 0.0) -> ImuLayout:
        msg = imu_message(store, 0, 0, frame_id, _SENTINELS, accel_variance)
        raw = bytes(store.serialize_cdr(msg, IMU_TYPE))
        offset = raw.find(struct.pack("<d", _SENTINELS[0]))
        if offset < 0 or raw[offset + 8:offset + 16] != struct.pack("<d", _SENTINELS[1]):
            raise BagError("cannot locate linear_acceleration in the Imu layout")
        template = bytearray(raw)
        template[offset:offset + 24] = bytes(24)
        return cls(size=len(raw), template=bytes(template), accel_offset=offset)


def imu_message(store: Typestore, sec: int, nanosec: int, frame_id: str, accel: Iterable[float],
                accel_variance: float = 0.0) -> Any:
    """A ``sensor_msgs/Imu`` with unknown orientation and angular velocity (covariance[0] = -1)."""
    t = store.types
    ax, ay, az = accel
    unknown = np.zeros(9)
    unknown[0] = -1.0
    return t[IMU_TYPE](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
                                         frame_id=frame_id),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=unknown.copy(),
        angular_velocity=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
        angular_velocity_covariance=unknown.copy(),
        linear_acceleration=t["geometry_msgs/msg/Vector3"](x=float(ax), y=float(ay), z=float(az)),
        linear_acceleration_covariance=np.diag([accel_variance] * 3).reshape(9),
    )


def encode_imu_batch(layout: ImuLayout, stamps_ns: npt.NDArray[np.int64], accel: FloatArray
                     ) -> npt.NDArray[np.uint8]:
    """Serialised Imu records, shape (n, layout.size), for stamps (ns) and accelerations (n, 3)."""
    n = stamps_ns.shape[0]
    buf = np.tile(np.frombuffer(layout.template, np.uint8), (n, 1))
    sec = (stamps_ns // 1_000_000_000).astype("<i4")
    nsec = (stamps_ns % 1_000_000_000).astype("<u4")
    buf[:, 4:8] = sec.view(np.uint8).reshape(n, 4)
    buf[:, 8:12] = nsec.view(np.uint8).reshape(n, 4)
    buf[:, layout.accel_offset:layout.accel_offset + 24] = (
        np.ascontiguousarray(accel, "<f8").view(np.uint8).reshape(n, 24))
    return buf


@dataclass(frozen=True)
class ImuSeries:
    """One Imu topic read from a bag: header stamps (s, ROS time) and linear accelerations (n, 3)."""

    topic: str
    frame_id: str
    stamps_s: FloatArray
    linear_acceleration: FloatArray
    receive_stamps_ns: npt.NDArray[np.int64]


def decode_imu_records(raws: list[bytes], topic: str, store: Typestore) -> ImuSeries:
    """Decode Imu records: fixed-layout records as one numpy view, anything else generically."""
    if not raws:
        return ImuSeries(topic, "", np.zeros(0), np.zeros((0, 3)), np.zeros(0, np.int64))
    first: Any = store.deserialize_cdr(raws[0], IMU_TYPE)
    frame_id = str(first.header.frame_id)
    layout = ImuLayout.for_frame_id(store, frame_id)
    sizes = {len(r) for r in raws}
    big_endian = raws[0][1] == 0
    if sizes == {layout.size} and not big_endian:
        arr = np.frombuffer(b"".join(raws), np.uint8).reshape(len(raws), layout.size)
        sec = arr[:, 4:8].copy().view("<i4").reshape(-1).astype(np.int64)
        nsec = arr[:, 8:12].copy().view("<u4").reshape(-1).astype(np.int64)
        acc = arr[:, layout.accel_offset:layout.accel_offset + 24].copy().view("<f8").reshape(-1, 3)
        stamps = sec + nsec * 1e-9
        return ImuSeries(topic, frame_id, stamps.astype(float), acc, np.zeros(0, np.int64))
    stamps_l = []
    acc_l = []
    for raw in raws:
        m: Any = store.deserialize_cdr(raw, IMU_TYPE)
        stamps_l.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)
        la = m.linear_acceleration
        acc_l.append((la.x, la.y, la.z))
    return ImuSeries(topic, frame_id, np.array(stamps_l, float), np.array(acc_l, float).reshape(-1, 3),
                     np.zeros(0, np.int64))


@dataclass(frozen=True)
class BagContents:
    """What the analysis needs from a bag."""

    path: Path
    imu: dict[str, ImuSeries]
    events: list[dict[str, Any]]
    topics: dict[str, str]  # topic -> message type


def read_bag(path: str | Path, imu_topics: Iterable[str], event_topic: str | None = "/pantomon/test_events"
             ) -> BagContents:
    """Read Imu topics and JSON test events from a rosbag2 bag (mcap or sqlite3).

    Raises:
        BagError: the bag cannot be opened or read, or a requested topic has another type.
    """
    bag = Path(path)
    wanted = list(imu_topics)
    store = typestore()
    raws: dict[str, list[bytes]] = {t: [] for t in wanted}
    receive: dict[str, list[int]] = {t: [] for t in wanted}
    events: list[dict[str, Any]] = []
    if not bag.exists():
        raise BagError(f"{bag}: no such bag")
    try:
        with Reader(bag) as reader:
            topics = {c.topic: c.msgtype for c in reader.connections}
            for topic in wanted:
                if topic in topics and topics[topic] != IMU_TYPE:
                    raise BagError(f"{bag}: topic {topic} holds {topics[topic]}, expected {IMU_TYPE}")
            conns = [c for c in reader.connections if c.topic in raws
                     or (c.topic == event_topic and c.msgtype == STRING_TYPE)]
            for conn, ts, raw in reader.messages(connections=conns):
                if conn.topic in raws:
                    raws[conn.topic].append(bytes(raw))
                    receive[conn.topic].append(ts)
                else:
                    message: Any = store.deserialize_cdr(raw, STRING_TYPE)
                    text = message.data
                    try:
                        events.append(json.loads(text))
                    except json.JSONDecodeError:
                        continue
    except BagError:
        raise
    except Exception as exc:  # rosbags raises many kinds for corrupt or truncated storage
        raise BagError(f"{bag}: cannot read bag ({type(exc).__name__}: {exc})") from None
    imu = {}
    for topic in wanted:
        try:
            series = decode_imu_records(raws[topic], topic, store)
        except Exception as exc:
            raise BagError(f"{bag}: cannot decode {topic} ({type(exc).__name__}: {exc})") from None
        imu[topic] = ImuSeries(series.topic, series.frame_id, series.stamps_s, series.linear_acceleration,
                               np.asarray(receive[topic], np.int64))
    return BagContents(path=bag, imu=imu, events=events, topics=topics)


class BagWriter:
    """Write a rosbag2 bag with rosbags (metadata version 9). mcap storage uses zstd chunk compression,
    which ``ros2 bag``, Foxglove and PlotJuggler read."""

    def __init__(self, path: str | Path, storage: str = "mcap") -> None:
        self.path = Path(path)
        if storage not in ("mcap", "sqlite3"):
            raise BagError(f"unknown storage {storage!r}: use mcap or sqlite3")
        if self.path.exists():
            raise BagError(f"{self.path} exists already; choose another --out")
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self.store = typestore()
        try:
            self._writer = Writer(self.path, version=9, storage_plugin=plugin)
            if storage == "mcap":
                self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
            self._writer.open()
        except Exception as exc:
            raise BagError(f"cannot create bag {self.path}: {exc}") from None
        self._connections: dict[str, Connection] = {}

    def connection(self, topic: str, msgtype: str) -> Connection:
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=self.store)
        return self._connections[topic]

    def write_raw(self, topic: str, msgtype: str, stamp_ns: int, data: bytes | memoryview) -> None:
        self._writer.write(self.connection(topic, msgtype), int(stamp_ns), data)

    def write(self, topic: str, msgtype: str, stamp_ns: int, message: Any) -> None:
        self.write_raw(topic, msgtype, stamp_ns, self.store.serialize_cdr(message, msgtype))

    def write_imu_batch(self, topic: str, frame_id: str, stamps_ns: npt.NDArray[np.int64], accel: FloatArray,
                        accel_variance: float = 0.0) -> None:
        layout = ImuLayout.for_frame_id(self.store, frame_id, accel_variance)
        records = encode_imu_batch(layout, stamps_ns, accel)
        conn = self.connection(topic, IMU_TYPE)
        for stamp, rec in zip(stamps_ns.tolist(), records, strict=True):
            self._writer.write(conn, stamp, rec.tobytes())

    def write_string(self, topic: str, stamp_ns: int, text: str) -> None:
        self.write(topic, STRING_TYPE, stamp_ns, self.store.types[STRING_TYPE](data=text))

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
