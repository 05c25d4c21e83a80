"""The per-test segmenter (pantomon_core.live.segmenter, ROS-free): snapshots of a test under way, late start events.
The cutting by events and auto-detection: tests/core/live/test_ros_helpers.py."""

from __future__ import annotations

import numpy as np
import pytest

from pantomon_core.io import messages
from pantomon_core.live.segmenter import Segmenter, warm_up_segment


def _event(test_id: str, event: str, stamp_s: float) -> dict[str, object]:
    return messages.test_event(test_id, event, stamp_s, {"kind": "release"} if event == "start" else None)


def _rest(t: np.ndarray) -> np.ndarray:
    return np.column_stack([np.zeros_like(t), np.zeros_like(t), np.full_like(t, 9.81)])


def test_snapshot_is_the_test_so_far_and_leaves_it_running() -> None:
    seg = Segmenter(auto=False)
    t = np.arange(0.0, 10.0, 0.01)
    xyz = _rest(t)
    assert seg.snapshot() is None  # no test under way
    seg.on_event(_event("a", "start", 1.0))
    seg.on_event(_event("a", "release", 2.0))
    seg.add_block("frame", t[:500], xyz[:500])
    seg.add_block("head", t[:450], xyz[:450])
    snap = seg.snapshot(since_s=1.5)
    assert snap is not None and snap.test_id == "a" and snap.release_s == 2.0 and not snap.aborted
    # from since_s, up to the latest stamp both channels reached
    assert snap.frame_t[0] == pytest.approx(1.5) and snap.frame_t[-1] == pytest.approx(4.49)
    assert snap.head_t[-1] == pytest.approx(4.49)
    assert seg.snapshot(since_s=0.0).frame_t[0] == pytest.approx(1.0)  # type: ignore[union-attr]
    # its time origin: the test's first frame sample, which the final judgement measures time from
    assert snap.origin_s == t[100]
    # the test goes on and completes as before
    seg.on_event(_event("a", "end", 8.0))
    seg.add_block("frame", t[500:], xyz[500:])
    done = seg.add_block("head", t[450:], xyz[450:])
    assert done is not None and done.frame_t[0] == pytest.approx(1.0) and done.frame_t[-1] == pytest.approx(8.0)
    assert done.origin_s is None  # the whole test: its own first sample


def test_a_start_heard_after_its_samples_were_dropped_gives_an_aborted_test_with_the_reason() -> None:
    seg = Segmenter(auto=False, pre_s=2.0, history_s=2.0)
    t = np.arange(0.0, 20.0, 0.01)
    xyz = _rest(t)
    # the node runs from t = 0 but hears the start (stamped 5.0) only at t = 12: it kept the last 2 s only
    seg.add_block("frame", t[:1200], xyz[:1200])
    seg.add_block("head", t[:1200], xyz[:1200])
    seg.on_event(_event("late", "start", 5.0))
    seg.on_event(_event("late", "release", 7.0))
    seg.add_block("frame", t[1200:], xyz[1200:])
    seg.add_block("head", t[1200:], xyz[1200:])
    done = seg.on_event(_event("late", "end", 18.0))
    assert done is not None and done.aborted
    assert "start 5.0 s late" in done.reason  # kept from 10.0 s (2 s before 12)
    # with the default history, the same late start still finds its samples: judged normally
    seg = Segmenter(auto=False, pre_s=2.0)
    seg.add_block("frame", t[:1200], xyz[:1200])
    seg.add_block("head", t[:1200], xyz[:1200])
    seg.on_event(_event("late", "start", 5.0))
    seg.add_block("frame", t[1200:], xyz[1200:])
    seg.add_block("head", t[1200:], xyz[1200:])
    kept = seg.on_event(_event("late", "end", 18.0))
    assert kept is not None and not kept.aborted and kept.frame_t[0] == pytest.approx(5.0)
    # heard in time (within a sample period): judged normally
    seg = Segmenter(auto=False, pre_s=2.0)
    seg.add_block("frame", t[:500], xyz[:500])
    seg.add_block("head", t[:500], xyz[:500])
    seg.on_event(_event("ok", "start", 5.0))
    seg.add_block("frame", t[500:], xyz[500:])
    seg.add_block("head", t[500:], xyz[500:])
    seg.on_event(_event("ok", "end", 18.0))
    ok = seg.on_event(_event("ok", "end", 18.0))
    assert ok is None or not ok.aborted
    assert seg.test_id is None and "ok" not in seg.dropped_tests


def test_warm_up_segment_is_a_complete_release_test() -> None:
    seg = warm_up_segment(rate_hz=500.0, duration_s=10.0)
    assert [e["event"] for e in seg.events] == ["start", "release", "end"]
    assert seg.release_s is not None and seg.frame_t[0] < seg.release_s < seg.frame_t[-1]
    assert seg.samples == seg.frame_t.shape[0] and np.all(np.diff(seg.frame_t) > 0)
    # at rest before the release (gravity on +z), moving after it
    before = seg.frame_t < seg.release_s - 0.1
    assert np.allclose(seg.frame_xyz[before, 2], 9.80665, atol=1e-6)
    assert np.ptp(seg.frame_xyz[~before, 2]) > 0.5  # 20 mm released: 0.8 m/s^2 peak to peak


def test_a_snapshots_origin_is_where_the_final_judgements_time_starts() -> None:
    """The first frame stamp the head shares, as the validation of the whole test pairs them: here the head's first
    two samples of the test are missing, and a frame sample arrives late."""
    from pantomon_core.io.validation import validate_recording

    seg = Segmenter(auto=False)
    t = np.arange(0.0, 6.0, 0.01)
    xyz = _rest(t)
    xyz[:, 2] += 0.01 * np.sin(7 * t)
    seg.on_event(_event("b", "start", 1.0))
    seg.on_event(_event("b", "release", 2.0))
    order = np.r_[np.arange(0, 102), np.arange(103, 300), 102]  # the sample at 1.02 s arrives last
    head = np.r_[np.arange(0, 100), np.arange(102, 300)]  # no head sample at 1.00 and 1.01 s
    seg.add_block("frame", t[order], xyz[order])
    seg.add_block("head", t[head], xyz[head])
    snap = seg.snapshot(since_s=1.5)
    assert snap is not None and snap.origin_s == t[102]
    seg.on_event(_event("b", "end", 2.95))
    done = seg.add_block("head", t[300:], xyz[300:])
    done = seg.add_block("frame", t[300:], xyz[300:]) or done
    assert done is not None
    clean = validate_recording(done.frame_t, done.frame_xyz, done.head_t, done.head_xyz)
    assert clean.t_s[0] == snap.origin_s


def test_a_test_on_two_clocks_of_their_own_judged_live_as_from_its_recording() -> None:
    """Two accelerometers on their own clocks (1 kHz 150 ppm fast with 40 us of jitter; 800 Hz, 3 ms late) and the
    head mounted x up, streamed block by block as the plant node publishes them: the segmenter cuts the test, and
    the live judgement, a look and the phase reconstruction take it as `pantomon analyse` takes its recording."""
    from pantomon_core.io.sensors import Sensors, SensorSpec
    from pantomon_core.live.judging import judge_segment, look_at_segment
    from pantomon_core.live.phase import reconstruct_segment
    from pantomon_core.method.baseline import model_baseline
    from pantomon_core.method.decision import Look
    from pantomon_core.method.pipeline import judge_recording
    from pantomon_core.model.faults import Fault, apply_faults
    from pantomon_core.model.params import PantographParams
    from pantomon_core.rig.accelerometer import AccelerometerModel, Mount, SensorClock
    from pantomon_core.rig.plan import TestPlan
    from pantomon_core.rig.shaker import Release
    from pantomon_core.rig.simulation import RigSimulator, SimulationConfig

    params = PantographParams()
    plant = apply_faults(params, [Fault.parse("dashpot_leak=0.6")])
    frame = AccelerometerModel.with_noise_std(0.02, 1000.0)
    head = AccelerometerModel.with_noise_std(0.02, 1000.0, mount=Mount.parse("+x"))
    config = SimulationConfig(rate_hz=1000.0, duration_s=30.0, seed=9, frame_sensor=frame, head_sensor=head,
                              frame_clock=SensorClock(clock_ppm=150.0, jitter_s=40e-6),
                              head_clock=SensorClock(rate_hz=800.0, delay_s=3e-3))
    plan = TestPlan(Release(0.02, 2.0), 0.0, 26.0, plant.params, config.coupling, config.limits)
    rig = RigSimulator(plant, config, plan.initial_state(), plan.head_gain)
    internal = 1000.0 * config.oversample
    t0 = 100.0
    seg = Segmenter(auto=False)
    seg.on_event(messages.test_event("c", "start", t0, plan.excitation.describe()))
    assert plan.release_s is not None
    seg.on_event(messages.test_event("c", "release", t0 + plan.release_s))
    seen: dict[str, list[np.ndarray]] = {"ft": [], "fa": [], "ht": [], "ha": []}
    done = None
    block = 160  # 40 ms
    for k in range(round(30.0 * internal / block)):
        cmd = plan.commands((k * block + np.arange(block)) / internal)
        rig.advance(cmd.mode, cmd.inputs())
        out = rig.last_clocked
        assert out is not None
        for key, v in (("ft", t0 + out.frame_t_s), ("fa", out.frame), ("ht", t0 + out.head_t_s), ("ha", out.head)):
            seen[key].append(v)
        if k == round(12.0 * internal / block):  # a look at the test under way
            snap = seg.snapshot()
            assert snap is not None and snap.origin_s is None  # no shared stamps: its own time base
            sensors = Sensors(SensorSpec(), SensorSpec(Mount.parse("+x"), 3e-3))
            assert isinstance(look_at_segment(snap, model_baseline(params), params, sensors, window_s=5.0), Look)
        if k == round(29.0 * internal / block):
            seg.on_event(messages.test_event("c", "end", t0 + 29.0))
        done = seg.add_block("frame", t0 + out.frame_t_s, out.frame) or done
        done = seg.add_block("head", t0 + out.head_t_s, out.head) or done
        if done is not None:
            break
    assert done is not None and not done.aborted
    sensors = Sensors(SensorSpec(), SensorSpec(Mount.parse("+x"), 3e-3))
    live = judge_segment(done, model_baseline(params), params, sensors, early=False)
    assert live.verdict == "FAULTY" and live.fault is not None and live.fault.type == "dashpot_leak"
    assert live.fault.severity == pytest.approx(0.6, abs=0.05)
    assert live.analysis is not None and live.analysis["sensors"]["pairing"] == "resampled"
    assert live.analysis["sensors"]["head"]["mount"] == "+x"
    ft, fa, ht, ha = (np.concatenate(seen[k]) for k in ("ft", "fa", "ht", "ha"))
    fi, hi = (ft >= t0) & (ft <= t0 + 29.0), (ht >= t0) & (ht <= t0 + 29.0)
    offline = judge_recording(ft[fi], fa[fi], ht[hi], ha[hi], list(done.events), params, early=False,
                              sensors=sensors)
    assert (offline.verdict, offline.reason) == (live.verdict, live.reason)
    body = reconstruct_segment(done, params, sensors)
    assert body["rate_hz"] == pytest.approx(800.0, rel=1e-6) and len(body["dofs"]["head"]["reference_points"]) >= 6
