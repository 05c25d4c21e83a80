"""Reading recorded bags (pantomon_core.io.bag.reader): the fast sources (pantomon's mcap reader, sqlite3) against
rosbags' generic reader, on bags of other writers (other layouts, byte order, compression, no index)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.typesys.store import Typestore

from pantomon_core.errors import BagError
from pantomon_core.io.bag import BagWriter, ImuSeries, imu_message, read_bag, typestore
from pantomon_core.io.bag.storage_mcap import FOOTER, MAGIC, RECORD, U64, McapFile
from pantomon_core.io.bag.typesys import imu_sample
from pantomon_core.io.cdr import IMU_TYPE, ImuLayout
from pantomon_core.io.imu_codec import ImuEncoder, decode_imu
from pantomon_core.io.recording_bag import write_recording
from pantomon_core.io.records import RawRecords
from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC, TEST_EVENTS_TOPIC
from pantomon_core.method.pipeline import analyse_bag
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test

TOPICS = [FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC]
STORE = typestore()


@pytest.fixture(scope="module")
def leak():
    plant = apply_faults(PantographParams(), [Fault.parse("dashpot_leak=0.9")])
    sensor = AccelerometerModel.with_noise_std(0.005, 100.0)
    return simulate_test(plant, Release(0.02, 1.5), SimulationConfig(rate_hz=100.0, duration_s=60.0, seed=3,
                                                                     frame_sensor=sensor, head_sensor=sensor))


def _same(a, b, topics=TOPICS) -> None:
    assert a.topics == b.topics and a.events == b.events
    for topic in topics:
        x, y = a.imu[topic], b.imu[topic]
        assert x.frame_id == y.frame_id
        np.testing.assert_array_equal(x.stamps_s, y.stamps_s)
        np.testing.assert_array_equal(x.linear_acceleration, y.linear_acceleration)
        np.testing.assert_array_equal(x.receive_stamps_ns, y.receive_stamps_ns)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_fast_read_equals_generic_read(tmp_path, leak, storage: str, monkeypatch) -> None:
    bag = write_recording(leak, tmp_path / "bag", storage=storage, test_id="fast-1")
    generic = read_bag(bag, TOPICS, generic=True)
    calls = {"n": 0}
    original = Typestore.deserialize_cdr

    def counting(self, raw, typename):  # type: ignore[no-untyped-def]
        calls["n"] += 1
        return original(self, raw, typename)

    monkeypatch.setattr(Typestore, "deserialize_cdr", counting)
    fast = read_bag(bag, TOPICS)
    _same(fast, generic)
    assert fast.imu[FRAME_ACCEL_TOPIC].stamps_s.shape == (6000,)
    np.testing.assert_array_equal(fast.imu[HEAD_ACCEL_TOPIC].linear_acceleration, leak.head_specific_force)
    # no Python object per message: the first record of each topic and the three events only
    assert calls["n"] <= 2 + 3


def _live_like_bag(path, r, store: Typestore, storage: StoragePlugin, *, little_endian: bool = True,
                   frame_ids=("imu_a", "imu_b"), compression: CompressionMode | None = None,
                   shuffle_receive: bool = False) -> None:
    """A bag as another writer would make it: rosbags serialising each message, the two topics interleaved
    as they arrive, no events, no commands."""
    stamps = 1_700_000_000_000_000_000 + np.round(r.t_s * 1e9).astype(np.int64)
    receive = stamps + 300_000
    if shuffle_receive:  # a late message: receive times out of order within the topic
        receive = receive.copy()
        receive[10], receive[11] = receive[11], receive[10]
    w = Writer(path, version=9, storage_plugin=storage)
    if compression is not None:
        w.set_compression(compression, CompressionFormat.ZSTD)
    with w:
        conns = [w.add_connection(t, IMU_TYPE, typestore=store) for t in ("/rig2/imu_frame", "/rig2/imu_head")]
        for i, s in enumerate(stamps.tolist()):
            sec, nsec = divmod(s, 1_000_000_000)
            for k, (conn, sf) in enumerate(zip(conns, (r.frame_specific_force, r.head_specific_force),
                                               strict=True)):
                fid = frame_ids[k] if isinstance(frame_ids[k], str) else frame_ids[k](i)
                msg = imu_message(store, sec, nsec, fid, sf[i])
                w.write(conn, int(receive[i]) + k, bytes(store.serialize_cdr(msg, IMU_TYPE,
                                                                            little_endian=little_endian)))


OTHER = ["/rig2/imu_frame", "/rig2/imu_head"]


def _drop_summary(mcap) -> None:
    """The file's footer says it has no summary (``summary_start = 0``), as a writer that writes none."""
    data = bytearray(mcap.read_bytes())
    footer = len(data) - len(MAGIC) - RECORD.size - FOOTER.size
    data[footer + RECORD.size:footer + RECORD.size + U64.size] = U64.pack(0)
    mcap.write_bytes(bytes(data))


@pytest.mark.parametrize("case", ["mcap", "sqlite3", "big_endian", "frame_id_changes", "message_compression",
                                  "late_message", "unindexed_mcap"])
def test_bags_of_other_writers(tmp_path, leak, case: str) -> None:
    path = tmp_path / case
    storage = StoragePlugin.SQLITE3 if case == "sqlite3" else StoragePlugin.MCAP
    kwargs: dict = {}
    if case == "big_endian":
        kwargs["little_endian"] = False
    if case == "frame_id_changes":  # another record size mid-stream
        kwargs["frame_ids"] = ("imu_a", lambda i: "imu_b" if i < 3000 else "imu_b_replaced")
    if case == "message_compression":
        kwargs["compression"] = CompressionMode.MESSAGE
    if case == "late_message":
        kwargs["shuffle_receive"] = True
    _live_like_bag(path, leak, STORE, storage, **kwargs)
    if case == "unindexed_mcap":  # no summary: readers must scan the file
        _drop_summary(next(path.glob("*.mcap")))
    fast = read_bag(path, OTHER)
    generic = read_bag(path, OTHER, generic=True)
    order = np.arange(leak.t_s.shape[0])
    if case == "late_message":  # records come in receive order: the late one after its successor
        order[[10, 11]] = [11, 10]
    for topic, sf in zip(OTHER, (leak.frame_specific_force, leak.head_specific_force), strict=True):
        x, y = fast.imu[topic], generic.imu[topic]
        np.testing.assert_array_equal(x.linear_acceleration, sf[order])
        np.testing.assert_array_equal(x.linear_acceleration, y.linear_acceleration)
        np.testing.assert_array_equal(x.stamps_s, y.stamps_s)
        np.testing.assert_array_equal(x.receive_stamps_ns, y.receive_stamps_ns)
        assert np.all(np.diff(x.receive_stamps_ns) >= 0)
    assert fast.events == [] and set(fast.topics) == set(OTHER)


def test_another_writers_bag_is_judged_correctly(tmp_path, leak) -> None:
    """Only the two Imu topics, interleaved, other names and frame ids, no events: the release is found in
    the data, and the result is the one of the same test written by pantomon itself (without events)."""
    path = tmp_path / "other"
    _live_like_bag(path, leak, STORE, StoragePlugin.MCAP)
    result = analyse_bag(path, frame_topic=OTHER[0], head_topic=OTHER[1], early=False)
    own = analyse_bag(write_recording(leak, tmp_path / "own", with_events=False), early=False)
    assert result.verdict == own.verdict == "FAULTY"
    assert result.fault is not None and own.fault is not None and result.fault.type == "dashpot_leak"
    assert result.fault.severity == pytest.approx(0.9, abs=0.05)
    assert result.fault.severity == pytest.approx(own.fault.severity, abs=1e-6)
    assert result.reconstruction is not None and result.reconstruction.release_detected
    np.testing.assert_allclose(result.dofs["frame"].discrepancy_percent[:3],
                               own.dofs["frame"].discrepancy_percent[:3], rtol=1e-6)


def test_raw_records_columns_across_buffers() -> None:
    a = RawRecords.from_blobs([3, 1], [b"abcdef", b"ghijkl"])
    b = RawRecords.from_blobs([2], [b"mnopqr"])
    both = RawRecords.concatenate([a, b])  # sorted by receive time, stably
    assert both.log_ns.tolist() == [1, 2, 3]
    assert [bytes(r) for r in both.columns(1, 3)] == [b"hij", b"nop", b"bcd"]
    assert both.blobs() == [b"ghijkl", b"mnopqr", b"abcdef"]
    assert len(RawRecords.concatenate([])) == 0
    own = a.compact()
    assert own.blobs() == a.blobs() and own.log_ns.tolist() == [3, 1] and len(own.buffers) == 1


def test_imu_decoded_chunk_by_chunk_is_the_imu_of_all_the_records(tmp_path) -> None:
    """A bag's Imu records are decoded chunk by chunk as each chunk is decompressed; put together, the parts are
    the decoding of all the records in receive order (as rosbags' reader gives them), whatever the chunks'
    order and frame ids."""
    layout_stamps = np.arange(12, dtype=np.int64) * 1_000_000 + 5_000_000_000
    accel = np.arange(36, dtype=float).reshape(12, 3)
    def records(frame_id: str, idx: list[int], log: list[int]) -> RawRecords:
        blobs = [bytes(STORE.serialize_cdr(imu_message(STORE, int(layout_stamps[i] // 10**9),
                                                       int(layout_stamps[i] % 10**9), frame_id, accel[i]), IMU_TYPE))
                 for i in idx]
        return RawRecords.from_blobs(log, blobs)

    parts = [records("imu_b", [4, 5, 6, 7], [40, 50, 60, 70]), records("imu_a", [0, 1, 2, 3], [0, 10, 20, 30]),
             records("imu_a", [8, 9, 10, 11], [80, 90, 100, 35])]  # one late message: received before 40
    decoded = ImuSeries.concatenate("/t", [ImuSeries.of("/t", p, decode_imu(p, imu_sample)) for p in parts])
    whole_records = RawRecords.concatenate(parts)
    whole = ImuSeries.of("/t", whole_records, decode_imu(whole_records, imu_sample))
    assert decoded.frame_id == whole.frame_id == "imu_a"
    np.testing.assert_array_equal(decoded.receive_stamps_ns, whole.receive_stamps_ns)
    np.testing.assert_array_equal(decoded.stamps_s, whole.stamps_s)
    np.testing.assert_array_equal(decoded.linear_acceleration, whole.linear_acceleration)
    assert decoded.receive_stamps_ns.tolist() == [0, 10, 20, 30, 35, 40, 50, 60, 70, 80, 90, 100]
    assert len(decoded) == 12 and len(ImuSeries.concatenate("/t", [])) == 0


SOURCE = {"mcap": "mcap", "late_message": "mcap", "big_endian": "mcap", "frame_id_changes": "mcap",
          "unindexed_mcap": "mcap", "sqlite3": "sqlite3", "message_compression": "rosbags",
          "file_compression": "rosbags"}
"""Which source reads the bags of other writers: pantomon's mcap reader every mcap bag without file or message
compression (an mcap file without a summary is scanned), the standard library's sqlite3 the sqlite3 bag, rosbags'
reader the bags of compressed messages or files."""


@pytest.mark.parametrize("case", ["mcap", "late_message", "sqlite3", "message_compression", "file_compression",
                                  "unindexed_mcap", "big_endian", "frame_id_changes"])
def test_which_source_reads_which_bag(tmp_path, leak, case: str) -> None:
    path = tmp_path / case
    kwargs: dict = {"little_endian": case != "big_endian", "shuffle_receive": case == "late_message",
                    "compression": {"message_compression": CompressionMode.MESSAGE,
                                    "file_compression": CompressionMode.FILE}.get(case)}
    if case == "frame_id_changes":
        kwargs["frame_ids"] = ("imu_a", lambda i: "imu_b" if i < 3000 else "imu_b_replaced")
    _live_like_bag(path, leak, STORE, StoragePlugin.SQLITE3 if case == "sqlite3" else StoragePlugin.MCAP, **kwargs)
    if case == "unindexed_mcap":
        _drop_summary(next(path.glob("*.mcap")))
    fast, generic = read_bag(path, OTHER, None), read_bag(path, OTHER, None, generic=True)
    assert fast.source == SOURCE[case] and generic.source == "rosbags"
    assert fast.topics == generic.topics
    assert {t: len(s) for t, s in fast.imu.items()} == {t: leak.t_s.shape[0] for t in OTHER}
    _same(read_bag(path, OTHER), read_bag(path, OTHER, generic=True), OTHER)


def test_a_bag_split_into_several_files_reads_as_rosbags_reads_it(tmp_path, leak) -> None:
    """Two mcap files named by one metadata.yaml (as `ros2 bag record --max-bag-duration` splits a recording):
    both files' records, in receive order, as rosbags' reader gives them."""
    n = leak.t_s.shape[0] // 2
    first, second = write_recording(leak, tmp_path / "a", test_id="split-1"), tmp_path / "b"
    _live_like_bag(second, leak, STORE, StoragePlugin.MCAP)
    bag = tmp_path / "split"
    bag.mkdir()
    meta_a = yaml.safe_load((first / "metadata.yaml").read_text())
    meta_b = yaml.safe_load((second / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    info = meta_a["rosbag2_bagfile_information"]
    for src, name in ((next(first.glob("*.mcap")), "split_0.mcap"), (next(second.glob("*.mcap")), "split_1.mcap")):
        (bag / name).write_bytes(src.read_bytes())
    info["relative_file_paths"] = ["split_0.mcap", "split_1.mcap"]
    info["files"] = []
    info["topics_with_message_count"] += meta_b["topics_with_message_count"]
    info["message_count"] += meta_b["message_count"]
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta_a))
    wanted = [*TOPICS, *OTHER]
    fast, generic = read_bag(bag, wanted), read_bag(bag, wanted, generic=True)
    assert fast.source == "mcap"
    assert fast.topics == generic.topics and fast.events == generic.events and len(fast.events) == 3
    for topic in wanted:
        x, y = fast.imu[topic], generic.imu[topic]
        assert x.stamps_s.shape[0] == 2 * n
        np.testing.assert_array_equal(x.stamps_s, y.stamps_s)
        np.testing.assert_array_equal(x.linear_acceleration, y.linear_acceleration)
        np.testing.assert_array_equal(x.receive_stamps_ns, y.receive_stamps_ns)


def test_a_damaged_chunk_is_a_bag_error(tmp_path, leak) -> None:
    bag = write_recording(leak, tmp_path / "bag")
    mcap = next(bag.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    file = McapFile(mcap)
    assert file.summary is not None and file.summary.chunk_indexes
    head = file.chunk_head(file.summary.chunk_indexes[0].chunk_start_offset)
    middle = head.records_start + head.records_length // 2
    data[middle] ^= 0xFF
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagError, match=r"cannot read bag \(\w+: .*"):
        read_bag(bag, TOPICS)


def test_records_that_cannot_be_decoded_are_counted_left_out_and_noted(tmp_path, leak) -> None:
    """Two damaged Imu records and an event that is not JSON: the bag is read without them, the reading's notes
    say how many and the first one's receive time and reason, and the judgement carries the notes."""
    bag = tmp_path / "bag"
    stamps = 1_765_000_000_000_000_000 + np.round(leak.t_s * 1e9).astype(np.int64)
    damaged = {1000: b"\x00\x01\x00\x00" + bytes(12), 2000: ImuLayout.for_frame_id("imu").template[:-40]}
    with BagWriter(bag) as w:
        for topic, sf in zip(TOPICS, (leak.frame_specific_force, leak.head_specific_force), strict=True):
            for i, (s, raw) in enumerate(zip(stamps.tolist(), ImuEncoder("imu").encode(stamps, sf), strict=True)):
                w.write_raw(topic, IMU_TYPE, s, damaged.get(i, raw) if topic == FRAME_ACCEL_TOPIC else raw)
        w.write_string(TEST_EVENTS_TOPIC, int(stamps[0]), "{not json")
    contents = read_bag(bag, TOPICS)
    n = leak.t_s.shape[0]
    frame = contents.imu[FRAME_ACCEL_TOPIC]
    assert len(frame) == n - 2 and len(contents.imu[HEAD_ACCEL_TOPIC]) == n
    np.testing.assert_array_equal(frame.receive_stamps_ns, np.delete(stamps, [1000, 2000]))
    np.testing.assert_array_equal(frame.linear_acceleration, np.delete(leak.frame_specific_force, [1000, 2000], 0))
    first = f"{stamps[1000] * 1e-9:.3f}"
    assert contents.notes[0].startswith(f"2 record(s) on {FRAME_ACCEL_TOPIC} could not be decoded as {IMU_TYPE} and "
                                        f"were left out (the first, received at {first} s: ")
    assert contents.notes[1].startswith(f"1 record(s) on {TEST_EVENTS_TOPIC} are not JSON text and were left out "
                                        f"(the first, received at {stamps[0] * 1e-9:.3f} s: JSONDecodeError")
    assert contents.events == []
    generic = read_bag(bag, TOPICS, generic=True)
    assert generic.notes[0].split(" (")[0] == contents.notes[0].split(" (")[0]
    np.testing.assert_array_equal(generic.imu[FRAME_ACCEL_TOPIC].stamps_s, frame.stamps_s)
    result = analyse_bag(bag, early=False)
    assert result.verdict == "FAULTY"  # two samples missing: filled as a short gap, judged as the whole test
    assert f"note: 2 record(s) on {FRAME_ACCEL_TOPIC} could not be decoded" in result.reason
    assert f"1 record(s) on {TEST_EVENTS_TOPIC} are not JSON text" in result.reason


def test_a_bag_directory_that_cannot_be_read_says_why(tmp_path, leak) -> None:
    bag = write_recording(leak, tmp_path / "bag")
    meta = bag / "metadata.yaml"
    info = yaml.safe_load(meta.read_text())
    missing = dict(info)
    (name,) = info["rosbag2_bagfile_information"]["relative_file_paths"]
    missing["rosbag2_bagfile_information"] = {**info["rosbag2_bagfile_information"],
                                              "relative_file_paths": [name, "bag_1.mcap"]}
    meta.write_text(yaml.safe_dump(missing))
    with pytest.raises(BagError, match=r"bag: cannot read bag \(mcap: its storage file bag_1.mcap is missing\)"):
        read_bag(bag, TOPICS)
    del missing["rosbag2_bagfile_information"]["storage_identifier"]
    meta.write_text(yaml.safe_dump(missing))
    with pytest.raises(BagError, match=r"cannot read bag \(metadata.yaml lacks storage_identifier\)"):
        read_bag(bag, TOPICS)
    meta.unlink()
    with pytest.raises(BagError, match=r"cannot read bag \(no metadata.yaml: not a rosbag2 bag directory\)"):
        read_bag(bag, TOPICS)
    other = tmp_path / "notes.txt"
    other.write_text("not a bag")
    with pytest.raises(BagError, match=r"notes.txt is not a rosbag2 storage file \(.mcap or .db3\)"):
        read_bag(other, TOPICS)
