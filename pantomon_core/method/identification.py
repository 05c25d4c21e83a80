"""Identification of the model's parameters from a release test's accelerations.

The free response from rest at ``(x_p0, x_s0)`` is, with the state matrix ``A = V diag(lambda) V^-1``,
``a(t) = Re[(A V)_acc diag(exp(lambda t)) V^-1 z0]``. It is fitted (Levenberg-Marquardt,
:mod:`pantomon_core.method.lsq`, with the exact Jacobian of :class:`_FreeResponseFit`) to both DOFs'
gravity-free accelerations, low-passed at 20 Hz (zero phase; pass band to 16 Hz, stop band from 24 Hz) and
decimated to 50 Hz, where the pantograph's content (< 10 Hz) is intact and the samples' noise is nearly
independent. Unknowns: ``c_p,
k_p, k_s, m_s`` (``m_p`` fixed: with it the four are identifiable from a free response), the initial
displacements, a residual bias per DOF and the release instant. The parameter covariance is
``sigma^2 (J^T J)^-1`` with the noise ``sigma`` measured at rest; the fit ratio (residual RMS over that
noise) tells whether the linear model explains the response at all (friction and free play leave a
structured residual).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import AnalysisError
from pantomon_core.method.lsq import LsqResult, levenberg_marquardt
from pantomon_core.method.reconstruction import Reconstruction
from pantomon_core.model.lumped import state_matrix, state_matrix_log_derivatives, state_matrix_of
from pantomon_core.model.params import FITTED, PantographParams
from pantomon_core.signals import lowpass_noise_gain, lowpass_taps, zero_phase_lowpass

FloatArray = npt.NDArray[np.float64]

FIT_RATE_HZ = 50.0
FIT_LOWPASS_HZ = 20.0
SKIP_AFTER_RELEASE_S = 0.02
"""The anti-alias filter smears the release step over a few milliseconds: left out of the fit."""
SKIP_AFTER_RELEASE_SAMPLES = 4.5
"""... and over about four samples at a low rate (a linear-phase FIR of 8 output samples): at least so much is left
out."""
NOISE_FLOOR_RELATIVE = 3e-4
"""Noise floor relative to the peak acceleration (a noise-free simulation still has round-off)."""


@dataclass(frozen=True)
class FitData:
    """The accelerations of both DOFs from the release that the fit uses: ``t_s`` (n,), ``accel_mps2`` (n, 2), the
    per-DOF noise standard deviation of the low-passed samples, m/s^2 (2,), and each sample's weight ``weight`` (n,
    2), the inverse of its noise (1/(m/s^2)): the first stretch after the release, where the zero-phase low-pass
    would reach back across the release, is taken raw at the full rate (noisier, weighted less)."""

    t_s: FloatArray
    accel_mps2: FloatArray
    noise_std_mps2: FloatArray
    weight: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))

    def __post_init__(self) -> None:
        if self.weight.shape != self.accel_mps2.shape:  # every sample low-passed: weighted by the noise alone
            object.__setattr__(self, "weight", np.broadcast_to(1.0 / np.asarray(self.noise_std_mps2, float),
                                                               self.accel_mps2.shape).copy())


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


def params_from_modes(modes: Sequence[tuple[float, float]], guess: PantographParams) -> PantographParams | None:
    """The parameter set whose two modes are ``modes`` (damped frequency, Hz; damping ratio), with ``m_p`` and
    ``c_s = 0`` of ``guess``: the characteristic polynomial ``det(M s^2 + C s + K) / (m_p m_s) = s^4 + a3 s^3 + a2
    s^2 + a1 s + a0`` has ``a3 = c_p / m_p``, ``a1 / a3 = k_s / m_s``, ``a0 = k_p k_s / (m_p m_s)`` and ``a2 = k_s /
    m_s + (k_p + k_s) / m_p``, which give the four in closed form. None when ``c_s`` is not zero or the modes fit no
    positive parameters."""
    if guess.c_s != 0.0 or len(modes) != 2:
        return None
    sums = []
    for f_d, zeta in modes:
        if not (np.isfinite(f_d) and np.isfinite(zeta) and f_d > 0 and 0 < zeta < 1):
            return None
        w_n = 2.0 * np.pi * f_d / np.sqrt(1.0 - zeta ** 2)
        sums.append((2.0 * zeta * w_n, w_n ** 2))  # s^2 + b s + c of each pole pair
    (b1, c1), (b2, c2) = sums
    a3, a2, a1, a0 = b1 + b2, c1 + c2 + b1 * b2, b1 * c2 + b2 * c1, c1 * c2
    m_p = guess.m_p
    ratio = a1 / a3
    c_p = a3 * m_p
    k_p = a0 * m_p / ratio
    k_s = (a2 - ratio) * m_p - k_p
    m_s = k_s / ratio
    values = {"c_p": c_p, "k_p": k_p, "k_s": k_s, "m_s": m_s}
    if not all(np.isfinite(v) and v > 0 for v in values.values()):
        return None
    return guess.replace(**{k: float(v) for k, v in values.items()})


def _ratio(fit: LsqResult) -> float:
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
    raw = np.asarray(accel_mps2, float)
    if raw.shape[0] < 64:
        raise AnalysisError("too little response to identify the parameters")
    filtered = zero_phase_lowpass(raw, rate, cutoff, axis=0)
    skip = int(np.ceil(max(SKIP_AFTER_RELEASE_S * rate, SKIP_AFTER_RELEASE_SAMPLES)))
    # the zero-phase low-pass reaches half its length into the past: closer to the release it would mix the
    # response with the mirror image the filter pads the start with, so the samples there are taken raw
    clean = skip + lowpass_taps(rate, cutoff).shape[0] // 2
    keep = raw.shape[0] - int(np.ceil(drop_end_s * rate))
    t_all = np.asarray(t_s, float)
    raw_part = slice(skip, min(clean, keep))
    low_part = slice(min(clean, keep), keep, step)
    t = np.concatenate([t_all[raw_part], t_all[low_part]])
    y = np.concatenate([raw[raw_part], filtered[low_part]])
    if t.shape[0] < 20:
        raise AnalysisError("too little response to identify the parameters")
    # noise of the filtered samples: white input noise sigma through the low-pass
    gain = lowpass_noise_gain(rate, cutoff)
    noise = np.asarray(noise_std_mps2, float)
    floor = np.maximum(NOISE_FLOOR_RELATIVE * np.max(np.abs(y), axis=0), 1e-12)
    sigma = np.maximum(noise * gain, floor)
    sample_sigma = np.empty_like(y)
    n_raw = t_all[raw_part].shape[0]
    sample_sigma[:n_raw] = np.maximum(noise, floor)
    sample_sigma[n_raw:] = sigma
    return FitData(t, y, sigma, 1.0 / sample_sigma)


def free_response_accel(params: PantographParams, x0: tuple[float, float], t_s: FloatArray) -> FloatArray:
    """Accelerations (n, 2) of the free response from rest at ``x0`` (m), at times ``t_s`` (s)."""
    modes = _Modes(state_matrix(params))
    return modes.accel(np.asarray(t_s, float), np.array([x0[0], x0[1], 0.0, 0.0]))


class _Modes:
    """The free response ``z(t) = V diag(exp(lambda t)) V^-1 z0`` of ``z' = A z`` and its acceleration rows."""

    def __init__(self, a: FloatArray) -> None:
        self.a = a
        self.lam, self.vec = np.linalg.eig(a)
        self.vec_inv = np.linalg.inv(self.vec)
        self.out = (a @ self.vec)[2:]  # acceleration rows in modal coordinates, (2, 4)

    def accel(self, t_s: FloatArray, z0: FloatArray) -> FloatArray:
        """(n, 2) accelerations from the state ``z0`` at t = 0."""
        coef = self.vec_inv @ z0
        e = np.exp(np.outer(t_s, self.lam)) * coef
        return np.asarray(np.real(e @ self.out.T), float)


_UPPER = np.triu_indices(4)
"""The pole pairs ``i <= j`` of the divided exponentials (they are symmetric in ``i, j``)."""


def _divided_exponentials(lam: npt.NDArray[np.complex128], t_s: FloatArray, e: npt.NDArray[np.complex128]
                          ) -> npt.NDArray[np.complex128]:
    """``Phi[n, p] = (e_i - e_j) / (lambda_i - lambda_j)`` for the pole pairs ``p = (i, j)`` of :data:`_UPPER`
    at the times ``t_s`` (``t e_i`` where the poles coincide), with ``e = exp(outer(t_s, lam))``; written as
    ``e_k expm1(s t) / s`` about the slower-decaying pole ``k`` of the pair, so neither close poles nor a long,
    fast decay lose it to round-off or overflow."""
    i, j = _UPPER
    diff = lam[i] - lam[j]
    slow_i = diff.real >= 0
    about = np.where(slow_i, i, j)
    step = np.where(slow_i, -diff, diff)
    same = np.abs(diff) <= 1e-12 * max(1.0, float(np.max(np.abs(lam))))
    step_safe = np.where(same, 1.0, step)
    with np.errstate(over="ignore", invalid="ignore"):
        ratio = np.expm1(np.multiply.outer(t_s, step_safe)) / step_safe
    ratio[:, same] = t_s[:, None]
    return np.asarray(e[:, about] * ratio)


class _FreeResponseFit:
    """The fit's model, ``a(t - shift) + bias``, and its exact Jacobian in the fit's unknowns ``theta``:
    log-parameters (:data:`FITTED`), initial displacements in units of ``x_scale``, biases in units of the
    noise, and the release shift in :data:`RELEASE_SHIFT_UNIT_S`.

    The parameters' columns come from the derivative of the matrix exponential along ``dA`` (Daleckii-Krein):
    ``d exp(A t) = V [(V^-1 dA V) o Phi(t)] V^-1`` with ``Phi_ij = (e^(lambda_i t) - e^(lambda_j t)) /
    (lambda_i - lambda_j)`` (``t e^(lambda_i t)`` on the diagonal), so one evaluation gives the whole Jacobian
    instead of one model evaluation per unknown.
    """

    def __init__(self, guess: PantographParams, t_s: FloatArray, x_scale: float, noise_std_mps2: FloatArray) -> None:
        self.guess = guess
        self.ref = np.array([getattr(guess, k) for k in FITTED])
        self.t_s = t_s
        self.x_scale = x_scale
        self.noise_std = noise_std_mps2

    def values(self, theta: FloatArray) -> dict[str, float]:
        """The six parameter values at ``theta`` (the fitted four within a factor 400 of the guess)."""
        fitted = self.ref * np.exp(np.clip(theta[:4], -6.0, 6.0))
        v = {k: float(getattr(self.guess, k)) for k in ("m_p", "m_s", "k_p", "k_s", "c_p", "c_s")}
        v.update({k: float(x) for k, x in zip(FITTED, fitted, strict=True)})
        return v

    def evaluate(self, theta: FloatArray, n: int, jacobian: bool) -> tuple[FloatArray, FloatArray | None]:
        """The model at the first ``n`` times, (n, 2), and its Jacobian (n, 2, len(theta)) when asked."""
        v = self.values(theta)
        a = state_matrix_of(**v)
        modes = _Modes(a)
        lam = modes.lam
        tau = self.t_s[:n] - float(theta[8]) * RELEASE_SHIFT_UNIT_S
        z0 = np.array([theta[4] * self.x_scale, theta[5] * self.x_scale, 0.0, 0.0])
        coef = modes.vec_inv @ z0
        e = np.exp(np.outer(tau, lam))  # (n, 4)
        model = np.real((e * coef) @ modes.out.T) + theta[6:8] * self.noise_std
        if not jacobian:
            return model, None
        jac = np.zeros((n, 2, theta.size))
        # initial displacements: the response to a unit displacement of each DOF
        for col, dof in ((4, 0), (5, 1)):
            jac[:, :, col] = np.real((e * modes.vec_inv[:, dof]) @ modes.out.T) * self.x_scale
        jac[:, 0, 6] = self.noise_std[0]
        jac[:, 1, 7] = self.noise_std[1]
        # release shift: a(t - s) moves with -da/dt
        jac[:, :, 8] = -np.real((e * (coef * lam)) @ modes.out.T) * RELEASE_SHIFT_UNIT_S
        # parameters: dA z(t) on the acceleration rows plus A d z(t)
        phi = _divided_exponentials(lam, tau, e)  # (n, pairs)
        states = np.real((e * coef) @ modes.vec.T)  # z(t), (n, 4)
        derivatives = state_matrix_log_derivatives(**v)
        i, j = _UPPER
        weights = np.zeros((i.size, 2, 4), complex)
        direct = np.zeros((4, 2, 4))
        for col, name in enumerate(FITTED):
            if abs(float(theta[col])) >= 6.0:  # clipped: the model does not move with it
                continue
            da = derivatives[name]
            g = modes.vec_inv @ da @ modes.vec
            w = np.einsum("di,ij,j->ijd", modes.out, g, coef)  # (4, 4, 2)
            weights[:, :, col] = np.where((i == j)[:, None], w[i, j], w[i, j] + w[j, i])
            direct[:, :, col] = da[2:].T
        jac[:, :, :4] = (np.real(phi @ weights.reshape(i.size, 8)) + states @ direct.reshape(4, 8)).reshape(-1, 2, 4)
        return model, jac


def _linear_start(response: _FreeResponseFit, theta: FloatArray, y: FloatArray, w: FloatArray,
                  mask: npt.NDArray[np.bool_] | None) -> FloatArray:
    """``theta`` with the initial displacements and biases that fit best for its parameters (``w``: the samples'
    weights, (n, 2)): the model is linear in them (weighted linear least squares), so the nonlinear fit starts from
    the guess's best explanation of the data rather than from the reconstruction's displacements alone."""
    n = y.shape[0] if mask is None else int(np.count_nonzero(mask))
    _, jac = response.evaluate(theta, n, jacobian=True)
    assert jac is not None
    linear = (jac[:, :, 4:8] * w[:n, :, None]).reshape(2 * n, 4)
    target = (y[:n] * w[:n]).ravel()
    if not (np.all(np.isfinite(linear)) and np.all(np.isfinite(target))):
        return theta
    coef = np.linalg.lstsq(linear, target, rcond=None)[0]
    out = theta.copy()
    out[4:8] = coef
    return out


def identify(data: FitData, guess: PantographParams, x0_guess: tuple[float, float],
             t_max_s: float | None = None, start: Sequence[float] | None = None,
             modes: Sequence[tuple[float, float]] | None = None) -> Identification:
    """Fit c_p, k_p, k_s, m_s, the initial displacements and a bias per DOF to the accelerations.

    Args:
        data: from :func:`fit_data`.
        guess: the healthy model; m_p and c_s are kept.
        x0_guess: starting initial displacements (the reconstruction's), m.
        t_max_s: fit only the response up to this time from the release (early verdicts).
        start: a previous fit's ``Identification.solution`` to start from (warm start).
        modes: the two modes identified from the same response (damped frequency, Hz; damping ratio;
            :func:`pantomon_core.method.frequency_shift.identify_modes`): the fit starts from the parameters they
            give (:func:`params_from_modes`), then from the healthy ones if that leaves a large residual. A lightly
            damped fault is a phase away from the healthy model after a few cycles, and its modes are not.
    """
    use = data.t_s <= (t_max_s if t_max_s is not None else np.inf)
    t = data.t_s[use]
    y = data.accel_mps2[use]
    if t.shape[0] < 20:
        raise AnalysisError("too little response to identify the parameters")
    w = data.weight[use]
    x_scale = max(abs(x0_guess[0]), abs(x0_guess[1]), 1e-4)
    response = _FreeResponseFit(guess, t, x_scale, data.noise_std_mps2)

    def solve(theta_start: FloatArray, mask: npt.NDArray[np.bool_] | None = None) -> LsqResult:
        n = t.shape[0] if mask is None else int(np.count_nonzero(mask))  # a mask is a leading stretch

        def evaluate(theta: FloatArray) -> tuple[FloatArray, FloatArray]:
            with np.errstate(over="ignore", invalid="ignore"):
                model, jac = response.evaluate(theta, n, jacobian=True)
            assert jac is not None
            r = ((model - y[:n]) * w[:n]).ravel()
            j = (jac * w[:n, :, None]).reshape(2 * n, theta.size)
            bad = ~np.isfinite(r) | ~np.all(np.isfinite(j), axis=1)
            return np.where(bad, 1e6, r), np.where(bad[:, None], 0.0, j)

        return levenberg_marquardt(evaluate, theta_start, max_nfev=200)

    leading = t <= CONTINUATION_S if t[-1] > 2 * CONTINUATION_S else None

    def from_params(log_factors: FloatArray) -> LsqResult:
        theta = _linear_start(response, np.array([*log_factors, x0_guess[0] / x_scale, x0_guess[1] / x_scale,
                                                  0.0, 0.0, 0.0]), y, w, leading)
        if leading is not None:
            # a long, lightly damped response has local minima a phase away: fit the first seconds first
            theta = solve(theta, leading).x
        return solve(theta)

    fit: LsqResult | None = None
    if start is not None:
        fit = solve(np.asarray(start, float))
    else:
        from_modes = params_from_modes(modes, guess) if modes is not None else None
        if from_modes is not None:
            factors = np.array([getattr(from_modes, k) / getattr(guess, k) for k in FITTED])
            if np.all(np.abs(np.log(factors)) < 5.0):
                fit = from_params(np.log(factors))
        if fit is None or _ratio(fit) > RETRY_FIT_RATIO:
            healthy = from_params(np.zeros(4))
            fit = healthy if fit is None or healthy.cost < fit.cost else fit
    assert fit is not None
    if _ratio(fit) > RETRY_FIT_RATIO and start is None:
        # before calling the response nonlinear, make sure no other start explains it linearly
        for restart_factors in RESTARTS:
            restart = np.array([*np.log(restart_factors), x0_guess[0] / x_scale, x0_guess[1] / x_scale, 0.0, 0.0,
                                0.0])
            early = t <= CONTINUATION_S
            trial = solve(solve(_linear_start(response, restart, y, w, early), early).x)
            if trial.cost < fit.cost:
                fit = trial
    p = guess.replace(**{k: response.values(fit.x)[k] for k in FITTED})
    x0 = (float(fit.x[4] * x_scale), float(fit.x[5] * x_scale))
    j = fit.jac
    ratio = _ratio(fit)
    try:
        cov = np.linalg.inv(j.T @ j)
    except np.linalg.LinAlgError:
        cov = np.full((fit.x.size, fit.x.size), np.inf)
    # log-parameters: their covariance is the relative covariance of the parameters
    rel_cov = np.asarray(cov[:4, :4], float)
    rel_std = np.sqrt(np.clip(np.diag(rel_cov), 0.0, None))
    return Identification(p, rel_std, rel_cov, x0, ratio, float(t[-1]), int(t.shape[0]),
                          tuple(float(v) for v in fit.x))
