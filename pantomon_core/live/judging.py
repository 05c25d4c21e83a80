"""The health judge's core calls on a live test, ROS-free: its baseline, the final judgement of a test by the call
``pantomon analyse`` makes for a bag (:func:`pantomon_core.method.pipeline.judge_recording`), and the early looks
at a test under way (:func:`pantomon_core.method.early.look`, on the samples validated as a recording is).

With a fleet store (:class:`FleetConfig`), a unit with enough healthy tests in it is judged against its own
history, and each final verdict is recorded there (:func:`judge_and_record`, in the judge's worker: the store is
never written from the node's callbacks); a live test's digest is that of its samples (:func:`segment_digest`).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from pantomon_core.errors import AnalysisError, MessageError, PantomonError
from pantomon_core.io.events import test_unit
from pantomon_core.io.fleet import open_store
from pantomon_core.io.sensors import Sensors
from pantomon_core.live.segmenter import Segment
from pantomon_core.method.baseline import Baseline, load_baseline, model_baseline
from pantomon_core.method.decision import Look, NoLook
from pantomon_core.method.fleet_judgement import DEFAULT_MIN_HISTORY, UnitBaseline, test_record, unit_baseline
from pantomon_core.method.verdict import FaultEstimate, Verdict
from pantomon_core.model.params import PantographParams, load_params

if TYPE_CHECKING:
    from pantomon_core.method.analysis import AnalysisResult


@dataclass(frozen=True)
class JudgeBaseline:
    """What the judge judges against: the baseline, the healthy parameters and a description for the verdicts."""

    baseline: Baseline
    params: PantographParams
    description: str


def load_judge_baseline(baseline_file: str = "", params_file: str = "") -> JudgeBaseline:
    """The baseline from ``baseline_file`` (``pantomon baseline``), or the model's (the parameters of
    ``params_file``, else the paper's) when empty.

    Raises:
        PantomonError (BaselineError, ParameterError): a missing, corrupt or mismatched file, with the reason.
    """
    params = load_params(params_file) if params_file else PantographParams()
    if baseline_file:
        baseline = load_baseline(baseline_file)
        baseline.check_fits(params=params)
        desc = f"{baseline.kind} baseline from {baseline_file}"
        if baseline.n_recordings:
            desc += f" ({baseline.n_recordings} healthy recordings)"
    else:
        baseline = model_baseline(params, params_source=params_file or "default")
        desc = f"model baseline ({'parameters from ' + params_file if params_file else 'paper operating point'})"
    return JudgeBaseline(baseline, params, desc)


@dataclass(frozen=True)
class Judged:
    """A test's final judgement as the verdict message carries it (picklable, small: the analysis as its JSON).

    Attributes:
        verdict, reason, fault, decided_after_s: as :class:`~pantomon_core.method.analysis.AnalysisResult`'s.
        analysis: ``AnalysisResult.as_dict()`` (the JSON of ``pantomon analyse --json``); None when the test was
            not analysed (aborted, the pipeline failed).
        unit_id: the pantograph judged (from the test's events), or None.
        baseline: what it was judged against when not the judge's own baseline (its unit's history), else empty.
        store: what the fleet store did with it: ``recorded``, ``already recorded``, ``not recorded: <why>``;
            empty when it was not offered to a store.
    """

    verdict: Verdict
    reason: str
    fault: FaultEstimate | None = None
    decided_after_s: float | None = None
    analysis: dict[str, Any] | None = None
    unit_id: str | None = None
    baseline: str = ""
    store: str = ""

    @classmethod
    def unknown(cls, reason: str) -> Judged:
        """A test that cannot be judged (never HEALTHY), and why."""
        return cls(Verdict.UNKNOWN, " ".join(reason.split()))

    @classmethod
    def of(cls, result: AnalysisResult) -> Judged:
        return cls(result.verdict, result.reason, result.fault, result.decided_after_s, result.as_dict())


def judge_segment(seg: Segment, baseline: Baseline, params: PantographParams, sensors: Sensors | str = "+z",
                  early: bool = True) -> Judged:
    """One test's final judgement (see :class:`Judged`), naming the unit its events name; ``sensors``: each
    accelerometer's mount and delay (an axis: both mounted with it up). Never raises: anything wrong is UNKNOWN with
    the reason."""
    return replace(_judge_segment(seg, baseline, params, sensors, early), unit_id=events_unit(seg.events))


def _judge_segment(seg: Segment, baseline: Baseline, params: PantographParams, sensors: Sensors | str, early: bool
                   ) -> Judged:
    from pantomon_core.method.pipeline import judge_recording

    if seg.aborted:
        return Judged.unknown(f"test aborted: {seg.reason}")
    try:
        result = judge_recording(seg.frame_t, seg.frame_xyz, seg.head_t, seg.head_xyz, list(seg.events), params,
                                 baseline, early=early, source=seg.test_id, sensors=Sensors.of(sensors))
    except PantomonError as exc:
        return Judged.unknown(str(exc))
    except Exception as exc:  # the analysis must never take the judge down; UNKNOWN, never HEALTHY
        return Judged.unknown(f"analysis failed: {type(exc).__name__}: {exc}")
    return Judged.of(result)


def events_unit(events: Iterable[Any]) -> str | None:
    """The unit a test's events name (None: none, or several: such a test is in no unit's history)."""
    try:
        return test_unit(events)
    except (AnalysisError, MessageError):
        return None


@dataclass(frozen=True)
class FleetConfig:
    """The judge's fleet store: where (an SQLite file or a ``postgresql://`` URL), from how many healthy tests a
    unit is judged against its own history, and the records' source (``live:<node>``)."""

    location: str
    min_history: int = DEFAULT_MIN_HISTORY
    source: str = "live:health_judge"


def check_fleet(fleet: FleetConfig) -> str:
    """Open the judge's fleet store once (creating or migrating it), at the judge's start: a corrupt or foreign
    file, or an unreachable server, refuses the start. Returns the store in words.

    Raises:
        StoreError: with the reason.
    """
    with open_store(fleet.location) as store:
        return (f"fleet store {store.location} (schema {store.schema_version}, {store.count()} tests; own history "
                f"from {fleet.min_history} healthy tests)")


def segment_digest(seg: Segment) -> str:
    """``sha256:<hex>`` of a live test: of its id, unit and window (JSON), then its samples as received (stamps and
    specific force of the frame, then of the head, float64 little-endian): the key the store keeps it by."""
    h = hashlib.sha256(json.dumps({"test_id": seg.test_id, "unit_id": events_unit(seg.events),
                                   "start_s": seg.start_s, "end_s": seg.end_s}, sort_keys=True).encode())
    for a in (seg.frame_t, seg.frame_xyz, seg.head_t, seg.head_xyz):
        h.update(np.ascontiguousarray(a, dtype="<f8").tobytes())
    return f"sha256:{h.hexdigest()}"


def resolve_unit_baseline(fleet: FleetConfig, events: Sequence[Any], start_s: float, judge: JudgeBaseline
                          ) -> UnitBaseline:
    """The baseline for a test of the unit its events name, started at ``start_s``: its own history when the store
    holds enough of its healthy tests, else the judge's (:func:`pantomon_core.method.fleet_judgement.unit_baseline`).

    Raises:
        StoreError: the store cannot be opened or read.
    """
    unit = events_unit(events)
    if unit is None:
        return UnitBaseline(judge.baseline, judge.description)
    with open_store(fleet.location) as store:
        return unit_baseline(store, unit, start_s, judge.baseline, judge.description, fleet.min_history)


def record_judged(seg: Segment, judged: Judged, fleet: FleetConfig, used: UnitBaseline) -> Judged:
    """Record a test's final judgement in the fleet store: ``judged`` with what the store did (:attr:`Judged.store`;
    a store that fails leaves a note in the reason, the verdict stands). Never raises."""
    analysis = judged.analysis or {"verdict": str(judged.verdict), "reason": judged.reason,
                                   "fault": judged.fault.as_dict() if judged.fault else None}
    try:
        rec = test_record(analysis, unit_id=judged.unit_id, test_id=seg.test_id, started_s=seg.start_s,
                          baseline=used, source=fleet.source, digest=segment_digest(seg))
        with open_store(fleet.location) as store:
            new = store.record(rec)
    except PantomonError as exc:
        why = " ".join(str(exc).split())
        return replace(judged, store=f"not recorded: {why}",
                       reason=f"{judged.reason}; note: not recorded in the fleet store: {why}"[:2000])
    except Exception as exc:  # the store must never take the verdict down
        return replace(judged, store=f"not recorded: {type(exc).__name__}: {exc}")
    return replace(judged, store="recorded" if new else "already recorded")


def judge_and_record(seg: Segment, judge: JudgeBaseline, sensors: Sensors | str, early: bool, fleet: FleetConfig,
                     unit: UnitBaseline | None = None) -> Judged:
    """A test's final judgement with a fleet store: against its unit's history (``unit``, resolved at the test's
    start, else now) or the judge's baseline, then recorded (:func:`record_judged`). Never raises."""
    note = ""
    if unit is None:
        try:
            unit = resolve_unit_baseline(fleet, seg.events, seg.start_s, judge)
        except PantomonError as exc:
            unit = UnitBaseline(judge.baseline, judge.description)
            note = f"; note: the fleet store could not be read, judged against the judge's baseline: {exc}"
    judged = judge_segment(seg, unit.baseline, judge.params, sensors, early)
    judged = replace(judged, baseline=unit.description if unit.unit_history else "",
                     reason=f"{judged.reason}{' '.join(note.split())}"[:2000] if note else judged.reason)
    return record_judged(seg, judged, fleet, unit)


def look_at_segment(seg: Segment, baseline: Baseline, params: PantographParams, sensors: Sensors | str = "+z",
                    start: Sequence[float] | None = None, window_s: float | None = None) -> Look | NoLook:
    """An early look at a test under way, on its samples so far validated as ``pantomon analyse`` validates a
    recording: the :class:`~pantomon_core.method.early.Look` at ``window_s`` after the release (default: all
    received), or why there is none yet (too little response, bad data: the end-of-test verdict will say).
    Never raises.

    Its time runs from the test's first sample (``seg.origin_s``), as the final judgement's does: the final
    judgement's replay of the looks then has the same inputs, bit for bit, and finds this look already taken.

    A test of several releases is looked at across the releases its events hold so far
    (:func:`~pantomon_core.method.early.look_releases`): the earlier ones whole, the newest (``seg.release_s``) up
    to ``window_s``."""
    from pantomon_core.io.events import ReleaseSpan, release_spans
    from pantomon_core.io.validation import validate_recording
    from pantomon_core.method.early import look, look_releases

    if seg.release_s is None:
        return NoLook("no release event")
    try:
        clean = validate_recording(seg.frame_t, seg.frame_xyz, seg.head_t, seg.head_xyz, params,
                                   frame_name="frame accelerometer", head_name="head accelerometer",
                                   sensors=Sensors.of(sensors))
        origin = float(clean.t_s[0]) if seg.origin_s is None else seg.origin_s
        spans = release_spans(seg.events, seg.start_s, max(seg.end_s, float(clean.t_s[-1])))
        if len(spans) > 1:
            shifted = [ReleaseSpan(s.number, s.release_s - origin, s.start_s - origin, s.end_s - origin)
                       for s in spans]
            return look_releases(clean.t_s - origin, clean.frame_vertical, clean.head_vertical, shifted, params,
                                 baseline, start, window_s, noise_scale=clean.noise_scale)
        return look(clean.t_s - origin, clean.frame_vertical, clean.head_vertical, seg.release_s - origin, params,
                    baseline, start, window_s, noise_scale=clean.noise_scale)
    except PantomonError as exc:
        return NoLook(" ".join(str(exc).split()))
    except Exception as exc:  # an early look must never take the judge down
        return NoLook(f"look failed: {type(exc).__name__}: {exc}")


__all__ = ["FleetConfig", "JudgeBaseline", "Judged", "check_fleet", "events_unit", "judge_and_record", "judge_segment",
           "load_judge_baseline", "look_at_segment", "record_judged", "resolve_unit_baseline", "segment_digest"]
