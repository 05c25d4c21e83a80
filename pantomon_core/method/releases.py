"""Judging a test of several releases as one.

Each release is reconstructed on its own stretch of the recording, the model identified on all of them jointly,
and one verdict given.

A test of ``k`` releases (the test plan's ``releases``) repeats approach, hold, release and settle; the unit is the
same through it, so c_p, k_p, k_s and m_s are shared, while each release has its own initial state (the frame at
the preload, the head where it was held) and its own gravity level and residual bias (measured from its own hold).
The steps:

1. Each release's stretch (:class:`~pantomon_core.io.events.ReleaseSpan`: from its approach to the next one's) is
   reconstructed as a recording of one release is (:func:`~.reconstruction.reconstruct`: release from its event,
   the quiet hold, the settling, the rest tail). A release after the first whose hold is not quiet (it did not
   start from rest), or that cannot be reconstructed or identified, is left out with the reason.
2. Each release is identified alone (:func:`~.identification.identify`, the plan's initial state fused where the
   data agree), then all together (:func:`~.identification.identify_joint`): the covariance of the shared
   parameters is that of all the releases' samples. Their information adds, so the statistical 1-sigma falls as
   ``1 / sqrt(k)``; the unit's test-to-test variation does not (the releases share the test's unit state).
3. The verdict is :func:`~.judgement.decide` of the joint identification; when it was decided, the early rule
   replayed across the releases (:func:`~.early.replay_releases`). The paper's features (phase plots, discrepancy
   indices, frequency shift) are the first release's, smoothed on the jointly identified model.

A test of one release never comes here (:func:`pantomon_core.method.pipeline.judge_recording`): it is judged as it
always was.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from pantomon_core.errors import AnalysisError
from pantomon_core.io.events import ReleaseSpan
from pantomon_core.method.analysis import AnalysisResult, PhaseAnalysis, ReleaseSummary, phase_features
from pantomon_core.method.baseline import Baseline, model_baseline
from pantomon_core.method.early import early_fit_data, initial_displacement_guess, replay_releases
from pantomon_core.method.frequency_shift import try_identify_modes
from pantomon_core.method.identification import FitData, Identification, fit_data, identify, identify_joint
from pantomon_core.method.judgement import decide
from pantomon_core.method.reconstruction import InitialStatePrior, Reconstruction, reconstruct
from pantomon_core.method.smoother import smoothed_reconstruction
from pantomon_core.method.verdict import Verdict
from pantomon_core.model.params import FITTED, PantographParams
from pantomon_core.signals import sample_rate
from pantomon_core.typing import FloatArray


@dataclass(frozen=True)
class ReleaseFitted:
    """One release of a test reconstructed and identified alone (:func:`fit_release`), or why not.

    Parameters
    ----------
    span : ReleaseSpan
        The release and its part of the recording.
    reconstruction : Reconstruction or None
        Its trajectories; None: not reconstructed.
    data : FitData or None
        What it was identified on; None: not identified.
    modes : list of (float, float) or None
        The modes found in it (each one's damped frequency, Hz, and damping ratio), the identification's start;
        None: none found.
    identification : Identification or None
        Its identification alone; None: not identified.
    error : str
        Why it was left out; empty: it was not.
    note : str
        What is to be said of one identified (a response that had not died out by the end of its part).
    """

    span: ReleaseSpan
    reconstruction: Reconstruction | None = None
    data: FitData | None = None
    modes: list[tuple[float, float]] | None = None
    identification: Identification | None = None
    error: str = ""
    note: str = ""


def cut(t_s: FloatArray, span: ReleaseSpan, *signals: FloatArray) -> tuple[FloatArray, ...]:
    """The samples of one release's part of a recording.

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        The recording's stamps, s.
    span : ReleaseSpan
        The release's part, on the clock of ``t_s``.
    *signals : ndarray of float, shape (n,)
        Signals sampled at ``t_s``.

    Returns
    -------
    tuple of ndarray of float, shape (m,)
        The stamps of the part and each signal's samples there: from its start, included, to its end, excluded
        but for the test's last part, whose end is the last stamp.
    """
    t = np.asarray(t_s, float)
    lo = int(np.searchsorted(t, span.start_s, side="left"))
    hi = int(np.searchsorted(t, span.end_s, side="right" if span.end_s >= t[-1] else "left"))
    return (t[lo:hi], *(np.asarray(s, float)[lo:hi] for s in signals))


def fit_release(t_s: FloatArray, frame_vertical: FloatArray, head_vertical: FloatArray, span: ReleaseSpan,
                params: PantographParams, prior: InitialStatePrior | None,
                noise_scale: tuple[float, float] = (1.0, 1.0)) -> ReleaseFitted:
    """Reconstruct and identify one release of a test on its own stretch.

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        The recording's stamps, s.
    frame_vertical : ndarray of float, shape (n,)
        The frame's vertical specific force (gravity included), m/s^2.
    head_vertical : ndarray of float, shape (n,)
        The head's, m/s^2.
    span : ReleaseSpan
        The release and its part, on the clock of ``t_s``.
    params : PantographParams
        The model identified from.
    prior : InitialStatePrior or None
        The initial displacements the plan states; None: none.
    noise_scale : tuple of (float, float)
        As :func:`~.analysis.analyse_signals`.

    Returns
    -------
    ReleaseFitted
        The release reconstructed and identified; never raises for bad data: ``error`` says what failed.
    """
    t, f, h = cut(t_s, span, frame_vertical, head_vertical)
    if t.shape[0] < 64:
        return ReleaseFitted(span, error="too few samples in its part of the recording")
    try:
        rec = reconstruct(t, f, h, span.release_s, noise_scale)
    except AnalysisError as exc:
        return _unsettled(t, f, h, span, params, prior, str(exc), noise_scale)
    if span.number > 1 and rec.hold_s <= 0:
        return ReleaseFitted(span, rec, error="no quiet hold before it: it did not start from rest (settle longer "
                                              "after each release)")
    try:
        data = fit_data(rec)
        modes = try_identify_modes(rec, params, data)
        ident = identify(data, params, rec.initial_displacement_m, modes=modes, prior=prior)
    except (AnalysisError, np.linalg.LinAlgError, ValueError) as exc:
        return ReleaseFitted(span, rec, error=f"cannot identify the model from it: {exc}")
    return ReleaseFitted(span, rec, data, modes, ident)


def _unsettled(t_s: FloatArray, frame_vertical: FloatArray, head_vertical: FloatArray, span: ReleaseSpan,
               params: PantographParams, prior: InitialStatePrior | None, why: str,
               noise_scale: tuple[float, float] = (1.0, 1.0)) -> ReleaseFitted:
    """A release whose response had not died out by the end of its part, or that cannot be reconstructed otherwise.

    A lightly damped fault rings past the settle the healthy model needs: identified on the gravity level and noise
    of its hold, as a look at it is (:func:`~.early.early_fit_data`), without phase trajectories.
    """
    try:
        data = early_fit_data(t_s, frame_vertical, head_vertical, span.release_s, noise_scale=noise_scale)
        ident = identify(data, params, initial_displacement_guess(data, params), prior=prior)
    except (AnalysisError, np.linalg.LinAlgError, ValueError):
        return ReleaseFitted(span, error=why)
    return ReleaseFitted(span, None, data, None, ident,
                         note=f"not reconstructed ({why}): identified on its hold's gravity level and noise")


def identify_releases(fitted: Sequence[ReleaseFitted], params: PantographParams,
                      prior: InitialStatePrior | None) -> Identification:
    """The joint identification of the releases that were identified alone.

    Parameters
    ----------
    fitted : sequence of ReleaseFitted
        The releases, each identified alone or not.
    params : PantographParams
        The model identified from.
    prior : InitialStatePrior or None
        The initial displacements the plan states (each release's); None: none.

    Returns
    -------
    Identification
        The joint identification: shared parameters, each release's own initial state; the one release's own
        when only one was identified.

    Raises
    ------
    AnalysisError
        No release was identified, or the joint fit failed.
    """
    used = [r for r in fitted if r.identification is not None and r.data is not None]
    if not used:
        raise AnalysisError("no release could be identified")
    if len(used) == 1 and (alone := used[0].identification) is not None:
        return alone
    singles = [r.identification for r in used if r.identification is not None]
    datas = [r.data for r in used if r.data is not None]
    try:
        return identify_joint(datas, params, [s.initial_displacement_m for s in singles], singles,
                              [prior] * len(used))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise AnalysisError(f"cannot identify the model from the releases together: {exc}") from exc


def _summaries(fitted: Sequence[ReleaseFitted], joint: Identification | None, t0_s: float
               ) -> tuple[ReleaseSummary, ...]:
    used = [r for r in fitted if r.identification is not None]
    parts = {id(r): k for k, r in enumerate(used)}
    out = []
    for r in fitted:
        own = r.identification
        rec = r.reconstruction
        k = parts.get(id(r))
        part = joint.releases[k] if joint is not None and joint.releases and k is not None else None
        x0 = part.initial_displacement_m if part is not None else own.initial_displacement_m if own else None
        ratio = part.fit_ratio if part is not None else own.fit_ratio if own else None
        out.append(ReleaseSummary(
            r.span.number, r.span.release_s - t0_s, own is not None and joint is not None, r.error,
            rec.hold_s if rec else 0.0, rec.settle_s if rec else 0.0, x0, ratio,
            {name: float(getattr(own.params, name)) for name in FITTED} if own else {},
            {name: float(v) for name, v in zip(FITTED, own.relative_std, strict=True)} if own else {},
            own.initial_prior if own else ""))
    return tuple(out)


def analyse_releases(t_s: FloatArray, frame_vertical: FloatArray, head_vertical: FloatArray,
                     spans: Sequence[ReleaseSpan], params: PantographParams | None = None, source: str = "",
                     baseline: Baseline | None = None, early: bool = True,
                     prior: InitialStatePrior | None = None, noise_scale: tuple[float, float] = (1.0, 1.0)
                     ) -> AnalysisResult:
    """Judge a test of several releases (see the module docstring).

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        The recording's stamps, s.
    frame_vertical : ndarray of float, shape (n,)
        The frame's vertical specific force (gravity included), m/s^2.
    head_vertical : ndarray of float, shape (n,)
        The head's, m/s^2.
    spans : sequence of ReleaseSpan
        The releases and their parts, on the clock of ``t_s``, at least two.
    params : PantographParams, optional
        The model; None: the baseline's.
    source : str
        The recording, for the result.
    baseline : Baseline, optional
        What the test is judged against; None: the model baseline of ``params``.
    early : bool
        Whether to replay the early rule across the releases, to say when the verdict was decided.
    prior : InitialStatePrior, optional
        The initial displacements the plan states; None: none.
    noise_scale : tuple of (float, float)
        As :func:`~.analysis.analyse_signals`.

    Returns
    -------
    AnalysisResult
        The verdict of the test; never raises for bad data: UNKNOWN with the reason.

    Raises
    ------
    pantomon_core.errors.BaselineError
        A baseline of another rate or parameter set.
    """
    if baseline is None:
        baseline = model_baseline(params)
    if params is None:
        params = baseline.params
    baseline.check_fits(params=params)
    t = np.asarray(t_s, float)
    fitted = [fit_release(t, frame_vertical, head_vertical, span, params, prior, noise_scale) for span in spans]
    first = fitted[0]
    if not any(r.identification is not None for r in fitted):
        why = "; ".join(f"release {r.span.number}: {r.error}" for r in fitted)
        return AnalysisResult.unknown(f"cannot identify the model from any release of this test ({why})", source,
                                      baseline)
    baseline.check_fits(rate_hz=first.reconstruction.rate_hz if first.reconstruction is not None else
                        sample_rate(t))
    joint: Identification | None = None
    error = ""
    try:
        joint = identify_releases(fitted, params, prior)
    except AnalysisError as exc:
        error = str(exc)
    summaries = _summaries(fitted, joint, float(t[0]))
    evidence: dict[str, Any] = {"source": source, "baseline": baseline, "releases": summaries}
    if first.reconstruction is not None:
        phase = _first_release_features(first, params, baseline, joint)
        evidence |= {"reconstruction": phase.reconstruction, "reference": phase.reference, "dofs": phase.dofs,
                     "frequency_shift": phase.frequency_shift, "phase_plot_verdict": phase.index_test.verdict,
                     "index_test": phase.index_test}
    if joint is None:
        return AnalysisResult(verdict=Verdict.UNKNOWN, reason=f"cannot identify the model from this test: {error}",
                              **evidence)
    decision = decide(joint, baseline)
    used = [s for s in summaries if s.used]
    reason = decision.reason
    if decision.verdict != Verdict.UNKNOWN:
        reason += f"; {len(used) if len(used) > 1 else 'one'} of {len(spans)} releases judged together"
        notes = [f"release {s.number} left out: {s.note}" for s in summaries if not s.used]
        notes += [f"release {r.span.number} {r.note}" for r in fitted if r.note]
        if not all(r.reconstruction.settled for r in fitted if r.reconstruction is not None):
            notes.append("a release's part ends before its response died out")
        if first.reconstruction is None:
            notes.append("no phase plots: the first release was not reconstructed")
        if notes:
            reason += "; note: " + "; ".join(notes)
    decided: float | None = None
    decided_release: int | None = None
    if early and decision.verdict != Verdict.UNKNOWN:
        usable = [r.span for r in fitted if r.identification is not None]
        rule = replay_releases(t, frame_vertical, head_vertical, usable, params, baseline, noise_scale)
        if rule.firm is not None and rule.firm.key == decision.key:
            decided, decided_release = rule.firm.after_release_s, rule.firm.release
        else:
            decided = float(joint.releases[-1].window_s) if joint.releases else float(joint.window_s)
            decided_release = usable[-1].number
    return AnalysisResult(verdict=decision.verdict, reason=reason, identification=joint, decision=decision,
                          fault=decision.fault, decided_after_s=decided, decided_release=decided_release,
                          **evidence)


def _first_release_features(first: ReleaseFitted, params: PantographParams, baseline: Baseline,
                            joint: Identification | None) -> PhaseAnalysis:
    """The paper's features of the test's first release, its phase trajectories smoothed on the joint model."""
    rec = first.reconstruction
    if rec is None:
        raise AnalysisError("the test's first release has no reconstruction to take its features from")
    error = first.error or None
    own = joint.release(1) if joint is not None and joint.releases and first.identification is not None else \
        first.identification
    if own is not None and first.data is not None:
        try:
            rec = smoothed_reconstruction(rec, own, first.data)
        except (AnalysisError, np.linalg.LinAlgError, ValueError) as exc:
            error = str(exc)
    phase = phase_features(rec, params, baseline, first.modes, joint, error)
    return replace(phase, identification=joint)


__all__ = ["ReleaseFitted", "analyse_releases", "cut", "fit_release", "identify_releases"]
