"""The health judge's core calls on a live test, ROS-free: its baseline, the final judgement of a test by the call
``pantomon analyse`` makes for a bag (:func:`pantomon_core.method.pipeline.judge_recording`), and the early looks
at a test under way (:func:`pantomon_core.method.early.look`, on the samples validated as a recording is).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from pantomon_core.errors import PantomonError
from pantomon_core.live.segmenter import Segment
from pantomon_core.method.baseline import Baseline, load_baseline, model_baseline
from pantomon_core.method.decision import Look, NoLook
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
    """

    verdict: Verdict
    reason: str
    fault: FaultEstimate | None = None
    decided_after_s: float | None = None
    analysis: dict[str, Any] | None = None

    @classmethod
    def unknown(cls, reason: str) -> Judged:
        """A test that cannot be judged (never HEALTHY), and why."""
        return cls(Verdict.UNKNOWN, " ".join(reason.split()))

    @classmethod
    def of(cls, result: AnalysisResult) -> Judged:
        return cls(result.verdict, result.reason, result.fault, result.decided_after_s, result.as_dict())


def judge_segment(seg: Segment, baseline: Baseline, params: PantographParams, vertical_axis: str = "+z",
                  early: bool = True) -> Judged:
    """One test's final judgement (see :class:`Judged`). Never raises: anything wrong is UNKNOWN with the reason."""
    from pantomon_core.method.pipeline import judge_recording

    if seg.aborted:
        return Judged.unknown(f"test aborted: {seg.reason}")
    try:
        result = judge_recording(seg.frame_t, seg.frame_xyz, seg.head_t, seg.head_xyz, list(seg.events), params,
                                 baseline, vertical_axis, early, source=seg.test_id)
    except PantomonError as exc:
        return Judged.unknown(str(exc))
    except Exception as exc:  # the analysis must never take the judge down; UNKNOWN, never HEALTHY
        return Judged.unknown(f"analysis failed: {type(exc).__name__}: {exc}")
    return Judged.of(result)


def look_at_segment(seg: Segment, baseline: Baseline, params: PantographParams, vertical_axis: str = "+z",
                    start: Sequence[float] | None = None, window_s: float | None = None) -> Look | NoLook:
    """An early look at a test under way, on its samples so far validated as ``pantomon analyse`` validates a
    recording: the :class:`~pantomon_core.method.early.Look` at ``window_s`` after the release (default: all
    received), or why there is none yet (too little response, bad data: the end-of-test verdict will say).
    Never raises."""
    from pantomon_core.io.validation import validate_recording
    from pantomon_core.method.early import look

    if seg.release_s is None:
        return NoLook("no release event")
    try:
        clean = validate_recording(seg.frame_t, seg.frame_xyz, seg.head_t, seg.head_xyz, params, vertical_axis,
                                   frame_name="frame accelerometer", head_name="head accelerometer")
        return look(clean.t_s, clean.frame_vertical, clean.head_vertical, seg.release_s, params, baseline, start,
                    window_s)
    except PantomonError as exc:
        return NoLook(" ".join(str(exc).split()))
    except Exception as exc:  # an early look must never take the judge down
        return NoLook(f"look failed: {type(exc).__name__}: {exc}")


__all__ = ["JudgeBaseline", "Judged", "judge_segment", "load_judge_baseline", "look_at_segment"]
