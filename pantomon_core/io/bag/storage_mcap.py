"""A small reader of the MCAP format, the fast way to a ``ros2`` mcap file's records (no Python object per message).

The records' layouts are named :class:`struct.Struct` unpackers (numpy record dtypes where many records are viewed
at once) unpacked into complete NamedTuples; the field names are the MCAP specification's. An indexed file is read
through its summary: the chunk indexes say which chunks hold a wanted channel, only those are decompressed, and
each chunk's message indexes give every record's offset in it, so the records are sliced out with numpy. A file
without a summary, without chunk or message indexes, or whose indexes disagree with its statistics or its records,
is scanned record by record instead (every writer's file can be read that way: unchunked, unindexed, its messages
in any order). A file cut short (no footer), a damaged chunk (size or CRC), a chunk compression without a codec
here, or a record running past its end is refused (:class:`pantomon_core.errors.BagError`).

``tests/core/io/bag/test_storage_mcap.py`` compares what it reads with the mcap project's own reader and with
rosbags' reader, on files of several writers.
"""

from __future__ import annotations

import binascii
import os
import struct
import sys
from collections.abc import Callable, Collection, Iterator, Mapping
from dataclasses import dataclass
from enum import IntEnum
from functools import cache
from pathlib import Path
from typing import Any, NamedTuple, TypeVar

import numpy as np

from pantomon_core.errors import BagError
from pantomon_core.io.records import RawRecords, Take
from pantomon_core.typing import ByteArray, IntArray

T = TypeVar("T")

MAGIC = b"\x89MCAP0\r\n"
"""The first and last bytes of an MCAP file (major version 0)."""


class Op(IntEnum):
    """The opcodes of the records this reader uses (the others are skipped)."""

    HEADER = 0x01
    FOOTER = 0x02
    SCHEMA = 0x03
    CHANNEL = 0x04
    MESSAGE = 0x05
    CHUNK = 0x06
    MESSAGE_INDEX = 0x07
    CHUNK_INDEX = 0x08
    STATISTICS = 0x0B
    SUMMARY_OFFSET = 0x0E


RECORD = struct.Struct("<BQ")
"""Every record's prefix: opcode, content length."""
FOOTER = struct.Struct("<QQI")
"""Footer: summary_start, summary_offset_start, summary_crc."""
SCHEMA = struct.Struct("<H")
"""Schema, before its strings: id (then name, encoding, data)."""
CHANNEL = struct.Struct("<HH")
"""Channel, before its strings: id, schema_id (then topic, message_encoding, metadata)."""
MESSAGE = struct.Struct("<HIQQ")
"""Message, before its data: channel_id, sequence, log_time, publish_time."""
CHUNK = struct.Struct("<QQQI")
"""Chunk, before its compression and records: message_start_time, message_end_time, uncompressed_size,
uncompressed_crc."""
CHUNK_INDEX = struct.Struct("<QQQQ")
"""Chunk index, before its maps: message_start_time, message_end_time, chunk_start_offset, chunk_length."""
MESSAGE_INDEX = struct.Struct("<HI")
"""Message index, before its entries: channel_id, the entries' byte length."""
STATISTICS = struct.Struct("<QHIIIIQQ")
"""Statistics, before the per-channel counts: message_count, schema_count, channel_count, attachment_count,
metadata_count, chunk_count, message_start_time, message_end_time."""
U32 = struct.Struct("<I")
"""A string's or map's byte length."""
U64 = struct.Struct("<Q")
"""A length or offset."""
U16_U64 = struct.Struct("<HQ")
"""A ``map<uint16, uint64>`` entry."""

MESSAGE_RECORD = np.dtype([("opcode", "u1"), ("length", "<u8"), ("channel_id", "<u2"), ("sequence", "<u4"),
                           ("log_time", "<u8"), ("publish_time", "<u8")])
"""A message record up to its data (:data:`RECORD` then :data:`MESSAGE`)."""
MESSAGE_RECORD_TO_LOG_TIME = np.dtype(MESSAGE_RECORD.descr[:-1])
""":data:`MESSAGE_RECORD` up to its log time, to view many at once (the bytes copied for each record)."""
MESSAGE_INDEX_ENTRY = np.dtype([("log_time", "<u8"), ("offset", "<u8")])
"""A message index entry: the message's log time and its record's offset in the chunk's records."""


class Footer(NamedTuple):
    """The footer record.

    Parameters
    ----------
    summary_start : int
        The summary section's offset in the file, bytes; 0: the file has none.
    summary_offset_start : int
        The summary offset section's offset, bytes; 0: none.
    summary_crc : int
        The CRC-32 of the summary sections; 0: not computed.
    """

    summary_start: int
    summary_offset_start: int
    summary_crc: int


class Schema(NamedTuple):
    """A schema record.

    Parameters
    ----------
    id : int
        The schema's id.
    name : str
        Its name: the message type (``sensor_msgs/msg/Imu``).
    encoding : str
        Its encoding (``ros2msg``).
    data : bytes
        Its definition.
    """

    id: int
    name: str
    encoding: str
    data: bytes


class Channel(NamedTuple):
    """A channel record.

    Parameters
    ----------
    id : int
        The channel's id.
    schema_id : int
        Its schema's id; 0: none.
    topic : str
        Its topic.
    message_encoding : str
        Its messages' encoding (``cdr``).
    metadata : dict of str to str
        Its metadata (rosbag2 writes the offered QoS profiles there).
    """

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


class ChunkHead(NamedTuple):
    """A chunk record up to its records, and where they are in the file.

    Parameters
    ----------
    message_start_time : int
        The earliest log time of its messages, ns.
    message_end_time : int
        The latest, ns.
    uncompressed_size : int
        Its records' size once decompressed, bytes.
    uncompressed_crc : int
        Their CRC-32 once decompressed; 0: not computed.
    compression : str
        ``""``, ``"zstd"`` or ``"lz4"``.
    records_start : int
        The offset of its (compressed) records in the file, bytes.
    records_length : int
        Their (compressed) length, bytes.
    """

    message_start_time: int
    message_end_time: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    records_start: int
    records_length: int


class ChunkIndex(NamedTuple):
    """A chunk index record of the summary.

    Parameters
    ----------
    message_start_time : int
        The earliest log time of the chunk's messages, ns.
    message_end_time : int
        The latest, ns.
    chunk_start_offset : int
        The chunk record's offset in the file, bytes.
    chunk_length : int
        The chunk record's length, bytes.
    message_index_offsets : dict of int to int
        Each channel's message index record's offset in the file, by channel id.
    message_index_length : int
        The length of the chunk's message index records, bytes.
    compression : str
        The chunk's compression.
    compressed_size : int
        Its records' stored size, bytes.
    uncompressed_size : int
        Their size once decompressed, bytes.
    """

    message_start_time: int
    message_end_time: int
    chunk_start_offset: int
    chunk_length: int
    message_index_offsets: dict[int, int]
    message_index_length: int
    compression: str
    compressed_size: int
    uncompressed_size: int


class Statistics(NamedTuple):
    """The statistics record of the summary.

    Parameters
    ----------
    message_count : int
        The file's messages.
    schema_count : int
        Its schemas.
    channel_count : int
        Its channels.
    attachment_count : int
        Its attachments.
    metadata_count : int
        Its metadata records.
    chunk_count : int
        Its chunks.
    message_start_time : int
        The earliest log time of its messages, ns.
    message_end_time : int
        The latest, ns.
    channel_message_counts : dict of int to int
        The messages of each channel, by channel id.
    """

    message_count: int
    schema_count: int
    channel_count: int
    attachment_count: int
    metadata_count: int
    chunk_count: int
    message_start_time: int
    message_end_time: int
    channel_message_counts: dict[int, int]


class Summary(NamedTuple):
    """What the summary section holds of what this reader uses (empty where the file has none).

    Parameters
    ----------
    schemas : dict of int to Schema
        The schemas by id.
    channels : dict of int to Channel
        The channels by id.
    chunk_indexes : list of ChunkIndex
        The chunk indexes, in file order.
    statistics : Statistics or None
        The statistics; None where the summary has none.
    """

    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    chunk_indexes: list[ChunkIndex]
    statistics: Statistics | None


class _Fields:
    """Reads a record's fields from ``at`` on, never past ``end``; anything else is a :class:`BagError`."""

    def __init__(self, data: ByteArray, at: int, end: int, what: str) -> None:
        self.data, self.at, self.end, self.what = data, at, end, what
        self.buffer = data.data

    def span(self, n: int) -> int:
        """The offset of the next ``n`` bytes, which are then passed over."""
        start = self.at
        if n < 0 or start + n > self.end:
            raise BagError(f"{self.what} at offset {start} runs past the end of its record")
        self.at += n
        return start

    def take(self, layout: struct.Struct) -> tuple[Any, ...]:
        return layout.unpack_from(self.buffer, self.span(layout.size))

    def raw(self) -> bytes:
        (n,) = self.take(U32)
        start = self.span(n)
        return self.data[start:start + n].tobytes()

    def string(self) -> str:
        try:
            return self.raw().decode("utf-8")
        except UnicodeDecodeError as err:
            raise BagError(f"{self.what}: a string is not UTF-8 ({err})") from err

    def counts(self) -> dict[int, int]:
        """A ``map<uint16, uint64>``."""
        (n,) = self.take(U32)
        if n % U16_U64.size:
            raise BagError(f"{self.what}: a map of {n} bytes is not of (uint16, uint64) entries")
        start = self.span(n)
        return dict(U16_U64.iter_unpack(self.data[start:start + n].tobytes()))

    def strings(self) -> dict[str, str]:
        """A ``map<string, string>``."""
        (n,) = self.take(U32)
        inner = _Fields(self.data, self.span(n), self.at, self.what)
        out = {}
        while inner.at < inner.end:
            key = inner.string()
            out[key] = inner.string()
        return out


def _schema(f: _Fields) -> Schema:
    (sid,) = f.take(SCHEMA)
    return Schema(sid, f.string(), f.string(), f.raw())


def _channel(f: _Fields) -> Channel:
    cid, schema_id = f.take(CHANNEL)
    return Channel(cid, schema_id, f.string(), f.string(), f.strings())


def _chunk_index(f: _Fields) -> ChunkIndex:
    start, end, offset, length = f.take(CHUNK_INDEX)
    offsets = f.counts()
    (index_length,) = f.take(U64)
    compression = f.string()
    compressed, uncompressed = f.take(struct.Struct("<QQ"))
    return ChunkIndex(start, end, offset, length, offsets, index_length, compression, compressed, uncompressed)


def _statistics(f: _Fields) -> Statistics:
    messages, schemas, channels, attachments, metadata, chunks, start, end = f.take(STATISTICS)
    return Statistics(messages, schemas, channels, attachments, metadata, chunks, start, end, f.counts())


DECOMPRESS_THREADS = 2
"""Threads decompressing an mcap file's chunks (zstd and lz4 release the GIL while they work): one bag read alone
is read sooner; a worker process of a batch (one per core already) decompresses in its own thread, where the
threads would only add their cost."""
DECOMPRESS_THREADED_CHUNKS = 8
"""Fewer chunks than this are decompressed in the calling thread (a pool costs more than it saves)."""


@cache
def decompressor(compression: str) -> Callable[[bytes], bytes]:
    """The chunk decompressor of a compression.

    Parameters
    ----------
    compression : str
        ``""``, ``"zstd"`` or ``"lz4"`` (what the MCAP specification names).

    Returns
    -------
    callable
        ``decompress(compressed) -> records``, bytes to bytes.

    Raises
    ------
    BagError
        Another compression, or its codec package is missing.
    """
    if compression == "":
        return bytes
    try:
        if compression == "zstd":
            if sys.version_info >= (3, 14):  # pragma: no cover - the standard library's
                from compression import zstd  # type: ignore[import-not-found,unused-ignore]
            else:
                from backports import zstd  # type: ignore[import-not-found,unused-ignore]
            return zstd.decompress  # type: ignore[no-any-return,unused-ignore]
        if compression == "lz4":
            from lz4.frame import decompress  # type: ignore[import-untyped,unused-ignore]

            return decompress  # type: ignore[no-any-return,unused-ignore]
    except ImportError as err:  # pragma: no cover - a set-up without the project's dependencies
        raise BagError(f"chunks compressed with {compression} need the {err.name} package") from err
    raise BagError(f"chunks compressed with {compression!r}: pantomon reads zstd, lz4 and uncompressed chunks")


def prepare_reading() -> None:
    """Import the chunk decompressors now (a batch's parent process, before it forks its workers)."""
    decompressor("zstd")
    decompressor("lz4")


def _in_worker_process() -> bool:
    """Whether this is a child process of :mod:`multiprocessing` (a batch's worker)."""
    mp = sys.modules.get("multiprocessing")
    return mp is not None and mp.parent_process() is not None


class _Compressed(NamedTuple):
    """Where a chunk's records are stored, and what they must be once decompressed.

    ``length`` bytes from ``start`` of ``file``; the chunk record is at ``at``.
    """

    file: ByteArray
    start: int
    length: int
    compression: str
    uncompressed_size: int
    uncompressed_crc: int
    at: int

    @classmethod
    def of(cls, file: ByteArray, head: ChunkHead, at: int) -> _Compressed:
        return cls(file, head.records_start, head.records_length, head.compression, head.uncompressed_size,
                   head.uncompressed_crc, at)


def _decompress(chunk: _Compressed) -> bytes:
    """A chunk's records, checked against their size and CRC."""
    decompress = decompressor(chunk.compression)
    try:
        raw = decompress(chunk.file[chunk.start:chunk.start + chunk.length].tobytes())
    except Exception as err:  # the codec packages raise their own kinds (zstd.ZstdError, RuntimeError)
        raise BagError(f"chunk at offset {chunk.at} does not decompress ({type(err).__name__}: {err})") from err
    if len(raw) != chunk.uncompressed_size:
        raise BagError(f"chunk at offset {chunk.at} holds {len(raw)} bytes, its header says "
                       f"{chunk.uncompressed_size}")
    if chunk.uncompressed_crc and binascii.crc32(raw) != chunk.uncompressed_crc:
        raise BagError(f"chunk at offset {chunk.at} fails its checksum (the file is damaged)")
    return raw


def _each_chunk(chunks: list[_Compressed], use: Callable[[int, bytes], T]) -> list[T]:
    """``use(i, records)`` for each chunk's records, in order, each chunk decompressed just before its use.

    Each is dropped after its use: a file's chunks are never all in memory at once, and a chunk's buffer is reused
    for the next (see :func:`pantomon_core.live.heap.reuse_freed_memory`) instead of mapping and faulting fresh
    pages for each.
    """
    threads = min(DECOMPRESS_THREADS, os.cpu_count() or 1)
    if threads < 2 or len(chunks) < DECOMPRESS_THREADED_CHUNKS or _in_worker_process():
        return [use(i, _decompress(c)) for i, c in enumerate(chunks)]
    import threading  # (not concurrent.futures: its import, logging with it, costs more than a chunk)

    out: list[Any] = [None] * len(chunks)
    failed: list[BaseException] = []

    def work(first: int) -> None:
        try:
            for i in range(first, len(chunks), threads):
                out[i] = use(i, _decompress(chunks[i]))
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


@dataclass
class _Messages:
    """Message records found by a scan, in one buffer: where each one's data is."""

    log_time: list[int]
    offset: list[int]
    size: list[int]

    @classmethod
    def new(cls) -> _Messages:
        return cls([], [], [])


class McapFile:
    """One mcap file: its summary, its channels and its records (see the module docstring).

    Parameters
    ----------
    path : pathlib.Path
        The file (read into memory whole).

    Raises
    ------
    BagError
        The file is not an MCAP file, cut short, or malformed; from any method.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.data: ByteArray = np.fromfile(path, np.uint8)
        size = self.data.shape[0]
        if size == 0:
            raise BagError(f"{path.name} is empty")
        if self.data[:len(MAGIC)].tobytes() != MAGIC:
            raise BagError(f"{path.name} is not an MCAP file (it does not start with the MCAP magic)")
        footer_at = size - len(MAGIC) - RECORD.size - FOOTER.size
        if (footer_at < len(MAGIC) or self.data[size - len(MAGIC):].tobytes() != MAGIC
                or self.data[footer_at] != Op.FOOTER):
            raise BagError(f"{path.name} ends without its footer: cut short while it was written? "
                           "(`mcap recover` can mend such a file)")
        self.footer = Footer(*self._fields(footer_at, Op.FOOTER, "footer").take(FOOTER))
        op, length = RECORD.unpack_from(self.data.data, len(MAGIC))
        if op != Op.HEADER:
            raise BagError(f"{path.name}: no header record after the magic")
        self.data_start = len(MAGIC) + RECORD.size + length
        self.data_end = self.footer.summary_start or footer_at
        if not len(MAGIC) < self.data_start <= self.data_end <= footer_at:
            raise BagError(f"{path.name}: its header and footer do not fit its size ({size} bytes)")
        self.summary = self._summary(footer_at) if self.footer.summary_start else None

    def _fields(self, at: int, op: int, what: str) -> _Fields:
        """The fields of the record at ``at``, which must be of opcode ``op``."""
        if at + RECORD.size > self.data.shape[0]:
            raise BagError(f"{self.path.name}: the {what} at offset {at} is past the end of the file")
        found, length = RECORD.unpack_from(self.data.data, at)
        if found != op:
            raise BagError(f"{self.path.name}: no {what} record at offset {at}")
        end = at + RECORD.size + length
        if end > self.data.shape[0]:
            raise BagError(f"{self.path.name}: the {what} at offset {at} runs past the end of the file")
        return _Fields(self.data, at + RECORD.size, end, f"{self.path.name}: {what}")

    def _records(self, buf: ByteArray, start: int, end: int, what: str) -> Iterator[tuple[int, int, _Fields]]:
        """``(opcode, offset, fields)`` of each record of ``buf[start:end]``."""
        at = start
        view = buf.data
        while at < end:
            if at + RECORD.size > end:
                raise BagError(f"{self.path.name}: a record at offset {at} of the {what} is cut short")
            op, length = RECORD.unpack_from(view, at)
            body = at + RECORD.size
            if body + length > end:
                raise BagError(f"{self.path.name}: a record at offset {at} runs past the end of the {what}")
            yield op, at, _Fields(buf, body, body + length, f"{self.path.name}: record at offset {at} of the {what}")
            at = body + length

    def _summary(self, footer_at: int) -> Summary:
        end = self.footer.summary_offset_start or footer_at
        if not self.data_start <= self.footer.summary_start <= end <= footer_at:
            raise BagError(f"{self.path.name}: its footer points outside the file")
        summary = Summary({}, {}, [], None)
        statistics = None
        for op, _, f in self._records(self.data, self.footer.summary_start, end, "summary"):
            if op == Op.SCHEMA:
                s = _schema(f)
                summary.schemas[s.id] = s
            elif op == Op.CHANNEL:
                c = _channel(f)
                summary.channels[c.id] = c
            elif op == Op.CHUNK_INDEX:
                summary.chunk_indexes.append(_chunk_index(f))
            elif op == Op.STATISTICS:
                statistics = _statistics(f)
        return summary._replace(statistics=statistics)

    def channels(self) -> tuple[dict[int, Channel], dict[int, Schema]]:
        """The file's channels and schemas: its summary's, else those a scan finds.

        Returns
        -------
        channels : dict of int to Channel
            The channels by id.
        schemas : dict of int to Schema
            The schemas by id.
        """
        if self.summary is not None and self.summary.channels:
            return self.summary.channels, self.summary.schemas
        channels: dict[int, Channel] = {}
        schemas: dict[int, Schema] = {}
        self._scan(lambda c: False, channels, schemas, lambda buf, found: None)
        return channels, schemas

    def topics(self) -> dict[str, str]:
        """The file's topics.

        Returns
        -------
        dict of str to str
            Each topic's message type (its schema's name; ``""`` where a channel has none), by topic.
        """
        channels, schemas = self.channels()
        return {c.topic: schemas[c.schema_id].name if c.schema_id in schemas else "" for c in channels.values()}

    def read(self, topics: Collection[str], take: Take[T]) -> dict[str, list[T]]:
        """The records of some topics, each topic as parts.

        Parameters
        ----------
        topics : collection of str
            The topics to read.
        take : callable
            ``take(topic, records) -> part`` (:data:`pantomon_core.io.records.Take`), called with each chunk's
            (each buffer's) records of a topic while that buffer is in memory.

        Returns
        -------
        dict of str to list
            Each topic's parts, in the order read; a topic without records has none.
        """
        summary = self.summary
        if summary is not None and summary.chunk_indexes and summary.channels:
            wanted = {c.id: c.topic for c in summary.channels.values() if _wanted(c, topics)}
            got = self._indexed(summary, wanted, take)
            if got is not None:
                return got
        return self._scanned(topics, take)

    def _indexed(self, summary: Summary, wanted: Mapping[int, str], take: Take[T]) -> dict[str, list[T]] | None:
        """The records of the ``wanted`` channels (id -> topic) located through the summary's and chunks' indexes.

        None where the indexes cannot be trusted (missing, disagreeing with the statistics or with the records they
        point at): the file is then scanned.
        """
        if any(not c.message_index_offsets and not c.message_index_length for c in summary.chunk_indexes):
            return None  # chunks without message indexes: only a scan finds their records
        offsets: list[dict[int, IntArray]] = []
        compressed: list[_Compressed] = []
        for index in summary.chunk_indexes:
            cids = [c for c in index.message_index_offsets if c in wanted]
            if not cids:
                continue
            try:
                head = self.chunk_head(index.chunk_start_offset)
            except BagError:
                return None  # the index points elsewhere: a scan finds the chunks
            if (head.compression != index.compression or head.records_length != index.compressed_size
                    or head.uncompressed_size != index.uncompressed_size):
                return None
            per_channel = {cid: self._message_index(index.message_index_offsets[cid], cid) for cid in cids}
            found = {cid: o for cid, o in per_channel.items() if o is not None}
            if len(found) != len(per_channel):
                return None
            decompressor(head.compression)  # (an unknown compression is refused before any chunk is read)
            offsets.append(found)
            compressed.append(_Compressed.of(self.data, head, index.chunk_start_offset))

        def parts_of(i: int, blob: bytes) -> list[tuple[int, T, int]] | None:
            buf = np.frombuffer(blob, np.uint8)
            got = []
            for cid, at in offsets[i].items():
                records = _messages_at(buf, at if np.all(at[1:] >= at[:-1]) else np.sort(at), cid)
                if records is None:
                    return None
                if len(records):
                    got.append((cid, take(wanted[cid], records), len(records)))
            return got

        out: dict[str, list[T]] = {t: [] for t in wanted.values()}
        counted = dict.fromkeys(wanted, 0)
        for got in _each_chunk(compressed, parts_of):
            if got is None:
                return None
            for cid, part, n in got:
                out[wanted[cid]].append(part)
                counted[cid] += n
        stats = summary.statistics
        if stats is not None and stats.channel_message_counts and any(
                stats.channel_message_counts.get(cid, 0) != n for cid, n in counted.items()):
            return None  # the indexes disagree with the statistics: trust a scan
        return out

    def chunk_head(self, at: int) -> ChunkHead:
        """The chunk record at an offset.

        Parameters
        ----------
        at : int
            The record's offset in the file, bytes.

        Returns
        -------
        ChunkHead
            The chunk up to its records, and where they are.
        """
        f = self._fields(at, Op.CHUNK, "chunk")
        start, end, size, crc = f.take(CHUNK)
        compression = f.string()
        (length,) = f.take(U64)
        records_start = f.span(length)
        return ChunkHead(start, end, size, crc, compression, records_start, length)

    def _message_index(self, at: int, cid: int) -> IntArray | None:
        """The record offsets the message index at ``at`` gives for channel ``cid``, or None when it is not one."""
        try:
            f = self._fields(at, Op.MESSAGE_INDEX, "message index")
            channel, length = f.take(MESSAGE_INDEX)
            start = f.span(length)
        except BagError:
            return None
        if channel != cid or length % MESSAGE_INDEX_ENTRY.itemsize:
            return None
        entries = np.frombuffer(self.data, MESSAGE_INDEX_ENTRY, count=length // MESSAGE_INDEX_ENTRY.itemsize,
                                offset=start)
        return entries["offset"].astype(np.int64)

    def _scanned(self, topics: Collection[str], take: Take[T]) -> dict[str, list[T]]:
        """The records of ``topics``, found by reading the file's records one after another."""
        out: dict[str, list[T]] = {t: [] for t in topics}
        channels: dict[int, Channel] = {}
        schemas: dict[int, Schema] = {}

        def collect(buf: ByteArray, found: dict[int, _Messages]) -> None:
            for cid, m in found.items():
                topic = channels[cid].topic
                records = RawRecords.in_buffer(buf, np.array(m.log_time, np.int64), np.array(m.offset, np.int64),
                                               np.array(m.size, np.int64))
                out[topic].append(take(topic, records))

        self._scan(lambda c: _wanted(c, topics), channels, schemas, collect)
        return out

    def _scan(self, wanted: Callable[[Channel], bool], channels: dict[int, Channel], schemas: dict[int, Schema],
              collect: Callable[[ByteArray, dict[int, _Messages]], None]) -> None:
        """Read every record of the data section (and of its chunks), filling ``channels`` and ``schemas``.

        ``collect(buffer, messages)`` is called with the messages of the wanted channels of each buffer (the file's
        own records, each decompressed chunk).
        """
        if self.summary is not None:
            channels.update(self.summary.channels)
            schemas.update(self.summary.schemas)
        keep = {cid for cid, c in channels.items() if wanted(c)}
        top: dict[int, _Messages] = {}

        def walk(buf: ByteArray, start: int, end: int, what: str, found: dict[int, _Messages]) -> None:
            for op, at, f in self._records(buf, start, end, what):
                if op == Op.MESSAGE:
                    cid, _, log_time, _ = f.take(MESSAGE)
                    if cid in keep:
                        m = found.setdefault(cid, _Messages.new())
                        m.log_time.append(log_time)
                        m.offset.append(f.at)
                        m.size.append(f.end - f.at)
                elif op == Op.CHANNEL:
                    c = _channel(f)
                    channels[c.id] = c
                    if wanted(c):
                        keep.add(c.id)
                elif op == Op.SCHEMA:
                    s = _schema(f)
                    schemas[s.id] = s
                elif op == Op.CHUNK:
                    if buf is not self.data:
                        raise BagError(f"{self.path.name}: a chunk inside a chunk at offset {at}")
                    _, _, size, crc = f.take(CHUNK)
                    compression = f.string()
                    (length,) = f.take(U64)
                    records = f.span(length)
                    chunk = _Compressed(self.data, records, length, compression, size, crc, at)
                    inner = np.frombuffer(_decompress(chunk), np.uint8)
                    in_chunk: dict[int, _Messages] = {}
                    walk(inner, 0, inner.shape[0], f"chunk at offset {at}", in_chunk)
                    if in_chunk:
                        collect(inner, in_chunk)

        walk(self.data, self.data_start, self.data_end, "data section", top)
        if top:
            collect(self.data, top)


def _wanted(channel: Channel, topics: Collection[str]) -> bool:
    """Whether ``channel`` is of one of ``topics``; one of them in another encoding than CDR is refused."""
    if channel.topic not in topics:
        return False
    if channel.message_encoding != "cdr":
        raise BagError(f"topic {channel.topic} is encoded as {channel.message_encoding!r}; pantomon reads cdr")
    return True


def _messages_at(buf: ByteArray, offsets: IntArray, cid: int) -> RawRecords | None:
    """The message records of channel ``cid`` at ``offsets`` of a chunk's records.

    None when they are not all such records (the message index cannot be trusted).
    """
    n = offsets.shape[0]
    if n == 0:
        return RawRecords.in_buffer(buf, offsets, offsets, offsets)
    head_size = MESSAGE_RECORD.itemsize
    if np.any(offsets < 0) or np.any(offsets + head_size > buf.shape[0]):
        return None
    window = MESSAGE_RECORD_TO_LOG_TIME.itemsize
    heads = np.lib.stride_tricks.sliding_window_view(buf, window)[offsets].view(MESSAGE_RECORD_TO_LOG_TIME).reshape(n)
    sizes = heads["length"].astype(np.int64) - MESSAGE.size
    if (np.any(heads["opcode"] != Op.MESSAGE) or np.any(heads["channel_id"] != cid) or np.any(sizes < 0)
            or np.any(offsets + head_size + sizes > buf.shape[0])):
        return None
    return RawRecords.in_buffer(buf, heads["log_time"].astype(np.int64), offsets + head_size, sizes)


__all__ = ["DECOMPRESS_THREADED_CHUNKS", "DECOMPRESS_THREADS", "MAGIC", "Channel", "ChunkHead", "ChunkIndex",
           "Footer", "McapFile", "Op", "Schema", "Statistics", "Summary", "decompressor", "prepare_reading"]
