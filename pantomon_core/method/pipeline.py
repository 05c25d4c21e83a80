"""``pantomon analyse`` on a bag: read the two Imu topics (and the test events when present), judge.

A bag holding the events of one complete test (its ``start`` and ``end``) is judged on the samples stamped from
the start to the end, as the health judge cuts the test live (``pantomon_core.live.segmenter``): a recorder opens and
closes a test's bag around it (the rest before the start, the data until the final verdict), and the same test
must give the same verdict live and offline.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import AnalysisError, BagError
from pantomon_core.io.bagio import read_bag
from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC, TEST_EVENTS_TOPIC
from pantomon_core.io.validation import check_events, check_result, validate_recording
from pantomon_core.method.analysis import AnalysisResult, analyse_signals
from pantomon_core.method.baseline import Baseline
from pantomon_core.model.params import PantographParams

FloatArray = npt.NDArray[np.float64]


def _release_from_events(events: list[dict[str, Any]]) -> float | None:
    releases = [e for e in events if isinstance(e, dict) and e.get("event") == "release"
                and isinstance(e.get("stamp_s"), (int, float))]
    return float(releases[0]["stamp_s"]) if len(releases) == 1 else None


def _test_window(events: list[dict[str, Any]]) -> tuple[str, float, float] | None:
    """``(test id, start, end)`` when the events are those of one complete test: exactly one start and one end,
    of the same test; else None (the whole recording is judged)."""
    starts = [e for e in events if e.get("event") == "start"]
    ends = [e for e in events if e.get("event") == "end"]
    if len(starts) != 1 or len(ends) != 1 or starts[0].get("test_id") != ends[0].get("test_id"):
        return None
    start, end = float(starts[0]["stamp_s"]), float(ends[0]["stamp_s"])
    return (str(starts[0]["test_id"]), start, end) if start < end else None


def _within(stamps: FloatArray, xyz: FloatArray, start_s: float, end_s: float) -> tuple[FloatArray, FloatArray]:
    """The samples stamped from ``start_s`` to ``end_s`` (both included), in the order recorded."""
    sel = (stamps >= start_s) & (stamps <= end_s)
    return stamps[sel], xyz[sel]


def analyse_bag(path: str | Path, params: PantographParams | None = None,
                frame_topic: str = FRAME_ACCEL_TOPIC, head_topic: str = HEAD_ACCEL_TOPIC,
                baseline: Baseline | None = None, early: bool = True) -> AnalysisResult:
    """Judge the release test recorded in a bag.

    Raises:
        BagError: the bag cannot be read (missing, corrupt, unknown storage, wrong message type).
    """
    bag = read_bag(path, [frame_topic, head_topic], TEST_EVENTS_TOPIC)
    frame = bag.imu[frame_topic]
    head = bag.imu[head_topic]
    src = str(path)
    for series, topic in ((frame, frame_topic), (head, head_topic)):
        if series.stamps_s.shape[0] == 0:
            present = ", ".join(sorted(bag.topics)) or "none"
            return AnalysisResult("UNKNOWN", f"no messages on {topic} (topics in the bag: {present})", source=src)
    # bad input (issue 7): refused as UNKNOWN with the reason, or cleaned with a note (pantomon_core.io.validation)
    try:
        events, _ = check_events(bag.events)  # (their notes come with the judgement)
        (ft, fa), (ht, ha) = ((frame.stamps_s, frame.linear_acceleration), (head.stamps_s, head.linear_acceleration))
        window = _test_window(events)
        if window is not None:  # the test's span, as the health judge cuts it
            test_id, start_s, end_s = window
            (ft, fa), (ht, ha) = _within(ft, fa, start_s, end_s), _within(ht, ha, start_s, end_s)
            for stamps, topic in ((ft, frame_topic), (ht, head_topic)):
                if stamps.shape[0] == 0:
                    return AnalysisResult("UNKNOWN", f"no messages on {topic} between the start and the end of the "
                                          f"test {test_id} (its test events)", source=src)
    except AnalysisError as exc:
        return AnalysisResult("UNKNOWN", str(exc), source=src)
    return judge_recording(ft, fa, ht, ha, bag.events, params, baseline, early=early, source=src,
                           frame_name=f"frame accelerometer ({frame_topic})",
                           head_name=f"head accelerometer ({head_topic})", topics=(frame_topic, head_topic))


def judge_recording(frame_t: FloatArray, frame_xyz: FloatArray, head_t: FloatArray, head_xyz: FloatArray,
                    events: list[Any], params: PantographParams | None = None, baseline: Baseline | None = None,
                    vertical_axis: str = "+z", early: bool = True, source: str = "",
                    frame_name: str = "frame accelerometer", head_name: str = "head accelerometer",
                    topics: tuple[str, str] | None = None) -> AnalysisResult:
    """Judge one test from its two accelerometers as received and its test events: the event checks, the
    validation and pairing by stamp (``pantomon_core.io.validation``), ``analyse_signals`` with the release from
    the events, ``check_result``. What ``pantomon analyse`` does with a bag and the health judge with a live test.

    Args:
        frame_t, head_t: stamps, s, shapes (n,), (m,); frame_xyz, head_xyz: specific force, m/s^2, (n, 3), (m, 3).
        events: the test events as received (invalid ones are left out with a note).
        topics: the accelerometer topics, checked against the baseline's (a recording baseline names them).

    Bad data gives UNKNOWN with the reason. Raises BaselineError for a baseline of another rate or parameter set.
    """
    try:
        checked, notes = check_events(events)
        clean = validate_recording(frame_t, frame_xyz, head_t, head_xyz, params, vertical_axis,
                                   frame_name=frame_name, head_name=head_name)
    except AnalysisError as exc:
        return AnalysisResult("UNKNOWN", str(exc), source=source)
    notes += clean.warnings
    if baseline is not None and topics is not None:
        baseline.check_fits(topics=topics)
    t = clean.t_s
    release = _release_from_events(checked)
    t0 = float(t[0])
    result = analyse_signals(t - t0, clean.frame_vertical, clean.head_vertical, params,
                             None if release is None else release - t0, source=source, baseline=baseline,
                             early=early)
    return check_result(result, notes)


__all__ = ["BagError", "analyse_bag", "judge_recording"]
