"""The ROS-free helpers of the nodes: Imu records and the batched stream, shaker commands and their schedule,
the per-test segmenter and the judge's core call (no rclpy needed)."""

from __future__ import annotations

import numpy as np
import pytest

from pantomon_core.errors import ParameterError
from pantomon_core.io import messages
from pantomon_core.io.bagio import encode_imu_batch
from pantomon_core.io.imu_codec import (
    ImuEncoder,
    batch_topic,
    decode_batch,
    decode_float64_multi_array,
    decode_imu,
    encode_batch,
)
from pantomon_core.live.segmenter import Segmenter
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.commands import CommandSchedule, command_dims, parse_command
from pantomon_core.rig.plan import approach_command, smoothstep
from pantomon_core.rig.shaker import SAFE_COMMAND, ShakerCommand, ShakerLimits, ShakerMode

T0 = 1_765_000_000 * 1_000_000_000


def _stamps(n: int, rate_hz: float = 500.0, start_ns: int = T0) -> np.ndarray:
    return start_ns + np.round(np.arange(n) * 1e9 / rate_hz).astype(np.int64)


def test_imu_records_round_trip_and_match_rclpy_serialisation() -> None:
    stamps = _stamps(7)
    acc = np.column_stack([np.arange(7.0), -np.arange(7.0), 9.80665 + 0.01 * np.arange(7)])
    records = ImuEncoder("pantograph_frame_accel", 1e-4).encode(stamps, acc)
    d = decode_imu(records)
    assert d.invalid == 0 and d.frame_id == "pantograph_frame_accel"
    assert np.array_equal(d.stamps_ns, stamps)
    assert np.array_equal(d.xyz, acc)
    assert np.array_equal(d.stamps_s, (stamps // 10**9) + (stamps % 10**9) * 1e-9)
    rclpy_ser = pytest.importorskip("rclpy.serialization")
    from sensor_msgs.msg import Imu

    m = rclpy_ser.deserialize_message(records[3], Imu)
    assert m.header.frame_id == "pantograph_frame_accel" and m.linear_acceleration.z == acc[3, 2]
    assert m.orientation_covariance[0] == -1.0 and m.angular_velocity_covariance[0] == -1.0
    assert decode_imu([rclpy_ser.serialize_message(m)]).stamps_ns[0] == stamps[3]  # (padding bytes may differ)


def test_imu_decoding_mixed_frame_ids_and_garbage() -> None:
    a = ImuEncoder("a").encode(_stamps(2), np.ones((2, 3)))
    b = ImuEncoder("a_much_longer_frame_id").encode(_stamps(2, start_ns=T0 + 10**9), 2 * np.ones((2, 3)))
    d = decode_imu([a[0], b[0], b"\x00\x01\x00\x00garbage", a[1], b[1]])
    assert d.invalid == 1 and d.stamps_ns.shape == (4,)
    assert list(d.xyz[:, 0]) == [1.0, 2.0, 1.0, 2.0]
    fallback = decode_imu([b"\x00\x00\x00\x00big endian?"], fallback=lambda raw: (1, 2, 3.0, 4.0, 5.0))
    assert fallback.invalid == 0 and fallback.stamps_ns[0] == 1_000_000_002


def test_batched_stream_round_trip_and_refusals() -> None:
    stamps = _stamps(5)
    acc = np.random.default_rng(0).normal(size=(5, 3))
    dims, data = encode_batch(stamps, acc)
    d = decode_batch(dims, data)
    assert d.invalid == 0 and np.array_equal(d.stamps_ns, stamps) and np.array_equal(d.xyz, acc)
    assert batch_topic("/pantograph/accel/frame") == "/pantograph/accel/frame/batch"
    assert decode_batch(dims[:1], data).invalid == 1                      # another layout
    assert decode_batch(dims, data[:-1]).invalid == 1                     # truncated
    bad = list(data)
    bad[3] = float("nan")
    assert decode_batch(dims, bad).invalid == 1                           # non-finite
    bad = list(data)
    bad[1] = 0.5                                                          # a fractional nanosecond
    assert decode_batch(dims, bad).invalid == 1


def test_imu_encoder_reuses_its_rows_and_gives_the_records_of_encode_imu_batch() -> None:
    enc = ImuEncoder("pantograph_head_accel", 2.5e-5)
    rng = np.random.default_rng(1)
    earlier: list[tuple[list[bytes], list[bytes]]] = []
    for i, n in enumerate([10, 10, 3, 10, 1, 10]):
        stamps = _stamps(n, 1000.0, T0 + i * 10**9 - 1)  # nanoseconds carry into the next second
        acc = rng.normal(size=(n, 3))
        got = enc.encode(stamps, acc)
        want = [r.tobytes() for r in encode_imu_batch(enc.layout, stamps, acc)]
        assert got == want
        earlier.append((got, list(want)))
    assert all(got == want for got, want in earlier)  # records handed out are never changed by later calls
    assert enc.encode(np.zeros(0, np.int64), np.zeros((0, 3))) == []


def _cdr_multi_array(dims: list[tuple[str, int, int]], data: list[float]) -> bytes:
    """Little-endian CDR of a Float64MultiArray, written out by hand (as rclpy's serialiser lays it out)."""
    import struct

    out = bytearray(b"\x00\x01\x00\x00") + struct.pack("<I", len(dims))
    for label, size, stride in dims:
        raw = label.encode() + b"\x00"
        out += struct.pack("<I", len(raw)) + raw
        out += bytes(-(len(out) - 4) % 4) + struct.pack("<II", size, stride)
    out += struct.pack("<II", 0, len(data))  # data_offset, then the length of data
    out += bytes(-(len(out) - 4) % 8) + struct.pack(f"<{len(data)}d", *data)
    return bytes(out)


def test_float64_multi_array_decoded_without_message_objects() -> None:
    dims = command_dims(1_765_000_000_123_456_789)
    raw = _cdr_multi_array(dims, [1.0, 0.01, -0.02, 0.0])
    assert decode_float64_multi_array(raw) == (dims, [1.0, 0.01, -0.02, 0.0])
    assert decode_float64_multi_array(_cdr_multi_array([], [])) == ([], [])
    b_dims, b_data = encode_batch(_stamps(3), np.ones((3, 3)))
    assert decode_float64_multi_array(_cdr_multi_array(b_dims, b_data)) == (b_dims, b_data)
    # anything else is left to rclpy's deserialiser
    assert decode_float64_multi_array(b"\x00\x00\x00\x00" + raw[4:]) is None   # big-endian
    assert decode_float64_multi_array(raw[:-8]) is None                        # truncated
    assert decode_float64_multi_array(raw + bytes(8)) is None                  # trailing bytes
    assert decode_float64_multi_array(raw[:8] + b"\xff\xff\xff\xff" + raw[12:]) is None  # a label too long
    assert decode_float64_multi_array(_cdr_multi_array([("ab", 1, 1)], []).replace(b"ab", b"\xff\xfe")) is None
    assert decode_float64_multi_array(b"\x00\x01\x00\x00") is None
    rclpy_ser = pytest.importorskip("rclpy.serialization")
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    for m_dims, m_data in ((dims, [1.0, 0.01, -0.02, 0.0]), (command_dims(None), [0.0] * 4), ([], []),
                           (b_dims, b_data), ([("", 0, 0), ("x" * 7, 1, 2)], [float("nan"), -1e300])):
        msg = Float64MultiArray()
        msg.layout.dim = [MultiArrayDimension(label=lb, size=sz, stride=st) for lb, sz, st in m_dims]
        msg.data = m_data
        ser = rclpy_ser.serialize_message(msg)
        got = decode_float64_multi_array(ser)
        assert got is not None and got[0] == m_dims
        np.testing.assert_array_equal(got[1], m_data)
        back = rclpy_ser.deserialize_message(ser, Float64MultiArray)
        assert got[0] == [(d.label, d.size, d.stride) for d in back.layout.dim]


def test_smoothstep_approach_is_smooth_and_reaches_the_target() -> None:
    assert smoothstep(0.0) == (0.0, 0.0) and smoothstep(1.0) == (1.0, 0.0)
    assert smoothstep(0.5)[0] == pytest.approx(0.5)
    s = np.linspace(0, 1, 2001)
    values = np.array([smoothstep(x)[0] for x in s])
    assert np.all(np.diff(values) >= -1e-15)
    for x in (1e-3, 1e-2):  # the first five derivatives vanish at both ends: it starts and ends like x**6
        assert smoothstep(x)[0] / x**6 == pytest.approx(462.0, rel=0.1)
        assert (1.0 - smoothstep(1.0 - x)[0]) / x**6 == pytest.approx(462.0, rel=0.1)
    cmd = approach_command(0.02, 2.5, 5.0)
    assert cmd.mode == ShakerMode.POSITION and cmd.position_m == pytest.approx(0.01)


def test_commands_are_parsed_with_their_stamp_and_refused_beyond_limits() -> None:
    cmd, stamp = parse_command([1.0, 0.01, 0.0, 0.0], command_dims(123))
    assert cmd.position_m == 0.01 and stamp == 123
    assert parse_command([0.0, 0.0, 0.0, 0.0])[1] is None
    limits = ShakerLimits()
    for data in ([1.0, 0.2, 0.0, 0.0], [1.0, 0.0, 5.0, 0.0], [2.0, 0.0, 0.0, 500.0]):
        with pytest.raises(ParameterError, match="refused"):
            parse_command(data, limits=limits)
    for data in ([1.0, 0.0], [3.0, 0, 0, 0], [1.0, float("inf"), 0, 0]):
        with pytest.raises(ParameterError):
            parse_command(data)


def test_schedule_applies_commands_at_their_stamps_and_times_out() -> None:
    sched = CommandSchedule(timeout_ns=500_000_000)
    dt = 1e6  # 1 ms internal samples
    assert set(sched.block(0, dt, 10).modes) == {0}  # nothing received: released
    sched.receive(ShakerCommand(ShakerMode.POSITION, 0.001, 0.01, 0.0), 5_000_000, 0, steady_s=0.0)
    b = sched.block(0, dt, 10)
    assert list(b.modes) == [0] * 5 + [1] * 5
    assert b.inputs[5, 0] == pytest.approx(0.001) and b.inputs[9, 0] == pytest.approx(0.001 + 0.01 * 4e-3)
    assert sched.engaged()
    # no command for the timeout: released (safe state), once
    late = sched.block(1_000_000_000, dt, 10)
    assert late.timed_out and set(late.modes) == {0} and not sched.engaged()


def test_an_unstamped_command_acts_at_once_and_drops_the_plan() -> None:
    sched = CommandSchedule(timeout_ns=10**9)
    for k in range(1, 5):
        sched.receive(ShakerCommand(ShakerMode.POSITION, 0.001 * k), k * 10_000_000, 0, steady_s=0.0)
    sched.receive(SAFE_COMMAND, None, 0, steady_s=1.0)               # the abort
    sched.receive(ShakerCommand(ShakerMode.POSITION, 0.009), 90_000_000, 0, steady_s=1.1)  # still in flight
    assert set(sched.block(0, 1e6, 100).modes) == {0} and sched.quarantined == 1
    # a late stamped command moves on from its own stamp
    sched.receive(ShakerCommand(ShakerMode.POSITION, 0.0, 0.1, 0.0), 50_000_000, 100_000_000, steady_s=5.0)
    b = sched.block(100_000_000, 1e6, 1)
    assert sched.late == 1 and b.inputs[0, 0] == pytest.approx(0.1 * 0.05)


def _event(test_id: str, event: str, stamp_s: float) -> dict[str, object]:
    return messages.test_event(test_id, event, stamp_s, {"kind": "release"} if event == "start" else None)


def test_segmenter_cuts_a_test_by_its_events() -> None:
    seg = Segmenter(auto=False)
    t = np.arange(0.0, 10.0, 0.01)
    xyz = np.column_stack([np.zeros_like(t), np.zeros_like(t), np.full_like(t, 9.81)])
    assert seg.add_block("frame", t[:100], xyz[:100]) is None
    seg.add_block("head", t[:100], xyz[:100])
    assert seg.on_event(_event("a", "start", 1.0)) is None
    seg.on_event(_event("a", "release", 2.0))
    assert seg.on_event(_event("a", "end", 8.0)) is None  # the samples up to the end have not arrived yet
    seg.add_block("frame", t[100:], xyz[100:])
    done = seg.add_block("head", t[100:], xyz[100:])
    assert done is not None and done.test_id == "a" and done.release_s == 2.0 and not done.aborted
    assert done.frame_t[0] == pytest.approx(1.0) and done.frame_t[-1] == pytest.approx(8.0)
    assert [e["event"] for e in done.events] == ["start", "release", "end"]


def test_segmenter_does_not_judge_a_past_test_replayed_to_a_late_joiner() -> None:
    seg = Segmenter(auto=False)
    t = np.arange(100.0, 101.0, 0.01)
    xyz = np.tile([0.0, 0.0, 9.81], (t.size, 1))
    seg.add_block("frame", t, xyz)
    seg.add_block("head", t, xyz)
    for name, stamp in (("start", 10.0), ("release", 12.0), ("end", 40.0)):
        assert seg.on_event(_event("old", name, stamp)) is None
    assert seg.dropped_tests == ["old"]
    # a test that began before this node's first sample and ended after it: judged UNKNOWN (partial)
    seg.on_event(_event("mid", "start", 99.0))
    partial = seg.on_event(_event("mid", "end", 100.5))
    assert partial is not None and partial.aborted and "started" in partial.reason


def test_segmenter_auto_detects_a_test_without_events() -> None:
    seg = Segmenter(auto=True, threshold_mps2=0.05, quiet_s=1.0, pre_s=0.5)
    t = np.arange(0.0, 6.0, 0.01)
    z = np.full_like(t, 9.81)
    z[(t >= 2.0) & (t < 2.5)] += 1.0
    xyz = np.column_stack([np.zeros_like(t), np.zeros_like(t), z])
    seg.add_block("head", t, xyz)
    done = seg.add_block("frame", t, xyz)
    assert done is not None and done.test_id == "auto-1"
    assert done.frame_t[0] == pytest.approx(1.5) and done.frame_t[-1] == pytest.approx(3.49, abs=0.02)


def test_judge_segment_gives_unknown_with_the_reason_never_a_traceback() -> None:
    from pantomon_core.live.judging import judge_segment, load_judge_baseline
    from pantomon_core.live.segmenter import Segment

    judge = load_judge_baseline("")
    baseline, params = judge.baseline, judge.params
    assert judge.description.startswith("model baseline") and params == PantographParams()
    t = np.arange(0.0, 5.0, 0.002)
    xyz = np.tile([0.0, 0.0, 9.80665], (t.size, 1))
    xyz[100, 2] = np.nan
    body = judge_segment(Segment("x", t, xyz, t, xyz, None), baseline, params)
    assert body.verdict == "UNKNOWN" and "NaN" in body.reason and body.fault is None and body.decided_after_s is None
    aborted = judge_segment(Segment("y", t, xyz, t, xyz, None, aborted=True, reason="watchdog"), baseline, params)
    assert aborted.verdict == "UNKNOWN" and "watchdog" in aborted.reason and aborted.analysis is None
    with pytest.raises(Exception, match="baseline"):
        load_judge_baseline("/nonexistent/baseline.json")
