"""Rosbag2 bags (metadata version 9; mcap or sqlite3 storage) through rosbags.

``sensor_msgs/Imu`` records have a fixed layout once the frame id is known, so they are written and
read as numpy arrays of bytes: one template message is serialised by rosbags, and the stamps and
accelerations of every record are patched in (writing) or viewed out (reading) at offsets found in
that template. Other message types go through rosbags' generic (de)serialiser.

Reading skips rosbags' per-message iteration where the storage allows it: an indexed mcap file's
message indexes give every record's offset in its (decompressed) chunk, and SQLite concatenates a
topic's rows itself; bags that allow neither (per-message compression, unindexed mcap) are read
through rosbags' reader, one message at a time. A bag directory of indexed mcap files (what ``ros2 bag
record`` and :class:`BagWriter` write) is read without rosbags at all: ``metadata.yaml`` with PyYAML, each
file's summary (channels, chunk indexes, statistics) here; importing ``rosbags.rosbag2`` (its YAML parser,
both storage plugins, ``importlib.metadata``) would cost a command a tenth of a second; its Imu records are decoded
chunk by chunk as each chunk is decompressed, so that a file's chunks are never all in memory. Anything else in
such a bag (another storage, file compression, an unindexed file) goes to rosbags' reader.
"""

from __future__ import annotations

import binascii
import itertools
import json
import os
import struct
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path, PurePath
from typing import TYPE_CHECKING, Any, NamedTuple, TypeVar

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import BagError
from pantomon_core.io.cdr import ImuLayout, decode_string, encode_string, imu_frame_id

if TYPE_CHECKING:  # rosbags is imported where it is used: reading a bag directory of mcap files needs none of it
    from rosbags.interfaces import Connection, Qos
    from rosbags.rosbag2 import Reader
    from rosbags.typesys.store import Typestore

FloatArray = npt.NDArray[np.float64]
IMU_TYPE = "sensor_msgs/msg/Imu"
STRING_TYPE = "std_msgs/msg/String"
FLOAT64_ARRAY_TYPE = "std_msgs/msg/Float64MultiArray"
T = TypeVar("T")


def typestore() -> Typestore:
    """The Jazzy message definitions (loaded once: it takes a fifth of a second; imported only here, so that
    reading a bag's fixed-layout records imports no message definitions at all)."""
    global _STORE
    if _STORE is None:
        from rosbags.typesys import Stores, get_typestore

        _STORE = get_typestore(Stores.ROS2_JAZZY)
    return _STORE


_STORE: Typestore | None = None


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

    def __len__(self) -> int:
        return int(self.stamps_s.shape[0])

    @classmethod
    def empty(cls, topic: str) -> ImuSeries:
        """A topic without records."""
        return cls(topic, "", np.zeros(0), np.zeros((0, 3)), np.zeros(0, np.int64))

    @classmethod
    def concatenate(cls, topic: str, parts: Sequence[ImuSeries]) -> ImuSeries:
        """One topic's series from parts decoded apart (a file's chunks, several files), in receive-time order
        (a stable sort, as :meth:`RawRecords.concatenate` orders records); the frame id is the first
        record's."""
        parts = [p for p in parts if p.stamps_s.shape[0]]
        if not parts:
            return cls.empty(topic)
        if len(parts) == 1:
            return parts[0]
        log_ns = np.concatenate([p.receive_stamps_ns for p in parts])
        stamps = np.concatenate([p.stamps_s for p in parts])
        acc = np.concatenate([p.linear_acceleration for p in parts])
        first = 0
        if np.any(np.diff(log_ns) < 0):
            order = np.argsort(log_ns, kind="stable")
            log_ns, stamps, acc = log_ns[order], stamps[order], acc[order]
            sizes = np.array([p.stamps_s.shape[0] for p in parts])
            first = int(np.searchsorted(np.cumsum(sizes), order[0], side="right"))
        return cls(topic, parts[first].frame_id, stamps, acc, log_ns)


@dataclass(frozen=True)
class RawRecords:
    """The serialised records of one topic, in receive-time order, without one Python object per record.

    The record bytes stay in the buffers they were read into (a decompressed mcap chunk, a concatenation of
    sqlite3 rows): record ``i`` is ``buffers[b][offsets[i]:offsets[i] + sizes[i]]`` with ``b = buffer_index[i]``.
    """

    log_ns: npt.NDArray[np.int64]
    sizes: npt.NDArray[np.int64]
    offsets: npt.NDArray[np.int64]
    buffer_index: npt.NDArray[np.int64]
    buffers: tuple[npt.NDArray[np.uint8], ...]

    @classmethod
    def from_blobs(cls, log_ns: Iterable[int], blobs: list[bytes]) -> RawRecords:
        sizes = np.fromiter((len(b) for b in blobs), np.int64, len(blobs))
        offsets = np.zeros(len(blobs), np.int64)
        if len(blobs) > 1:
            np.cumsum(sizes[:-1], out=offsets[1:])
        buf = np.frombuffer(b"".join(blobs), np.uint8)
        return cls(np.fromiter(log_ns, np.int64, len(blobs)), sizes, offsets, np.zeros(len(blobs), np.int64),
                   (buf,))

    @classmethod
    def concatenate(cls, parts: list[RawRecords]) -> RawRecords:
        """One topic's records from several buffers, sorted (stably) by receive time."""
        if not parts:
            empty = np.zeros(0, np.int64)
            return cls(empty, empty, empty, empty, ())
        buffers: list[npt.NDArray[np.uint8]] = []
        index = []
        for part in parts:
            index.append(part.buffer_index + len(buffers))
            buffers.extend(part.buffers)
        log_ns = np.concatenate([p.log_ns for p in parts])
        sizes = np.concatenate([p.sizes for p in parts])
        offsets = np.concatenate([p.offsets for p in parts])
        buffer_index = np.concatenate(index)
        if log_ns.shape[0] > 1 and np.any(np.diff(log_ns) < 0):
            order = np.argsort(log_ns, kind="stable")
            log_ns, sizes, offsets, buffer_index = log_ns[order], sizes[order], offsets[order], buffer_index[order]
        return cls(log_ns, sizes, offsets, buffer_index, tuple(buffers))

    def __len__(self) -> int:
        return int(self.log_ns.shape[0])

    def compact(self) -> RawRecords:
        """The same records in one buffer of their own (a few records no longer keep a whole chunk alive)."""
        return RawRecords.from_blobs(self.log_ns.tolist(), self.blobs())

    def blob(self, i: int) -> bytes:
        o, n = int(self.offsets[i]), int(self.sizes[i])
        return self.buffers[int(self.buffer_index[i])][o:o + n].tobytes()

    def blobs(self) -> list[bytes]:
        return [self.blob(i) for i in range(len(self))]

    def columns(self, start: int, length: int) -> npt.NDArray[np.uint8]:
        """Bytes ``start:start + length`` of every record as one (n, length) array (records must be long
        enough); only those bytes are copied."""
        if np.any(self.sizes < start + length):
            raise BagError(f"records shorter than {start + length} bytes")
        out = np.empty((len(self), length), np.uint8)
        if len(self) == 0:
            return out
        windows = [np.lib.stride_tricks.sliding_window_view(buf, length) for buf in self.buffers]
        offs = self.offsets + start
        # records come in runs from one buffer (a chunk); copy run by run
        cuts = np.flatnonzero(np.diff(self.buffer_index)) + 1
        if cuts.shape[0] < 4 * len(self.buffers):
            bounds = [0, *cuts.tolist(), len(self)]
            for i, j in itertools.pairwise(bounds):
                out[i:j] = windows[int(self.buffer_index[i])][offs[i:j]]
        else:
            for b, window in enumerate(windows):
                sel = np.flatnonzero(self.buffer_index == b)
                out[sel] = window[offs[sel]]
        return out


def _imu_fixed(records: RawRecords, layout: ImuLayout) -> tuple[FloatArray, FloatArray] | None:
    """Stamps and accelerations of fixed-layout little-endian records, or None if they are not all such."""
    if not np.all(records.sizes == layout.size):
        return None
    head = records.columns(0, 12)
    if not (np.all(head[:, 0] == 0) and np.all(head[:, 1] == 1)):  # encapsulation CDR_LE (0x0001)
        return None
    sec = head[:, 4:8].copy().view("<i4").reshape(-1).astype(np.int64)
    nsec = head[:, 8:12].copy().view("<u4").reshape(-1).astype(np.int64)
    acc = records.columns(layout.accel_offset, 24).view("<f8").reshape(-1, 3).astype(float)
    return (sec + nsec * 1e-9).astype(float), acc


def _imu_generic(raws: Iterable[bytes], store: Typestore) -> tuple[FloatArray, FloatArray]:
    stamps_l = []
    acc_l = []
    for raw in raws:
        m: Any = store.deserialize_cdr(raw, IMU_TYPE)
        stamps_l.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)
        la = m.linear_acceleration
        acc_l.append((la.x, la.y, la.z))
    return np.array(stamps_l, float), np.array(acc_l, float).reshape(-1, 3)


def decode_imu(records: RawRecords, topic: str, store: Typestore | None = None) -> ImuSeries:
    """Decode one topic's Imu records: fixed-layout little-endian records as one numpy view (no Python work
    per record), anything else (other sizes, big-endian CDR) through rosbags' generic deserialiser (``store``,
    default :func:`typestore`)."""
    n = len(records)
    if n == 0:
        return ImuSeries.empty(topic)
    first = records.blob(0)
    frame_id = imu_frame_id(first)
    fixed = None if frame_id is None else _imu_fixed(records, ImuLayout.for_frame_id(frame_id))
    if fixed is None:
        store = store or typestore()
        message: Any = store.deserialize_cdr(first, IMU_TYPE)
        frame_id = str(message.header.frame_id)
        fixed = _imu_generic(records.blobs(), store)
    assert frame_id is not None
    stamps, acc = fixed
    return ImuSeries(topic, frame_id, stamps, acc, records.log_ns)


def decode_imu_records(raws: list[bytes], topic: str, store: Typestore | None = None) -> ImuSeries:
    """Decode Imu records: fixed-layout records as one numpy view, anything else generically.
    (``receive_stamps_ns`` is left empty: the records come without their bag times.)"""
    series = decode_imu(RawRecords.from_blobs(range(len(raws)), raws), topic, store)
    return ImuSeries(series.topic, series.frame_id, series.stamps_s, series.linear_acceleration,
                     np.zeros(0, np.int64))


def _u64_at(buf: npt.NDArray[np.uint8], offsets: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    return np.lib.stride_tricks.sliding_window_view(buf, 8)[offsets].copy().view("<u8").reshape(-1).astype(np.int64)


DECOMPRESS_THREADS = 2
"""Threads decompressing an mcap file's chunks (zstd and lz4 release the GIL while they work): one bag read alone
is read sooner; a worker process of a batch (one per core already) decompresses in its own thread, where the
threads would only add their cost."""
DECOMPRESS_THREADED_CHUNKS = 8
"""Fewer chunks than this are decompressed in the calling thread (a pool costs more than it saves)."""


def _in_worker_process() -> bool:
    """Whether this is a child process of :mod:`multiprocessing` (a batch's worker)."""
    mp = sys.modules.get("multiprocessing")
    return mp is not None and mp.parent_process() is not None


@cache
def _decompressor(compression: str) -> Callable[[bytes], bytes] | None:
    """The mcap chunk decompressor of ``compression`` ("", "zstd", "lz4"): the codec packages rosbags reads them
    with, else rosbags' own table; None when there is none here (rosbags' reader then reads the file, or says
    what is wrong)."""
    try:
        if compression == "":
            return bytes
        if compression == "zstd":
            if sys.version_info >= (3, 14):  # pragma: no cover - the standard library's
                from compression import zstd  # type: ignore[import-not-found,unused-ignore]
            else:
                from backports import zstd  # type: ignore[import-not-found,unused-ignore]
            return zstd.decompress  # type: ignore[no-any-return,unused-ignore]
        if compression == "lz4":
            from lz4.frame import decompress  # type: ignore[import-untyped,unused-ignore]

            return decompress  # type: ignore[no-any-return,unused-ignore]
    except ImportError:  # pragma: no cover - another rosbags' dependencies
        pass
    try:
        from rosbags.rosbag2.storage_mcap import DECOMPRESSORS
    except ImportError:  # pragma: no cover - another rosbags
        return None
    table = DECOMPRESSORS.get(compression)
    return None if table is None else (lambda data: table(data, 0))


def prepare_reading() -> None:
    """Import now what reading a bag directory imports on first use (the metadata's YAML parser, the chunk
    decompressors): a batch's parent process calls it before it forks its workers, which then inherit them
    instead of each importing them again."""
    import yaml  # noqa: F401

    _decompressor("zstd")
    _decompressor("lz4")


def _decompress(data: bytes, compression: str, size: int, crc: int) -> bytes:
    """A chunk's records, checked against its size and CRC as rosbags checks them."""
    decompress = _decompressor(compression)
    assert decompress is not None  # (checked before any chunk is read)
    raw = decompress(data)
    if len(raw) != size:
        raise ValueError(f"chunk size mismatch: expected {size} bytes, got {len(raw)}")
    if crc and binascii.crc32(raw) != crc:
        raise ValueError("chunk checksum mismatch")
    return raw


def _each_chunk(chunks: list[tuple[bytes, str, int, int]], use: Callable[[int, bytes], T]) -> list[T]:
    """``use(i, records)`` for each chunk's records (compressed bytes, compression, uncompressed size, CRC), in
    order, each chunk decompressed just before its use and dropped after it: a file's chunks are never all in
    memory at once, and a chunk's buffer is reused for the next (see
    :func:`pantomon_core.live.heap.reuse_freed_memory`) instead of mapping and faulting fresh pages for each."""
    threads = min(DECOMPRESS_THREADS, os.cpu_count() or 1)
    if threads < 2 or len(chunks) < DECOMPRESS_THREADED_CHUNKS or _in_worker_process():
        return [use(i, _decompress(*c)) for i, c in enumerate(chunks)]
    import threading  # (not concurrent.futures: its import, logging with it, costs more than a chunk)

    out: list[Any] = [None] * len(chunks)
    failed: list[BaseException] = []

    def work(first: int) -> None:
        try:
            for i in range(first, len(chunks), threads):
                out[i] = use(i, _decompress(*chunks[i]))
        except BaseException as exc:  # raised in the calling thread below
            failed.append(exc)

    helpers = [threading.Thread(target=work, args=(k,), daemon=True) for k in range(1, threads)]
    for h in helpers:
        h.start()
    work(0)
    for h in helpers:
        h.join()
    if failed:
        raise failed[0]
    return out


def _mcap_records(storage: Any, wanted: dict[int, str],
                  shrink: Callable[[str, RawRecords], Any] | None = None) -> dict[str, list[Any]] | None:
    """Records of the wanted channels (id -> topic) of an indexed mcap file, located through the chunk
    indexes and message indexes of its summary: only chunks holding a wanted channel are decompressed, and
    the records are sliced out of them with numpy. Each chunk's records of a topic are one part, or
    ``shrink(topic, records)`` of them, taken while the chunk is in memory (decoded, or copied out of it).
    None when the file is not indexed (read it generically).
    """
    chunks = getattr(storage, "chunks", None)
    path = getattr(storage, "path", None)
    if not chunks or path is None:
        return None
    if any(not c.message_index_offsets and not c.message_index_length for c in chunks):
        return None  # chunks without message indexes: only a scan finds their records
    if any(_decompressor(c.compression) is None for c in chunks):
        return None  # a compression without a codec here
    data = np.fromfile(path, np.uint8)
    raw = data.data
    jobs: list[tuple[Any, list[int], tuple[bytes, str, int, int]]] = []
    for chunk in chunks:
        cids = [c for c in chunk.message_index_offsets if c in wanted]
        if not cids:
            continue
        start = int(chunk.chunk_start_offset)
        if data[start] != 0x06:
            raise BagError(f"no chunk record at offset {start}")
        (crc,) = struct.unpack_from("<I", raw, start + 9 + 24)
        body = start + 9 + 40 + len(chunk.compression)
        jobs.append((chunk, cids, (bytes(raw[body:body + chunk.compressed_size]), chunk.compression,
                                   chunk.uncompressed_size, crc)))

    def parts_of(i: int, blob: bytes) -> list[tuple[int, Any, int]]:
        chunk, cids, _ = jobs[i]
        buf = np.frombuffer(blob, np.uint8)
        got = []
        for cid in cids:
            at = int(chunk.message_index_offsets[cid])
            if data[at] != 0x07:
                raise BagError(f"no message index record at offset {at}")
            (channel, length) = struct.unpack_from("<HI", raw, at + 9)
            if channel != cid:
                raise BagError(f"message index at offset {at} is of channel {channel}, expected {cid}")
            entries = np.frombuffer(raw, "<u8", count=length // 8, offset=at + 15).reshape(-1, 2).astype(np.int64)
            if entries.shape[0] == 0:
                continue
            offs = entries[:, 1]
            if np.any(offs + 31 > buf.shape[0]) or np.any(buf[offs] != 0x05):
                raise BagError("message index points outside the chunk's message records")
            sizes = _u64_at(buf, offs + 1) - 22
            if np.any(sizes < 0) or np.any(offs + 31 + sizes > buf.shape[0]):
                raise BagError("message record runs past the end of its chunk")
            records = RawRecords(entries[:, 0], sizes, offs + 31, np.zeros(offs.shape[0], np.int64), (buf,))
            got.append((cid, records if shrink is None else shrink(wanted[cid], records), offs.shape[0]))
        return got

    out: dict[str, list[Any]] = {t: [] for t in wanted.values()}
    found = dict.fromkeys(wanted, 0)
    for got in _each_chunk([j[2] for j in jobs], parts_of):
        for cid, part, n in got:
            out[wanted[cid]].append(part)
            found[cid] += n
    stats = getattr(storage, "statistics", None)
    counts = getattr(stats, "channel_message_counts", None)
    if counts and any(counts.get(cid, 0) != n for cid, n in found.items()):
        return None  # the indexes disagree with the statistics: trust a scan
    return out


def _sqlite3_records(storage: Any, wanted: dict[int, str]) -> dict[str, list[RawRecords]] | None:
    """Records of the wanted topics (id -> topic) of a rosbag2 sqlite3 file, each topic in one query whose
    rows SQLite concatenates itself. None when the storage is not the expected one."""
    db = getattr(storage, "dbconn", None)
    if db is None:
        return None
    out: dict[str, list[RawRecords]] = {t: [] for t in wanted.values()}
    query = ("SELECT CAST(group_concat(data, x'') AS BLOB), group_concat(timestamp), group_concat(length(data)), "
             "count(*) FROM (SELECT data, timestamp FROM messages WHERE topic_id = ? ORDER BY id)")
    for tid, topic in wanted.items():
        blob, stamps, lengths, n = db.execute(query, (tid,)).fetchone()
        if not n:
            continue
        log_ns = np.array(str(stamps).split(","), np.int64)
        sizes = np.array(str(lengths).split(","), np.int64)
        buf = np.frombuffer(blob, np.uint8)
        if log_ns.shape[0] != n or sizes.shape[0] != n or int(sizes.sum()) != buf.shape[0]:
            raise BagError(f"inconsistent rows of {topic}")
        offsets = np.zeros(n, np.int64)
        np.cumsum(sizes[:-1], out=offsets[1:])
        out[topic].append(RawRecords(log_ns, sizes, offsets, np.zeros(n, np.int64), (buf,)))
    return out


MCAP_MAGIC = b"\x89MCAP0\r\n"


class McapChunk(NamedTuple):  # (named tuples: a frozen dataclass costs an import a millisecond more each)
    """One chunk index record of an mcap file's summary: where the chunk is and its message indexes."""

    chunk_start_offset: int
    message_index_offsets: dict[int, int]
    message_index_length: int
    compression: str
    compressed_size: int
    uncompressed_size: int


class McapStatistics(NamedTuple):
    channel_message_counts: dict[int, int]


class McapSummary(NamedTuple):
    """What reading an indexed mcap file's records needs, from its summary section: the channels (id -> topic),
    the chunk indexes and the statistics' message counts (None: the summary has none)."""

    path: Path
    channels: dict[int, str]
    chunks: list[McapChunk]
    statistics: McapStatistics | None


def _counts(body: bytes, at: int) -> tuple[dict[int, int], int]:
    """An mcap map<uint16, uint64> at ``at`` and the offset after it."""
    (n,) = struct.unpack_from("<I", body, at)
    if n % 10 or at + 4 + n > len(body):
        raise ValueError("malformed map")
    return dict(struct.iter_unpack("<HQ", body[at + 4:at + 4 + n])), at + 4 + n


def _string(body: bytes, at: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", body, at)
    if at + 4 + n > len(body):
        raise ValueError("string past the end of its record")
    return body[at + 4:at + 4 + n].decode(), at + 4 + n


def mcap_summary(path: Path) -> McapSummary | None:
    """The summary of an indexed ``ros2``-profile mcap file (the checks rosbags' reader makes on its header and
    footer); None when the file has no summary, another profile, or anything unexpected (rosbags' reader then
    reads it, or says what is wrong)."""
    try:
        with path.open("rb") as f:
            head = f.read(17)
            if len(head) < 17 or head[:8] != MCAP_MAGIC or head[8] != 0x01:
                return None
            (header_length,) = struct.unpack_from("<Q", head, 9)
            header = f.read(header_length)
            if len(header) != header_length or _string(header, 0)[0] != "ros2":
                return None
            data_start = 17 + header_length
            size = f.seek(0, os.SEEK_END)
            if size < data_start + 37:
                return None
            f.seek(size - 37)
            footer = f.read(37)
            if footer[-8:] != MCAP_MAGIC or footer[:9] != b"\x02\x14" + bytes(7):
                return None
            (summary_start,) = struct.unpack_from("<Q", footer, 9)
            if not summary_start or not data_start <= summary_start <= size - 37:
                return None
            f.seek(summary_start)
            summary = f.read(size - 37 - summary_start)
        channels: dict[int, str] = {}
        chunks: list[McapChunk] = []
        statistics = None
        at = 0
        while at < len(summary):
            op = summary[at]
            (length,) = struct.unpack_from("<Q", summary, at + 1)
            body = summary[at + 9:at + 9 + length]
            if len(body) != length:
                return None
            at += 9 + length
            if op == 0x04:  # channel: id, schema id, topic, message encoding, metadata
                (cid,) = struct.unpack_from("<H", body, 0)
                channels[cid], _ = _string(body, 4)
            elif op == 0x08:  # chunk index
                (start,) = struct.unpack_from("<Q", body, 16)
                offsets, k = _counts(body, 32)
                (index_length,) = struct.unpack_from("<Q", body, k)
                compression, k = _string(body, k + 8)
                compressed, uncompressed = struct.unpack_from("<QQ", body, k)
                chunks.append(McapChunk(start, offsets, index_length, compression, compressed, uncompressed))
            elif op == 0x0B:  # statistics: counts, times, then the messages per channel
                statistics = McapStatistics(_counts(body, 42)[0])
            elif op in (0x02, 0x0E):  # the footer, the summary offsets: nothing more to read
                break
    except (OSError, ValueError, struct.error, IndexError, UnicodeDecodeError):
        return None
    return McapSummary(path, channels, chunks, statistics) if channels else None


def _direct_records(bag: Path, wanted: list[str], event_topic: str | None
                    ) -> tuple[dict[str, str], dict[str, RawRecords | ImuSeries]] | None:
    """The bag's topics (topic -> type) and what it holds of the wanted ones, read without rosbags: a bag directory
    whose ``metadata.yaml`` names indexed mcap files without file or message compression. The Imu topics come
    decoded, chunk by chunk as each is decompressed (:func:`decode_imu`), the others as records. None for any
    other bag (rosbags' reader reads it, or says what is wrong)."""
    meta = bag / "metadata.yaml"
    if not meta.is_file():
        return None
    import yaml

    try:
        info = yaml.load(meta.read_text(), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
        info = info["rosbag2_bagfile_information"]
        names = info["relative_file_paths"]
        if (type(info["version"]) is not int or info["version"] > 9 or info["storage_identifier"] != "mcap"
                or str(info.get("compression_mode") or "none").lower() != "none"
                or not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names)):
            return None
        topics: dict[str, str] = {}
        for entry in info["topics_with_message_count"]:
            t = entry["topic_metadata"]
            if not (isinstance(t["name"], str) and isinstance(t["type"], str)
                    and t["serialization_format"] == "cdr"):
                return None
            topics[t["name"]] = t["type"]
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        return None
    files = [bag / PurePath(n).name for n in names]
    if not all(f.suffix == ".mcap" and f.is_file() for f in files):
        return None
    selected = _selected(bag, topics, wanted, event_topic)
    imu_topics = set(wanted)

    def shrink(topic: str, records: RawRecords) -> RawRecords | ImuSeries:
        if topic in imu_topics:
            return _decoded(bag, records, topic)
        return records.compact()

    parts: dict[str, list[Any]] = {t: [] for t in selected}
    for f in files:
        summary = mcap_summary(f)
        if summary is None:
            return None
        got = _mcap_records(summary, {cid: t for cid, t in summary.channels.items() if t in selected}, shrink)
        if got is None:
            return None
        for topic, recs in got.items():
            parts[topic].extend(recs)
    return topics, {t: ImuSeries.concatenate(t, p) if t in imu_topics else RawRecords.concatenate(p)
                    for t, p in parts.items()}


def _decoded(bag: Path, records: RawRecords, topic: str) -> ImuSeries:
    try:
        return decode_imu(records, topic)
    except Exception as exc:
        raise BagError(f"{bag}: cannot decode {topic} ({type(exc).__name__}: {exc})") from None


def _selected(bag: Path, topics: dict[str, str], wanted: list[str], event_topic: str | None) -> set[str]:
    """The topics to read: the wanted Imu topics the bag has (one of another type is refused) and the events'."""
    for topic in wanted:
        if topic in topics and topics[topic] != IMU_TYPE:
            raise BagError(f"{bag}: topic {topic} holds {topics[topic]}, expected {IMU_TYPE}")
    selected = {t for t in wanted if t in topics}
    if event_topic is not None and topics.get(event_topic) == STRING_TYPE:
        selected.add(event_topic)
    return selected


def _fast_records(reader: Reader, topics: set[str]) -> dict[str, RawRecords] | None:
    """The records of ``topics`` read past rosbags' per-message iteration (indexed mcap, sqlite3), or None
    when the bag needs the generic path (per-message compression, unindexed mcap, another storage)."""
    from rosbags.rosbag2.storage_mcap import McapReader
    from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

    if reader.compression_mode == "message":
        return None
    storage = reader.storage
    storages = getattr(storage, "storages", [storage])
    parts: dict[str, list[RawRecords]] = {t: [] for t in topics}
    for st in storages:
        wanted = {int(c.id): c.topic for c in st.connections if c.topic in topics}
        if not wanted:
            continue
        if isinstance(st, McapReader):
            got = _mcap_records(st, wanted)
        elif isinstance(st, Sqlite3Reader):
            got = _sqlite3_records(st, wanted)
        else:
            got = None
        if got is None:
            return None
        for topic, recs in got.items():
            parts[topic].extend(recs)
    return {t: RawRecords.concatenate(p) for t, p in parts.items()}


def _generic_records(reader: Reader, topics: set[str]) -> dict[str, RawRecords]:
    """The records of ``topics`` through rosbags' reader, one message at a time."""
    blobs: dict[str, list[bytes]] = {t: [] for t in topics}
    stamps: dict[str, list[int]] = {t: [] for t in topics}
    conns = [c for c in reader.connections if c.topic in topics]
    for conn, ts, raw in reader.messages(connections=conns):
        blobs[conn.topic].append(bytes(raw))
        stamps[conn.topic].append(ts)
    return {t: RawRecords.from_blobs(stamps[t], blobs[t]) for t in topics}


@dataclass(frozen=True)
class BagContents:
    """What the analysis needs from a bag."""

    path: Path
    imu: dict[str, ImuSeries]
    events: list[dict[str, Any]]
    topics: dict[str, str]  # topic -> message type


def read_bag(path: str | Path, imu_topics: Iterable[str], event_topic: str | None = "/pantomon/test_events",
             generic: bool = False) -> BagContents:
    """Read Imu topics and JSON test events from a rosbag2 bag (mcap or sqlite3).

    Only the wanted topics' records are read. Indexed mcap files and sqlite3 files are read without one
    Python object per message (see :func:`decode_imu`); ``generic`` forces rosbags' per-message reader and
    deserialiser (the reference path the benchmark compares with).

    Raises:
        BagError: the bag cannot be opened or read, or a requested topic has another type.
    """
    bag = Path(path)
    wanted = list(imu_topics)
    events: list[dict[str, Any]] = []
    if not bag.exists():
        raise BagError(f"{bag}: no such bag")
    try:
        records: Mapping[str, RawRecords | ImuSeries]
        direct = None if generic else _direct_records(bag, wanted, event_topic)
        if direct is not None:
            topics, records = direct
        else:
            from rosbags.rosbag2 import Reader

            with Reader(bag) as reader:
                topics = {c.topic: c.msgtype for c in reader.connections}
                selected = _selected(bag, topics, wanted, event_topic)
                fast = None if generic else _fast_records(reader, selected)
                records = _generic_records(reader, selected) if fast is None else fast
    except BagError:
        raise
    except Exception as exc:  # rosbags raises many kinds for corrupt or truncated storage
        raise BagError(f"{bag}: cannot read bag ({type(exc).__name__}: {exc})") from None
    ev = records.get(event_topic) if event_topic is not None and event_topic not in wanted else None
    if isinstance(ev, RawRecords):
        for i in range(len(ev)):
            try:
                text = decode_string(ev.blob(i))
                if text is None:
                    message: Any = typestore().deserialize_cdr(ev.blob(i), STRING_TYPE)
                    text = str(message.data)
                events.append(json.loads(text))
            except Exception:  # a malformed event is skipped, as a missing one would be
                continue
    imu = {}
    empty = RawRecords.concatenate([])
    for topic in wanted:
        got = records.get(topic, empty)
        if isinstance(got, ImuSeries):  # decoded as it was read
            imu[topic] = got
            continue
        try:
            if generic:
                store = typestore()
                recs = got
                stamps, acc = _imu_generic(recs.blobs(), store)
                first: Any = store.deserialize_cdr(recs.blob(0), IMU_TYPE) if len(recs) else None
                imu[topic] = ImuSeries(topic, str(first.header.frame_id) if first is not None else "", stamps,
                                       acc, recs.log_ns)
            else:
                imu[topic] = decode_imu(got, topic)
        except Exception as exc:
            raise BagError(f"{bag}: cannot decode {topic} ({type(exc).__name__}: {exc})") from None
    return BagContents(path=bag, imu=imu, events=events, topics=topics)


class BagWriter:
    """Write a rosbag2 bag with rosbags (metadata version 9). mcap storage uses zstd chunk compression,
    which ``ros2 bag``, Foxglove and PlotJuggler read."""

    def __init__(self, path: str | Path, storage: str = "mcap") -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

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

    def connection(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = ()) -> Connection:
        """The topic's connection, added on first use (``offered_qos``: the publishers' QoS profiles, stored
        in the metadata so that ``ros2 bag play`` republishes with them)."""
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=self.store,
                                                                   offered_qos_profiles=offered_qos)
        return self._connections[topic]

    def write_raw(self, topic: str, msgtype: str, stamp_ns: int, data: bytes | memoryview) -> None:
        self._writer.write(self.connection(topic, msgtype), int(stamp_ns), data)

    def write(self, topic: str, msgtype: str, stamp_ns: int, message: Any) -> None:
        self.write_raw(topic, msgtype, stamp_ns, self.store.serialize_cdr(message, msgtype))

    def write_imu_batch(self, topic: str, frame_id: str, stamps_ns: npt.NDArray[np.int64], accel: FloatArray,
                        accel_variance: float = 0.0) -> None:
        layout = ImuLayout.for_frame_id(frame_id, accel_variance)
        records = encode_imu_batch(layout, stamps_ns, accel)
        conn = self.connection(topic, IMU_TYPE)
        for stamp, rec in zip(stamps_ns.tolist(), records, strict=True):
            self._writer.write(conn, stamp, rec.tobytes())

    def write_string(self, topic: str, stamp_ns: int, text: str) -> None:
        self.write_raw(topic, STRING_TYPE, stamp_ns, encode_string(text))

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
