"""Identification of the model's parameters from a release test's accelerations.

The free response from rest at ``(x_p0, x_s0)`` is, with the state matrix ``A = V diag(lambda) V^-1``,
``a(t) = Re[(A V)_acc diag(exp(lambda t)) V^-1 z0]``. It is fitted (Levenberg-Marquardt,
:mod:`pantomon_core.method.lsq`, with the exact Jacobian of :class:`_FreeResponseFit`) to both DOFs'
gravity-free accelerations, low-passed at 20 Hz (zero phase; pass band to 16 Hz, stop band from 24 Hz) and
decimated to 50 Hz, where the pantograph's content (< 10 Hz) is intact. Unknowns: ``c_p,
k_p, k_s, m_s`` (``m_p`` fixed: with it the four are identifiable from a free response), the initial
displacements, a residual bias per DOF and the release instant. Each sample is weighted by its noise (``sigma``
measured at rest, through the low-pass); the parameter covariance is the sandwich ``H^-1 J' R J H^-1``
(:func:`parameter_covariance`) with the correlation ``R`` the low-pass leaves between neighbouring decimated
samples, marginal over the nuisance unknowns; the fit ratio (residual RMS over that noise) tells whether the
linear model explains the response at all (friction and free play leave a structured residual).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal, overload

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import AnalysisError
from pantomon_core.method.lsq import LsqResult, levenberg_marquardt
from pantomon_core.method.reconstruction import InitialStatePrior, Reconstruction
from pantomon_core.model.lumped import state_matrix, state_matrix_log_derivatives, state_matrix_of
from pantomon_core.model.params import FITTED, PantographParams
from pantomon_core.signals import lowpass_noise_gain, lowpass_taps, zero_phase_lowpass
from pantomon_core.typing import FloatArray

FIT_RATE_HZ = 50.0
FIT_LOWPASS_HZ = 20.0
SKIP_AFTER_RELEASE_S = 0.02
"""The anti-alias filter smears the release step over a few milliseconds: left out of the fit."""
SKIP_AFTER_RELEASE_SAMPLES = 4.5
"""... and over about four samples at a low rate (a linear-phase FIR of 8 output samples): at least so much is left
out."""
NOISE_FLOOR_RELATIVE = 3e-4
"""Noise floor relative to the peak acceleration (a noise-free simulation still has round-off)."""
_P = len(FITTED)
RELEASE_UNKNOWNS = 5
"""A release's own unknowns in a fit: its initial displacements, a residual bias per DOF and its release shift.

The fit's solution vector holds the four log-parameters, then these of each release in turn.
"""


@dataclass(frozen=True)
class FitData:
    """The accelerations of both DOFs from the release that the fit uses.

    The first stretch after the release, where the zero-phase low-pass would reach back across the release, is
    taken raw at the full rate (noisier, weighted less).

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        Time from the release, s.
    accel_mps2 : ndarray of float, shape (n, 2)
        Both DOFs' accelerations, gravity- and bias-free, m/s^2.
    noise_std_mps2 : ndarray of float, shape (2,)
        The per-DOF noise standard deviation of the low-passed samples, m/s^2.
    weight : ndarray of float, shape (n, 2)
        Each sample's weight, the inverse of its noise, 1/(m/s^2); empty: ``1 / noise_std_mps2`` throughout
        (every sample low-passed).
    sample_index : ndarray of int64, shape (n,)
        Each sample's index in the recording it was taken from; empty: unknown, the samples' noise taken as
        independent.
    filtered : ndarray of bool, shape (n,)
        Whether each sample is low-passed by ``taps`` (else raw).
    taps : ndarray of float, shape (k,)
        The low-pass FIR the filtered samples went through (empty: none): the noise of neighbouring filtered
        samples is correlated through it, which the parameters' covariance accounts for.
    """

    t_s: FloatArray
    accel_mps2: FloatArray
    noise_std_mps2: FloatArray
    weight: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    sample_index: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    filtered: npt.NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, bool))
    taps: FloatArray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        """Weight every sample by the noise alone where no weights are given."""
        if self.weight.shape != self.accel_mps2.shape:  # every sample low-passed: weighted by the noise alone
            object.__setattr__(self, "weight", np.broadcast_to(1.0 / np.asarray(self.noise_std_mps2, float),
                                                               self.accel_mps2.shape).copy())


@dataclass(frozen=True)
class Identification:
    """The fitted parameters with their statistical uncertainty.

    Parameters
    ----------
    params : PantographParams
        The identified parameter set (m_p and c_s as given).
    relative_std : ndarray of float, shape (4,)
        The 1-sigma relative uncertainty of c_p, k_p, k_s and m_s (noise alone).
    relative_cov : ndarray of float, shape (4, 4)
        Their relative covariance.
    initial_displacement_m : tuple of (float, float)
        The fitted initial displacements (x_p0, x_s0), m.
    fit_ratio : float
        The RMS of the normalised residual (1 when the model explains the data down to the noise).
    window_s : float
        The length of response fitted, s from the release.
    samples : int
        The fitted samples per DOF.
    solution : tuple of float
        The fit's solution vector (log-parameters, scaled displacements, biases, release shift): the warm start of
        a later fit of the same test (``identify(..., start=solution)``).
    initial_prior : str
        What became of the test plan's initial state (``identify(..., prior=...)``): ``""`` none given,
        ``"fused"``, or why it was not (the data disagree with it).
    releases : tuple of ReleaseFit
        A test of several releases identified jointly (:func:`identify_joint`): each release's own part (the
        first's displacements, window and samples are also those above); empty for one release.
    """

    params: PantographParams
    relative_std: FloatArray
    relative_cov: FloatArray
    initial_displacement_m: tuple[float, float]
    fit_ratio: float
    window_s: float
    samples: int
    solution: tuple[float, ...] = ()
    initial_prior: str = ""
    releases: tuple[ReleaseFit, ...] = ()

    def release(self, number: int) -> Identification:
        """One release of a joint identification as an identification of its own.

        Parameters
        ----------
        number : int
            The release's number, from 1.

        Returns
        -------
        Identification
            The shared parameters and their joint covariance; that release's displacements, fit ratio, window,
            samples and solution (what the smoother of that release needs); itself for one release.
        """
        if not self.releases:
            return self
        part = self.releases[number - 1]
        own = self.solution[:_P] + self.solution[_P + RELEASE_UNKNOWNS * (number - 1):
                                                 _P + RELEASE_UNKNOWNS * number]
        return Identification(self.params, self.relative_std, self.relative_cov, part.initial_displacement_m,
                              part.fit_ratio, part.window_s, part.samples, own, part.initial_prior)


@dataclass(frozen=True)
class ReleaseFit:
    """One release's own part of a joint identification (:func:`identify_joint`).

    Parameters
    ----------
    initial_displacement_m : tuple of (float, float)
        Its initial displacements, m.
    fit_ratio : float
        Its samples' fit ratio under the shared parameters.
    window_s : float
        The response fitted, s from its release.
    samples : int
        Its samples per DOF.
    initial_prior : str
        What became of the plan's initial state for it.
    """

    initial_displacement_m: tuple[float, float]
    fit_ratio: float
    window_s: float
    samples: int
    initial_prior: str = ""



CONTINUATION_S = 5.0
RELEASE_SHIFT_UNIT_S = 1e-3
"""The release instant is fitted too (a shift in ms): detected from sampled data it is off by a fraction of a
sample, which at 100 Hz is enough to leave a residual the model would otherwise be blamed for."""
RETRY_FIT_RATIO = 1.2
RESTARTS = ((0.1, 1.0, 1.0, 1.0), (0.3, 1.0, 1.0, 1.0), (1.0, 0.5, 1.0, 1.0), (1.0, 1.0, 0.5, 1.0),
            (1.0, 1.0, 1.0, 0.7), (1.0, 1.0, 1.0, 1.4))
"""Relative (c_p, k_p, k_s, m_s) starting points tried when the first fit leaves a large residual."""


def params_from_modes(modes: Sequence[tuple[float, float]], guess: PantographParams) -> PantographParams | None:
    """The parameter set whose two modes are given.

    Parameters
    ----------
    modes : sequence of (float, float), length 2
        Each mode's damped frequency, Hz, and damping ratio.
    guess : PantographParams
        The model whose m_p (and ``c_s = 0``) are kept.

    Returns
    -------
    PantographParams or None
        The parameters; None when ``guess.c_s`` is not zero or the modes fit no positive parameters.

    Notes
    -----
    The characteristic polynomial ``det(M s^2 + C s + K) / (m_p m_s) = s^4 + a3 s^3 + a2 s^2 + a1 s + a0`` has
    ``a3 = c_p / m_p``, ``a1 / a3 = k_s / m_s``, ``a0 = k_p k_s / (m_p m_s)`` and ``a2 = k_s / m_s + (k_p + k_s) /
    m_p``, which give the four in closed form.
    """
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
    """The accelerations the fit uses, from a reconstruction.

    Parameters
    ----------
    rec : Reconstruction
        The reconstruction (gravity and bias already removed).

    Returns
    -------
    FitData
        The fit's samples (:func:`fit_samples`).

    Raises
    ------
    pantomon_core.errors.AnalysisError
        Too little response to identify the parameters.
    """
    return fit_samples(rec.frame.t_s, np.column_stack([rec.frame.a_mps2, rec.head.a_mps2]),
                       np.asarray(rec.noise_std_mps2, float), rec.rate_hz)


def fit_samples(t_s: FloatArray, accel_mps2: FloatArray, noise_std_mps2: FloatArray, rate_hz: float,
                drop_end_s: float = 0.0) -> FitData:
    """The fit's samples from gravity-free accelerations after the release.

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        Stamps from the release, s.
    accel_mps2 : ndarray of float, shape (n, 2)
        Both DOFs' accelerations, m/s^2.
    noise_std_mps2 : ndarray of float, shape (2,)
        The per-sample white-noise standard deviation of each DOF at ``rate_hz``, m/s^2.
    rate_hz : float
        The sample rate, Hz.
    drop_end_s : float
        Leave out this much of the end, s (where the zero-phase filter has no future samples: a response cut while
        still moving).

    Returns
    -------
    FitData
        The samples: raw just after the release, low-passed and decimated after it.

    Raises
    ------
    AnalysisError
        Too little response to identify the parameters.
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
    index = np.concatenate([np.arange(raw.shape[0])[raw_part], np.arange(raw.shape[0])[low_part]])
    return FitData(t, y, sigma, 1.0 / sample_sigma, index.astype(np.int64), np.arange(t.shape[0]) >= n_raw,
                   lowpass_taps(rate, cutoff))


def free_response_accel(params: PantographParams, x0: tuple[float, float], t_s: FloatArray) -> FloatArray:
    """The accelerations of the model's free response from rest.

    Parameters
    ----------
    params : PantographParams
        The model.
    x0 : tuple of (float, float)
        The initial displacements (frame, head), m.
    t_s : ndarray of float, shape (n,)
        The times, s.

    Returns
    -------
    ndarray of float, shape (n, 2)
        Both DOFs' accelerations, m/s^2.
    """
    modes = _Modes(state_matrix(params))
    return modes.accel(np.asarray(t_s, float), np.array([x0[0], x0[1], 0.0, 0.0]))


def free_response_states(params: PantographParams, z0: FloatArray, t_s: FloatArray) -> FloatArray:
    """The states of the model's free response from a state: the healthy model's phase curve beside a measured one.

    Parameters
    ----------
    params : PantographParams
        The model.
    z0 : ndarray of float, shape (4,)
        The initial state ``(x_p, x_s, v_p, v_s)``, m and m/s.
    t_s : ndarray of float, shape (n,)
        The times, s.

    Returns
    -------
    ndarray of float, shape (n, 4)
        The states ``(x_p, x_s, v_p, v_s)``, m and m/s.
    """
    modes = _Modes(state_matrix(params))
    return modes.states(np.asarray(t_s, float), np.asarray(z0, float))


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

    def states(self, t_s: FloatArray, z0: FloatArray) -> FloatArray:
        """(n, 4) states from the state ``z0`` at t = 0."""
        coef = self.vec_inv @ z0
        e = np.exp(np.outer(t_s, self.lam)) * coef
        return np.asarray(np.real(e @ self.vec.T), float)


_UPPER = np.triu_indices(4)
"""The pole pairs ``i <= j`` of the divided exponentials (they are symmetric in ``i, j``)."""


def _conjugates(lam: npt.NDArray[np.complex128]) -> tuple[int, ...]:
    """For each pole the index of its complex conjugate among ``lam`` (itself for a real pole).

    -1 where there is none exactly (the eigenvalues of a real matrix come as exact conjugate pairs).
    """
    match = lam[None, :] == np.conj(lam)[:, None]
    return tuple(int(np.argmax(row)) if row.any() else -1 for row in match)


@functools.cache
def _mirrored_pairs(conj: tuple[int, ...]) -> npt.NDArray[np.int64]:
    """For each pole pair of :data:`_UPPER` the earlier pair it is the complex conjugate of; -1 for those computed.

    The poles are paired as ``conj`` (:func:`_conjugates`).
    """
    i, j = _UPPER
    index = {(int(a), int(b)): p for p, (a, b) in enumerate(zip(i, j, strict=True))}
    mirror = np.full(i.size, -1, np.int64)
    for p, (a, b) in enumerate(zip(i, j, strict=True)):
        ca, cb = conj[a], conj[b]
        if ca >= 0 and cb >= 0:
            q = index[(min(ca, cb), max(ca, cb))]
            if q < p and mirror[q] < 0:
                mirror[p] = q
    mirror.setflags(write=False)
    return mirror


def _divided_exponentials(lam: npt.NDArray[np.complex128], t_s: FloatArray, e: npt.NDArray[np.complex128]
                          ) -> npt.NDArray[np.complex128]:
    """The divided exponentials of the pole pairs of :data:`_UPPER` at the times ``t_s``.

    ``Phi[n, p] = (e_i - e_j) / (lambda_i - lambda_j)`` for the pole pairs ``p = (i, j)`` (``t e_i`` where the poles
    coincide), with ``e = exp(outer(t_s, lam))``; written as ``e_k expm1(s t) / s`` about the slower-decaying pole ``k``
    of the pair, so neither close poles nor a long, fast decay lose it to round-off or overflow. A pair whose conjugate
    pair comes earlier is that one's complex conjugate (the same arithmetic on conjugate numbers): only the others are
    computed.
    """
    i, j = _UPPER
    diff = lam[i] - lam[j]
    slow_i = diff.real >= 0
    about = np.where(slow_i, i, j)
    step = np.where(slow_i, -diff, diff)
    same = np.abs(diff) <= 1e-12 * max(1.0, float(np.max(np.abs(lam))))
    mirror = _mirrored_pairs(_conjugates(lam))
    out = np.empty((t_s.shape[0], i.size), complex)
    compute = np.flatnonzero((mirror < 0) & ~same)
    if compute.size:
        with np.errstate(over="ignore", invalid="ignore"):
            ratio = np.expm1(np.multiply.outer(t_s, step[compute])) / step[compute]
        out[:, compute] = e[:, about[compute]] * ratio
    diagonal = np.flatnonzero((mirror < 0) & same)
    if diagonal.size:
        out[:, diagonal] = e[:, about[diagonal]] * t_s[:, None]
    for column in np.flatnonzero(mirror >= 0):
        np.conjugate(out[:, mirror[column]], out=out[:, column])
    return out


def _exponentials(lam: npt.NDArray[np.complex128], t_s: FloatArray, conj: tuple[int, ...] | None = None
                  ) -> npt.NDArray[np.complex128]:
    """``exp(outer(t_s, lam))``, (n, 4).

    A pole's column is the conjugate of its conjugate's where that comes first (the same arithmetic on conjugate
    numbers); ``conj``: :func:`_conjugates` of ``lam`` when known.
    """
    conj = _conjugates(lam) if conj is None else conj
    first = [k for k in range(lam.shape[0]) if not 0 <= conj[k] < k]
    e = np.empty((t_s.shape[0], lam.shape[0]), complex)
    e[:, first] = np.exp(np.outer(t_s, lam[first]))
    for k in range(lam.shape[0]):
        if 0 <= conj[k] < k:
            np.conjugate(e[:, conj[k]], out=e[:, k])
    return e


class _FreeResponseFit:
    """The fit's model, ``a(t - shift) + bias``, and its exact Jacobian in the fit's unknowns ``theta``.

    The unknowns: log-parameters (:data:`FITTED`), initial displacements in units of ``x_scale``, biases in units of the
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
        self._given = {k: float(getattr(guess, k)) for k in ("m_p", "m_s", "k_p", "k_s", "c_p", "c_s")}

    def values(self, theta: FloatArray) -> dict[str, float]:
        """The six parameter values at ``theta`` (the fitted four within a factor 400 of the guess)."""
        fitted = self.ref * np.exp(np.clip(theta[:4], -6.0, 6.0))
        v = dict(self._given)
        v.update({k: float(x) for k, x in zip(FITTED, fitted, strict=True)})
        return v

    @overload
    def evaluate(self, theta: FloatArray, n: int, jacobian: Literal[True]) -> tuple[FloatArray, FloatArray]: ...

    @overload
    def evaluate(self, theta: FloatArray, n: int, jacobian: bool) -> tuple[FloatArray, FloatArray | None]: ...

    def evaluate(self, theta: FloatArray, n: int, jacobian: bool) -> tuple[FloatArray, FloatArray | None]:
        """The model at the first ``n`` times, (n, 2), and its Jacobian (n, 2, len(theta)) when asked."""
        v = self.values(theta)
        a = state_matrix_of(**v)
        modes = _Modes(a)
        lam = modes.lam
        tau = self.t_s[:n] - float(theta[8]) * RELEASE_SHIFT_UNIT_S
        z0 = np.array([theta[4] * self.x_scale, theta[5] * self.x_scale, 0.0, 0.0])
        coef = modes.vec_inv @ z0
        conj = _conjugates(lam)
        e = _exponentials(lam, tau, conj)  # (n, 4)
        model = np.real((e * coef) @ modes.out.T) + theta[6:8] * self.noise_std
        if not jacobian:
            return model, None
        if _separated(lam):
            return model, self._modal_jacobian(theta, modes, coef, tau, e, v, conj)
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

    def _modal_jacobian(self, theta: FloatArray, modes: _Modes, coef: npt.NDArray[np.complex128], tau: FloatArray,
                        e: npt.NDArray[np.complex128], v: dict[str, float], conj: tuple[int, ...]) -> FloatArray:
        """The Jacobian (n, 2, len(theta)) for poles apart (:func:`_separated`).

        Every column is a combination of the modes' ``exp(lambda_k t)`` and ``t exp(lambda_k t)``. The divided
        exponentials of the parameters' columns split as ``Phi_ij = (e_i - e_j) / (lambda_i - lambda_j)``, so the
        columns are one product of those functions with a small matrix of their weights, the same sums :meth:`evaluate`
        forms otherwise by pole pair. Of a complex-conjugate pair of poles (``conj``, :func:`_conjugates`) only the
        first is taken, twice: the weights of the other are the conjugates, and the columns are real parts.
        """
        lam, vec, vec_inv, out = modes.lam, modes.vec, modes.vec_inv, modes.out
        p = theta.size
        weights = np.zeros((8, 2, p), complex)  # rows: exp(lambda_k t), then t exp(lambda_k t); (DOF, unknown)
        weights[:4, :, 4] = (out * vec_inv[:, 0]).T * self.x_scale
        weights[:4, :, 5] = (out * vec_inv[:, 1]).T * self.x_scale
        weights[:4, :, 8] = -(out * (coef * lam)).T * RELEASE_SHIFT_UNIT_S
        derivatives = state_matrix_log_derivatives(**v)
        da = np.stack([derivatives[name] for name in FITTED])  # (4 parameters, 4, 4)
        g = vec_inv @ da @ vec  # V^-1 dA V per parameter
        w = out[None, :, :, None] * g[:, None, :, :] * coef  # (parameter, DOF, i, j): out_di g_ij coef_j
        diff = lam[:, None] - lam[None, :]
        off = ~np.eye(4, dtype=bool)
        inverse = np.divide(1.0, diff, out=np.zeros((4, 4), complex), where=off)
        pair = np.einsum("mdkj,kj->mdk", w + np.swapaxes(w, 2, 3), inverse)  # the e_k of the pairs (k, j != k)
        direct = (da[:, 2:, :] @ vec) * coef  # dA z(t) on the acceleration rows, (parameter, DOF, k)
        weights[:4, :, :4] = np.transpose(pair + direct, (2, 1, 0))
        weights[4:, :, :4] = np.transpose(np.diagonal(w, axis1=2, axis2=3), (2, 1, 0))  # t e_k from i == j
        weights[:, :, :4] *= np.abs(theta[:4]) < 6.0  # clipped: the model does not move with it
        first = [k for k in range(4) if not 0 <= conj[k] < k]
        twice = np.array([2.0 if conj[k] > k else 1.0 for k in first])
        rows = [*first, *(4 + k for k in first)]
        used = weights[rows].reshape(len(rows), 2 * p) * np.concatenate([twice, twice])[:, None]
        basis = np.empty((tau.shape[0], len(rows)), complex)
        basis[:, :len(first)] = e[:, first]
        np.multiply(basis[:, :len(first)], tau[:, None], out=basis[:, len(first):])
        # Re(basis @ used) as one real product: the basis' real and imaginary parts interleaved
        real_weights = np.stack([used.real, -used.imag], axis=1).reshape(2 * len(rows), 2 * p)
        jac = (basis.view(float) @ real_weights).reshape(-1, 2, p)
        jac[:, 0, 6] = self.noise_std[0]
        jac[:, 1, 7] = self.noise_std[1]
        return np.asarray(jac)


SEPARATION = 1e-3
"""Poles at least this far apart, relative to the largest, make the Jacobian's divided exponentials safe to split
into the single exponentials (:meth:`_FreeResponseFit._modal_jacobian`): the split loses about ``eps / (|lambda_i
- lambda_j| t)`` of a column near the release (1e-12 at worst), less than any step of the fit notices; closer
poles
take the divided exponentials' own form (:func:`_divided_exponentials`)."""


def _separated(lam: npt.NDArray[np.complex128]) -> bool:
    """Whether every two poles are at least :data:`SEPARATION` of the largest apart."""
    diff = np.abs(lam[:, None] - lam[None, :])[~np.eye(lam.shape[0], dtype=bool)]
    return bool(np.min(diff) >= SEPARATION * float(np.max(np.abs(lam))))


def _linear_start(response: _FreeResponseFit, theta: FloatArray, y: FloatArray, w: FloatArray,
                  mask: npt.NDArray[np.bool_] | None) -> FloatArray:
    """``theta`` with the initial displacements and biases that fit best for its parameters.

    ``w``: the samples' weights, (n, 2). The model is linear in them (weighted linear least squares), so the nonlinear
    fit starts from the guess's best explanation of the data rather than from the reconstruction's displacements alone.
    """
    n = y.shape[0] if mask is None else int(np.count_nonzero(mask))
    _, jac = response.evaluate(theta, n, jacobian=True)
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
             modes: Sequence[tuple[float, float]] | None = None,
             prior: InitialStatePrior | None = None) -> Identification:
    """Fit c_p, k_p, k_s, m_s, the initial displacements and a bias per DOF to the accelerations.

    Parameters
    ----------
    data : FitData
        The samples, from :func:`fit_data`.
    guess : PantographParams
        The healthy model; m_p and c_s are kept.
    x0_guess : tuple of (float, float)
        The starting initial displacements (the reconstruction's), m.
    t_max_s : float, optional
        Fit only the response up to this time from the release, s (early verdicts); None: all of it.
    start : sequence of float, optional
        A previous fit's ``Identification.solution`` to start from (warm start).
    modes : sequence of (float, float), optional
        The two modes identified from the same response (damped frequency, Hz; damping ratio;
        :func:`pantomon_core.method.frequency_shift.identify_modes`): the fit starts from the parameters they give
        (:func:`params_from_modes`), then from the healthy ones if that leaves a large residual. A lightly damped
        fault is a phase away from the healthy model after a few cycles, and its modes are not.
    prior : InitialStatePrior, optional
        The initial displacements the test's plan states, with their uncertainty: once the accelerations alone are
        fitted, they are fused as two more measurements (the fit refined from its solution) unless the two
        disagree by more than :data:`PRIOR_CONSISTENCY_Z` standard deviations of their difference.

    Returns
    -------
    Identification
        The fitted parameters with their uncertainty.

    Raises
    ------
    AnalysisError
        Too little response within ``t_max_s`` to identify the parameters.
    """
    use = data.t_s <= (t_max_s if t_max_s is not None else np.inf)
    t = data.t_s[use]
    y = data.accel_mps2[use]
    if t.shape[0] < 20:
        raise AnalysisError("too little response to identify the parameters")
    w = data.weight[use]
    x_scale = max(abs(x0_guess[0]), abs(x0_guess[1]), 1e-4)
    response = _FreeResponseFit(guess, t, x_scale, data.noise_std_mps2)

    def solve(theta_start: FloatArray, mask: npt.NDArray[np.bool_] | None = None,
              planned: InitialStatePrior | None = None) -> LsqResult:
        n = t.shape[0] if mask is None else int(np.count_nonzero(mask))  # a mask is a leading stretch

        def evaluate(theta: FloatArray) -> tuple[FloatArray, FloatArray]:
            with np.errstate(over="ignore", invalid="ignore"):
                model, jac = response.evaluate(theta, n, jacobian=True)
            r = ((model - y[:n]) * w[:n]).ravel()
            j = (jac * w[:n, :, None]).reshape(2 * n, theta.size)
            if not (np.isfinite(r).all() and np.isfinite(j).all()):  # overflow: those samples left out
                bad = ~np.isfinite(r) | ~np.all(np.isfinite(j), axis=1)
                r, j = np.where(bad, 1e6, r), np.where(bad[:, None], 0.0, j)
            if planned is not None:  # the plan's displacements as two more measurements
                std = np.asarray(planned.std_m, float)
                rows = np.zeros((2, theta.size))
                rows[[0, 1], [4, 5]] = x_scale / std
                r = np.concatenate([r, (theta[4:6] * x_scale - np.asarray(planned.displacement_m, float)) / std])
                j = np.vstack([j, rows])
            return r, j

        return levenberg_marquardt(evaluate, theta_start, max_nfev=200)

    leading = t <= CONTINUATION_S if t[-1] > 2 * CONTINUATION_S else None

    def from_params(log_factors: FloatArray) -> LsqResult:
        theta = _linear_start(response, np.array([*log_factors, x0_guess[0] / x_scale, x0_guess[1] / x_scale,
                                                  0.0, 0.0, 0.0]), y, w, leading)
        if leading is not None:
            # a long, lightly damped response has local minima a phase away: fit the first seconds first
            theta = solve(theta, leading).x
        return solve(theta)

    if start is not None:
        fit = solve(np.asarray(start, float))
    else:
        from_modes = params_from_modes(modes, guess) if modes is not None else None
        moded: LsqResult | None = None
        if from_modes is not None:
            factors = np.array([getattr(from_modes, k) / getattr(guess, k) for k in FITTED])
            if np.all(np.abs(np.log(factors)) < 5.0):
                moded = from_params(np.log(factors))
        if moded is None or _ratio(moded) > RETRY_FIT_RATIO:
            healthy = from_params(np.zeros(4))
            fit = healthy if moded is None or healthy.cost < moded.cost else moded
        else:
            fit = moded
    if _ratio(fit) > RETRY_FIT_RATIO and start is None:
        # before calling the response nonlinear, make sure no other start explains it linearly
        for restart_factors in RESTARTS:
            restart = np.array([*np.log(restart_factors), x0_guess[0] / x_scale, x0_guess[1] / x_scale, 0.0, 0.0,
                                0.0])
            early = t <= CONTINUATION_S
            trial = solve(solve(_linear_start(response, restart, y, w, early), early).x)
            if trial.cost < fit.cost:
                fit = trial
    ratio = _ratio(fit)
    fused = ""
    if prior is not None:
        found = fit.x
        fit, ratio, fused = _fuse_prior(fit, ratio, prior, x_scale, lambda: solve(found, planned=prior))
    p = guess.replace(**{k: response.values(fit.x)[k] for k in FITTED})
    x0 = (float(fit.x[4] * x_scale), float(fit.x[5] * x_scale))
    cov = parameter_covariance(fit.jac, data, use)
    # log-parameters: their covariance is the relative covariance of the parameters
    rel_cov = np.asarray(cov[:4, :4], float)
    rel_std = np.sqrt(np.clip(np.diag(rel_cov), 0.0, None))
    return Identification(p, rel_std, rel_cov, x0, ratio, float(t[-1]), int(t.shape[0]),
                          tuple(float(v) for v in fit.x), fused)


PRIOR_CONSISTENCY_Z = 5.0
"""The test plan's initial displacements are fused only within so many standard deviations of the fit's (the fit's
covariance and the plan's stated uncertainty): a plan the data contradict (a head held elsewhere than the plan
says, a preload off the command) is left out, not forced on the response."""


def _fuse_prior(fit: LsqResult, ratio: float, prior: InitialStatePrior, x_scale: float,
                refit: Callable[[], LsqResult]) -> tuple[LsqResult, float, str]:
    """``(fit, fit ratio, what became of the prior)``.

    The fit refined with the prior (``refit``) when the two agree (:data:`PRIOR_CONSISTENCY_Z`), the accelerations'
    own fit otherwise; the fit ratio stays the accelerations'.
    """
    try:
        cov = np.linalg.inv(fit.jac.T @ fit.jac)
    except np.linalg.LinAlgError:
        return fit, ratio, "not fused: the fit has no covariance"
    fitted = fit.x[4:6] * x_scale
    var = np.clip(np.diag(cov)[4:6], 0.0, None) * x_scale ** 2 * max(1.0, ratio) ** 2
    z = np.abs(fitted - np.asarray(prior.displacement_m, float)) / np.sqrt(var + np.square(prior.std_m))
    if not np.all(z <= PRIOR_CONSISTENCY_Z):
        return fit, ratio, (f"not fused: the plan's initial displacements ({prior.displacement_m[0]:.4g}, "
                            f"{prior.displacement_m[1]:.4g} m) are {float(np.max(z)):.1f} standard deviations from "
                            f"the accelerations' ({fitted[0]:.4g}, {fitted[1]:.4g} m)")
    fused = refit()
    n = fused.fun.size - 2
    return fused, float(np.sqrt(np.sum(fused.fun[:n] ** 2) / max(1, n - fused.x.size))), "fused"


def identify_joint(datas: Sequence[FitData], guess: PantographParams, x0_guesses: Sequence[tuple[float, float]],
                   singles: Sequence[Identification] | None = None,
                   priors: Sequence[InitialStatePrior | None] | None = None, start: Sequence[float] | None = None
                   ) -> Identification:
    """Fit the releases of one test together.

    c_p, k_p, k_s and m_s are shared (the unit is the same through the test); each release has its own initial
    displacements, residual biases (each release's gravity level is measured from its own hold) and release shift;
    the covariance comes from all of them (:func:`joint_covariance`).

    Parameters
    ----------
    datas : sequence of FitData
        Each release's fit samples (:func:`fit_data`), in order.
    guess : PantographParams
        The healthy model; m_p and c_s are kept.
    x0_guesses : sequence of (float, float)
        Each release's initial displacements to scale its unknowns with, m.
    singles : sequence of Identification, optional
        Each release identified alone (:func:`identify`, the same ``guess``): where the joint fit starts (the
        shared parameters their precision-weighted mean, each release's own unknowns its own fit's), and whose
        plan's initial state is fused (where its own fit fused it).
    priors : sequence of InitialStatePrior or None, optional
        Each release's plan's initial state (None: none), fused where its own fit fused it (all of them without
        ``singles``).
    start : sequence of float, optional
        A previous joint fit's ``solution`` of these releases to start from (warm start; a shorter one, of the
        releases before the last, is extended with ``x0_guesses``' last).

    Returns
    -------
    Identification
        The shared parameters with their joint uncertainty, the first release's displacements, and each release's
        own part (:attr:`Identification.releases`).

    Raises
    ------
    AnalysisError
        Not as many samples, initial displacements and priors as releases, or neither the releases' own fits nor a
        previous solution to start from.
    """
    k = len(datas)
    if k < 1 or len(x0_guesses) != k or (singles is not None and len(singles) != k):
        raise AnalysisError("a joint identification needs each release's data and initial displacements")
    if priors is None:
        fused: list[InitialStatePrior | None] = [None] * k
    elif singles is None:
        fused = list(priors)
    else:
        fused = [prior if prior is not None and single.initial_prior == "fused" else None
                 for prior, single in zip(priors, singles, strict=True)]
    x_scales = [max(abs(x0[0]), abs(x0[1]), 1e-4) for x0 in x0_guesses]
    responses = [_FreeResponseFit(guess, d.t_s, x_scale, d.noise_std_mps2) for d, x_scale in zip(datas, x_scales,
                                                                                                  strict=True)]
    p = _P + RELEASE_UNKNOWNS * k
    theta0 = np.empty(p)
    if start is not None and len(start) in (p, p - RELEASE_UNKNOWNS) and len(start) >= _P + RELEASE_UNKNOWNS:
        theta0[:len(start)] = np.asarray(start, float)
        if len(start) < p:  # a new release: from its guessed displacements, no bias, no shift
            theta0[len(start):] = [x0_guesses[-1][0] / x_scales[-1], x0_guesses[-1][1] / x_scales[-1], 0.0, 0.0, 0.0]
    elif singles is not None:
        theta0[:_P] = _pooled_log_parameters(singles)
        for j, (single, x_scale) in enumerate(zip(singles, x_scales, strict=True)):
            own = np.asarray(single.solution, float)[_P:].copy()  # biases (noise units) and shift (ms) as they are
            own[:2] = np.asarray(single.initial_displacement_m, float) / x_scale  # displacements in this fit's scale
            theta0[_P + RELEASE_UNKNOWNS * j: _P + RELEASE_UNKNOWNS * (j + 1)] = own
    else:
        raise AnalysisError("a joint identification starts from the releases' own fits or a previous solution")
    rows = [2 * d.t_s.shape[0] for d in datas]
    offsets = np.concatenate([[0], np.cumsum(rows)]).astype(int)
    n_prior = 2 * sum(f is not None for f in fused)

    def evaluate(theta: FloatArray) -> tuple[FloatArray, FloatArray]:
        r = np.empty(offsets[-1] + n_prior)
        j_all = np.zeros((offsets[-1] + n_prior, p))
        extra = offsets[-1]
        for j, (data, response) in enumerate(zip(datas, responses, strict=True)):
            own = slice(_P + RELEASE_UNKNOWNS * j, _P + RELEASE_UNKNOWNS * (j + 1))
            theta_j = np.concatenate([theta[:_P], theta[own]])
            n = data.t_s.shape[0]
            with np.errstate(over="ignore", invalid="ignore"):
                model, jac = response.evaluate(theta_j, n, jacobian=True)
            w = data.weight
            rj = ((model - data.accel_mps2) * w).ravel()
            jj = (jac * w[:, :, None]).reshape(2 * n, theta_j.size)
            if not (np.isfinite(rj).all() and np.isfinite(jj).all()):  # overflow: those samples left out
                bad = ~np.isfinite(rj) | ~np.all(np.isfinite(jj), axis=1)
                rj, jj = np.where(bad, 1e6, rj), np.where(bad[:, None], 0.0, jj)
            block = slice(offsets[j], offsets[j + 1])
            r[block] = rj
            j_all[block, :_P] = jj[:, :_P]
            j_all[block, own] = jj[:, _P:]
            planned = fused[j]
            if planned is not None:  # the plan's displacements as two more measurements
                std = np.asarray(planned.std_m, float)
                x_scale = responses[j].x_scale
                r[extra:extra + 2] = (theta[own][:2] * x_scale - np.asarray(planned.displacement_m, float)) / std
                j_all[[extra, extra + 1], [own.start, own.start + 1]] = x_scale / std
                extra += 2
        return r, j_all

    fit = levenberg_marquardt(evaluate, theta0, max_nfev=200)
    cov = joint_covariance(fit.jac, datas)
    rel_cov = np.asarray(cov[:_P, :_P], float)
    rel_std = np.sqrt(np.clip(np.diag(rel_cov), 0.0, None))
    values = responses[0].values(fit.x)
    params = guess.replace(**{name: values[name] for name in FITTED})
    parts = []
    words = [s.initial_prior for s in singles] if singles is not None else ["" if f is None else "fused" for f in fused]
    for j, (data, response, said) in enumerate(zip(datas, responses, words, strict=True)):
        own = fit.x[_P + RELEASE_UNKNOWNS * j: _P + RELEASE_UNKNOWNS * (j + 1)]
        residual = fit.fun[offsets[j]:offsets[j + 1]]
        dof = max(1, residual.size - RELEASE_UNKNOWNS - _P)
        parts.append(ReleaseFit((float(own[0] * response.x_scale), float(own[1] * response.x_scale)),
                                float(np.sqrt(np.sum(residual ** 2) / dof)), float(data.t_s[-1]),
                                int(data.t_s.shape[0]), said))
    residuals = fit.fun[:offsets[-1]]
    ratio = float(np.sqrt(np.sum(residuals ** 2) / max(1, residuals.size - p)))
    prior_words = _joint_prior_words([part.initial_prior for part in parts])
    first = parts[0]
    return Identification(params, rel_std, rel_cov, first.initial_displacement_m, ratio, first.window_s,
                          sum(part.samples for part in parts), tuple(float(v) for v in fit.x), prior_words,
                          tuple(parts))


def _pooled_log_parameters(singles: Sequence[Identification]) -> FloatArray:
    """The precision-weighted mean of the releases' own log-parameter estimates, where the joint fit starts.

    Each is weighted by its fit's relative covariance; their plain mean if a covariance cannot be inverted.
    """
    logs = [np.asarray(s.solution[:_P], float) for s in singles]
    try:
        weights = [np.linalg.inv(np.asarray(s.relative_cov, float)) for s in singles]
        total = np.sum(weights, axis=0)
        pooled = np.linalg.solve(total, np.sum([w @ x for w, x in zip(weights, logs, strict=True)], axis=0))
        if np.all(np.isfinite(pooled)):
            return np.asarray(pooled, float)
    except np.linalg.LinAlgError:
        pass
    return np.asarray(np.mean(logs, axis=0), float)


def _joint_prior_words(words: Sequence[str]) -> str:
    """What became of the plan's initial state over the releases.

    As one release's when all agree, else release by release.
    """
    if all(w == words[0] for w in words):
        return words[0]
    return "; ".join(f"release {j}: {w or 'none given'}" for j, w in enumerate(words, 1))


def joint_covariance(jac: FloatArray, datas: Sequence[FitData]) -> FloatArray:
    """The covariance of a joint fit's unknowns (:func:`identify_joint`).

    Parameters
    ----------
    jac : ndarray of float, shape (m, p)
        The fit's weighted Jacobian: each release's ``2 n`` sample rows in turn, then the prior's rows.
    datas : sequence of FitData
        Each release's samples, in order.

    Returns
    -------
    ndarray of float, shape (p, p)
        :func:`parameter_covariance`'s sandwich ``H^-1 (sum over the releases of Jw' R Jw + Je' Je) H^-1``, the
        releases' noise independent of one another (each its own stretch of samples), each correlated within
        itself through the low-pass; ``inf`` throughout where ``H`` is singular.
    """
    p = jac.shape[1]
    try:
        h_inv = np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        return np.full((p, p), np.inf)
    if not np.all(np.isfinite(h_inv)):
        return np.asarray(h_inv, float)
    info = np.zeros((p, p))
    row = 0
    for j, data in enumerate(datas):
        n = data.t_s.shape[0]
        cols = np.r_[0:_P, _P + RELEASE_UNKNOWNS * j: _P + RELEASE_UNKNOWNS * (j + 1)]
        block = jac[row:row + 2 * n][:, cols].reshape(n, 2, cols.size)
        info[np.ix_(cols, cols)] += residual_correlation_information(block, data, np.ones(n, bool))
        row += 2 * n
    extra = jac[row:]
    info += extra.T @ extra
    cov = h_inv @ info @ h_inv
    return np.asarray(0.5 * (cov + cov.T), float)


def residual_correlation_information(jw: FloatArray, data: FitData, use: npt.NDArray[np.bool_]) -> FloatArray:
    """``Jw' R Jw``: the information of samples whose noise is correlated through the low-pass.

    Parameters
    ----------
    jw : ndarray of float, shape (n, 2, p)
        The weighted Jacobian of the samples ``use``.
    data : FitData
        The samples.
    use : ndarray of bool, shape (N,)
        Which of ``data``'s samples the fit used.

    Returns
    -------
    ndarray of float, shape (p, p)
        ``Jw' R Jw``, with ``R`` the correlation of their weighted noise.

    Notes
    -----
    ``R``: white noise at the recording's rate, each sample weighted by the inverse
    of its own noise, the filtered samples correlated through the low-pass (``rho = acf(dq) / acf(0)`` between two
    filtered samples ``dq`` recording samples apart, ``taps[dq] / sqrt(acf(0))`` between a raw and a filtered
    one), the two DOFs independent. Without the samples' indices or a filter: ``Jw' Jw`` (independent samples).

    The low-passed samples decimated to the fit's rate are not independent: in the pantograph's band their noise
    density is ``1 / (step * sum(taps**2))`` times (1.30 at 1 kHz) what independent samples of their variance
    would have.
    """
    taps = np.asarray(data.taps, float)
    n = data.t_s.shape[0]
    if taps.size == 0 or data.sample_index.shape[0] != n or data.filtered.shape[0] != n:
        return np.asarray(np.einsum("nda,ndb->ab", jw, jw), float)
    q = data.sample_index[use]
    lp = data.filtered[use]
    size = taps.shape[0]
    half = size // 2
    acf = np.correlate(taps, taps, "full")[size - 1:]
    gain = float(np.sqrt(acf[0]))
    raw_i, lp_i = np.flatnonzero(~lp), np.flatnonzero(lp)
    ql = q[lp_i]
    out = np.zeros((jw.shape[2], jw.shape[2]))
    m = ql.shape[0]
    uniform = m > 1 and bool(np.all(np.diff(ql) == ql[1] - ql[0]))
    if uniform:  # evenly decimated (as fit_samples takes them): one correlation per lag, both DOFs at once
        by_dof = np.ascontiguousarray(np.swapaxes(jw[lp_i], 0, 1))  # (DOF, m, unknown)
        spacing = abs(int(ql[1] - ql[0]))
        for lag in range(min(m, (size - 1) // spacing + 1) if spacing else m):
            products = np.matmul(np.swapaxes(by_dof[:, :m - lag], 1, 2), by_dof[:, lag:])
            term = (acf[lag * spacing] / acf[0]) * products.sum(axis=0)
            out += term if lag == 0 else term + term.T
    for d in range(jw.shape[1]):
        gr, gl = jw[raw_i, d, :], jw[lp_i, d, :]
        out += gr.T @ gr
        for lag in range(0 if uniform else ql.shape[0]):
            dq = ql[lag:] - ql[:ql.shape[0] - lag]
            near = np.abs(dq) < size
            if not np.any(near):
                break
            rho = np.where(near, acf[np.minimum(np.abs(dq), size - 1)], 0.0) / acf[0]
            term = gl[:ql.shape[0] - lag].T @ (gl[lag:] * rho[:, None])
            out += term if lag == 0 else term + term.T
        if raw_i.size and lp_i.size:
            close = ql <= int(np.max(q[raw_i])) + half
            dq = q[raw_i][:, None] - ql[close][None, :]
            mix = np.where(np.abs(dq) <= half, taps[np.clip(half + dq, 0, size - 1)], 0.0) / gain
            term = gr.T @ mix @ gl[close]
            out += term + term.T
    return out


def parameter_covariance(jac: FloatArray, data: FitData, use: npt.NDArray[np.bool_]) -> FloatArray:
    """The covariance of the fit's unknowns.

    Parameters
    ----------
    jac : ndarray of float, shape (m, p)
        The fit's weighted Jacobian: 2 n rows of samples, DOF fastest, then any rows of independent extra
        measurements such as a prior.
    data : FitData
        The samples.
    use : ndarray of bool, shape (N,)
        Which of ``data``'s samples the fit used.

    Returns
    -------
    ndarray of float, shape (p, p)
        The covariance of all the unknowns (the parameters' block is marginal over the initial displacements,
        biases and release instant); ``inf`` throughout where the fit's normal matrix is singular.

    Notes
    -----
    The sandwich ``H^-1 (Jw' R Jw +
    Je' Je) H^-1`` with ``H = J' J`` the fit's own normal matrix and ``R`` the samples' noise correlation
    (:func:`residual_correlation_information`). The weights are those of independent samples, so the fit is a
    little short of efficient, and ``H^-1`` alone would be too small (by about 1.2 in variance at 1 kHz); the
    sandwich is the estimate's actual covariance, and agrees with the scatter of estimates over noise seeds and
    with the Cramer-Rao bound of the raw samples.
    """
    p = jac.shape[1]
    n = int(np.count_nonzero(use))
    try:
        h_inv = np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        return np.full((p, p), np.inf)
    if jac.shape[0] < 2 * n or not np.all(np.isfinite(h_inv)):
        return np.asarray(h_inv, float)
    extra = jac[2 * n:]
    info = residual_correlation_information(jac[:2 * n].reshape(n, 2, p), data, use) + extra.T @ extra
    cov = h_inv @ info @ h_inv
    return np.asarray(0.5 * (cov + cov.T), float)
