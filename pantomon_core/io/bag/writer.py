"""Writing rosbag2 bags (metadata version 9; mcap or sqlite3 storage) with rosbags' public writer."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from pantomon_core.errors import BagError
from pantomon_core.io.bag.typesys import typestore
from pantomon_core.io.cdr import IMU_TYPE, STRING_TYPE, encode_string
from pantomon_core.io.imu_codec import ImuEncoder
from pantomon_core.typing import FloatArray, IntArray

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rosbags.interfaces import Connection, Qos

STORAGES = ("mcap", "sqlite3")


class BagWriter:
    """A new rosbag2 bag, written with rosbags (metadata version 9). mcap storage uses zstd chunk compression,
    which ``ros2 bag``, Foxglove and PlotJuggler read.

    Raises
    ------
    BagError
        ``storage`` is not one of :data:`STORAGES`, the bag exists already, or it cannot be created.
    """

    def __init__(self, path: str | Path, storage: str = "mcap") -> None:
        import sqlite3

        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer, WriterError

        self.path = Path(path)
        if storage not in STORAGES:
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
        except (WriterError, OSError, sqlite3.Error) as err:  # rosbags', and the file system's or SQLite's below it
            raise BagError(f"cannot create bag {self.path}: {err}") from err
        self._connections: dict[str, Connection] = {}

    def connection(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = ()) -> Connection:
        """The topic's connection, added on first use (``offered_qos``: the publishers' QoS profiles, stored
        in the metadata so that ``ros2 bag play`` republishes with them)."""
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=self.store,
                                                                   offered_qos_profiles=offered_qos)
        return self._connections[topic]

    def write_raw(self, topic: str, msgtype: str, stamp_ns: int, data: bytes | memoryview) -> None:
        """A serialised message received at ``stamp_ns`` (ns since the epoch)."""
        self._writer.write(self.connection(topic, msgtype), int(stamp_ns), data)

    def write(self, topic: str, msgtype: str, stamp_ns: int, message: Any) -> None:
        """A message object of rosbags' typestore."""
        self.write_raw(topic, msgtype, stamp_ns, self.store.serialize_cdr(message, msgtype))

    def write_imu_batch(self, topic: str, frame_id: str, stamps_ns: IntArray, accel: FloatArray,
                        accel_variance: float = 0.0, received_ns: IntArray | None = None) -> None:
        """Imu messages stamped at ``stamps_ns`` (ns, shape (n,)) with accelerations ``accel`` (m/s^2, (n, 3)) of
        variance ``accel_variance`` (m^2/s^4), received at ``received_ns`` ((n,); default: their stamps)."""
        records = ImuEncoder(frame_id, accel_variance).encode(stamps_ns, accel)
        conn = self.connection(topic, IMU_TYPE)
        log_ns = stamps_ns if received_ns is None else received_ns
        for stamp, record in zip(log_ns.tolist(), records, strict=True):
            self._writer.write(conn, stamp, record)

    def write_string(self, topic: str, stamp_ns: int, text: str) -> None:
        """A ``std_msgs/String`` holding ``text``."""
        self.write_raw(topic, STRING_TYPE, stamp_ns, encode_string(text))

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["STORAGES", "BagWriter"]
