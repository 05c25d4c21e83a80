"""The judge's firm verdict before the end, ROS-free: the worker's look at a test under way
(pantomon_core.live.judging; the segmenter's snapshot of it: tests/test_segmenter.py)."""

from __future__ import annotations

import numpy as np
import pytest

from pantomon_core.live.judging import load_judge_baseline, look_at_segment
from pantomon_core.live.segmenter import Segment
from pantomon_core.method.decision import Look, NoLook
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test


def test_look_at_a_leaking_test_under_way_finds_the_fault() -> None:
    params = PantographParams()
    judge = load_judge_baseline("")
    baseline, params = judge.baseline, judge.params
    sensor = AccelerometerModel.with_noise_std(0.02, 500.0)
    r = simulate_test(apply_faults(params, [Fault.parse("dashpot_leak=0.9")]), Release(hold_s=2.0),
                      SimulationConfig(rate_hz=500.0, duration_s=20.0, seed=3, frame_sensor=sensor,
                                       head_sensor=sensor))
    assert r.release_s is not None
    stamps = 1000.0 + r.t_s  # ROS time
    n = int(np.searchsorted(r.t_s, r.release_s + 3.0))  # 3 s of response received so far
    seg = Segment("t1", stamps[:n], r.frame_specific_force[:n], stamps[:n], r.head_specific_force[:n],
                  1000.0 + r.release_s)
    seen = look_at_segment(seg, baseline, params)
    assert isinstance(seen, Look), seen
    assert seen.key == ("FAULTY", "dashpot_leak") and seen.after_release_s == pytest.approx(2.9, abs=0.05)
    assert seen.solution is not None
    # warm-started from it, a later look agrees
    n2 = int(np.searchsorted(r.t_s, r.release_s + 3.5))
    seg2 = Segment("t1", stamps[:n2], r.frame_specific_force[:n2], stamps[:n2], r.head_specific_force[:n2],
                   1000.0 + r.release_s)
    again = look_at_segment(seg2, baseline, params, start=seen.solution)
    assert isinstance(again, Look) and again.key == seen.key


def test_look_at_bad_data_is_a_reason_never_a_look_or_a_traceback() -> None:
    judge = load_judge_baseline("")
    baseline, params = judge.baseline, judge.params
    t = np.arange(0.0, 5.0, 0.002)
    xyz = np.tile([0.0, 0.0, 9.80665], (t.size, 1))
    assert look_at_segment(Segment("x", t, xyz, t, xyz, None), baseline, params) == NoLook("no release event")
    bad = xyz.copy()
    bad[100, 2] = np.nan
    reason = look_at_segment(Segment("x", t, bad, t, bad, 2.0), baseline, params)
    assert isinstance(reason, NoLook) and "NaN" in reason.reason
    moving = xyz.copy()
    moving[:, 2] += 0.5 * np.exp(-t) * np.cos(20 * t)
    reason = look_at_segment(Segment("x", t, moving, t, moving, 0.01), baseline, params)  # no rest before it
    assert isinstance(reason, NoLook) and "rest before the release" in reason.reason
