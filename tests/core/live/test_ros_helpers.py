"""The ROS-free helpers of the nodes: shaker commands and their schedule, the per-test segmenter and the judge's
core call (no rclpy needed; the Imu records and the batched stream: tests/core/io/test_imu_codec.py)."""

from __future__ import annotations

import numpy as np
import pytest

from pantomon_core.errors import ParameterError
from pantomon_core.io import messages
from pantomon_core.live.segmenter import Segmenter
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.commands import CommandSchedule, command_dims, parse_command
from pantomon_core.rig.plan import approach_command, smoothstep
from pantomon_core.rig.shaker import SAFE_COMMAND, ShakerCommand, ShakerLimits, ShakerMode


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
