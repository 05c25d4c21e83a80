"""Test events (``start``, ``release``, ``end``, ``abort``: JSON on ``std_msgs/String``, schema
``msgs_json/test_event.schema.json``) as a recording or a live stream carries them, and what they say about the
test: which events to trust, where the release is, and the test's window.

The window is one rule, live and offline: a test holds the samples stamped from its ``start`` event to its
``end`` event, both included (:func:`samples_within`). The health judge cuts the live stream so
(:class:`pantomon_core.live.segmenter.Segmenter`), and ``pantomon analyse`` a bag holding one complete test, so
a test gives the same verdict live and from its recording.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import AnalysisError, MessageError
from pantomon_core.io import messages
from pantomon_core.model.constants import LINEAR_RANGE_M

FloatArray = npt.NDArray[np.float64]


def _check_finite_numbers(obj: Any, where: str = "(root)") -> None:
    """JSON has no NaN or infinity, but Python's parser accepts them (and the schemas' number type does)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        raise MessageError(f"test_event message invalid at {where}: {obj!r} is not a JSON number")
    if isinstance(obj, dict):
        for k, v in obj.items():
            _check_finite_numbers(v, str(k) if where == "(root)" else f"{where}/{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _check_finite_numbers(v, f"{where}/{i}")


def check_events(events: Iterable[Any], limit_m: float = LINEAR_RANGE_M) -> tuple[list[dict[str, Any]], list[str]]:
    """Keep the test events that conform to their schema (the others are ignored with a warning); refuse an
    aborted test, an excitation other than a release, and a preload beyond the linear range.

    Returns ``(valid_events, warnings)``.
    """
    valid: list[dict[str, Any]] = []
    invalid: list[str] = []
    for e in events:
        try:
            messages.validate("test_event", e)
            _check_finite_numbers(e)
        except MessageError as exc:
            invalid.append(str(exc))
            continue
        valid.append(e)
    warnings = []
    if invalid:
        warnings.append(f"{len(invalid)} test event(s) ignored ({invalid[0]})")
    for e in valid:
        if e["event"] == "abort":
            why = e.get("reason") or "no reason given"
            raise AnalysisError(f"the test {e['test_id']} was aborted ({why}): there is no complete test to judge")
        exc_desc = e.get("excitation")
        if e["event"] == "start" and isinstance(exc_desc, dict):
            kind = exc_desc.get("kind")
            if kind != "release":
                raise AnalysisError(f"the test {e['test_id']} was a {kind} excitation: pantomon analyse judges "
                                    "release tests only")
            amp = exc_desc.get("amplitude_m")
            if isinstance(amp, (int, float)) and abs(amp) > limit_m:
                raise AnalysisError(
                    f"the test {e['test_id']} preloaded the frame by {abs(amp):.3g} m, beyond the linear range of "
                    f"the model ({limit_m:g} m); repeat the test with a smaller preload")
    return valid, warnings


def release_from_events(events: Iterable[dict[str, Any]]) -> float | None:
    """The release instant (s, the stamps' clock) when the events hold exactly one release, else None (the
    release is then found in the data)."""
    releases = [e for e in events if isinstance(e, dict) and e.get("event") == "release"
                and isinstance(e.get("stamp_s"), (int, float))]
    return float(releases[0]["stamp_s"]) if len(releases) == 1 else None


@dataclass(frozen=True)
class TestWindow:
    """A test's span on the stamps' clock: from its start event to its end event, s."""

    test_id: str
    start_s: float
    end_s: float


def test_window(events: Iterable[dict[str, Any]]) -> TestWindow | None:
    """The window of the events' test when they are those of one complete test (exactly one start and one end,
    of the same test, in order); else None (a recording is then judged whole)."""
    listed = list(events)
    starts = [e for e in listed if e.get("event") == "start"]
    ends = [e for e in listed if e.get("event") == "end"]
    if len(starts) != 1 or len(ends) != 1 or starts[0].get("test_id") != ends[0].get("test_id"):
        return None
    start, end = float(starts[0]["stamp_s"]), float(ends[0]["stamp_s"])
    return TestWindow(str(starts[0]["test_id"]), start, end) if start < end else None


def samples_within(stamps_s: FloatArray, xyz: FloatArray, start_s: float, end_s: float
                   ) -> tuple[FloatArray, FloatArray]:
    """The samples stamped from ``start_s`` to ``end_s`` (both included), in the order given (copies)."""
    keep = (stamps_s >= start_s) & (stamps_s <= end_s)
    return stamps_s[keep].copy(), xyz[keep].copy()


# not a test of pytest's: a function named test_* in a module tests import
test_window.__test__ = False  # type: ignore[attr-defined]
TestWindow.__test__ = False  # type: ignore[attr-defined]

__all__ = ["TestWindow", "check_events", "release_from_events", "samples_within", "test_window"]
