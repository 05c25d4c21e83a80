"""``pantomon analyse`` on a bag: read the two Imu topics (and the test events when present), judge."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pantomon_core.analysis import AnalysisResult, analyse_signals
from pantomon_core.bagio import read_bag
from pantomon_core.errors import BagError
from pantomon_core.params import PantographParams
from pantomon_core.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC, TEST_EVENTS_TOPIC


def _release_from_events(events: list[dict[str, Any]]) -> float | None:
    releases = [e for e in events if isinstance(e, dict) and e.get("event") == "release"
                and isinstance(e.get("stamp_s"), (int, float))]
    return float(releases[0]["stamp_s"]) if len(releases) == 1 else None


def analyse_bag(path: str | Path, params: PantographParams | None = None,
                frame_topic: str = FRAME_ACCEL_TOPIC, head_topic: str = HEAD_ACCEL_TOPIC) -> AnalysisResult:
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
    if frame.stamps_s.shape != head.stamps_s.shape or np.max(np.abs(frame.stamps_s - head.stamps_s)) > 1e-6:
        # pair the two accelerometers by stamp
        common, fi, hi = np.intersect1d(np.round(frame.stamps_s, 6), np.round(head.stamps_s, 6),
                                        return_indices=True)
        if common.shape[0] < 0.9 * max(frame.stamps_s.shape[0], head.stamps_s.shape[0]):
            return AnalysisResult("UNKNOWN", "the two accelerometers' samples do not share stamps", source=src)
        t = frame.stamps_s[fi]
        fz = frame.linear_acceleration[fi, 2]
        hz = head.linear_acceleration[hi, 2]
    else:
        t = frame.stamps_s
        fz = frame.linear_acceleration[:, 2]
        hz = head.linear_acceleration[:, 2]
    release = _release_from_events(bag.events)
    t0 = float(t[0])
    result = analyse_signals(t - t0, fz, hz, params, None if release is None else release - t0, source=src)
    return result


__all__ = ["BagError", "analyse_bag"]
