"""The per-test segmenter (pantomon_core.live.segmenter, ROS-free): snapshots of a test under way, late start events.
The cutting by events and auto-detection: tests/test_ros_helpers.py."""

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
