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
    """A new rosbag2 bag, written with rosbags (metadata version 9).

    Parameters
    ----------
    path : str or pathlib.Path
        The bag directory to create (it must not exist).
    storage : str
        ``mcap`` (zstd chunk compression, which ``ros2 bag``, Foxglove and PlotJuggler read) or ``sqlite3``.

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
        """A topic's connection, added on first use.

        Parameters
        ----------
        topic : str
            The topic.
        msgtype : str
            Its message type.
        offered_qos : sequence of rosbags.interfaces.Qos
            The publishers' QoS profiles, stored in the metadata so that ``ros2 bag play`` republishes with them.

        Returns
        -------
        rosbags.interfaces.Connection
            The connection the topic's messages are written to.
        """
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=self.store,
                                                                   offered_qos_profiles=offered_qos)
        return self._connections[topic]

    def write_raw(self, topic: str, msgtype: str, stamp_ns: int, data: bytes | memoryview) -> None:
        """Write a serialised message.

        Parameters
        ----------
        topic : str
            The topic.
        msgtype : str
            Its message type.
        stamp_ns : int
            The receive time, the bag's log time, ns since the epoch.
        data : bytes or memoryview
            The serialised message, written as given.
        """
        self._writer.write(self.connection(topic, msgtype), int(stamp_ns), data)

    def write(self, topic: str, msgtype: str, stamp_ns: int, message: Any) -> None:
        """Write a message object of rosbags' typestore, serialised as little-endian CDR.

        Parameters
        ----------
        topic : str
            The topic.
        msgtype : str
            Its message type.
        stamp_ns : int
            The receive time, the bag's log time, ns since the epoch.
        message : object
            The message, of the typestore's class for ``msgtype``.
        """
        self.write_raw(topic, msgtype, stamp_ns, self.store.serialize_cdr(message, msgtype))

    def write_imu_batch(self, topic: str, frame_id: str, stamps_ns: IntArray, accel: FloatArray,
                        accel_variance: float = 0.0, received_ns: IntArray | None = None) -> None:
        """Write a series of Imu messages of one accelerometer.

        Parameters
        ----------
        topic : str
            The topic.
        frame_id : str
            The messages' ``header.frame_id``.
        stamps_ns : ndarray of int64, shape (n,)
            Their stamps, ns since the epoch.
        accel : ndarray of float, shape (n, 3)
            Their linear accelerations (x, y, z), m/s^2.
        accel_variance : float
            The variance of each acceleration component, m^2/s^4, on their covariances' diagonal.
        received_ns : ndarray of int64, shape (n,), optional
            Their receive (log) times, ns since the epoch; None: their stamps.
        """
        records = ImuEncoder(frame_id, accel_variance).encode(stamps_ns, accel)
        conn = self.connection(topic, IMU_TYPE)
        log_ns = stamps_ns if received_ns is None else received_ns
        for stamp, record in zip(log_ns.tolist(), records, strict=True):
            self._writer.write(conn, stamp, record)

    def write_string(self, topic: str, stamp_ns: int, text: str) -> None:
        """Write a ``std_msgs/String`` message.

        Parameters
        ----------
        topic : str
            The topic.
        stamp_ns : int
            The receive time, the bag's log time, ns since the epoch.
        text : str
            The message's ``data``.
        """
        self.write_raw(topic, STRING_TYPE, stamp_ns, encode_string(text))

    def close(self) -> None:
        """Finish the bag: its summary and ``metadata.yaml`` written, readable by any rosbag2 reader."""
        self._writer.close()

    def __enter__(self) -> BagWriter:
        """The writer itself, closed on exit."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the bag, whether or not an exception ended the block."""
        self.close()


__all__ = ["STORAGES", "BagWriter"]
