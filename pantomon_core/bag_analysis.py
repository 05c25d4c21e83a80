"""``pantomon analyse`` on a bag: read the two Imu topics (and the test events when present), judge."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pantomon_core.analysis import AnalysisResult, analyse_signals
from pantomon_core.bagio import read_bag
from pantomon_core.baseline import Baseline
from pantomon_core.errors import AnalysisError, BagError
from pantomon_core.params import PantographParams
from pantomon_core.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC, TEST_EVENTS_TOPIC
from pantomon_core.validation import check_events, check_result, validate_recording


def _release_from_events(events: list[dict[str, Any]]) -> float | None:
    releases = [e for e in events if isinstance(e, dict) and e.get("event") == "release"
                and isinstance(e.get("stamp_s"), (int, float))]
    return float(releases[0]["stamp_s"]) if len(releases) == 1 else None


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
    # bad input (issue 7): refused as UNKNOWN with the reason, or cleaned with a note (pantomon_core.validation)
    try:
        events, notes = check_events(bag.events)
        clean = validate_recording(frame.stamps_s, frame.linear_acceleration, head.stamps_s,
                                   head.linear_acceleration, params, frame_name=f"frame accelerometer ({frame_topic})",
                                   head_name=f"head accelerometer ({head_topic})")
    except AnalysisError as exc:
        return AnalysisResult("UNKNOWN", str(exc), source=src)
    notes += clean.warnings
    t, fz, hz = clean.t_s, clean.frame_vertical, clean.head_vertical
    release = _release_from_events(events)
    t0 = float(t[0])
    if baseline is not None:
        baseline.check_fits(topics=(frame_topic, head_topic))
    result = analyse_signals(t - t0, fz, hz, params, None if release is None else release - t0, source=src,
                             baseline=baseline, early=early)
    return check_result(result, notes)


__all__ = ["BagError", "analyse_bag"]
