"""Test events as a recording or a live stream carries them, and what they say about the test.

The events are ``start``, ``release``, ``end`` and ``abort``: JSON on ``std_msgs/String``, schema
``msgs_json/test_event.schema.json``. What they say: which events to trust, where the release is (where each
release is, and the stretch of samples each one's response holds, in a test of several releases:
:func:`release_instants`, :func:`release_spans`), the test's window, and which test of which pantograph it is
(``test_id``, the optional ``unit_id``: the pantograph's serial).

The window is one rule, live and offline: a test holds the samples stamped from its ``start`` event to its
``end`` event, both included (:func:`samples_within`). The health judge cuts the live stream so
(:class:`pantomon_core.live.segmenter.Segmenter`), and ``pantomon analyse`` a bag holding one complete test, so
a test gives the same verdict live and from its recording.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from pantomon_core.errors import AnalysisError, MessageError
from pantomon_core.io import messages
from pantomon_core.model.constants import LINEAR_RANGE_M
from pantomon_core.typing import FloatArray

if TYPE_CHECKING:
    from pantomon_core.rig.plan import TestRun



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
    """Keep the test events that conform to their schema, and refuse the tests that cannot be judged.

    Parameters
    ----------
    events : iterable of object
        The events as read (parsed JSON, anything).
    limit_m : float
        The linear range of the model, m: a larger preload is refused.

    Returns
    -------
    valid_events : list of dict
        The events that conform, in their order.
    warnings : list of str
        ``"N test event(s) ignored (the first's problem)"`` when some did not; empty else.

    Raises
    ------
    AnalysisError
        An aborted test, an excitation other than a release, or a preload beyond ``limit_m``.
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
    """The release instant when the events hold exactly one release.

    Parameters
    ----------
    events : iterable of dict
        The test events, parsed JSON, in receive order.

    Returns
    -------
    float or None
        The release instant, s (the stamps' clock); None when the events hold none or several (the release is then
        found in the data).
    """
    releases = [e for e in events if isinstance(e, dict) and e.get("event") == "release"
                and isinstance(e.get("stamp_s"), (int, float))]
    return float(releases[0]["stamp_s"]) if len(releases) == 1 else None


def _duration_s(value: object) -> float | None:
    """A duration an event states: a finite non-negative number of seconds, else None."""
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0:
        return float(value)
    return None


def _planned(events: Iterable[Any]) -> dict[str, Any]:
    """The excitation the (one) start event describes, else empty."""
    starts = [e for e in events if isinstance(e, dict) and e.get("event") == "start"]
    exc = starts[0].get("excitation") if len(starts) == 1 else None
    return exc if isinstance(exc, dict) else {}


def planned_releases(events: Iterable[Any]) -> int:
    """How many releases the test's start event plans.

    Parameters
    ----------
    events : iterable of dict
        The test events, parsed JSON, in receive order.

    Returns
    -------
    int
        The releases planned; 1 when the start event does not say.
    """
    n = _planned(events).get("releases", 1)
    return int(n) if isinstance(n, (int, float)) and not isinstance(n, bool) and n >= 1 and n == int(n) else 1


def planned_settle_s(events: Iterable[Any]) -> float | None:
    """How long the test's start event plans each release but the last to be left free.

    Parameters
    ----------
    events : iterable of dict
        The test events, parsed JSON, in receive order.

    Returns
    -------
    float or None
        The time, s: where that release's part of the test ends, before the next one's approach; None when the
        start event does not say.
    """
    return _duration_s(_planned(events).get("settle_s")) or None  # 0 s: no settle stated


def release_instants(events: Iterable[Any]) -> tuple[float, ...]:
    """Every release instant the (checked) events hold, in the order of their numbers.

    Parameters
    ----------
    events : iterable of dict
        The test events, parsed JSON, in receive order.

    Returns
    -------
    tuple of float
        The instants, s (the stamps' clock), by a release event's ``release`` number or, for a recording whose
        events number none (one release, as every recording before tests of several releases), their stamps'
        order; an event heard twice (transient-local) counts once. Empty when the events hold no release.

    Raises
    ------
    AnalysisError
        The numbers contradict one another (one number at two instants, some numbered and some not, a number
        missing), or a complete test (its end event) holds fewer releases than its start event planned: an event
        was lost, and no release can be told from the next.
    """
    listed = [e for e in events if isinstance(e, dict)]
    found: dict[tuple[int | None, float], None] = {}
    for e in listed:
        if e.get("event") == "release" and isinstance(e.get("stamp_s"), (int, float)):
            number = e.get("release")
            found[(int(number) if isinstance(number, int) else None, float(e["stamp_s"]))] = None
    if not found:
        return ()
    keys = list(found)
    numbers = [n for n, _ in keys]
    if all(n is None for n in numbers):
        instants = tuple(sorted(t for _, t in keys))
    else:
        if any(n is None for n in numbers):
            raise AnalysisError("the test events number some releases and not others: the releases cannot be told "
                                "apart")
        by_number = sorted((n, t) for n, t in keys if n is not None)
        if len({n for n, _ in by_number}) != len(by_number):
            raise AnalysisError("the test events name one release at two instants")
        if [n for n, _ in by_number] != list(range(1, len(by_number) + 1)):
            missing = sorted(set(range(1, max(n for n, _ in by_number) + 1)) - {n for n, _ in by_number})
            raise AnalysisError(f"the test events lack release {', '.join(map(str, missing))}: the releases cannot "
                                "be told apart")
        instants = tuple(t for _, t in by_number)
        if any(b <= a for a, b in itertools.pairwise(instants)):
            raise AnalysisError("the test events' releases are not in time order")
    planned = planned_releases(listed)
    ended = any(e.get("event") == "end" for e in listed)
    if ended and len(instants) != planned and planned > 1:
        raise AnalysisError(f"the test planned {planned} releases, its events hold {len(instants)}: an event was "
                            "lost")
    return instants


@dataclass(frozen=True)
class ReleaseSpan:
    """One release of a test of several, and the stretch of samples its part of the test holds.

    Parameters
    ----------
    number : int
        The release's number, from 1.
    release_s : float
        Its instant, s (the stamps' clock).
    start_s : float
        Its part's start, s: the start of its approach (the first's: the test's start).
    end_s : float
        Its part's end, s: the start of the next one's approach (the last's: the test's end). The part holds its
        hold before the release, its response and the rest after it, and nothing of the next release.
    """

    number: int
    release_s: float
    start_s: float
    end_s: float


def release_spans(events: Iterable[Any], start_s: float, end_s: float) -> tuple[ReleaseSpan, ...]:
    """The releases of the test the (checked) events describe, each with its stretch of samples.

    Parameters
    ----------
    events : iterable of dict
        The test events, parsed JSON, in receive order.
    start_s : float
        The recording's first stamp, s.
    end_s : float
        Its last stamp, s.

    Returns
    -------
    tuple of ReleaseSpan
        The releases in order: the next release's part starts its hold and approach before it, as the start
        event's excitation states them (``hold_s``, ``approach_s``); a test of one release spans the whole
        recording. Empty when the events hold no release.

    Raises
    ------
    AnalysisError
        As :func:`release_instants`; or several releases whose start event does not state the hold and the
        approach, or a release outside its part of the recording.
    """
    listed = list(events)
    instants = release_instants(listed)
    if len(instants) <= 1:
        return tuple(ReleaseSpan(1, t, start_s, end_s) for t in instants)
    plan = _planned(listed)
    hold, approach = _duration_s(plan.get("hold_s")), _duration_s(plan.get("approach_s"))
    if hold is None or approach is None:
        raise AnalysisError(f"the test holds {len(instants)} releases, but its start event does not state the hold "
                            "and the approach before each: the releases cannot be told apart")
    bounds = [start_s, *(t - hold - approach for t in instants[1:]), end_s]
    spans = []
    for j, t in enumerate(instants):
        lo, hi = bounds[j], bounds[j + 1]
        if not lo < t < hi:
            raise AnalysisError(f"release {j + 1} of the test lies outside its part of the recording ({lo:.3f} to "
                                f"{hi:.3f} s)")
        spans.append(ReleaseSpan(j + 1, t, lo, hi))
    return tuple(spans)


@dataclass(frozen=True)
class TestWindow:
    """A test's span on the stamps' clock.

    Parameters
    ----------
    test_id : str
        The test's id.
    start_s : float
        Its start event's stamp, s.
    end_s : float
        Its end event's stamp, s.
    """

    test_id: str
    start_s: float
    end_s: float


def test_window(events: Iterable[dict[str, Any]]) -> TestWindow | None:
    """The window of the events' test.

    Parameters
    ----------
    events : iterable of dict
        The test events, parsed JSON, in receive order.

    Returns
    -------
    TestWindow or None
        The window when the events are those of one complete test (exactly one start and one end, of the same
        test, in order); else None (a recording is then judged whole).
    """
    listed = list(events)
    starts = [e for e in listed if e.get("event") == "start"]
    ends = [e for e in listed if e.get("event") == "end"]
    if len(starts) != 1 or len(ends) != 1 or starts[0].get("test_id") != ends[0].get("test_id"):
        return None
    start, end = float(starts[0]["stamp_s"]), float(ends[0]["stamp_s"])
    return TestWindow(str(starts[0]["test_id"]), start, end) if start < end else None


_UNIT_ID = re.compile(r"[A-Za-z0-9_.-]{1,64}")


def check_unit_id(unit_id: str) -> str:
    """Check a pantograph's serial as test events and verdicts carry it.

    Parameters
    ----------
    unit_id : str
        The serial.

    Returns
    -------
    str
        ``unit_id``, when it is 1 to 64 letters, digits, ``_``, ``.`` or ``-``.

    Raises
    ------
    MessageError
        Anything else, with the rule.
    """
    if not _UNIT_ID.fullmatch(unit_id):
        raise MessageError(f"unit id {unit_id!r}: expected 1 to 64 letters, digits, '_', '.' or '-' (the "
                           "pantograph's serial)")
    return unit_id


def units_named(events: Iterable[Any]) -> list[str]:
    """The distinct unit ids the events name.

    Parameters
    ----------
    events : iterable of object
        The test events, parsed JSON.

    Returns
    -------
    list of str
        The unit ids, in the order they first appear.
    """
    out: list[str] = []
    for e in events:
        unit = e.get("unit_id") if isinstance(e, dict) else None
        if isinstance(unit, str) and unit not in out:
            out.append(unit)
    return out


def test_unit(events: Iterable[Any], unit_id: str | None = None, where: str = "the recording") -> str | None:
    """The pantograph a test is of.

    Parameters
    ----------
    events : iterable of object
        The test events, parsed JSON.
    unit_id : str, optional
        The unit given for a recording whose events name none.
    where : str
        The recording, in the refusals' words.

    Returns
    -------
    str or None
        The unit the events name, else ``unit_id``; None when neither says.

    Raises
    ------
    AnalysisError
        The events name several units, or another unit than ``unit_id`` (a recording of another pantograph is
        refused, never judged against this one's history).
    pantomon_core.errors.MessageError
        ``unit_id`` is no valid serial.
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
    """A test event of a running test, as the exciter publishes it.

    Parameters
    ----------
    run : pantomon_core.rig.plan.TestRun
        The running test.
    name : str
        ``start``, ``release``, ``end`` or ``abort``.
    stamp_ns : int
        When, ns (ROS time).
    excitation : dict of str to object, optional
        The excitation (a start event's).
    reason : str, optional
        Why (an abort's).

    Returns
    -------
    dict of str to object
        The event, naming the run's unit when it has one and, in a test of several releases, a release its number
        (a test of one release is described as it always was, for the software that reads it).
    """
    release = run.release_number(stamp_ns) if name == "release" and run.plan.releases > 1 else None
    return messages.test_event(run.test_id, name, stamp_ns * 1e-9, excitation, reason, unit_id=run.unit_id,
                               release=release)


@dataclass(frozen=True)
class TestIdentity:
    """Which test a recording holds.

    Parameters
    ----------
    test_id : str
        Its id.
    unit_id : str or None
        The pantograph's serial; None: not named.
    start_s : float
        Its start, s (the stamps' clock: ROS time, seconds since the epoch on a rig).
    """

    test_id: str
    unit_id: str | None
    start_s: float


def test_identity(events: Iterable[Any], fallback_test_id: str, fallback_start_s: float,
                  unit_id: str | None = None, where: str = "the recording") -> TestIdentity:
    """The identity of the test the events describe.

    Parameters
    ----------
    events : iterable of object
        The test events, parsed JSON.
    fallback_test_id : str
        The id when the events hold no one start event (a recording without events, or of several tests).
    fallback_start_s : float
        The start then, s.
    unit_id : str, optional
        The unit given for a recording whose events name none.
    where : str
        The recording, in the refusals' words.

    Returns
    -------
    TestIdentity
        The id and stamp of its one ``start`` event, else the fallbacks, and its unit (:func:`test_unit`).

    Raises
    ------
    pantomon_core.errors.AnalysisError
        As :func:`test_unit`.
    """
    listed = [e for e in events if isinstance(e, dict)]
    unit = test_unit(listed, unit_id, where)
    starts = [e for e in listed if e.get("event") == "start" and isinstance(e.get("test_id"), str)
              and isinstance(e.get("stamp_s"), (int, float))]
    if len(starts) == 1:
        return TestIdentity(str(starts[0]["test_id"]), unit, float(starts[0]["stamp_s"]))
    return TestIdentity(fallback_test_id, unit, float(fallback_start_s))


def samples_within(stamps_s: FloatArray, xyz: FloatArray, start_s: float, end_s: float
                   ) -> tuple[FloatArray, FloatArray]:
    """The samples of a test's window.

    Parameters
    ----------
    stamps_s : ndarray of float, shape (n,)
        The samples' stamps, s.
    xyz : ndarray of float, shape (n, 3)
        Their readings (m/s^2).
    start_s : float
        The window's start, s (included).
    end_s : float
        Its end, s (included).

    Returns
    -------
    stamps_s : ndarray of float, shape (m,)
        The stamps inside the window, in the order given (a copy).
    xyz : ndarray of float, shape (m, 3)
        Their readings (a copy).

    Examples
    --------
    Both ends of the window are in it:

    >>> import numpy as np
    >>> t, xyz = samples_within(np.array([0.0, 0.5, 1.0, 1.5]), np.arange(12.0).reshape(4, 3), 0.5, 1.0)
    >>> t.tolist(), xyz[:, 0].tolist()
    ([0.5, 1.0], [3.0, 6.0])
    """
    keep = (stamps_s >= start_s) & (stamps_s <= end_s)
    return stamps_s[keep].copy(), xyz[keep].copy()


# not a test of pytest's: a function named test_* in a module tests import
test_window.__test__ = False  # type: ignore[attr-defined]
TestWindow.__test__ = False  # type: ignore[attr-defined]
test_unit.__test__ = False  # type: ignore[attr-defined]
test_identity.__test__ = False  # type: ignore[attr-defined]
TestIdentity.__test__ = False  # type: ignore[attr-defined]

__all__ = ["ReleaseSpan", "TestIdentity", "TestWindow", "check_events", "check_unit_id", "planned_releases",
           "planned_settle_s", "release_from_events", "release_instants", "release_spans", "run_event",
           "samples_within", "test_identity", "test_unit", "test_window", "units_named"]
