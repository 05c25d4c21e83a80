"""Identification of the model's parameters from a release test's accelerations.

The free response from rest at ``(x_p0, x_s0)`` is, with the state matrix ``A = V diag(lambda) V^-1``,
``a(t) = Re[(A V)_acc diag(exp(lambda t)) V^-1 z0]``. It is fitted (``scipy.optimize.least_squares``) to
both DOFs' gravity-free accelerations, low-passed at 20 Hz (zero phase) and decimated to 50 Hz, where the
pantograph's content (< 10 Hz) is intact and the samples' noise is nearly independent. Unknowns: ``c_p,
k_p, k_s, m_s`` (``m_p`` fixed: with it the four are identifiable from a free response), the initial
displacements, a residual bias per DOF and the release instant. The parameter covariance is
``sigma^2 (J^T J)^-1`` with the noise ``sigma`` measured at rest; the fit ratio (residual RMS over that
noise) tells whether the linear model explains the response at all (friction and free play leave a
structured residual).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares
from scipy.signal import butter, sosfiltfilt

from pantomon_core.errors import AnalysisError
from pantomon_core.method.reconstruction import Reconstruction
from pantomon_core.model.lumped import state_matrix
from pantomon_core.model.params import FITTED, PantographParams

FloatArray = npt.NDArray[np.float64]

FIT_RATE_HZ = 50.0
FIT_LOWPASS_HZ = 20.0
SKIP_AFTER_RELEASE_S = 0.02
"""The anti-alias filter smears the release step over a few milliseconds: left out of the fit."""
NOISE_FLOOR_RELATIVE = 3e-3
"""Noise floor relative to the peak acceleration (a noise-free simulation still has round-off)."""


@dataclass(frozen=True)
class FitData:
    """Decimated accelerations of both DOFs from the release: ``t_s`` (n,), ``accel_mps2`` (n, 2),
    and the per-DOF noise standard deviation of these samples, m/s^2."""

    t_s: FloatArray
    accel_mps2: FloatArray
    noise_std_mps2: FloatArray


@dataclass(frozen=True)
class Identification:
    """The fitted parameters with their statistical uncertainty.

    Attributes:
        params: the identified parameter set (m_p and c_s as given).
        relative_std: 1-sigma relative uncertainty of c_p, k_p, k_s, m_s (noise alone), shape (4,).
        relative_cov: their covariance, relative, shape (4, 4).
        initial_displacement_m: fitted (x_p0, x_s0).
        fit_ratio: RMS of the normalised residual (1 when the model explains the data down to the noise).
        window_s: the length of response fitted, s from the release.
        samples: number of fitted samples per DOF.
        solution: the fit's solution vector (log-parameters, scaled displacements, biases, release shift): the
            warm start of a later fit of the same test (``identify(..., start=solution)``).
    """

    params: PantographParams
    relative_std: FloatArray
    relative_cov: FloatArray
    initial_displacement_m: tuple[float, float]
    fit_ratio: float
    window_s: float
    samples: int
    solution: tuple[float, ...] = ()



CONTINUATION_S = 5.0
RELEASE_SHIFT_UNIT_S = 1e-3
"""The release instant is fitted too (a shift in ms): detected from sampled data it is off by a fraction of a
sample, which at 100 Hz is enough to leave a residual the model would otherwise be blamed for."""
RETRY_FIT_RATIO = 1.2
RESTARTS = ((0.1, 1.0, 1.0, 1.0), (0.3, 1.0, 1.0, 1.0), (1.0, 0.5, 1.0, 1.0), (1.0, 1.0, 0.5, 1.0),
            (1.0, 1.0, 1.0, 0.7), (1.0, 1.0, 1.0, 1.4))
"""Relative (c_p, k_p, k_s, m_s) starting points tried when the first fit leaves a large residual."""


def _ratio(fit: Any) -> float:
    dof = max(1, fit.fun.size - fit.x.size)
    return float(np.sqrt(np.sum(fit.fun ** 2) / dof))


def fit_data(rec: Reconstruction) -> FitData:
    """The accelerations the fit uses, from a reconstruction (gravity and bias already removed)."""
    return fit_samples(rec.frame.t_s, np.column_stack([rec.frame.a_mps2, rec.head.a_mps2]),
                       np.asarray(rec.noise_std_mps2, float), rec.rate_hz)


def fit_samples(t_s: FloatArray, accel_mps2: FloatArray, noise_std_mps2: FloatArray, rate_hz: float,
                drop_end_s: float = 0.0) -> FitData:
    """The fit's samples from gravity-free accelerations after the release.

    Args:
        t_s: stamps from the release, s, shape (n,); accel_mps2: both DOFs, m/s^2, shape (n, 2).
        noise_std_mps2: per-sample white-noise std of each DOF at ``rate_hz``, shape (2,).
        drop_end_s: leave out this much of the end (where the zero-phase filter has no future samples: a
            response cut while still moving), s.
    """
    rate = rate_hz
    step = max(1, round(rate / FIT_RATE_HZ))
    cutoff = min(FIT_LOWPASS_HZ, 0.4 * rate / step * 2.0, 0.45 * rate)
    sos = butter(4, cutoff, fs=rate, output="sos")
    raw = np.asarray(accel_mps2, float)
    if raw.shape[0] < 64:
        raise AnalysisError("too little response to identify the parameters")
    filtered = sosfiltfilt(sos, raw, axis=0, padtype="even")
    skip = int(np.ceil(SKIP_AFTER_RELEASE_S * rate))
    keep = raw.shape[0] - int(np.ceil(drop_end_s * rate))
    t = np.asarray(t_s, float)[skip:keep:step]
    y = filtered[skip:keep:step]
    if t.shape[0] < 20:
        raise AnalysisError("too little response to identify the parameters")
    # noise of the filtered samples: white input noise sigma through the low-pass
    sigma = np.asarray(noise_std_mps2, float) * np.sqrt(min(1.0, 2.0 * cutoff / rate))
    floor = NOISE_FLOOR_RELATIVE * np.max(np.abs(y), axis=0)
    return FitData(t, y, np.maximum(sigma, np.maximum(floor, 1e-12)))


def free_response_accel(params: PantographParams, x0: tuple[float, float], t_s: FloatArray) -> FloatArray:
    """Accelerations (n, 2) of the free response from rest at ``x0`` (m), at times ``t_s`` (s)."""
    a = state_matrix(params)
    lam, vec = np.linalg.eig(a)
    z0 = np.array([x0[0], x0[1], 0.0, 0.0])
    coef = np.linalg.solve(vec, z0)
    out = (a @ vec)[2:]  # (2, 4)
    if np.all(np.abs(lam.imag) > 0) and np.count_nonzero(lam.imag > 0) == 2:
        # two complex-conjugate pairs: the conjugates add the complex conjugate, so keep one of each x 2
        upper = lam.imag > 0
        e = np.exp(np.outer(t_s, lam[upper])) * coef[upper]
        return np.asarray(2.0 * np.real(e @ out[:, upper].T), float)
    e = np.exp(np.outer(t_s, lam)) * coef  # (n, 4)
    return np.real(e @ out.T)


def identify(data: FitData, guess: PantographParams, x0_guess: tuple[float, float],
             t_max_s: float | None = None, start: Sequence[float] | None = None) -> Identification:
    """Fit c_p, k_p, k_s, m_s, the initial displacements and a bias per DOF to the accelerations.

    Args:
        data: from :func:`fit_data`.
        guess: the starting parameters (the healthy model); m_p and c_s are kept.
        x0_guess: starting initial displacements (the reconstruction's), m.
        t_max_s: fit only the response up to this time from the release (early verdicts).
        start: a previous fit's ``Identification.solution`` to start from (warm start).
    """
    use = data.t_s <= (t_max_s if t_max_s is not None else np.inf)
    t = data.t_s[use]
    y = data.accel_mps2[use]
    if t.shape[0] < 20:
        raise AnalysisError("too little response to identify the parameters")
    w = 1.0 / data.noise_std_mps2
    ref = np.array([getattr(guess, k) for k in FITTED])
    x_scale = max(abs(x0_guess[0]), abs(x0_guess[1]), 1e-4)

    def unpack(theta: FloatArray) -> tuple[PantographParams, tuple[float, float], FloatArray]:
        values = ref * np.exp(np.clip(theta[:4], -6.0, 6.0))  # within a factor 400 of the guess
        p = guess.replace(**{k: float(v) for k, v in zip(FITTED, values, strict=True)})
        return p, (float(theta[4] * x_scale), float(theta[5] * x_scale)), theta[6:8] * data.noise_std_mps2

    def release_shift_s(theta: FloatArray) -> float:
        return float(theta[8]) * RELEASE_SHIFT_UNIT_S

    def residual(theta: FloatArray, n_use: int | None = None) -> FloatArray:
        tt = t if n_use is None else t[:n_use]
        yy = y if n_use is None else y[:n_use]
        try:
            p, x0, bias = unpack(theta)
        except ValueError:
            return np.full(yy.size, 1e6)
        with np.errstate(over="ignore", invalid="ignore"):
            model = free_response_accel(p, x0, tt - release_shift_s(theta)) + bias
            r = ((model - yy) * w).ravel()
        return np.asarray(np.where(np.isfinite(r), r, 1e6))

    def solve(theta_start: FloatArray, mask: npt.NDArray[np.bool_] | None = None) -> Any:
        if mask is None:
            return least_squares(residual, theta_start, method="trf", x_scale="jac", max_nfev=200)
        n_mask = int(np.count_nonzero(mask))  # the mask is a leading stretch of the samples

        def part(theta: FloatArray) -> FloatArray:
            return residual(theta, n_mask)

        return least_squares(part, theta_start, method="trf", x_scale="jac", max_nfev=200)

    theta0 = np.asarray(start, float) if start is not None else np.array(
        [0.0, 0.0, 0.0, 0.0, x0_guess[0] / x_scale, x0_guess[1] / x_scale, 0.0, 0.0, 0.0])
    if start is None and t[-1] > 2 * CONTINUATION_S:
        # a long, lightly damped response has local minima a phase away: fit the first seconds first
        theta0 = solve(theta0, t <= CONTINUATION_S).x
    fit = solve(theta0)
    if _ratio(fit) > RETRY_FIT_RATIO and start is None:
        # before calling the response nonlinear, make sure no other start explains it linearly
        for factors in RESTARTS:
            trial = np.array([*np.log(factors), x0_guess[0] / x_scale, x0_guess[1] / x_scale, 0.0, 0.0, 0.0])
            trial = solve(solve(trial, t <= CONTINUATION_S).x)
            if trial.cost < fit.cost:
                fit = trial
    p, x0, _ = unpack(fit.x)
    j = fit.jac
    ratio = _ratio(fit)
    try:
        cov = np.linalg.inv(j.T @ j)
    except np.linalg.LinAlgError:
        cov = np.full((fit.x.size, fit.x.size), np.inf)
    # log-parameters: their covariance is the relative covariance of the parameters
    rel_cov = cov[:4, :4]
    rel_std = np.sqrt(np.clip(np.diag(rel_cov), 0.0, None))
    return Identification(p, rel_std, rel_cov, x0, ratio, float(t[-1]), int(t.shape[0]),
                          tuple(float(v) for v in fit.x))
