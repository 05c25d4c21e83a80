"""The judge's firm verdict before the end, ROS-free: the worker's look at a test under way
(pantomon_core.live.judging; the segmenter's snapshot of it: tests/core/live/test_segmenter.py)."""

from __future__ import annotations

import numpy as np
import pytest

from pantomon_core.live.judging import load_judge_baseline, look_at_segment
from pantomon_core.live.segmenter import Segment
from pantomon_core.method.decision import Look, NoLook
from pantomon_core.method.identification import identify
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


def test_the_final_judgement_replays_the_live_looks_without_taking_them_again(monkeypatch: pytest.MonkeyPatch
                                                                              ) -> None:
    """The judge's looks at a test under way run on its samples with the final judgement's time origin
    (``Segment.origin_s``), so the final judgement's replay of the looks (its ``decided_after_s``) finds them
    taken: the same judgement, to the last bit, as one that takes every look itself, with fewer identifications."""
    import time

    from pantomon_core.io import messages
    from pantomon_core.live.judge_loop import FinalOut, FirmOut, JudgeLoop
    from pantomon_core.live.judging import judge_segment
    from pantomon_core.live.segmenter import Segmenter
    from pantomon_core.live.watchdog import PhaseCover
    from pantomon_core.method import early

    judge = load_judge_baseline("")
    rate = 500.0
    sensor = AccelerometerModel.with_noise_std(0.02, rate)
    r = simulate_test(apply_faults(judge.params, [Fault.parse("dashpot_leak=0.9")]), Release(hold_s=2.0),
                      SimulationConfig(rate_hz=rate, duration_s=30.0, seed=8, frame_sensor=sensor,
                                       head_sensor=sensor))
    assert r.release_s is not None
    stamps = 5000.0 + r.t_s
    events = [messages.test_event("live-1", kind, stamp, {"kind": "release"} if kind == "start" else None)
              for kind, stamp in (("start", stamps[0]), ("release", 5000.0 + r.release_s), ("end", stamps[-1]))]
    segmenter = Segmenter(auto=False)
    segmenter.on_event(events[0])
    loop = JudgeLoop(judge, processes=False)
    loop.test_started()
    early.forget_looks()
    outs: list[FirmOut | FinalOut] = []
    step = 50  # 0.1 s blocks
    for k in range(0, stamps.shape[0], step):
        if stamps[k] >= events[1]["stamp_s"] and segmenter.release_s is None:
            segmenter.on_event(events[1])
        segmenter.add_block("frame", stamps[k:k + step], r.frame_specific_force[k:k + step])
        segmenter.add_block("head", stamps[k:k + step], r.head_specific_force[k:k + step])
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # as a judge that keeps up: each look done before the next block
            outs += loop.poll(segmenter)
            if loop._look is None:
                break
            time.sleep(0.005)
    firm = [o for o in outs if isinstance(o, FirmOut)]
    assert len(firm) == 1 and firm[0].look.key == ("FAULTY", "dashpot_leak")
    finished = segmenter.on_event(events[2])
    assert finished is not None
    calls = []

    def counted(*args: object, **kwargs: object) -> object:
        calls.append(1)
        return identify(*args, **kwargs)

    monkeypatch.setattr(early, "identify", counted)
    loop.finished(finished, PhaseCover())
    deadline = time.monotonic() + 60
    while not any(isinstance(o, FinalOut) for o in outs) and time.monotonic() < deadline:
        outs += loop.poll(segmenter)
        time.sleep(0.01)
    loop.shutdown()
    final = next(o for o in outs if isinstance(o, FinalOut)).judged
    assert final.verdict == "FAULTY", final.reason
    assert calls == []  # every look of the replay was taken live
    early.forget_looks()
    alone = judge_segment(finished, judge.baseline, judge.params)
    assert len(calls) >= 3  # taken afresh
    assert final.analysis == alone.analysis and final.decided_after_s == alone.decided_after_s
    assert final.decided_after_s == firm[0].look.after_release_s
