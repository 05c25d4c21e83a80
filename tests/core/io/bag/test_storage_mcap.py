"""pantomon's reader of the MCAP format (pantomon_core.io.bag.storage_mcap) against the mcap project's own reader,
on files the mcap project's writer makes as other rigs' recorders would: chunked or not, uncompressed, lz4 or zstd
chunks, with or without message and chunk indexes, statistics and a summary, messages out of order; and the files
it refuses, each with its reason."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from pantomon_core.errors import BagError
from pantomon_core.io.bag import read_bag, typestore
from pantomon_core.io.bag.storage_mcap import (
    CHUNK,
    MAGIC,
    MESSAGE_INDEX,
    MESSAGE_INDEX_ENTRY,
    RECORD,
    STATISTICS,
    U16_U64,
    U32,
    U64,
    McapFile,
    Op,
)
from pantomon_core.io.bag.typesys import imu_message
from pantomon_core.io.cdr import IMU_TYPE, STRING_TYPE, encode_string
from pantomon_core.io.imu_codec import ImuEncoder
from pantomon_core.io.records import RawRecords

STORE = typestore()
T0 = 1_765_000_000 * 1_000_000_000
FRAME, HEAD, EVENTS = "/rig3/accel_frame", "/rig3/accel_head", "/pantomon/test_events"
N = 3000


def _schema_text(msgtype: str) -> bytes:
    return f"# {msgtype} (the reader does not need the definition)".encode()


def _write(path: Path, *, compression: CompressionType = CompressionType.ZSTD, chunked: bool = True,
           index: IndexType = IndexType.ALL, statistics: bool = True, summary: bool = True,
           chunk_size: int = 64 * 1024, disorder: bool = False, big_endian_every: int = 0) -> dict[str, list]:
    """An mcap file of two Imu topics and a topic of events as the mcap project writes it; what was written, per
    topic: ``(log_time, data)`` in the order written."""
    rng = np.random.default_rng(5)
    stamps = T0 + np.arange(N, dtype=np.int64) * 1_000_000
    frame = rng.normal(size=(N, 3))
    head = rng.normal(size=(N, 3))
    records = {FRAME: ImuEncoder("imu_frame").encode(stamps, frame),
               HEAD: ImuEncoder("imu_head_on_another_rig").encode(stamps, head)}
    if big_endian_every:  # another serialiser: some records in big-endian CDR
        for i in range(0, N, big_endian_every):
            records[HEAD][i] = bytes(STORE.serialize_cdr(
                imu_message(STORE, int(stamps[i] // 10**9), int(stamps[i] % 10**9), "imu_head_on_another_rig",
                            head[i]), IMU_TYPE, little_endian=False))
    log = stamps + 250_000
    if disorder:  # late messages: receive times out of order within and across chunks
        log = log.copy()
        for i in range(10, N - 400, 97):
            log[i], log[i + 300] = log[i + 300], log[i]
    written: dict[str, list] = {FRAME: [], HEAD: [], EVENTS: []}
    with path.open("wb") as f:
        w = Writer(f, chunk_size=chunk_size, compression=compression, index_types=index, use_chunking=chunked,
                   use_statistics=statistics, repeat_channels=summary, repeat_schemas=summary,
                   use_summary_offsets=summary)
        w.start(profile="ros2", library="another rig's recorder")
        imu = w.register_schema(IMU_TYPE, "ros2msg", _schema_text(IMU_TYPE))
        text = w.register_schema(STRING_TYPE, "ros2msg", _schema_text(STRING_TYPE))
        ids = {FRAME: w.register_channel(FRAME, "cdr", imu), HEAD: w.register_channel(HEAD, "cdr", imu),
               EVENTS: w.register_channel(EVENTS, "cdr", text)}
        for i in range(N):
            for k, topic in enumerate((FRAME, HEAD)):
                t = int(log[i]) + k
                w.add_message(ids[topic], t, records[topic][i], publish_time=t, sequence=i)
                written[topic].append((t, records[topic][i]))
            if i % 1000 == 0:
                event = encode_string(f'{{"event": "tick", "i": {i}}}')
                w.add_message(ids[EVENTS], int(log[i]) + 5, event, publish_time=int(log[i]))
                written[EVENTS].append((int(log[i]) + 5, event))
        w.finish()
    return written


def _by_mcap_library(path: Path) -> dict[str, list]:
    """Every message as the mcap project's reader gives it, per topic, in receive-time order."""
    out: dict[str, list] = {}
    with path.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append((message.log_time, bytes(message.data)))
    return {t: sorted(m, key=lambda x: x[0]) for t, m in out.items()}


def _by_pantomon(path: Path, topics=(FRAME, HEAD, EVENTS)) -> dict[str, list]:
    parts = McapFile(path).read(set(topics), lambda topic, records: records)
    return {t: [(int(s), b) for s, b in zip(r.log_ns, r.blobs(), strict=True)]
            for t, r in ((t, RawRecords.concatenate(p)) for t, p in parts.items())}


CASES = {
    "zstd chunks, indexed": {},
    "lz4 chunks": {"compression": CompressionType.LZ4},
    "uncompressed chunks": {"compression": CompressionType.NONE},
    "unchunked": {"chunked": False},
    "no message indexes": {"index": IndexType.CHUNK},
    "no indexes, no statistics": {"index": IndexType.NONE, "statistics": False},
    "no summary at all": {"index": IndexType.NONE, "statistics": False, "summary": False},
    "messages out of order": {"disorder": True},
    "out of order, unindexed, unchunked": {"disorder": True, "chunked": False, "index": IndexType.NONE},
    "one big chunk": {"chunk_size": 1 << 30},
}


@pytest.mark.parametrize("case", CASES)
def test_reads_what_the_mcap_library_reads(tmp_path: Path, case: str) -> None:
    path = tmp_path / "rig3.mcap"
    written = _write(path, **CASES[case])
    reference = _by_mcap_library(path)
    got = _by_pantomon(path)
    for topic in (FRAME, HEAD, EVENTS):
        assert len(got[topic]) == len(written[topic]) == len(reference[topic])
        assert got[topic] == reference[topic]  # the same bytes at the same receive times, in receive order
        assert got[topic] == sorted(written[topic], key=lambda x: x[0])
    assert McapFile(path).topics() == {FRAME: IMU_TYPE, HEAD: IMU_TYPE, EVENTS: STRING_TYPE}
    if case == "no summary at all":
        assert McapFile(path).summary is None


@pytest.mark.parametrize("case", ["zstd chunks, indexed", "unchunked", "no summary at all",
                                  "out of order, unindexed, unchunked"])
def test_a_bare_mcap_file_of_another_rig_is_read_whole(tmp_path: Path, case: str) -> None:
    """``read_bag`` of the file itself (no metadata.yaml): its topics from its channels and schemas, the Imu
    records decoded (one in 50 big-endian, through rosbags' deserialiser), the events' JSON."""
    path = tmp_path / "rig3.mcap"
    written = _write(path, big_endian_every=50, **CASES[case])
    contents = read_bag(path, [FRAME, HEAD], EVENTS)
    assert contents.source == "mcap" and contents.notes == ()
    assert contents.topics == {FRAME: IMU_TYPE, HEAD: IMU_TYPE, EVENTS: STRING_TYPE}
    for topic, frame_id in ((FRAME, "imu_frame"), (HEAD, "imu_head_on_another_rig")):
        series = contents.imu[topic]
        order = sorted(written[topic], key=lambda x: x[0])
        assert series.frame_id == frame_id and len(series) == N
        np.testing.assert_array_equal(series.receive_stamps_ns, [t for t, _ in order])
        want = [STORE.deserialize_cdr(raw, IMU_TYPE) for _, raw in order]
        np.testing.assert_array_equal(series.linear_acceleration,
                                      [(m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z)
                                       for m in want])
        np.testing.assert_array_equal(series.stamps_s, [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
                                                        for m in want])
    assert [e["i"] for e in contents.events] == [0, 1000, 2000]


def _summary_record(data: bytes, f: McapFile, op: int) -> int:
    """The offset of the first record of opcode ``op`` in the summary section."""
    at = f.footer.summary_start
    while True:
        found, length = RECORD.unpack_from(data, at)
        if found == op:
            return at
        at += RECORD.size + length


def test_indexes_that_disagree_with_the_records_are_not_trusted(tmp_path: Path) -> None:
    """Statistics that count other messages, or a message index whose entries point elsewhere: the file is
    scanned, and read as the mcap library reads it."""
    path = tmp_path / "rig3.mcap"
    _write(path)
    reference = _by_mcap_library(path)
    f = McapFile(path)
    assert f.summary is not None and f.summary.statistics is not None
    data = bytearray(path.read_bytes())
    index = f.summary.chunk_indexes[1]
    entries = next(iter(index.message_index_offsets.values())) + RECORD.size + MESSAGE_INDEX.size
    offset_field = entries + MESSAGE_INDEX_ENTRY.fields["offset"][1]
    data[offset_field:offset_field + 8] = struct.pack("<Q", 3)  # the first entry points inside another record
    broken_index = tmp_path / "broken_index.mcap"
    broken_index.write_bytes(bytes(data))
    assert _by_pantomon(broken_index) == reference

    data = bytearray(path.read_bytes())
    counts = _summary_record(data, f, Op.STATISTICS) + RECORD.size + STATISTICS.size + U32.size
    cid, n = U16_U64.unpack_from(data, counts)
    data[counts:counts + U16_U64.size] = U16_U64.pack(cid, n - 1)  # one message fewer on a channel
    wrong_statistics = tmp_path / "wrong_statistics.mcap"
    wrong_statistics.write_bytes(bytes(data))
    stats = McapFile(wrong_statistics).summary.statistics
    assert stats is not None and stats.channel_message_counts[cid] == n - 1
    assert _by_pantomon(wrong_statistics) == reference


def _damaged(tmp_path: Path, change) -> Path:
    path = tmp_path / "rig3.mcap"
    if not path.exists():
        _write(path, compression=CompressionType.NONE)
    data = bytearray(path.read_bytes())
    out = tmp_path / "damaged.mcap"
    out.write_bytes(bytes(change(data, McapFile(path))))
    return out


def test_what_it_refuses_and_why(tmp_path: Path) -> None:
    def flip_in_first_chunk(data: bytearray, f: McapFile) -> bytearray:
        assert f.summary is not None
        head = f.chunk_head(f.summary.chunk_indexes[0].chunk_start_offset)
        data[head.records_start + head.records_length // 2] ^= 0xFF
        return data

    def record_past_the_end(data: bytearray, f: McapFile) -> bytearray:
        assert f.summary is not None
        at = f.summary.chunk_indexes[0].chunk_start_offset
        data[at + 1:at + RECORD.size] = U64.pack(len(data))
        return data

    cases = [
        (lambda d, f: d[: len(d) // 2], "ends without its footer"),
        (lambda d, f: d[:-1], "ends without its footer"),
        (lambda d, f: bytearray(b"PK\x03\x04") + d[4:], "not an MCAP file"),
        (lambda d, f: bytearray(), "is empty"),
        (flip_in_first_chunk, "fails its checksum"),
        (record_past_the_end, "runs past the end"),
        (lambda d, f: d[:len(MAGIC)] + bytearray([Op.CHUNK]) + d[len(MAGIC) + 1:], "no header record"),
    ]
    for change, words in cases:
        bad = _damaged(tmp_path, change)
        with pytest.raises(BagError, match=words):
            McapFile(bad).read({FRAME}, lambda t, r: r)
        with pytest.raises(BagError, match=rf"cannot read bag \(mcap: .*{words}"):
            read_bag(bad, [FRAME])


def test_a_compression_without_a_codec_is_named(tmp_path: Path) -> None:
    """A chunk compressed otherwise than the specification's zstd and lz4 (here "br", in an unindexed file): refused
    with its name, never guessed."""
    path = tmp_path / "plain.mcap"
    with path.open("wb") as f:
        w = Writer(f, compression=CompressionType.NONE, index_types=IndexType.NONE, use_statistics=False,
                   repeat_channels=False, repeat_schemas=False, use_summary_offsets=False)
        w.start(profile="ros2", library="test")
        cid = w.register_channel(FRAME, "cdr", w.register_schema(IMU_TYPE, "ros2msg", b""))
        w.add_message(cid, T0, ImuEncoder("imu").encode(np.array([T0]), np.zeros((1, 3)))[0], publish_time=T0)
        w.finish()
    data = path.read_bytes()
    f = McapFile(path)
    assert f.summary is None
    chunk = data.index(bytes([Op.CHUNK]), f.data_start)
    op, length = RECORD.unpack_from(data, chunk)
    body = bytearray(data[chunk + RECORD.size:chunk + RECORD.size + length])
    compression = CHUNK.size
    assert body[compression:compression + U32.size] == U32.pack(0)  # "" (uncompressed)
    body[compression:compression + U32.size] = U32.pack(2)
    body[compression + U32.size:compression + U32.size] = b"br"
    patched = data[:chunk] + RECORD.pack(op, length + 2) + bytes(body) + data[chunk + RECORD.size + length:]
    bad = tmp_path / "br.mcap"
    bad.write_bytes(patched)
    with pytest.raises(BagError, match="compressed with 'br': pantomon reads zstd, lz4 and uncompressed"):
        McapFile(bad).read({FRAME}, lambda t, r: r)


def test_a_channel_in_another_encoding_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "json.mcap"
    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="", library="test")
        cid = w.register_channel(FRAME, "json", w.register_schema(IMU_TYPE, "jsonschema", b"{}"))
        w.add_message(cid, T0, b"{}", publish_time=T0)
        w.finish()
    with pytest.raises(BagError, match=f"topic {FRAME} is encoded as 'json'; pantomon reads cdr"):
        read_bag(path, [FRAME])
