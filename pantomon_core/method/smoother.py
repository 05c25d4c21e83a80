"""The state of both DOFs from their accelerations.

A steady-state Kalman filter and Rauch-Tung-Striebel smoother on the lumped model.

After the release the pantograph moves freely: ``v' = -M^-1 (K x + C v) + f``, where ``f`` (m/s^2, one per DOF)
is whatever the linear model does not explain (a parameter the fit got slightly wrong, the forces of a nonlinear
fault): a first-order Gauss-Markov process of stationary standard deviation ``force_std_mps2`` and correlation time
``force_time_s``. An accelerometer reads ``a = v' + b + e``: ``b`` its residual bias (a slow random walk), ``e`` its
white noise. The state ``z = (x_p, x_s, v_p, v_s, f_p, f_s, b_p, b_s)`` evolves by the model's exact
discretisation. The smoother follows the model where the data agree with it and the data where they do not, so a
fault the linear model cannot show still shows in the trajectory; integrating the accelerations instead lets the
noise walk the velocity and the displacement away (per second at 1 kHz and 0.02 m/s^2 about 0.6 mm/s and 0.4 mm).
A force constant over the whole response would shift the equilibrium and read nothing on the accelerometers (a
random walk there would be unobservable): ``f`` is zero-mean, and the rest position is the equilibrium.

The model and the noise are stationary, so the filter's and the smoother's gains are their steady-state values
(the Riccati equation solved by doubling): both passes are linear recursions with constant matrices, run in their
eigenbases as first-order recursions, on the means of boxes of samples at 100 Hz (:func:`smooth`), with numpy
alone. O(n) with 8 x 8 matrices: about 25 ms for 75 s at 1 kHz.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import AnalysisError
from pantomon_core.method.identification import RELEASE_SHIFT_UNIT_S, FitData, Identification
from pantomon_core.method.reconstruction import DofTrajectory, Reconstruction
from pantomon_core.model.lumped import state_matrix
from pantomon_core.model.params import PantographParams
from pantomon_core.typing import FloatArray

ComplexArray = npt.NDArray[np.complex128]

DOUBLING_ITERATIONS = 80
DOUBLING_TOLERANCE = 1e-12
_QUADRATURE = np.polynomial.legendre.leggauss(8)
_FORGOTTEN = 36.8
"""``exp(-36.8)`` is 1e-16: a mode's past beyond this many time constants is below round-off."""
_MAX_BLOCK = 512
_GROWTH_LIMIT = 1e6
"""A block of the first-order recursion is at most so long that ``|lam|^-c`` stays below this (round-off grows
with it)."""
BOX_RATE_HZ = 100.0
"""The smoother's recursion runs on the means of boxes of samples at this rate (Hz); see :func:`smooth`."""


N_STATES = 8
"""``(x_p, x_s, v_p, v_s, f_p, f_s, b_p, b_s)``."""


@dataclass(frozen=True)
class SmootherNoise:
    """The smoother's noise model.

    Parameters
    ----------
    measurement_std_mps2 : tuple of (float, float)
        The per-sample white noise of each accelerometer (frame, head), m/s^2.
    force_std_mps2 : tuple of (float, float)
        The stationary standard deviation of the unexplained acceleration on each DOF (frame, head), m/s^2 (a
        first-order Gauss-Markov process: what the linear model does not explain).
    force_time_s : float
        Its correlation time, s.
    bias_psd : float
        The intensity of the random walk of each accelerometer's residual bias, (m/s^2)^2 / s.
    """

    measurement_std_mps2: tuple[float, float]
    force_std_mps2: tuple[float, float]
    force_time_s: float = 0.5
    bias_psd: float = 1e-10


@dataclass(frozen=True)
class SmoothedStates:
    """The smoother's output.

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        The model's time of each sample (from the release), s.
    states : ndarray of float, shape (n, 4)
        ``(x_p, x_s, v_p, v_s)`` at each sample, m and m/s.
    initial_state : ndarray of float, shape (8,)
        The smoothed state at the release itself (t = 0).
    std : ndarray of float, shape (8,)
        The steady-state smoothed standard deviation of each state (the noise of the estimate away from the ends).
    box_t_s : ndarray of float, shape (m,)
        The time of the last sample of each box, s.
    box_states : ndarray of float, shape (m, 8)
        The whole smoothed state ``(x_p, x_s, v_p, v_s, f_p, f_s, b_p, b_s)`` (m, m/s, m/s^2) there.
    """

    t_s: FloatArray
    states: FloatArray
    initial_state: FloatArray
    std: FloatArray
    box_t_s: FloatArray
    box_states: FloatArray


class _Model:
    """The 8-state model's exact transition over any time ``tau``.

    The free response ``exp(A tau)`` of the 4 x 4 state matrix ``A``, driven by the unexplained accelerations ``f``
    (each decaying as ``exp(-t / T)``), and the biases constant: ``Phi(tau) = [[E, W, 0], [0, e I, 0], [0, 0, I]]`` with
    ``E = exp(A tau)``, ``e = exp(-tau / T)`` and ``W = int_0^tau exp(A (tau - s)) B e(s) ds`` (``B`` puts ``f`` on the
    accelerations), in the eigenbasis of ``A``.
    """

    def __init__(self, params: PantographParams, force_time_s: float) -> None:
        self.a = state_matrix(params)
        self.lam, self.vec = np.linalg.eig(self.a)
        if np.linalg.cond(self.vec) > 1e10:
            raise AnalysisError("the model is (nearly) defective: cannot estimate the state with it")
        self.inv = np.linalg.inv(self.vec)
        self.inv_b = self.inv[:, 2:]  # V^-1 B
        self.rate = 1.0 / force_time_s

    def transition(self, tau_s: float) -> FloatArray:
        """``Phi(tau)``, (8, 8)."""
        return np.asarray(self.transitions(np.array([tau_s]))[0])

    def transitions(self, tau_s: npt.ArrayLike) -> FloatArray:
        """``Phi`` at each of the times ``tau_s`` (m,), shape (m, 8, 8)."""
        lam = self.lam
        tau = np.asarray(tau_s, float)[:, None]
        e = np.exp(lam * tau)                                      # (m, 4)
        decay = np.exp(-self.rate * tau)                           # (m, 1)
        # int_0^tau e^(lam (tau - s)) e^(-rate s) ds = (e^(lam tau) - e^(-rate tau)) / (lam + rate)
        gap = lam + self.rate
        close = np.abs(gap * tau) < 1e-8
        driven = np.where(close, tau * e, (e - decay) / np.where(close, 1.0, gap))
        phi = np.broadcast_to(np.eye(N_STATES), (tau.shape[0], N_STATES, N_STATES)).copy()
        phi[:, :4, :4] = np.real((self.vec[None] * e[:, None, :]) @ self.inv)
        phi[:, :4, 4:6] = np.real((self.vec[None] * driven[:, None, :]) @ self.inv_b)
        phi[:, 4, 4] = phi[:, 5, 5] = decay[:, 0]
        return phi

    def measurement(self) -> FloatArray:
        """``H`` (2, 8): the accelerations the model gives, the unexplained ones and the biases."""
        h = np.zeros((2, N_STATES))
        h[:, :4] = self.a[2:]
        h[:, 4:6] = np.eye(2)
        h[:, 6:] = np.eye(2)
        return h

    def process_covariance(self, dt_s: float, noise: SmootherNoise) -> FloatArray:
        """``Q = int_0^dt Phi(s) G S G' Phi(s)' ds``: the process noise over one step.

        The white noise driving ``f`` (intensity ``2 sigma^2 / T``, a stationary variance ``sigma^2``) by
        Gauss-Legendre quadrature (8 nodes: exact to round-off for the short steps used here), and the biases'
        random walk.
        """
        nodes, weights = _QUADRATURE
        s = np.diag(2.0 * np.square(np.asarray(noise.force_std_mps2, float)) * self.rate)
        q = np.zeros((N_STATES, N_STATES))
        for col, weight in zip(self.transitions(0.5 * dt_s * (nodes + 1.0))[:, :, 4:6], weights, strict=True):
            q += 0.5 * dt_s * weight * (col @ s @ col.T)  # Phi(s) G S G' Phi(s)' at the node
        q[6:, 6:] += noise.bias_psd * dt_s * np.eye(2)
        return 0.5 * (q + q.T)


def filter_riccati(f: FloatArray, h: FloatArray, q: FloatArray, r: FloatArray) -> FloatArray:
    """The predicted covariance of the steady-state Kalman filter of ``z' = F z + w``, ``y = H z + e``.

    Parameters
    ----------
    f : ndarray of float, shape (d, d)
        ``F``, the state transition.
    h : ndarray of float, shape (k, d)
        ``H``, the measurement matrix.
    q : ndarray of float, shape (d, d)
        ``Q``, the process noise's covariance.
    r : ndarray of float, shape (k, k)
        ``R``, the measurement noise's covariance.

    Returns
    -------
    ndarray of float, shape (d, d)
        ``P``, the solution of ``P = F P F' - F P H' (H P H' + R)^-1 H P F' + Q``.

    Raises
    ------
    AnalysisError
        The iteration does not converge (a model the data cannot observe).

    Notes
    -----
    By the structure-preserving doubling algorithm (quadratic convergence: a few dozen steps however slow the
    filter is; the same as ``scipy.linalg.solve_discrete_are(F', H', Q, R)``, which the tests compare).
    """
    a = f.T.copy()
    g = h.T @ np.linalg.solve(r, h)
    x = q.copy()
    eye = np.eye(a.shape[0])
    for _ in range(DOUBLING_ITERATIONS):
        w = np.linalg.inv(eye + g @ x)
        a_next = a @ w @ a
        g_next = g + a @ w @ g @ a.T
        x_next = x + a.T @ x @ w @ a
        x_next = 0.5 * (x_next + x_next.T)
        if np.max(np.abs(x_next - x)) <= DOUBLING_TOLERANCE * max(1e-300, float(np.max(np.abs(x_next)))):
            return np.asarray(x_next)
        a, g, x = a_next, 0.5 * (g_next + g_next.T), x_next
    raise AnalysisError("the state estimator does not settle (the Riccati iteration does not converge)")


def discrete_lyapunov(a: FloatArray, c: FloatArray) -> FloatArray:
    """The solution of the discrete Lyapunov equation ``X = A X A' + C``.

    Parameters
    ----------
    a : ndarray of float, shape (d, d)
        ``A``, of spectral radius below 1.
    c : ndarray of float, shape (d, d)
        ``C``.

    Returns
    -------
    ndarray of float, shape (d, d)
        ``X = sum_k A^k C A'^k``, by doubling.

    Raises
    ------
    AnalysisError
        The doubling does not converge (a spectral radius of 1 or more).
    """
    x = c.copy()
    ak = a.copy()
    for _ in range(DOUBLING_ITERATIONS):
        step = ak @ x @ ak.T
        x = x + step
        ak = ak @ ak
        if np.max(np.abs(step)) <= DOUBLING_TOLERANCE * max(1e-300, float(np.max(np.abs(x)))):
            return np.asarray(0.5 * (x + x.T))
    raise AnalysisError("the state estimator does not settle (the smoother's covariance does not converge)")


@dataclass(frozen=True)
class SteadyGains:
    """The steady-state filter and smoother of ``z' = F z + w``, ``y = H z + e``.

    Parameters
    ----------
    kalman : ndarray of float, shape (8, 2)
        ``K``, the Kalman gain.
    rts : ndarray of float, shape (8, 8)
        ``G``, the RTS smoother's gain.
    predicted : ndarray of float, shape (8, 8)
        The predicted state's covariance.
    filtered : ndarray of float, shape (8, 8)
        The filtered state's.
    smoothed : ndarray of float, shape (8, 8)
        The smoothed state's.
    """

    kalman: FloatArray
    rts: FloatArray
    predicted: FloatArray
    filtered: FloatArray
    smoothed: FloatArray


def steady_gains(f: FloatArray, h: FloatArray, q: FloatArray, r: FloatArray) -> SteadyGains:
    """The steady-state Kalman gain, RTS gain and the covariances.

    Parameters
    ----------
    f : ndarray of float, shape (d, d)
        ``F``, the state transition.
    h : ndarray of float, shape (k, d)
        ``H``, the measurement matrix.
    q : ndarray of float, shape (d, d)
        ``Q``, the process noise's covariance.
    r : ndarray of float, shape (k, k)
        ``R``, the measurement noise's covariance.

    Returns
    -------
    SteadyGains
        The gains and covariances.

    Raises
    ------
    pantomon_core.errors.AnalysisError
        As :func:`filter_riccati` and :func:`discrete_lyapunov`.
    """
    p = filter_riccati(f, h, q, r)
    s = h @ p @ h.T + r
    k = np.asarray(np.linalg.solve(s, h @ p).T, float)
    p_filtered = p - k @ h @ p
    p_filtered = np.asarray(0.5 * (p_filtered + p_filtered.T), float)
    g = np.asarray(np.linalg.solve(p, f @ p_filtered).T, float)  # P+ F' P^-1 (P symmetric)
    # P_s = P+ + G (P_s - P) G'  ->  P_s = G P_s G' + (P+ - G P G')
    p_smoothed = discrete_lyapunov(g, p_filtered - g @ p @ g.T)
    return SteadyGains(k, g, p, p_filtered, p_smoothed)


def _modal_halves(lam: ComplexArray) -> tuple[npt.NDArray[np.intp], FloatArray]:
    """The eigenvalues to keep of a real matrix's, and their weights in the real part of the sum.

    One of each complex-conjugate pair (weight 2), and the real ones (weight 1).
    """
    keep: list[int] = []
    weights: list[float] = []
    used = np.zeros(lam.shape[0], bool)
    scale = max(1.0, float(np.max(np.abs(lam))))
    for i in range(lam.shape[0]):
        if used[i]:
            continue
        used[i] = True
        if abs(lam[i].imag) <= 1e-12 * scale:
            keep.append(i)
            weights.append(1.0)
            continue
        rest = np.flatnonzero(~used)
        partner = int(rest[np.argmin(np.abs(lam[rest] - np.conj(lam[i])))])
        used[partner] = True
        keep.append(i if lam[i].imag > 0 else partner)
        weights.append(2.0)
    return np.array(keep, dtype=np.intp), np.array(weights)


def _first_order(lam: complex, x: ComplexArray, y0: complex) -> ComplexArray:
    """``y[k] = lam y[k-1] + x[k]`` with ``y[-1] = y0`` (``|lam| <= 1``).

    In blocks short enough that ``|lam|^-c`` stays below :data:`_GROWTH_LIMIT`, each block as ``lam^i cumsum(lam^-j
    x[j])`` (no matrix products: the small ones a multi-threaded BLAS runs slowly), carried from block to block.
    """
    if lam == 0:
        return np.asarray(x.copy())
    n = x.shape[0]
    decay = -np.log(abs(lam))
    c = int(min(_MAX_BLOCK, max(1, np.floor(np.log(_GROWTH_LIMIT) / decay)) if decay > 0 else _MAX_BLOCK))
    c = min(c, max(1, n))
    blocks = -(-n // c)
    terms = int(np.ceil(_FORGOTTEN / decay)) if decay > 0 else n
    if terms < min(n, blocks // 3):
        # a fast mode forgets within a few samples: the recursion is a short FIR (lam^j below 1e-16 beyond it)
        y = x.copy()
        power = complex(1.0)
        for j in range(1, terms):
            power *= lam
            y[j:] += power * x[:-j]
        y[:terms] += lam ** np.arange(1, terms + 1, dtype=float) * y0
        return np.asarray(y)
    padded = np.zeros(blocks * c, complex)
    padded[:n] = x
    grow = lam ** -np.arange(c, dtype=float)
    shrink = lam ** np.arange(c, dtype=float)
    local = np.cumsum(padded.reshape(blocks, c) * grow, axis=1) * shrink  # each block from rest
    step = lam ** c
    ends = local[:, -1]
    carried = np.empty(blocks + 1, complex)
    carried[0] = y0
    for b in range(blocks):
        carried[b + 1] = ends[b] + step * carried[b]
    out = local + np.outer(carried[:-1], shrink * lam)  # the previous block's last value, lam^(i+1) later
    return np.asarray(out.reshape(-1)[:n])


def linear_recursion(m: FloatArray, u: FloatArray, z0: FloatArray) -> FloatArray:
    """A linear recursion ``z[k] = M z[k-1] + u[k]`` for ``k = 0 .. n-1`` with ``z[-1] = z0``.

    Parameters
    ----------
    m : ndarray of float, shape (d, d)
        ``M``, real, of spectral radius at most 1.
    u : ndarray of float, shape (n, d)
        The inputs.
    z0 : ndarray of float, shape (d,)
        The state before the first.

    Returns
    -------
    ndarray of float, shape (n, d)
        ``z``.

    Notes
    -----
    In the eigenbasis of ``M`` (one of each complex-conjugate pair), a first-order recursion per eigenvalue
    (:func:`_first_order`).
    """
    lam_all, vec_all = np.linalg.eig(m)
    inv_all = np.linalg.inv(vec_all)
    keep, weights = _modal_halves(lam_all)
    lam = lam_all[keep]
    inv = inv_all[keep]
    vec = vec_all[:, keep] * weights
    # the complex products as real ones (a complex matrix product of these shapes is several times slower)
    xi = u @ inv.real.T + 1j * (u @ inv.imag.T)
    start = inv @ z0
    modal = np.empty(xi.shape, complex)
    for j in range(lam.shape[0]):
        modal[:, j] = _first_order(complex(lam[j]), xi[:, j], complex(start[j]))
    return np.asarray(modal.real @ vec.real.T - modal.imag @ vec.imag.T)


def _box_measurement(model: _Model, h: FloatArray, length: int, dt_s: float) -> FloatArray:
    """``H`` of the mean of ``length`` samples ``dt_s`` apart, on the state at the last of them.

    ``mean_j H Phi(-j dt)``: the model carries the state back within the box; exact for it.
    """
    phi = model.transitions(np.asarray(-dt_s * np.arange(length), float))
    return np.asarray(np.mean(np.matmul(h, phi), axis=0))


def smooth(t_s: FloatArray, accel_mps2: FloatArray, params: PantographParams, initial_state: FloatArray,
           noise: SmootherNoise, skip_s: float = 0.0, box_rate_hz: float = BOX_RATE_HZ) -> SmoothedStates:
    """The smoothed state of a free response from the release on.

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        Sample times from the release, s, uniform (the first may be slightly before the release).
    accel_mps2 : ndarray of float, shape (n, 2)
        Both DOFs' gravity-free accelerations, m/s^2.
    params : PantographParams
        The model (the identified one: the healthy model is wrong for a faulty unit).
    initial_state : ndarray of float, shape (8,)
        The state at the release (t = 0): at rest at the initial displacements, no unexplained acceleration, the
        residual biases.
    noise : SmootherNoise
        The noise model.
    skip_s : float
        Samples before this time, s, are not used (the anti-alias filter's smear of the release step): the filter
        starts after it from ``initial_state`` carried there by the model, and the states before it (and at the
        release) are the first smoothed state carried back by the model.
    box_rate_hz : float
        The rate of the boxes, Hz.

    Returns
    -------
    SmoothedStates
        The smoothed states at every sample, at the release and at each box.

    Raises
    ------
    AnalysisError
        Too few samples, or a model the estimator cannot settle on.

    Notes
    -----
    The samples are taken in boxes of ``round(rate / box_rate_hz)`` (at least one): the filter and the smoother run
    on the boxes' means, whose relation to the state at a box's last sample the model gives exactly, and the state
    at every sample is the smoothed state of its box carried back by the model. The pantograph's motion is below
    10 Hz: the boxes lose nothing of it, and the recursion has a tenth of the steps at 1 kHz.
    """
    t = np.asarray(t_s, float)
    y = np.asarray(accel_mps2, float)
    n = t.shape[0]
    k0 = int(np.searchsorted(t, skip_s, side="left"))
    if n - k0 < 3:
        raise AnalysisError("too few samples to estimate the state")
    dt = float(t[k0 + 1] - t[k0])
    length = max(1, round(1.0 / (dt * box_rate_hz)))
    boxes = (n - k0) // length
    if boxes < 3:
        raise AnalysisError("too few samples to estimate the state")
    model = _Model(params, noise.force_time_s)
    span = length * dt
    f = model.transition(span)
    h = _box_measurement(model, model.measurement(), length, dt)
    q = model.process_covariance(span, noise)
    sigma = np.maximum(np.asarray(noise.measurement_std_mps2, float), 1e-9) / np.sqrt(length)
    gains = steady_gains(f, h, q, np.diag(np.square(sigma)))
    k, g = gains.kalman, gains.rts
    ikh = np.eye(N_STATES) - k @ h
    stop = k0 + boxes * length
    yy = y[k0:stop].reshape(boxes, length, 2).mean(axis=1)
    last = k0 + length - 1                                   # the first box's last sample
    # predictions z-[i]: z-[i+1] = F (I - K H) z-[i] + F K y[i], z-[0] = the initial state carried to the first box
    start = model.transition(float(t[last])) @ np.asarray(initial_state, float)
    pred = np.empty((boxes, N_STATES))
    pred[0] = start
    pred[1:] = linear_recursion(f @ ikh, yy[:-1] @ (f @ k).T, start)
    filtered = pred @ ikh.T + yy @ k.T                       # z+[i] = (I - K H) z-[i] + K y[i]
    # backward: zs[i] = G zs[i+1] + (z+[i] - G z-[i+1]), zs[m-1] = z+[m-1]
    offset = filtered[:-1] - pred[1:] @ g.T
    back = np.empty((boxes, N_STATES))
    back[-1] = filtered[-1]
    back[:-1] = linear_recursion(g, offset[::-1], filtered[-1])[::-1]
    # every sample: its box's smoothed state carried back (j samples before the box's last), those before the first
    # box and after the last carried from the nearest box
    states = np.empty((n, 4))
    back_in_box = model.transitions(np.asarray(-dt * np.arange(length - 1, -1, -1), float))[:, :4]          # (L, 4, 8)
    within = back_in_box.transpose(2, 0, 1).reshape(N_STATES, 4 * length)               # (8, 4 L)
    states[k0:stop] = (back @ within).reshape(-1, 4)
    if k0:
        states[:k0] = model.transitions(t[:k0] - t[last])[:, :4] @ back[0]
    if stop < n:
        states[stop:] = model.transitions(t[stop:] - t[stop - 1])[:, :4] @ back[-1]
    at_release = model.transition(-float(t[last])) @ back[0]
    return SmoothedStates(t, states, at_release, np.sqrt(np.clip(np.diag(gains.smoothed), 0.0, None)),
                          t[k0 + length - 1:stop:length], back)


__all__ = ["SmoothedStates", "SmootherNoise", "SteadyGains", "discrete_lyapunov", "filter_riccati",
           "linear_recursion", "smooth", "smoothed_reconstruction", "steady_gains"]


FORCE_RELATIVE = 0.025
"""The unexplained acceleration the smoother allows at least, relative to the noise of the fit's samples
(stationary std): enough to follow a model that is right to a fraction of a percent, far below what a fault
leaves."""
FORCE_FLOOR_MPS2 = 1e-7
SKIP_SMEAR_S = 0.006
SKIP_SMEAR_SAMPLES = 4.5
"""The anti-alias filter's smear of the release step: the first samples after it are not used (at least 6 ms, and
4.5 samples at a low rate)."""


def unexplained_std(ident: Identification, data: FitData) -> tuple[float, float]:
    """The unexplained acceleration per DOF the smoother allows.

    Parameters
    ----------
    ident : Identification
        The fit.
    data : FitData
        Its samples.

    Returns
    -------
    tuple of (float, float)
        Per DOF (frame, head), m/s^2: what the fit's residual holds beyond the noise, ``sigma sqrt(ratio^2 - 1)``
        (less three standard deviations of ``ratio^2`` over ``N`` residuals, ``sqrt(2 / N)``: zero where the linear
        model explains the response), and at least :data:`FORCE_RELATIVE` of ``sigma``, the noise of the fit's
        samples.
    """
    n = max(1, 2 * ident.samples - 9)
    excess = float(np.sqrt(max(ident.fit_ratio ** 2 - 1.0 - 3.0 * np.sqrt(2.0 / n), 0.0)))
    share = max(excess, FORCE_RELATIVE)
    return (max(FORCE_FLOOR_MPS2, share * float(data.noise_std_mps2[0])),
            max(FORCE_FLOOR_MPS2, share * float(data.noise_std_mps2[1])))


def smoothed_reconstruction(rec: Reconstruction, ident: Identification, data: FitData) -> Reconstruction:
    """A reconstruction with both DOFs' displacement and velocity from the smoother on the identified model.

    Parameters
    ----------
    rec : Reconstruction
        The integration's reconstruction.
    ident : Identification
        The identified model; the release instant, the initial displacements and the residual biases the fit found
        are the smoother's start.
    data : FitData
        The fit's samples.

    Returns
    -------
    Reconstruction
        ``rec`` with the smoothed trajectories (``method`` ``smoother``), the initial state at the release and
        their standard deviations.

    Raises
    ------
    pantomon_core.errors.AnalysisError
        The smoother cannot settle on the model.
    """
    theta = ident.solution
    shift_s = float(theta[8]) * RELEASE_SHIFT_UNIT_S if len(theta) > 8 else 0.0
    bias = np.asarray(theta[6:8], float) * data.noise_std_mps2 if len(theta) > 8 else np.zeros(2)
    start = np.zeros(N_STATES)
    start[:2] = ident.initial_displacement_m
    start[6:] = bias
    y = np.column_stack([rec.frame.a_mps2, rec.head.a_mps2])
    noise = SmootherNoise(rec.noise_std_mps2, unexplained_std(ident, data))
    out = smooth(rec.frame.t_s - shift_s, y, ident.params, start, noise,
                 skip_s=max(SKIP_SMEAR_S, SKIP_SMEAR_SAMPLES / rec.rate_hz))
    z = out.states
    frame = DofTrajectory(rec.frame.t_s, z[:, 0], z[:, 2], rec.frame.a_mps2)
    head = DofTrajectory(rec.head.t_s, z[:, 1], z[:, 3], rec.head.a_mps2)
    return replace(rec, frame=frame, head=head, method="smoother",
                   initial_state_m=(float(out.initial_state[0]), float(out.initial_state[1])),
                   displacement_std_m=(float(out.std[0]), float(out.std[1])),
                   velocity_std_mps=(float(out.std[2]), float(out.std[3])))
