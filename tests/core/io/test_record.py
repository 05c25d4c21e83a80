"""The recorder behind `pantomon record` (pantomon_core.io.recorder), without ROS: raw records in, bags out."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader

from pantomon_core.errors import BagError
from pantomon_core.io import messages
from pantomon_core.io.bag import read_bag, typestore
from pantomon_core.io.cdr import IMU_TYPE
from pantomon_core.io.imu_codec import ImuEncoder
from pantomon_core.io.recorder import RECORDED_TOPICS, Recorder, bag_name
from pantomon_core.io.topics import (
    DIAGNOSTICS_TOPIC,
    FRAME_ACCEL_FRAME_ID,
    FRAME_ACCEL_TOPIC,
    HEAD_ACCEL_FRAME_ID,
    HEAD_ACCEL_TOPIC,
    PHASE_TOPIC,
    SHAKER_COMMAND_TOPIC,
    TEST_EVENTS_TOPIC,
    VERDICT_TOPIC,
)
from pantomon_core.method.pipeline import analyse_bag
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test

STRING = "std_msgs/msg/String"
T0 = 1_765_000_000 * 1_000_000_000
STORE = typestore()


def _string(text: str) -> bytes:
    return bytes(STORE.serialize_cdr(STORE.types[STRING](data=text), STRING))


def _event(test_id: str, event: str, stamp_ns: int) -> bytes:
    msg = {"schema": "pantomon/test_event/1", "test_id": test_id, "event": event, "stamp_s": stamp_ns * 1e-9}
    # a foreign publisher's id need not match the schema's pattern: the recorder still cuts on it
    return _string(messages.encode("test_event", msg) if "/" not in test_id else json.dumps(msg))


def _verdict(test_id: str, status: str = "final") -> bytes:
    return _string(json.dumps({"schema": "pantomon/verdict/1", "test_id": test_id, "stamp_s": 1.0,
                               "status": status, "verdict": "HEALTHY", "reason": "test"}))


def _imu_records(n: int, frame_id: str, start_ns: int = T0, rate_hz: float = 100.0) -> list[tuple[int, bytes]]:
    stamps = start_ns + np.round(np.arange(n) * 1e9 / rate_hz).astype(np.int64)
    acc = np.column_stack([np.zeros(n), np.zeros(n), 9.80665 + 0.01 * np.arange(n)])
    return [(int(s), r) for s, r in zip(stamps, ImuEncoder(frame_id).encode(stamps, acc), strict=True)]


def _counts(path) -> dict[str, int]:
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}


def test_recorded_topics_are_the_graphs() -> None:
    spec = {t.topic: t for t in RECORDED_TOPICS}
    assert set(spec) == {FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC, SHAKER_COMMAND_TOPIC, TEST_EVENTS_TOPIC, PHASE_TOPIC,
                         VERDICT_TOPIC, DIAGNOSTICS_TOPIC}
    assert not spec[FRAME_ACCEL_TOPIC].reliable and not spec[FRAME_ACCEL_TOPIC].transient_local  # sensor data
    for topic in (TEST_EVENTS_TOPIC, PHASE_TOPIC, VERDICT_TOPIC):
        assert spec[topic].reliable and spec[topic].transient_local
    assert spec[DIAGNOSTICS_TOPIC].msgtype == "diagnostic_msgs/msg/DiagnosticArray"


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_one_bag_holds_every_message_as_received(tmp_path, storage: str) -> None:
    out = tmp_path / "bag"
    frame = _imu_records(50, FRAME_ACCEL_FRAME_ID)
    head = _imu_records(50, HEAD_ACCEL_FRAME_ID)
    sent: list[tuple[str, str, int, bytes]] = [(TEST_EVENTS_TOPIC, STRING, T0 - 1, _event("t-1", "start", T0))]
    for (s1, r1), (s2, r2) in zip(frame, head, strict=True):
        sent.append((FRAME_ACCEL_TOPIC, IMU_TYPE, s1, r1))
        sent.append((HEAD_ACCEL_TOPIC, IMU_TYPE, s2 + 1, r2))
    sent.append((VERDICT_TOPIC, STRING, T0 + 10**9, _verdict("t-1")))
    with Recorder(out, storage) as rec:
        for item in sent:
            rec.write(*item)
    assert rec.bags[0].total == len(sent) and rec.dropped == 0
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == storage
    if storage == "mcap":
        assert meta["compression_mode"] == "" and meta["compression_format"] == ""  # zstd inside the chunks
    # byte for byte what was written, in order, with the receive stamps
    got = []
    with Reader(out) as reader:
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
        for conn, stamp, raw in reader.messages():
            got.append((conn.topic, conn.msgtype, stamp, bytes(raw)))
    assert sorted(got, key=lambda x: x[2]) == sorted(sent, key=lambda x: x[2])
    # the QoS the recorder subscribed with is stored for `ros2 bag play`
    assert qos[FRAME_ACCEL_TOPIC][0].reliability.name == "BEST_EFFORT"
    assert qos[VERDICT_TOPIC][0].durability.name == "TRANSIENT_LOCAL"
    contents = read_bag(out, [FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC])
    np.testing.assert_array_equal(contents.imu[HEAD_ACCEL_TOPIC].receive_stamps_ns, [s + 1 for s, _ in head])
    assert [e["event"] for e in contents.events] == ["start"]


def test_one_bag_refuses_an_existing_directory_and_bad_storage(tmp_path) -> None:
    (tmp_path / "there").mkdir()
    with pytest.raises(BagError, match="exists already"):
        Recorder(tmp_path / "there")
    with pytest.raises(BagError, match="unknown storage"):
        Recorder(tmp_path / "x", storage="rosbag1")
    (tmp_path / "file").write_text("")
    with pytest.raises(BagError, match="not a directory"):
        Recorder(tmp_path / "file", split_per_test=True)


def test_an_empty_recording_is_a_readable_bag(tmp_path) -> None:
    with Recorder(tmp_path / "empty") as rec:
        pass
    assert rec.bags[0].total == 0
    with Reader(tmp_path / "empty") as reader:
        assert list(reader.messages()) == []


def test_split_per_test(tmp_path) -> None:
    out = tmp_path / "tests"
    seen: list[str] = []
    rec = Recorder(out, "mcap", split_per_test=True, linger_s=5.0, on_event=lambda e: seen.append(e["event"]))
    imu = iter(_imu_records(1000, FRAME_ACCEL_FRAME_ID))

    def data(k: int) -> None:
        for _ in range(k):
            stamp, raw = next(imu)
            rec.write(FRAME_ACCEL_TOPIC, IMU_TYPE, stamp, raw)

    now = T0
    # a late-joining recorder gets an old test's events replayed (transient local): no bag for it
    rec.write(TEST_EVENTS_TOPIC, STRING, now, _event("old", "start", now - 10**10))
    rec.write(TEST_EVENTS_TOPIC, STRING, now, _event("old", "end", now - 10**9))
    rec.write(VERDICT_TOPIC, STRING, now, _verdict("old"))
    data(10)  # idle data before any test: not recorded
    rec.write(TEST_EVENTS_TOPIC, STRING, now, _event("A", "start", now))
    rec.write(DIAGNOSTICS_TOPIC, "diagnostic_msgs/msg/DiagnosticArray", now,
              bytes(STORE.serialize_cdr(STORE.types["diagnostic_msgs/msg/DiagnosticArray"](
                  header=STORE.types["std_msgs/msg/Header"](
                      stamp=STORE.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""),
                  status=[]), "diagnostic_msgs/msg/DiagnosticArray")))
    data(100)
    rec.write(TEST_EVENTS_TOPIC, STRING, T0 + 10**9, _event("A", "release", T0 + 10**9))
    data(100)
    rec.write(TEST_EVENTS_TOPIC, STRING, T0 + 2 * 10**9, _event("A", "end", T0 + 2 * 10**9))
    data(50)
    rec.write(VERDICT_TOPIC, STRING, T0 + 2 * 10**9, _verdict("A", "firm"))  # not final: still open
    data(10)
    rec.write(VERDICT_TOPIC, STRING, T0 + 3 * 10**9, _verdict("A"))  # final: A's bag ends here
    data(20)  # between tests: not recorded
    assert rec.current_test is None
    rec.write(TEST_EVENTS_TOPIC, STRING, T0 + 4 * 10**9, _event("B/odd id", "start", T0 + 4 * 10**9))
    data(30)
    rec.write(TEST_EVENTS_TOPIC, STRING, T0 + 5 * 10**9, _event("B/odd id", "abort", T0 + 5 * 10**9))
    data(5)
    # no final verdict: B's bag lingers 5 s (receive time), then closes
    _, raw = next(imu)
    rec.write(FRAME_ACCEL_TOPIC, IMU_TYPE, T0 + 11 * 10**9, raw)
    assert rec.current_test is None
    (out / "C").mkdir()  # a name taken already: the next bag gets a suffix
    rec.write(TEST_EVENTS_TOPIC, STRING, T0 + 12 * 10**9, _event("C", "start", T0 + 12 * 10**9))
    data(7)
    bags = rec.close()  # C still running: closed properly by close()
    assert rec.close() is bags  # idempotent
    with pytest.raises(BagError, match="closed"):
        rec.write(FRAME_ACCEL_TOPIC, IMU_TYPE, 0, raw)

    assert seen == ["start", "end", "start", "release", "end", "start", "abort", "start"]
    assert [(b.test_id, b.path.name) for b in bags] == [("A", "A"), ("B/odd id", "B_odd_id"), ("C", "C_2")]
    a, b, c = (_counts(x.path) for x in bags)
    assert a == {TEST_EVENTS_TOPIC: 3, DIAGNOSTICS_TOPIC: 1, FRAME_ACCEL_TOPIC: 260, VERDICT_TOPIC: 2}
    assert b == {TEST_EVENTS_TOPIC: 2, FRAME_ACCEL_TOPIC: 35}
    assert c == {TEST_EVENTS_TOPIC: 1, FRAME_ACCEL_TOPIC: 7}
    assert all(x.counts == _counts(x.path) for x in bags)
    # the old test's 3 messages, 10 idle samples, 20 between tests, 1 after B's linger
    assert rec.dropped == 3 + 10 + 20 + 1
    assert sum(rec.received.values()) == sum(x.total for x in bags) + rec.dropped
    events_a = read_bag(bags[0].path, []).events
    assert [e["event"] for e in events_a] == ["start", "release", "end"]
    assert bag_name("..") == "test" and bag_name("ok-1.2_x") == "ok-1.2_x"


def test_a_recording_of_a_simulated_test_is_judged_like_the_simulation(tmp_path) -> None:
    """Records as the live graph delivers them (the two accelerometers interleaved, commands and events in
    between) go through the recorder and come out judged as the simulation itself."""
    plant = apply_faults(PantographParams(), [Fault.parse("dashpot_leak=0.9")])
    r = simulate_test(plant, Release(0.02, 1.0), SimulationConfig(rate_hz=100.0, duration_s=60.0))
    stamps = T0 + np.round(r.t_s * 1e9).astype(np.int64)
    frame = ImuEncoder(FRAME_ACCEL_FRAME_ID).encode(stamps, r.frame_specific_force)
    head = ImuEncoder(HEAD_ACCEL_FRAME_ID).encode(stamps, r.head_specific_force)
    release_ns = T0 + round(r.release_s * 1e9)
    out = tmp_path / "rec"
    with Recorder(out, "mcap", split_per_test=True) as rec:
        rec.write(TEST_EVENTS_TOPIC, STRING, T0, _event("sim-7", "start", T0))
        released = False
        for i in range(stamps.shape[0]):
            if not released and stamps[i] >= release_ns:
                rec.write(TEST_EVENTS_TOPIC, STRING, release_ns, _event("sim-7", "release", release_ns))
                released = True
            rec.write(HEAD_ACCEL_TOPIC, IMU_TYPE, int(stamps[i]) + 200_000, head[i])
            rec.write(FRAME_ACCEL_TOPIC, IMU_TYPE, int(stamps[i]) + 100_000, frame[i])
        rec.write(TEST_EVENTS_TOPIC, STRING, int(stamps[-1]), _event("sim-7", "end", int(stamps[-1])))
    bag = out / "sim-7"
    result = analyse_bag(bag, early=False)
    assert result.verdict == "FAULTY"
    assert result.fault is not None and result.fault.type == "dashpot_leak"
    assert result.reconstruction is not None and result.reconstruction.release_detected is False


def _record_test(out, test_id: str, r, before: int, after: np.ndarray, extras: bool = True) -> None:
    """One test into its bag as the recorder receives it live: ``before`` samples of rest before the start event,
    the test from its start to its end event, then ``after`` (the frame's specific force; the head at rest) until
    the final verdict closes the bag; with ``extras=False`` only the samples from the start to the end."""
    period_ns = round(1e9 / r.rate_hz)
    lf = ImuEncoder(FRAME_ACCEL_FRAME_ID)
    lh = ImuEncoder(HEAD_ACCEL_FRAME_ID)
    g = [0.0, 0.0, 9.80665]
    frame = np.vstack([np.tile(g, (before, 1)), r.frame_specific_force, after])
    head = np.vstack([np.tile(g, (before, 1)), r.head_specific_force, np.tile(g, (after.shape[0], 1))])
    stamps = T0 + np.arange(frame.shape[0], dtype=np.int64) * period_ns
    f, h = lf.encode(stamps, frame), lh.encode(stamps, head)
    first, last = before, before + r.t_s.shape[0] - 1
    start_ns, end_ns = int(stamps[first]), int(stamps[last])
    release_ns = start_ns + round(r.release_s * 1e9)
    with Recorder(out, "mcap", split_per_test=True) as rec:
        rec.write(TEST_EVENTS_TOPIC, STRING, T0, _event(test_id, "start", start_ns))  # ahead of its instant
        for i in range(stamps.shape[0]):
            if int(stamps[i]) == release_ns:
                rec.write(TEST_EVENTS_TOPIC, STRING, release_ns, _event(test_id, "release", release_ns))
            if extras or first <= i <= last:
                rec.write(FRAME_ACCEL_TOPIC, IMU_TYPE, int(stamps[i]) + 100_000, f[i])
                rec.write(HEAD_ACCEL_TOPIC, IMU_TYPE, int(stamps[i]) + 200_000, h[i])
            if i == last:
                rec.write(TEST_EVENTS_TOPIC, STRING, end_ns + 300_000, _event(test_id, "end", end_ns))
        rec.write(VERDICT_TOPIC, STRING, int(stamps[-1]) + 10**9, _verdict(test_id))


def test_a_test_is_judged_on_its_span_of_the_bag_as_the_judge_cuts_it_live(tmp_path) -> None:
    """The bag of a test holds more than the test (rest before its start event, whatever the sensors read after its
    end event until the verdict closes the bag): `pantomon analyse` judges the samples from the start to the end,
    as the health judge does live, so the same test gives the same result to the last digit."""
    plant = apply_faults(PantographParams(), [Fault.parse("dashpot_leak=0.9")])
    r = simulate_test(plant, Release(0.02, 1.0), SimulationConfig(rate_hz=100.0, duration_s=60.0, seed=3))
    assert r.release_s is not None and r.release_s * 100.0 == pytest.approx(round(r.release_s * 100.0))
    # 3 s of rest before the start; after the end, the frame knocked (3 m/s^2, ringing for a few seconds)
    t = np.arange(600) / 100.0
    knock = np.column_stack([0 * t, 0 * t, 9.80665 + 3.0 * np.exp(-t) * np.sin(2 * np.pi * 2.0 * t)])
    _record_test(tmp_path / "exact", "t-1", r, 300, knock, extras=False)
    _record_test(tmp_path / "more", "t-1", r, 300, knock)
    contents = read_bag(tmp_path / "more" / "t-1", [FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC])
    assert contents.imu[FRAME_ACCEL_TOPIC].stamps_s.shape[0] == 300 + r.t_s.shape[0] + 600  # all of it recorded
    exact, more = analyse_bag(tmp_path / "exact" / "t-1"), analyse_bag(tmp_path / "more" / "t-1")
    assert exact.verdict == "FAULTY" and exact.fault is not None and exact.fault.type == "dashpot_leak"
    d_exact, d_more = exact.as_dict(), more.as_dict()
    for d in (d_exact, d_more):
        d.pop("bag")
        d["baseline"]["provenance"].pop("created")  # the model baseline is made per analysis, stamped to the second
    assert d_more == d_exact


def test_a_bag_without_samples_in_its_test_is_unknown(tmp_path) -> None:
    """Test events that do not match the data (another clock, another test): UNKNOWN, saying so."""
    r = simulate_test(apply_faults(PantographParams()), Release(0.02, 1.0),
                      SimulationConfig(rate_hz=100.0, duration_s=30.0))
    bag = tmp_path / "bag"
    stamps = T0 + np.round(r.t_s * 1e9).astype(np.int64)
    with Recorder(bag, "mcap") as rec:
        late = T0 + 10**12  # the events' clock is 1000 s ahead of the accelerometers'
        rec.write(TEST_EVENTS_TOPIC, STRING, T0, _event("t-2", "start", late))
        rec.write(TEST_EVENTS_TOPIC, STRING, T0, _event("t-2", "end", late + 30 * 10**9))
        for k, (encoder, topic, xyz) in enumerate((
                (ImuEncoder(FRAME_ACCEL_FRAME_ID), FRAME_ACCEL_TOPIC, r.frame_specific_force),
                (ImuEncoder(HEAD_ACCEL_FRAME_ID), HEAD_ACCEL_TOPIC, r.head_specific_force))):
            for s, raw in zip(stamps, encoder.encode(stamps, xyz), strict=True):
                rec.write(topic, IMU_TYPE, int(s) + k, raw)
    result = analyse_bag(bag)
    assert result.verdict == "UNKNOWN"
    assert f"no messages on {FRAME_ACCEL_TOPIC} between the start and the end of the test t-2" in result.reason


@pytest.mark.parametrize("split", [True, False])
def test_malformed_test_events_are_counted_and_noted(tmp_path, split: bool) -> None:
    """Messages on the events' topic that are not test events are recorded as received, cut nothing, and the
    recording's notes say how many there were."""
    out = tmp_path / "rec"
    imu = iter(_imu_records(40, FRAME_ACCEL_FRAME_ID))
    with Recorder(out, "mcap", split_per_test=split) as rec:
        rec.write(TEST_EVENTS_TOPIC, STRING, T0, _event("A", "start", T0))
        for k in range(40):
            stamp, raw = next(imu)
            rec.write(FRAME_ACCEL_TOPIC, IMU_TYPE, stamp, raw)
            if k == 10:
                rec.write(TEST_EVENTS_TOPIC, STRING, T0 + 10**9, _string("{not json"))
            if k == 20:
                rec.write(TEST_EVENTS_TOPIC, STRING, T0 + 2 * 10**9, _string('["start"]'))
                rec.write(TEST_EVENTS_TOPIC, STRING, T0 + 3 * 10**9, _string('{"event": "end", "stamp_s": 1}'))
        assert rec.current_test == ("A" if split else None)
    bags = rec.bags
    assert rec.malformed_events == 3
    assert [b.counts[TEST_EVENTS_TOPIC] for b in bags] == [4]  # recorded all the same, in the one bag
    assert bags[0].counts[FRAME_ACCEL_TOPIC] == 40  # no test cut short by the event-like end
    assert rec.notes() == [f"3 malformed test event(s) on {TEST_EVENTS_TOPIC} (not a JSON object with a test_id; "
                           f"the first received at {(T0 + 10**9) * 1e-9:.3f} s)" + ("; they cut no test" if split
                                                                                      else "")]


def test_a_recording_without_malformed_events_has_no_notes(tmp_path) -> None:
    with Recorder(tmp_path / "rec") as rec:
        rec.write(TEST_EVENTS_TOPIC, STRING, T0, _event("A", "start", T0))
    assert rec.malformed_events == 0 and rec.notes() == []
