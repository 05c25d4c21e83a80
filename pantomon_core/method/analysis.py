"""Judging one release test from its two accelerometers: the paper's method and the judgement a depot acts on.

The paper's method: the reconstruction of the phase trajectories (the Kalman/RTS smoother on the identified
model, :mod:`.smoother`), their reference points, pair distances and discrepancy indices against the healthy
model's response to the same test from the same initial state, with a healthy spread and the index test at the
baseline's false-alarm rate (:mod:`.phase_plot`), and the frequency-shift comparison (:mod:`.frequency_shift`).
They are reported beside the verdict.

The verdict itself comes from the model-based identification (:mod:`.identification`) judged against a
baseline's healthy spread at a stated false-alarm rate (:mod:`.judgement`); when it was decided
(``decided_after_s``) follows from the one decision rule of :mod:`.early`, replayed on the recording.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from pantomon_core.errors import AnalysisError
from pantomon_core.method.baseline import Baseline, model_baseline
from pantomon_core.method.early import RestLevels, replay
from pantomon_core.method.frequency_shift import ModeShift, mode_shifts, try_identify_modes
from pantomon_core.method.identification import Identification, fit_data, identify
from pantomon_core.method.judgement import Decision, decide
from pantomon_core.method.phase_plot import (
    PAIR_COUNT,
    DofResult,
    HealthySpread,
    IndexTest,
    index_test,
    phase_indices,
    reference_points,
)
from pantomon_core.method.reconstruction import DofTrajectory, InitialStatePrior, Reconstruction, reconstruct
from pantomon_core.method.smoother import smoothed_reconstruction
from pantomon_core.method.verdict import FaultEstimate, Verdict
from pantomon_core.model.lumped import state_matrix
from pantomon_core.model.params import FITTED, PantographParams
from pantomon_core.rig.plant import LinearPlant
from pantomon_core.typing import FloatArray


@dataclass(frozen=True)
class ReleaseSummary:
    """What one release of a test of several gave (:mod:`.releases`).

    Parameters
    ----------
    number : int
        The release's number, from 1.
    release_s : float
        Its instant, s from the recording's first sample.
    used : bool
        Whether it entered the joint identification.
    note : str
        Why not (empty when used), or what is to be said of it.
    hold_s : float
        Its quiet hold before the release, s (0: not found).
    settle_s : float
        When its response had died out, s from the release (0: not found).
    initial_displacement_m : tuple of (float, float) or None
        Its initial displacements (frame, head), m: the joint fit's, its own fit's when not used; None: not
        identified.
    fit_ratio : float or None
        Its samples' residual over their noise under the joint parameters (its own fit's when not used); None:
        not identified.
    params : dict of str to float
        Its own identification alone (c_p in N s/m, k_p and k_s in N/m, m_s in kg), for comparison.
    relative_std : dict of str to float
        Their relative 1-sigma.
    initial_state_prior : str
        What became of the plan's initial state in its own fit.
    """

    number: int
    release_s: float
    used: bool
    note: str = ""
    hold_s: float = 0.0
    settle_s: float = 0.0
    initial_displacement_m: tuple[float, float] | None = None
    fit_ratio: float | None = None
    params: dict[str, float] = field(default_factory=dict)
    relative_std: dict[str, float] = field(default_factory=dict)
    initial_state_prior: str = ""

    def as_dict(self) -> dict[str, Any]:
        """The release as the JSON results carry it.

        Returns
        -------
        dict of str to object
            Every field, ``number`` as ``release``.
        """
        return {"release": self.number, "release_s": self.release_s, "used": self.used, "note": self.note,
                "hold_s": self.hold_s, "settle_s": self.settle_s,
                "initial_displacement_m": None if self.initial_displacement_m is None else
                list(self.initial_displacement_m), "fit_ratio": self.fit_ratio, "params": dict(self.params),
                "relative_std": dict(self.relative_std), "initial_state_prior": self.initial_state_prior}


def json_finite(value: Any) -> Any:
    """A JSON value with every NaN or infinite number as None (JSON null).

    A figure that could not be computed, say a fit's uncertainty or a discrepancy against a healthy value of 0, must
    not make the whole result unwritable: JSON has no NaN nor infinity.

    Parameters
    ----------
    value : object
        Nested dicts, lists and tuples of numbers, strings and None.

    Returns
    -------
    object
        The same structure, each non-finite float replaced by None and each NumPy float by a float.

    Examples
    --------
    >>> json_finite({"z": float("inf"), "ok": [1.5, float("nan")]})
    {'z': None, 'ok': [1.5, None]}
    """
    if isinstance(value, dict):
        return {k: json_finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [json_finite(v) for v in value]
    if isinstance(value, tuple):
        return tuple(json_finite(v) for v in value)
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    return value


@dataclass(frozen=True, kw_only=True)
class AnalysisResult:
    """Everything ``pantomon analyse`` reports for one recording.

    Consistent by construction: an UNKNOWN result carries no fault and no decided time, a HEALTHY one no fault
    (:meth:`refused` turns a result into UNKNOWN).

    Parameters
    ----------
    verdict : Verdict
        The judgement.
    reason : str
        Why.
    source : str
        The recording (a bag's path, a live test's id).
    reconstruction : Reconstruction or None
        The test's phase trajectories; None: not reconstructed.
    reference : tuple of (DofTrajectory, DofTrajectory) or None
        The healthy model's response to the test (frame, head); None with no reconstruction.
    dofs : dict of str to DofResult
        The paper's features per DOF (``frame``, ``head``).
    frequency_shift : list of ModeShift
        Both modes identified against the healthy ones.
    identification : Identification or None
        The model fit; None: not identified.
    decision : Decision or None
        Its judgement against the baseline; None: not judged.
    fault : FaultEstimate or None
        The faulty component and how badly (DEGRADED, FAULTY); None else.
    decided_after_s : float or None
        How much response it took to decide, s from the release (the early decision's rule); None: not found.
    phase_plot_verdict : str or None
        The paper's detector (the index test at the baseline's false-alarm rate), for comparison.
    index_test : IndexTest or None
        Its details.
    baseline : Baseline or None
        What healthy looks like for this judgement.
    sensors : dict of str to object or None
        How the accelerometers were read and paired (their mounts, tilts, delays; shared stamps or resampled, their
        rates): :attr:`pantomon_core.io.validation.CleanRecording.sensors`.
    releases : tuple of ReleaseSummary
        A test of several releases (:mod:`.releases`): what each release gave (the features above are its first
        release's, the identification and the decision all releases'); empty for one release.
    decided_release : int or None
        A test of several releases: the release whose response ``decided_after_s`` counts from.

    Raises
    ------
    ValueError
        A result that contradicts itself (a fault on an UNKNOWN or HEALTHY one, a decided time on an UNKNOWN one,
        no fault on a DEGRADED or FAULTY one): a programming error, never a user's.
    """

    verdict: Verdict
    reason: str
    source: str = ""
    reconstruction: Reconstruction | None = None
    reference: tuple[DofTrajectory, DofTrajectory] | None = None
    dofs: dict[str, DofResult] = field(default_factory=dict)
    frequency_shift: list[ModeShift] = field(default_factory=list)
    identification: Identification | None = None
    decision: Decision | None = None
    fault: FaultEstimate | None = None
    decided_after_s: float | None = None
    phase_plot_verdict: str | None = None
    index_test: IndexTest | None = None
    baseline: Baseline | None = None
    sensors: dict[str, Any] | None = None
    releases: tuple[ReleaseSummary, ...] = ()
    decided_release: int | None = None

    def __post_init__(self) -> None:
        """Refuse a result that contradicts itself (see Raises)."""
        object.__setattr__(self, "verdict", Verdict(self.verdict))
        if self.verdict in (Verdict.UNKNOWN, Verdict.HEALTHY) and self.fault is not None:
            raise ValueError(f"a {self.verdict} result carries no fault")
        if self.verdict == Verdict.UNKNOWN and self.decided_after_s is not None:
            raise ValueError("an UNKNOWN result has no decided time")
        if self.verdict in (Verdict.DEGRADED, Verdict.FAULTY) and self.fault is None:
            raise ValueError(f"a {self.verdict} result names its fault")

    @classmethod
    def unknown(cls, reason: str, source: str = "", baseline: Baseline | None = None) -> AnalysisResult:
        """A recording that cannot be judged, and why.

        Parameters
        ----------
        reason : str
            Why.
        source : str
            The recording.
        baseline : Baseline, optional
            What it would have been judged against.

        Returns
        -------
        AnalysisResult
            UNKNOWN, with no evidence.
        """
        return cls(verdict=Verdict.UNKNOWN, reason=reason, source=source, baseline=baseline)

    def refused(self, reason: str) -> AnalysisResult:
        """The result turned into UNKNOWN.

        Parameters
        ----------
        reason : str
            Why it is refused.

        Returns
        -------
        AnalysisResult
            UNKNOWN with ``reason``: the evidence kept; the fault, the judgement and the decided time dropped.
        """
        return replace(self, verdict=Verdict.UNKNOWN, reason=reason, fault=None, decision=None, decided_after_s=None,
                       decided_release=None)

    def with_notes(self, notes: Sequence[str]) -> AnalysisResult:
        """The result with notes on its reason.

        Parameters
        ----------
        notes : sequence of str
            What was cleaned in the data, a sentence each.

        Returns
        -------
        AnalysisResult
            The result with ``; note: ...`` appended to its reason; itself when there are no notes.
        """
        return replace(self, reason=f"{self.reason}; note: {'; '.join(notes)}") if notes else self

    def as_dict(self) -> dict[str, Any]:
        """The result as JSON.

        Returns
        -------
        dict of str to object
            The JSON of ``pantomon analyse --json`` (and the ``analysis`` of a verdict message).
        """
        out: dict[str, Any] = {"bag": self.source, "verdict": str(self.verdict), "reason": self.reason,
                               "fault": self.fault.as_dict() if self.fault else None,
                               "decided_after_s": self.decided_after_s,
                               "dofs": {k: v.as_dict() for k, v in self.dofs.items()},
                               "frequency_shift": [m.as_dict() for m in self.frequency_shift],
                               "phase_plot_verdict": self.phase_plot_verdict,
                              "phase_plot": self.index_test.as_dict() if self.index_test else None}
        if self.identification is not None:
            i = self.identification
            out["identification"] = {
                "params": {k: getattr(i.params, k) for k in FITTED},
                "relative_std": {k: float(v) for k, v in zip(FITTED, i.relative_std, strict=True)},
                "relative_cov": [[float(x) for x in row] for row in np.asarray(i.relative_cov, float)]
                if np.all(np.isfinite(i.relative_cov)) else None,
                "z": dict(self.decision.z) if self.decision else {},
                "threshold": self.decision.threshold if self.decision else None,
                "threshold_of": self.decision.threshold_of if self.decision else "",
                "thresholds": dict(self.decision.thresholds) if self.decision else {},
                "joint_t2": self.decision.statistic if self.decision else None,
                "joint_t2_threshold": self.decision.statistic_threshold if self.decision else None,
                "fit_ratio": i.fit_ratio, "window_s": i.window_s,
            }
            if i.releases:
                out["identification"]["releases"] = len(i.releases)
        if self.releases:
            out["decided_release"] = self.decided_release
            out["releases"] = [r.as_dict() for r in self.releases]
        if self.baseline is not None:
            out["baseline"] = self.baseline.summary()
        if self.reconstruction is not None:
            r = self.reconstruction
            out["test"] = {"release_s": r.release_time_s, "release_detected": r.release_detected,
                           "hold_s": r.hold_s, "settle_s": r.settle_s, "rate_hz": r.rate_hz,
                           "initial_displacement_m": list(r.initial_displacement_m),
                           "noise_std_mps2": list(r.noise_std_mps2), "reconstruction": r.method,
                           "initial_state_prior": self.identification.initial_prior if self.identification else ""}
        if self.sensors is not None:
            out["sensors"] = self.sensors
        finite: dict[str, Any] = json_finite(out)
        return finite


def reference_response(params: PantographParams, initial_displacement_m: tuple[float, float], t_s: FloatArray
                       ) -> tuple[DofTrajectory, DofTrajectory]:
    """The model's free response from rest at some displacements.

    Parameters
    ----------
    params : PantographParams
        The model.
    initial_displacement_m : tuple of (float, float)
        The displacements at the release (frame, head), m.
    t_s : ndarray of float, shape (n,)
        The times, s, uniform from 0.

    Returns
    -------
    tuple of (DofTrajectory, DofTrajectory)
        The frame's and the head's response at ``t_s``.
    """
    dt = float(t_s[1] - t_s[0])
    plant = LinearPlant(params, dt, initial_state=np.array([*initial_displacement_m, 0.0, 0.0]))
    states, accels = plant.advance(np.zeros(t_s.shape[0], np.int8), np.zeros((t_s.shape[0], 3)))
    return (DofTrajectory(t_s, states[:, 0], states[:, 2], accels[:, 0]),
            DofTrajectory(t_s, states[:, 1], states[:, 3], accels[:, 1]))


SENSITIVITY_STEP = 1e-3
"""The relative step of each parameter for the pair distances' sensitivities (finite differences)."""


def _turning_displacements(params: PantographParams, initial_displacement_m: tuple[float, float], dof: int,
                           t_guess: FloatArray) -> FloatArray:
    """The displacements of one DOF at its zero-velocity instants near ``t_guess`` (s) in the model's free response.

    From rest at the initial displacements: the closed-form response ``z(t) = V exp(lambda t) V^-1 z0``, each
    instant refined by Newton's steps on the velocity.
    """
    lam, vec = np.linalg.eig(state_matrix(params))
    coef = np.linalg.solve(vec, np.array([*initial_displacement_m, 0.0, 0.0]))
    t = np.asarray(t_guess, float).copy()
    for _ in range(3):
        e = np.exp(np.outer(t, lam)) * coef
        v = np.real(e @ vec[2 + dof])
        a = np.real((e * lam) @ vec[2 + dof])
        t -= np.where(a != 0, v / np.where(a != 0, a, 1.0), 0.0)
    return np.asarray(np.real((np.exp(np.outer(t, lam)) * coef) @ vec[dof]))


def pair_sensitivities(params: PantographParams, initial_displacement_m: tuple[float, float],
                       reference: tuple[DofTrajectory, DofTrajectory]) -> dict[str, FloatArray]:
    """The sensitivities of the healthy pair distances to the parameters.

    Parameters
    ----------
    params : PantographParams
        The healthy model.
    initial_displacement_m : tuple of (float, float)
        The displacements at the release (frame, head), m.
    reference : tuple of (DofTrajectory, DofTrajectory)
        The model's response from them (:func:`reference_response`).

    Returns
    -------
    dict of str to ndarray of float, shape (pairs, 4)
        Per DOF (``frame``, ``head``), the derivative of the logarithm of each of its first
        :data:`~.phase_plot.PAIR_COUNT` pair distances in the logarithms of c_p, k_p, k_s and m_s.

    Notes
    -----
    By finite differences of :data:`SENSITIVITY_STEP`: the turning points of the model's response from the same
    state, found in closed form near the reference's.
    """
    out: dict[str, FloatArray] = {}
    for dof, (name, traj) in enumerate(zip(("frame", "head"), reference, strict=True)):
        points = reference_points(traj, name)[:2 * PAIR_COUNT]
        pairs = len(points) // 2
        if pairs == 0:
            out[name] = np.zeros((0, len(FITTED)))
            continue
        times = np.array([p.t_s for p in points[:2 * pairs]])

        def distances(p: PantographParams, times: FloatArray = times, dof: int = dof) -> FloatArray:
            x = _turning_displacements(p, initial_displacement_m, dof, times)
            return np.asarray(np.abs(x[1::2] - x[0::2]))

        base = distances(params)
        rows = np.empty((pairs, len(FITTED)))
        for k, name_k in enumerate(FITTED):
            moved = distances(params.replace(**{name_k: getattr(params, name_k) * np.exp(SENSITIVITY_STEP)}))
            with np.errstate(divide="ignore", invalid="ignore"):
                rows[:, k] = (np.log(moved) - np.log(base)) / SENSITIVITY_STEP
        finite = np.all(np.isfinite(rows), axis=1)
        out[name] = rows[:int(np.argmin(finite))] if not finite.all() else rows
    return out


@dataclass(frozen=True)
class PhaseAnalysis:
    """The paper's part of a test's analysis, with what it was found with, for the rest of the analysis.

    Parameters
    ----------
    reconstruction : Reconstruction
        The test's phase trajectories.
    reference : tuple of (DofTrajectory, DofTrajectory)
        The healthy model's response to the same test (frame, head).
    dofs : dict of str to DofResult
        The features of both DOFs.
    index_test : IndexTest
        The paper's index test.
    frequency_shift : list of ModeShift
        The modes identified against the healthy ones.
    identification : Identification or None
        The identification; None: it failed.
    identification_error : str or None
        Why it failed; None: it did not.
    """

    reconstruction: Reconstruction
    reference: tuple[DofTrajectory, DofTrajectory]
    dofs: dict[str, DofResult]
    index_test: IndexTest = field(default_factory=lambda: IndexTest("UNKNOWN", "not judged"))
    frequency_shift: list[ModeShift] = field(default_factory=list)
    identification: Identification | None = None
    identification_error: str | None = None


def healthy_params(baseline: Baseline) -> PantographParams:
    """The healthy model the phase plots are compared with.

    Parameters
    ----------
    baseline : Baseline
        What healthy looks like.

    Returns
    -------
    PantographParams
        The baseline's parameters at its healthy mean.
    """
    return baseline.params.replace(**{k: float(v) for k, v in baseline.param_mean.items()})


def phase_analysis(t_s: FloatArray, frame_vertical: FloatArray, head_vertical: FloatArray,
                   params: PantographParams, release_time_s: float | None = None,
                   baseline: Baseline | None = None, prior: InitialStatePrior | None = None,
                   noise_scale: tuple[float, float] = (1.0, 1.0)) -> PhaseAnalysis:
    """Reconstruct a release test's phase trajectories and compute the paper's features against the healthy model.

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        The stamps, s.
    frame_vertical : ndarray of float, shape (n,)
        The frame's vertical specific force (gravity included), m/s^2.
    head_vertical : ndarray of float, shape (n,)
        The head's, m/s^2.
    params : PantographParams
        The model identified from.
    release_time_s : float, optional
        The release instant on the stamps' clock, s, when a test event recorded it.
    baseline : Baseline, optional
        What healthy looks like; None: the model baseline of ``params``.
    prior : InitialStatePrior, optional
        The initial displacements the test's plan states (the identification fuses them when the data agree,
        :func:`~.identification.identify`).
    noise_scale : tuple of (float, float)
        Per DOF, the factor of the noise measured on a resampled accelerometer
        (:func:`~.reconstruction.reconstruct`); 1 for one not resampled.

    Returns
    -------
    PhaseAnalysis
        The trajectories, the features and the index test, with the identification or why it failed.

    Raises
    ------
    pantomon_core.errors.AnalysisError
        The data cannot support a reconstruction (:func:`~.reconstruction.reconstruct`).

    Notes
    -----
    The steps: the release, the rest and the gravity-free accelerations (:func:`reconstruct`); the two modes
    (:func:`~.frequency_shift.try_identify_modes`), the identification started from them; the Kalman/RTS smoother
    on the identified model (:func:`~.smoother.smoothed_reconstruction`: the integration's trajectories stay when
    the model cannot be identified); the healthy model's response from the smoothed initial state and its
    sensitivities; the pair features, their healthy spread (the baseline's variation and the identification's
    uncertainty) and the index test at the baseline's false-alarm rate.
    """
    if baseline is None:
        baseline = model_baseline(params)
    rec = reconstruct(t_s, frame_vertical, head_vertical, release_time_s, noise_scale)
    modes: list[tuple[float, float]] | None = None
    ident: Identification | None = None
    error: str | None = None
    try:
        data = fit_data(rec)
        modes = try_identify_modes(rec, params, data)
        ident = identify(data, params, rec.initial_displacement_m, modes=modes, prior=prior)
        rec = smoothed_reconstruction(rec, ident, data)
    except (AnalysisError, np.linalg.LinAlgError, ValueError) as exc:
        error = str(exc)
    return phase_features(rec, params, baseline, modes, ident, error)


def phase_features(rec: Reconstruction, params: PantographParams, baseline: Baseline,
                   modes: list[tuple[float, float]] | None, ident: Identification | None, error: str | None
                   ) -> PhaseAnalysis:
    """The paper's features of a reconstructed release.

    Parameters
    ----------
    rec : Reconstruction
        The release's trajectories (smoothed on ``ident``'s model when it was identified).
    params : PantographParams
        The model the modes are compared with.
    baseline : Baseline
        What healthy looks like.
    modes : list of (float, float) or None
        The modes found (each one's damped frequency, Hz, and damping ratio); None: none.
    ident : Identification or None
        The identification; None: it failed.
    error : str or None
        Why it failed; None: it did not.

    Returns
    -------
    PhaseAnalysis
        The healthy model's response from the release's initial state, the pair features, their healthy spread
        (the baseline's variation and ``ident``'s uncertainty) and the index test; the frequency shift of
        ``modes``.
    """
    healthy = healthy_params(baseline)
    x0 = rec.initial_displacement_m
    ref = reference_response(healthy, x0, rec.frame.t_s)
    covariance = baseline.predictive_covariance
    if ident is not None and np.all(np.isfinite(ident.relative_cov)):
        covariance = covariance + np.asarray(ident.relative_cov, float)
    spread = HealthySpread(pair_sensitivities(healthy, x0, ref), covariance, baseline.uncertainty_matrix)
    dofs = phase_indices(rec, ref, spread)
    return PhaseAnalysis(rec, ref, dofs, index_test(dofs, baseline.false_alarm_rate),
                         [] if modes is None else mode_shifts(modes, params), ident, error)


def analyse_signals(t_s: FloatArray, frame_vertical: FloatArray, head_vertical: FloatArray,
                    params: PantographParams | None = None, release_time_s: float | None = None,
                    source: str = "", baseline: Baseline | None = None, early: bool = True,
                    prior: InitialStatePrior | None = None, noise_scale: tuple[float, float] = (1.0, 1.0)
                    ) -> AnalysisResult:
    """Judge one release test from the vertical readings of the two accelerometers.

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        The stamps, s.
    frame_vertical : ndarray of float, shape (n,)
        The frame's vertical specific force (gravity included), m/s^2.
    head_vertical : ndarray of float, shape (n,)
        The head's, m/s^2.
    params : PantographParams, optional
        The healthy parameter set; None: the baseline's, else the paper's.
    release_time_s : float, optional
        The release instant on the stamps' clock, s, when a test event recorded it.
    source : str
        The recording, for the result.
    baseline : Baseline, optional
        What healthy looks like; None: the model with 2 % unit spread.
    early : bool
        Also find when the verdict was decided (``decided_after_s``: the early decision's rule replayed).
    prior : InitialStatePrior, optional
        The initial displacements the test's plan states (its start event), with their uncertainty.
    noise_scale : tuple of (float, float)
        Per DOF, the factor of the noise measured on a resampled accelerometer
        (:func:`~.reconstruction.reconstruct`); 1 for one not resampled.

    Returns
    -------
    AnalysisResult
        The judgement and its evidence; never raises for bad data: verdict ``UNKNOWN`` and the reason.

    Raises
    ------
    pantomon_core.errors.BaselineError
        The baseline was made for another sample rate or parameter set.
    """
    if baseline is None:
        baseline = model_baseline(params)
    if params is None:
        params = baseline.params
    baseline.check_fits(params=params)
    try:
        phase = phase_analysis(t_s, frame_vertical, head_vertical, params, release_time_s, baseline, prior,
                               noise_scale)
    except AnalysisError as exc:
        return AnalysisResult.unknown(str(exc), source, baseline)
    rec = phase.reconstruction
    baseline.check_fits(rate_hz=rec.rate_hz)
    evidence: dict[str, Any] = {"source": source, "reconstruction": rec, "reference": phase.reference,
                                "dofs": phase.dofs, "frequency_shift": phase.frequency_shift,
                                "phase_plot_verdict": phase.index_test.verdict, "index_test": phase.index_test,
                                "baseline": baseline}
    ident = phase.identification
    if ident is None:
        return AnalysisResult(verdict=Verdict.UNKNOWN,
                              reason=f"cannot identify the model from this response: {phase.identification_error}",
                              **evidence)
    decision = decide(ident, baseline)
    reason = decision.reason
    if not rec.settled and decision.verdict != Verdict.UNKNOWN:
        reason += "; note: the recording ends before the response died out"
    decided = None
    if early and decision.verdict != Verdict.UNKNOWN:
        decided = decided_after(t_s, frame_vertical, head_vertical, rec, params, baseline, decision, ident,
                                noise_scale)
    return AnalysisResult(verdict=decision.verdict, reason=reason, identification=ident, decision=decision,
                          fault=decision.fault, decided_after_s=decided, **evidence)


def decided_after(t_s: FloatArray, frame_vertical: FloatArray, head_vertical: FloatArray, rec: Reconstruction,
                  params: PantographParams, baseline: Baseline, final: Decision, final_ident: Identification,
                  noise_scale: tuple[float, float] = (1.0, 1.0)) -> float:
    """How much response it took to decide the final verdict.

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        The stamps, s.
    frame_vertical : ndarray of float, shape (n,)
        The frame's vertical specific force (gravity included), m/s^2.
    head_vertical : ndarray of float, shape (n,)
        The head's, m/s^2.
    rec : Reconstruction
        The test's reconstruction.
    params : PantographParams
        The model.
    baseline : Baseline
        What healthy looks like.
    final : Decision
        The final verdict.
    final_ident : Identification
        The final identification.
    noise_scale : tuple of (float, float)
        Per DOF, the factor of the noise measured on a resampled accelerometer
        (:func:`~.reconstruction.reconstruct`); 1 for one not resampled.

    Returns
    -------
    float
        The window at which the early decision's rule (:func:`pantomon_core.method.early.replay`) made the same
        verdict firm, else the whole window the final identification fitted (decided only at the end), s from the
        release.
    """
    t = np.asarray(t_s, float)
    release = float(t[0]) + rec.release_time_s
    rest = None if rec.hold_s > 0 else RestLevels(rec.rest_level_mps2, rec.noise_std_mps2)
    rule = replay(t, frame_vertical, head_vertical, release, params, baseline, rest, noise_scale)
    if rule.firm is not None and rule.firm.key == final.key:
        return rule.firm.after_release_s
    return float(final_ident.window_s)


__all__ = ["AnalysisResult", "PhaseAnalysis", "ReleaseSummary", "analyse_signals", "decided_after", "healthy_params",
           "json_finite", "pair_sensitivities", "phase_analysis", "phase_features", "reference_response"]
