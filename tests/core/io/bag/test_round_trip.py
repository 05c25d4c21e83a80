"""Bags (pantomon_core.io.bag): a simulated test written and read back (mcap and sqlite3), checked with rosbags'
own reader."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader

from pantomon_cli.main import main
from pantomon_core.errors import BagError, MessageError
from pantomon_core.io import messages
from pantomon_core.io.bag import BagWriter, read_bag, storage_mcap, typestore
from pantomon_core.io.cdr import IMU_TYPE
from pantomon_core.io.recording_bag import DEFAULT_START_NS, write_recording
from pantomon_core.io.topics import (
    FRAME_ACCEL_FRAME_ID,
    FRAME_ACCEL_TOPIC,
    HEAD_ACCEL_FRAME_ID,
    HEAD_ACCEL_TOPIC,
    SHAKER_COMMAND_TOPIC,
    TEST_EVENTS_TOPIC,
)
from pantomon_core.model.faults import apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test

IMU_TOPICS = (FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC)
SAMPLES = Path(__file__).resolve().parents[4] / "bags"
RATE, DURATION, HOLD, NOISE = 200.0, 6.0, 1.0, 0.02


@pytest.fixture(scope="module")
def recording():
    sensor = AccelerometerModel.with_noise_std(NOISE, RATE)
    config = SimulationConfig(rate_hz=RATE, duration_s=DURATION, seed=1, frame_sensor=sensor, head_sensor=sensor)
    return simulate_test(apply_faults(PantographParams()), Release(0.02, HOLD), config)


def _raw_messages(path) -> dict[str, list]:
    """Every message of the bag, deserialised by rosbags (independent of pantomon's fast decoder)."""
    store = typestore()
    out: dict[str, list] = {}
    with Reader(path) as reader:
        for conn, stamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append((stamp, store.deserialize_cdr(raw, conn.msgtype)))
    for topic in out:
        out[topic].sort(key=lambda x: x[0])
    return out


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_round_trip(tmp_path, recording, storage: str) -> None:
    path = write_recording(recording, tmp_path / "bag", storage=storage, test_id="rt-1")
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    assert meta["storage_identifier"] == storage
    n = recording.t_s.shape[0]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts[FRAME_ACCEL_TOPIC] == n and counts[HEAD_ACCEL_TOPIC] == n and counts[TEST_EVENTS_TOPIC] == 3

    contents = read_bag(path, IMU_TOPICS)
    assert contents.topics[FRAME_ACCEL_TOPIC] == IMU_TYPE
    assert contents.topics[SHAKER_COMMAND_TOPIC] == "std_msgs/msg/Float64MultiArray"
    frame, head = contents.imu[FRAME_ACCEL_TOPIC], contents.imu[HEAD_ACCEL_TOPIC]
    assert frame.frame_id == FRAME_ACCEL_FRAME_ID and head.frame_id == HEAD_ACCEL_FRAME_ID
    np.testing.assert_array_equal(frame.linear_acceleration, recording.frame_specific_force)
    np.testing.assert_array_equal(head.linear_acceleration, recording.head_specific_force)
    t0 = DEFAULT_START_NS * 1e-9
    # float seconds of ROS time resolve 2.4e-7 s at this epoch (the exact stamps are checked below)
    np.testing.assert_allclose(frame.stamps_s - t0, recording.t_s, atol=5e-7)
    np.testing.assert_array_equal(frame.receive_stamps_ns, DEFAULT_START_NS + np.round(recording.t_s * 1e9))

    # events: start (with the excitation), release at the end of the hold, end at the last sample
    by_name = {e["event"]: e for e in contents.events}
    assert [e["event"] for e in sorted(contents.events, key=lambda e: e["stamp_s"])] == ["start", "release", "end"]
    for e in contents.events:
        messages.validate("test_event", e)
        assert e["test_id"] == "rt-1"
    assert by_name["start"]["stamp_s"] == pytest.approx(t0, abs=1e-6)
    assert by_name["start"]["excitation"] == {"kind": "release", "amplitude_m": 0.02, "hold_s": HOLD}
    assert by_name["release"]["stamp_s"] - t0 == pytest.approx(HOLD, abs=1e-6)
    assert by_name["end"]["stamp_s"] - t0 == pytest.approx(recording.t_s[-1], abs=1e-6)

    # every Imu record as rosbags decodes it: unknown orientation and angular velocity, stamps, frame ids
    raw = _raw_messages(path)
    for topic, frame_id, sf in ((FRAME_ACCEL_TOPIC, FRAME_ACCEL_FRAME_ID, recording.frame_specific_force),
                                (HEAD_ACCEL_TOPIC, HEAD_ACCEL_FRAME_ID, recording.head_specific_force)):
        msgs = raw[topic]
        assert len(msgs) == n
        for i in (0, 1, n // 2, n - 1):
            stamp, m = msgs[i]
            assert m.header.frame_id == frame_id
            assert m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == stamp
            assert m.orientation_covariance[0] == -1.0 and m.angular_velocity_covariance[0] == -1.0
            np.testing.assert_allclose(np.diag(m.linear_acceleration_covariance.reshape(3, 3)), NOISE**2,
                                       rtol=1e-9)
            la = m.linear_acceleration
            assert (la.x, la.y, la.z) == tuple(sf[i])
    # shaker commands: [mode, position, velocity, effort], holding before the release, released after
    cmds = raw[SHAKER_COMMAND_TOPIC]
    assert cmds[0][1].layout.dim[0].label == "mode,position,velocity,effort"
    first = cmds[0][1].data
    assert first[0] == 1.0 and first[1] == pytest.approx(0.02 * (1e6 + 256.99) / 1e6, rel=1e-12)
    assert cmds[-1][1].data.tolist() == [0.0, 0.0, 0.0, 0.0]


def test_round_trip_without_events_or_commands(tmp_path, recording) -> None:
    path = write_recording(recording, tmp_path / "bag", with_events=False, with_commands=False)
    contents = read_bag(path, IMU_TOPICS)
    assert contents.events == []
    assert set(contents.topics) == set(IMU_TOPICS)


def test_cli_simulate_round_trip(tmp_path, capsys) -> None:
    for storage, events in (("mcap", True), ("sqlite3", False)):
        out = tmp_path / f"cli-{storage}"
        args = ["simulate", "--out", str(out), "--duration", "4", "--rate", "100", "--hold", "1", "--noise",
                "0.01", "--seed", "3", "--storage", storage]
        assert main(args + ([] if events else ["--no-events"])) == 0
        assert "400 samples per accelerometer at 100 Hz" in capsys.readouterr().out
        meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert meta["version"] == 9 and meta["storage_identifier"] == storage
        contents = read_bag(out, IMU_TOPICS)
        assert contents.imu[FRAME_ACCEL_TOPIC].linear_acceleration.shape == (400, 3)
        assert (len(contents.events) == 3) is events
        assert (TEST_EVENTS_TOPIC in contents.topics) is events
        z = contents.imu[HEAD_ACCEL_TOPIC].linear_acceleration[:90, 2]  # the hold: at rest
        assert z.mean() == pytest.approx(9.80665, abs=0.005) and z.std() == pytest.approx(0.01, rel=0.3)
    # the same seed gives the same bag contents
    assert main(["simulate", "--out", str(tmp_path / "again"), "--duration", "4", "--rate", "100", "--hold", "1",
                 "--noise", "0.01", "--seed", "3"]) == 0
    again = read_bag(tmp_path / "again", IMU_TOPICS).imu[FRAME_ACCEL_TOPIC]
    first = read_bag(tmp_path / "cli-mcap", IMU_TOPICS).imu[FRAME_ACCEL_TOPIC]
    np.testing.assert_array_equal(again.linear_acceleration, first.linear_acceleration)


def test_bad_test_id_refused_before_any_bag_exists(tmp_path, recording) -> None:
    with pytest.raises(MessageError, match="test_id"):
        write_recording(recording, tmp_path / "bag", test_id="no spaces allowed")
    assert not (tmp_path / "bag").exists()


def test_bag_errors(tmp_path, recording) -> None:
    with pytest.raises(BagError, match="no such bag"):
        read_bag(tmp_path / "missing", IMU_TOPICS)
    path = write_recording(recording, tmp_path / "bag")
    with pytest.raises(BagError, match="exists already"):
        BagWriter(path)
    with pytest.raises(BagError, match="unknown storage 'rosbag1'"):
        BagWriter(tmp_path / "other", storage="rosbag1")
    with pytest.raises(BagError, match=f"topic {TEST_EVENTS_TOPIC} holds std_msgs/msg/String, expected"):
        read_bag(path, [TEST_EVENTS_TOPIC])
    # a corrupt storage file is a BagError, not a traceback
    storage_file = next(p for p in path.iterdir() if p.suffix == ".mcap")
    storage_file.write_bytes(b"\x89MCAP0\r\n" + b"garbage" * 100)
    with pytest.raises(BagError, match="cannot read bag"):
        read_bag(path, IMU_TOPICS)
    not_a_bag = tmp_path / "empty_dir"
    not_a_bag.mkdir()
    with pytest.raises(BagError):
        read_bag(not_a_bag, IMU_TOPICS)


def test_events_are_json_on_std_msgs_string(tmp_path, recording) -> None:
    path = write_recording(recording, tmp_path / "bag")
    raw = _raw_messages(path)[TEST_EVENTS_TOPIC]
    texts = [m.data for _, m in raw]
    assert [json.loads(t)["event"] for t in texts] == ["start", "release", "end"]
    assert [s for s, _ in raw] == [DEFAULT_START_NS, DEFAULT_START_NS + round(HOLD * 1e9),
                                   DEFAULT_START_NS + round(recording.t_s[-1] * 1e9)]


def test_threaded_chunk_decompression_reads_what_one_thread_reads(monkeypatch: pytest.MonkeyPatch) -> None:
    topics = [FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC]
    monkeypatch.setattr(storage_mcap, "DECOMPRESS_THREADS", 1)
    one = read_bag(SAMPLES / "dashpot_leak_90", topics)
    monkeypatch.setattr(storage_mcap, "DECOMPRESS_THREADS", 2)
    monkeypatch.setattr(storage_mcap, "DECOMPRESS_THREADED_CHUNKS", 1)
    threaded = read_bag(SAMPLES / "dashpot_leak_90", topics)
    assert threaded.events == one.events
    for topic in topics:
        assert one.imu[topic].stamps_s.shape[0] > 1000
        assert np.array_equal(threaded.imu[topic].stamps_s, one.imu[topic].stamps_s)
        assert np.array_equal(threaded.imu[topic].linear_acceleration, one.imu[topic].linear_acceleration)
