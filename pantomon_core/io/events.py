"""Test events (``start``, ``release``, ``end``, ``abort``: JSON on ``std_msgs/String``, schema
``msgs_json/test_event.schema.json``) as a recording or a live stream carries them, and what they say about the
test: which events to trust, where the release is, the test's window, and which test of which pantograph it is
(``test_id``, the optional ``unit_id``: the pantograph's serial).

The window is one rule, live and offline: a test holds the samples stamped from its ``start`` event to its
``end`` event, both included (:func:`samples_within`). The health judge cuts the live stream so
(:class:`pantomon_core.live.segmenter.Segmenter`), and ``pantomon analyse`` a bag holding one complete test, so
a test gives the same verdict live and from its recording.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import AnalysisError, MessageError
from pantomon_core.io import messages
from pantomon_core.model.constants import LINEAR_RANGE_M

if TYPE_CHECKING:
    from pantomon_core.rig.plan import TestRun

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


_UNIT_ID = re.compile(r"[A-Za-z0-9_.-]{1,64}")


def check_unit_id(unit_id: str) -> str:
    """A pantograph's serial as test events and verdicts carry it (1 to 64 letters, digits, ``_``, ``.``, ``-``).

    Raises:
        MessageError: anything else, with the rule.
    """
    if not _UNIT_ID.fullmatch(unit_id):
        raise MessageError(f"unit id {unit_id!r}: expected 1 to 64 letters, digits, '_', '.' or '-' (the "
                           "pantograph's serial)")
    return unit_id


def units_named(events: Iterable[Any]) -> list[str]:
    """The distinct unit ids the events name, in the order they first appear."""
    out: list[str] = []
    for e in events:
        unit = e.get("unit_id") if isinstance(e, dict) else None
        if isinstance(unit, str) and unit not in out:
            out.append(unit)
    return out


def test_unit(events: Iterable[Any], unit_id: str | None = None, where: str = "the recording") -> str | None:
    """The pantograph a test is of: the unit its events name, else ``unit_id`` (given for a recording whose events
    name none); None when neither says.

    Raises:
        AnalysisError: the events name several units, or another unit than ``unit_id`` (a recording of another
            pantograph is refused, never judged against this one's history).
        MessageError: ``unit_id`` is no valid serial.
    """
    if unit_id is not None:
        check_unit_id(unit_id)
    named = units_named(events)
    if len(named) > 1:
        raise AnalysisError(f"{where}: its test events name several units ({', '.join(named)}); a test is of one "
                            "pantograph")
    if named and unit_id is not None and named[0] != unit_id:
        raise AnalysisError(f"{where}: its test events name unit {named[0]}, not {unit_id}: refused (a recording "
                            "of another pantograph)")
    return named[0] if named else unit_id


def run_event(run: TestRun, name: str, stamp_ns: int, excitation: dict[str, Any] | None = None,
              reason: str | None = None) -> dict[str, Any]:
    """The test event ``name`` (``start``, ``release``, ``end``, ``abort``) of a running test at ``stamp_ns`` (ROS
    time, ns), naming the run's unit when it has one: what the exciter publishes."""
    return messages.test_event(run.test_id, name, stamp_ns * 1e-9, excitation, reason, unit_id=run.unit_id)


@dataclass(frozen=True)
class TestIdentity:
    """Which test a recording holds: its id, the pantograph's serial (None: not named) and its start, s (the
    stamps' clock: ROS time, seconds since the epoch on a rig)."""

    test_id: str
    unit_id: str | None
    start_s: float


def test_identity(events: Iterable[Any], fallback_test_id: str, fallback_start_s: float,
                  unit_id: str | None = None, where: str = "the recording") -> TestIdentity:
    """The identity of the test the events describe: the id and stamp of its one ``start`` event (else the
    fallbacks: a recording without events, or of several tests), and its unit (:func:`test_unit`)."""
    listed = [e for e in events if isinstance(e, dict)]
    unit = test_unit(listed, unit_id, where)
    starts = [e for e in listed if e.get("event") == "start" and isinstance(e.get("test_id"), str)
              and isinstance(e.get("stamp_s"), (int, float))]
    if len(starts) == 1:
        return TestIdentity(str(starts[0]["test_id"]), unit, float(starts[0]["stamp_s"]))
    return TestIdentity(fallback_test_id, unit, float(fallback_start_s))


def samples_within(stamps_s: FloatArray, xyz: FloatArray, start_s: float, end_s: float
                   ) -> tuple[FloatArray, FloatArray]:
    """The samples stamped from ``start_s`` to ``end_s`` (both included), in the order given (copies)."""
    keep = (stamps_s >= start_s) & (stamps_s <= end_s)
    return stamps_s[keep].copy(), xyz[keep].copy()


# not a test of pytest's: a function named test_* in a module tests import
test_window.__test__ = False  # type: ignore[attr-defined]
TestWindow.__test__ = False  # type: ignore[attr-defined]
test_unit.__test__ = False  # type: ignore[attr-defined]
test_identity.__test__ = False  # type: ignore[attr-defined]
TestIdentity.__test__ = False  # type: ignore[attr-defined]

__all__ = ["TestIdentity", "TestWindow", "check_events", "check_unit_id", "release_from_events", "run_event",
           "samples_within", "test_identity", "test_unit", "test_window", "units_named"]
