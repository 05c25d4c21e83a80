"""Judging one release test: the paper's method and the judgement a depot acts on.

The paper's method: reconstruction, reference points, pair distances and discrepancy indices against the
healthy model's response to the same test, and the frequency-shift comparison. They are reported, with the
paper's plain index test (``phase_plot_verdict``: a discrepancy of the first ``PAIR_COUNT`` pairs over
``DISCREPANCY_THRESHOLD_PERCENT``).

The verdict itself comes from the model-based identification (:mod:`pantomon_core.method.identification`)
judged against a baseline's healthy spread at a stated false-alarm rate (:mod:`pantomon_core.method.judgement`),
and is decided early: the fit is repeated on the response up to ``t`` for ``t`` every ``LOOK_STEP_S``
after the release, and ``decided_after_s`` is the first look from which three consecutive looks agree
with the final verdict (type included).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares
from scipy.signal import butter, sosfiltfilt

from pantomon_core.errors import AnalysisError
from pantomon_core.method.baseline import Baseline, model_baseline
from pantomon_core.method.identification import FITTED, Identification, fit_data, identify
from pantomon_core.method.judgement import Decision, FaultEstimate, decide
from pantomon_core.method.reconstruction import (
    DofTrajectory,
    Reconstruction,
    ReferencePoint,
    pair_distances,
    reconstruct,
    reference_points,
)
from pantomon_core.model.lumped import modal_analysis, state_matrix
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.plant import LinearPlant

FloatArray = npt.NDArray[np.float64]

DISCREPANCY_THRESHOLD_PERCENT = 10.0
"""A pair whose phase-plot distance differs from the healthy model's by more than this is a fault."""
PAIR_COUNT = 3
"""How many of the first pairs (A-B, C-D, E-F) of each DOF enter the verdict."""
IDENT_RATE_HZ = 50.0
LOOK_STEP_S = 0.5
FIRST_LOOK_S = 1.0
LAST_LOOK_S = 20.0
CONFIRMING_LOOKS = 3


@dataclass(frozen=True)
class DofResult:
    """Indices of one DOF: reference points, pair distances and discrepancy against the reference."""

    reference_points: list[ReferencePoint]
    pair_distances_m: list[float]
    reference_pair_distances_m: list[float]
    discrepancy_percent: list[float]

    def as_dict(self) -> dict[str, Any]:
        return {
            "reference_points": [{"label": p.label, "t_s": p.t_s, "x_m": p.x_m, "v_mps": p.v_mps}
                                 for p in self.reference_points],
            "pair_distances_m": self.pair_distances_m,
            "reference_pair_distances_m": self.reference_pair_distances_m,
            "discrepancy_percent": self.discrepancy_percent,
        }


@dataclass(frozen=True)
class ModeShift:
    """An identified mode against the reference."""

    damped_frequency_hz: float
    damping_ratio: float
    reference_damped_frequency_hz: float
    reference_damping_ratio: float

    @property
    def shift_percent(self) -> float:
        return 100.0 * (self.damped_frequency_hz - self.reference_damped_frequency_hz) / \
            self.reference_damped_frequency_hz

    def as_dict(self) -> dict[str, float]:
        return {"damped_frequency_hz": self.damped_frequency_hz, "damping_ratio": self.damping_ratio,
                "reference_damped_frequency_hz": self.reference_damped_frequency_hz,
                "reference_damping_ratio": self.reference_damping_ratio, "shift_percent": self.shift_percent}


@dataclass(frozen=True)
class AnalysisResult:
    """Everything ``pantomon analyse`` reports for one recording."""

    verdict: str
    reason: str
    reconstruction: Reconstruction | None = None
    reference: tuple[DofTrajectory, DofTrajectory] | None = None
    dofs: dict[str, DofResult] = field(default_factory=dict)
    frequency_shift: list[ModeShift] = field(default_factory=list)
    source: str = ""
    fault: FaultEstimate | None = None
    decided_after_s: float | None = None
    identification: Identification | None = None
    decision: Decision | None = None
    phase_plot_verdict: str | None = None
    baseline: Baseline | None = None

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"bag": self.source, "verdict": self.verdict, "reason": self.reason,
                               "fault": self.fault.as_dict() if self.fault else None,
                               "decided_after_s": self.decided_after_s,
                               "dofs": {k: v.as_dict() for k, v in self.dofs.items()},
                               "frequency_shift": [m.as_dict() for m in self.frequency_shift],
                               "phase_plot_verdict": self.phase_plot_verdict}
        if self.identification is not None:
            i = self.identification
            out["identification"] = {
                "params": {k: getattr(i.params, k) for k in FITTED},
                "relative_std": {k: float(v) for k, v in zip(FITTED, i.relative_std, strict=True)},
                "z": dict(self.decision.z) if self.decision else {},
                "threshold": self.decision.threshold if self.decision else None,
                "fit_ratio": i.fit_ratio, "window_s": i.window_s,
            }
        if self.baseline is not None:
            out["baseline"] = self.baseline.summary()
        if self.reconstruction is not None:
            r = self.reconstruction
            out["test"] = {"release_s": r.release_time_s, "release_detected": r.release_detected,
                           "hold_s": r.hold_s, "settle_s": r.settle_s, "rate_hz": r.rate_hz,
                           "initial_displacement_m": list(r.initial_displacement_m),
                           "noise_std_mps2": list(r.noise_std_mps2)}
        return out


def reference_response(params: PantographParams, initial_displacement_m: tuple[float, float], t_s: FloatArray
                       ) -> tuple[DofTrajectory, DofTrajectory]:
    """The model's free response from rest at the given displacements, at times ``t_s`` (uniform, from 0)."""
    dt = float(t_s[1] - t_s[0])
    plant = LinearPlant(params, dt, initial_state=np.array([*initial_displacement_m, 0.0, 0.0]))
    states, accels = plant.advance(np.zeros(t_s.shape[0], np.int8), np.zeros((t_s.shape[0], 3)))
    return (DofTrajectory(t_s, states[:, 0], states[:, 2], accels[:, 0]),
            DofTrajectory(t_s, states[:, 1], states[:, 3], accels[:, 1]))


def _velocity_noise(rec: Reconstruction, traj: DofTrajectory) -> float:
    """Velocity jitter from the acceleration noise over a few samples (m/s): crossings closer than that
    to the previous one are noise."""
    return float(max(rec.noise_std_mps2) / rec.rate_hz * np.sqrt(rec.rate_hz * 0.05))


def discrepancy(measured: list[float], reference: list[float]) -> list[float]:
    """|d_measured - d_reference| / d_reference x 100 for the pairs both have."""
    return [abs(m - r) / r * 100.0 for m, r in zip(measured, reference, strict=False) if r > 0]


def identify_modes(rec: Reconstruction, guess: PantographParams) -> list[tuple[float, float]]:
    """Damped frequency (Hz) and damping ratio of the two modes, fitted to both DOFs' accelerations.

    Variable projection: for trial poles the modal amplitudes of each DOF are linear (least squares); the
    poles are found by ``scipy.optimize.least_squares`` from the reference model's as first guess.
    """
    rate = rec.rate_hz
    t = rec.frame.t_s
    skip = int(np.ceil(0.02 * rate))  # the anti-alias smear of the release step
    sos = butter(4, min(0.4 * IDENT_RATE_HZ, 0.4 * rate), fs=rate, output="sos")
    step = max(1, round(rate / IDENT_RATE_HZ))
    y = np.column_stack([sosfiltfilt(sos, d.a_mps2, padtype="even") for d in (rec.frame, rec.head)])
    y = y[skip::step]
    tt = t[skip::step]
    if tt.shape[0] < 20:
        raise AnalysisError("too little response to identify the modes")
    modes0 = modal_analysis(guess).modes
    p0 = np.array([v for m in modes0 for v in (-m.pole.real, m.pole.imag)])

    def basis(p: FloatArray) -> FloatArray:
        cols = []
        for k in range(0, p.shape[0], 2):
            env = np.exp(-p[k] * tt)
            cols += [env * np.cos(p[k + 1] * tt), env * np.sin(p[k + 1] * tt)]
        return np.column_stack(cols)

    def residual(p: FloatArray) -> FloatArray:
        b = basis(p)
        coef, *_ = np.linalg.lstsq(b, y, rcond=None)
        return np.asarray((b @ coef - y).ravel())

    scale = float(np.max(np.abs(y))) or 1.0
    fit = least_squares(lambda p: residual(p) / scale, p0, x_scale=np.abs(p0), method="lm")
    out = []
    for k in range(0, fit.x.shape[0], 2):
        sigma, wd = float(fit.x[k]), abs(float(fit.x[k + 1]))
        out.append((wd / (2 * np.pi), sigma / float(np.hypot(sigma, wd))))
    out.sort()
    return out


def analyse_signals(t_s: FloatArray, frame_vertical: FloatArray, head_vertical: FloatArray,
                    params: PantographParams | None = None, release_time_s: float | None = None,
                    source: str = "", baseline: Baseline | None = None, early: bool = True) -> AnalysisResult:
    """Judge one release test from the vertical readings of the two accelerometers.

    Args:
        t_s: stamps, s; frame_vertical, head_vertical: vertical specific force, m/s^2 (shape (n,)).
        params: the healthy parameter set (default: the baseline's, else the paper's).
        release_time_s: the release instant on the stamps' clock, when a test event recorded it.
        baseline: what healthy looks like (default: the model with 2 % unit spread).
        early: also find when the verdict became firm (``decided_after_s``).

    Never raises for bad data: an :class:`AnalysisResult` with verdict ``UNKNOWN`` and the reason.

    Raises:
        BaselineError: the baseline was made for another sample rate or parameter set.
    """
    if baseline is None:
        baseline = model_baseline(params)
    if params is None:
        params = baseline.params
    baseline.check_fits(params=params)
    try:
        rec = reconstruct(t_s, frame_vertical, head_vertical, release_time_s)
    except AnalysisError as exc:
        return AnalysisResult("UNKNOWN", str(exc), source=source, baseline=baseline)
    baseline.check_fits(rate_hz=rec.rate_hz)
    ref = reference_response(params, rec.initial_displacement_m, rec.frame.t_s)
    dofs: dict[str, DofResult] = {}
    for name, meas, model in (("frame", rec.frame, ref[0]), ("head", rec.head, ref[1])):
        pts = reference_points(meas, name, noise_std_mps=_velocity_noise(rec, meas))
        ref_pts = reference_points(model, name)
        d = pair_distances(pts)
        d_ref = pair_distances(ref_pts)
        dofs[name] = DofResult(pts, d, d_ref, discrepancy(d, d_ref))
    shifts: list[ModeShift] = []
    try:
        identified = identify_modes(rec, params)
        for (fd, zeta), m in zip(identified, modal_analysis(params).modes, strict=False):
            shifts.append(ModeShift(fd, zeta, m.damped_frequency_hz, m.damping_ratio))
    except (AnalysisError, np.linalg.LinAlgError, ValueError):
        shifts = []
    phase_verdict, _ = _verdict(dofs)
    try:
        data = fit_data(rec)
        ident = identify(data, params, rec.initial_displacement_m)
    except (AnalysisError, np.linalg.LinAlgError, ValueError) as exc:
        return AnalysisResult("UNKNOWN", f"cannot identify the model from this response: {exc}", rec, ref, dofs,
                              shifts, source, phase_plot_verdict=phase_verdict, baseline=baseline)
    decision = decide(ident, baseline)
    reason = decision.reason
    if not rec.settled and decision.verdict != "UNKNOWN":
        reason += "; note: the recording ends before the response died out"
    decided = _decided_after(data, params, rec, baseline, decision, ident) if early else None
    return AnalysisResult(decision.verdict, reason, rec, ref, dofs, shifts, source, decision.fault, decided,
                          ident, decision, phase_verdict, baseline)


def _decided_after(data: Any, params: PantographParams, rec: Reconstruction, baseline: Baseline,
                   final: Decision, final_ident: Identification) -> float | None:
    """The first look (s after the release) from which CONFIRMING_LOOKS looks agree with the final verdict."""
    if final.verdict == "UNKNOWN":
        return None
    end = min(float(data.t_s[-1]), LAST_LOOK_S)
    looks = np.arange(FIRST_LOOK_S, end + 1e-9, LOOK_STEP_S)
    agree_run = 0
    start = None
    for t in looks:
        try:
            ident = identify(data, params, rec.initial_displacement_m, t_max_s=float(t), start=start)
            start = getattr(ident, "_theta", None)
            key = decide(ident, baseline).key
        except (AnalysisError, np.linalg.LinAlgError, ValueError):
            key = ("UNKNOWN", None)
        agree_run = agree_run + 1 if key == final.key else 0
        if agree_run >= CONFIRMING_LOOKS:
            return float(t)
    return float(final_ident.window_s)


def _verdict(dofs: dict[str, DofResult]) -> tuple[str, str]:
    usable = {k: v.discrepancy_percent[:PAIR_COUNT] for k, v in dofs.items()}
    if any(len(v) < PAIR_COUNT for v in usable.values()):
        short = ", ".join(f"{k} {len(v)}" for k, v in usable.items() if len(v) < PAIR_COUNT)
        return "UNKNOWN", (f"too few reference-point pairs to judge ({short}; {PAIR_COUNT} per DOF needed): "
                           "the response is too small for the noise, or the test was not a release")
    worst_dof, worst = max(((k, max(v)) for k, v in usable.items()), key=lambda kv: kv[1])
    if worst > DISCREPANCY_THRESHOLD_PERCENT:
        return "FAULTY", (f"phase-plot discrepancy {worst:.1f} % on the {worst_dof} DOF exceeds "
                          f"{DISCREPANCY_THRESHOLD_PERCENT:g} % (first {PAIR_COUNT} pairs)")
    return "HEALTHY", (f"phase-plot discrepancies within {DISCREPANCY_THRESHOLD_PERCENT:g} % "
                       f"(largest {worst:.1f} % on the {worst_dof} DOF, first {PAIR_COUNT} pairs)")


__all__ = ["AnalysisResult", "analyse_signals", "reference_response", "state_matrix"]
