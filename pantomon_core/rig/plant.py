"""Linear plant simulation by exact discretisation (zero-order hold on the inputs).

The plant is the 2-DOF model with the shaker on the frame. Inputs per sample ``w = (u, u_dot, f)``:
commanded shaker position (m) and velocity (m/s), used in position mode through the stiff coupling, and
the shaker force (N). Two configurations share one state: *coupled* (position mode) and *free*
(force mode or released).

For each configuration ``z[k+1] = Phi z[k] + Gamma w[k]`` with ``Phi = expm(A dt)`` and
``Gamma = int_0^dt expm(A s) ds B`` (exact for inputs held over a step). The recursion runs in the
eigenbasis of ``Phi`` (diagonal), which makes one step a handful of complex multiplications
(:meth:`LinearPlant.step`, the live node's streaming path) and a block of steps a first-order IIR per
mode (:meth:`LinearPlant.advance`): :func:`first_order_recursion` where the inputs vary, and where they are
held (a hold, a step, the free response after a release) the same recursion in closed form, powers of
the modal multipliers. Both update the same modal state, so a simulation can mix them; the tests check
they agree to round-off.
"""

from __future__ import annotations

import itertools
import weakref
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import ParameterError
from pantomon_core.model.lumped import state_matrix
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.shaker import ShakerCoupling, ShakerMode
from pantomon_core.typing import FloatArray

ComplexArray = npt.NDArray[np.complex128]
_Stepper = Callable[[int, float, float, float], tuple[float, float]]
_POSITION = int(ShakerMode.POSITION)
_CHUNK = 4096  # samples per chunk of the closed-form batch path (fits the cache)
_POWERS_KEPT = 8  # block lengths whose powers of the modal multipliers are kept (LinearPlant._powers)
_RECURSION_CHUNK = 64  # samples per chunk of the varying-input recursion (first_order_recursion)


def input_matrix(p: PantographParams, coupling: ShakerCoupling, coupled: bool, head_gain: float | None = None
                 ) -> FloatArray:
    """B, shape (4, 3), for inputs ``(u, u_dot, f)``; with ``head_gain`` the coupled configuration also pulls the
    pan head towards ``head_gain * u`` (the simulated head holder, :func:`~pantomon_core.rig.shaker.head_hold_gain`)."""
    b = np.zeros((4, 3))
    if coupled:
        b[2, 0] = coupling.stiffness_n_per_m / p.m_p
        b[2, 1] = coupling.damping_ns_per_m / p.m_p
        if head_gain is not None:
            b[3, 0] = head_gain * coupling.head_stiffness_n_per_m / p.m_s
            b[3, 1] = head_gain * coupling.head_damping_ns_per_m / p.m_s
    b[2, 2] = 1.0 / p.m_p
    return b


def coupled_state_matrix(p: PantographParams, coupling: ShakerCoupling, head_gain: float | None = None) -> FloatArray:
    """A of position mode: the shaker's coupling on the frame, and with ``head_gain`` the head holder's on the
    head (both to the ground)."""
    a = state_matrix(p, coupling.stiffness_n_per_m, coupling.damping_ns_per_m)
    if head_gain is not None:
        a[3, 1] -= coupling.head_stiffness_n_per_m / p.m_s
        a[3, 3] -= coupling.head_damping_ns_per_m / p.m_s
    return a


def zoh_discretise(a: FloatArray, b: FloatArray, dt_s: float) -> tuple[FloatArray, FloatArray]:
    """``(Phi, Gamma)`` of ``z' = a z + b w`` for inputs held over ``dt_s``: one matrix exponential (the reference
    the plant's own eigenbasis discretisation is tested against)."""
    from scipy.linalg import expm

    n, m = b.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = a
    aug[:n, n:] = b
    e = expm(aug * dt_s)
    return e[:n, :n], e[:n, n:]


@dataclass(frozen=True)
class _ModalForm:
    """One configuration in the eigenbasis: ``eta[k+1] = mu * eta[k] + G w[k]``.

    Only one of each complex-conjugate pair is kept (``weight`` 2); real poles have weight 1.
    ``z = Re(V_w @ eta)`` and ``a = Re(C_w @ eta) + D w`` with the weights folded into V_w and C_w.
    """

    mu: ComplexArray        # (k,)
    one_minus_mu: ComplexArray  # (k,), 1 - mu without cancellation (-expm1(lambda dt))
    gain: ComplexArray      # (k, 3)
    to_state: ComplexArray  # (4, k), weighted
    from_state: ComplexArray  # (k, 4)
    accel_c: ComplexArray   # (2, k), weighted
    accel_d: FloatArray     # (2, 3)
    phi: FloatArray         # (4, 4), for reference
    gamma: FloatArray       # (4, 3)


def _modal_form(a: FloatArray, b: FloatArray, dt_s: float) -> _ModalForm:
    """The exact zero-order-hold discretisation in the eigenbasis of ``a`` (``a = V diag(lambda) V^-1``):
    ``Phi = V diag(e^(lambda dt)) V^-1`` and ``Gamma = V diag((e^(lambda dt) - 1) / lambda) V^-1 b``, the same as
    :func:`zoh_discretise`'s matrix exponential, with numpy alone (no scipy import for the live nodes)."""
    lam, vec = np.linalg.eig(a)
    if np.linalg.cond(vec) > 1e10:
        raise ParameterError("the model is (nearly) defective: repeated poles, cannot diagonalise; "
                             "change a damping value slightly")
    inv = np.linalg.inv(vec)
    growth = -np.expm1(lam * dt_s)  # 1 - e^(lambda dt), without cancellation
    held = np.where(lam != 0, -growth / np.where(lam != 0, lam, 1.0), dt_s)  # (e^(lambda dt) - 1) / lambda
    phi = np.real(vec @ np.diag(np.exp(lam * dt_s)) @ inv)
    gamma = np.real(vec @ (held[:, None] * (inv @ b)))
    keep = []
    weights = []
    used = np.zeros(lam.shape[0], bool)
    tol = 1e-9 * max(1.0, float(np.max(np.abs(lam))))
    for i, li in enumerate(lam):
        if used[i]:
            continue
        used[i] = True
        if abs(li.imag) <= tol:
            keep.append(i)
            weights.append(1.0)
            continue
        partner = next(j for j in range(lam.shape[0]) if not used[j] and abs(lam[j] - np.conj(li)) <= 1e-6 *
                       max(1.0, abs(li)))
        used[partner] = True
        keep.append(i if li.imag > 0 else partner)
        weights.append(2.0)
    idx = np.array(keep)
    w = np.array(weights)
    mu = np.exp(lam[idx] * dt_s)
    gain = (inv @ gamma)[idx]
    to_state = vec[:, idx] * w
    accel_c = (a[2:] @ vec)[:, idx] * w
    return _ModalForm(mu=mu, one_minus_mu=-np.expm1(lam[idx] * dt_s), gain=gain, to_state=to_state,
                      from_state=inv[idx], accel_c=accel_c, accel_d=b[2:].copy(), phi=phi, gamma=gamma)


def first_order_recursion(mu: complex, x: ComplexArray, y0: complex) -> ComplexArray:
    """``y[n] = mu y[n-1] + x[n]`` with ``y[-1] = y0`` (what ``scipy.signal.lfilter([1], [1, -mu], x, zi=[mu y0])``
    computes), shape (n,): chunks of ``_RECURSION_CHUNK`` samples at a time as one matrix product with the powers of
    ``mu`` (stable for ``|mu| <= 1``), carried from chunk to chunk."""
    n = x.shape[0]
    c = min(_RECURSION_CHUNK, max(1, n))
    powers = mu ** np.arange(c + 1)                          # mu^0 .. mu^c
    lags = np.arange(c)[:, None] - np.arange(c)[None, :]     # j - i
    toeplitz = np.where(lags >= 0, powers[np.clip(lags, 0, c)], 0.0)  # (c, c): mu^(j-i) for i <= j
    full, rem = divmod(n, c)
    padded = np.zeros((full + (1 if rem else 0), c), complex)
    padded.reshape(-1)[:n] = x
    local = padded @ toeplitz.T                              # each chunk as if it started from 0
    carry = powers[1:]                                       # mu^(j+1): the previous chunk's last value's share
    y = np.empty_like(local)
    prev = y0
    for k in range(local.shape[0]):
        y[k] = local[k] + carry * prev
        prev = y[k, -1]
    return np.asarray(y.reshape(-1)[:n])


def _real_rows(weights: ComplexArray) -> FloatArray:
    """``R`` (2k, p) with ``Re(eta @ weights.T) == eta.view(float) @ R`` for ``weights`` of shape (p, k):
    the complex product as one real matrix product on the interleaved (re, im) columns of ``eta``."""
    p, k = weights.shape
    out = np.empty((2 * k, p))
    out[0::2] = weights.real.T
    out[1::2] = -weights.imag.T
    return out


def _pieces(w: FloatArray) -> list[tuple[int, int, bool]]:
    """Split ``m`` samples of inputs into ``(start, stop, constant)`` pieces: the constant stretches at
    the start and the end (a hold, a released tail, a step) and the varying middle."""
    m, width = w.shape
    # rows where the input changes (element-wise on the flat array: fast for long, narrow inputs)
    changed = np.flatnonzero(w[1:] != w[:-1]) // width + 1
    if changed.size == 0:
        return [(0, m, True)]
    first, last = int(changed[0]), int(changed[-1])
    if first == last:
        return [(0, first, True), (first, m, True)]
    one_value_between = not np.any((changed != first) & (changed != last))
    return [(0, first, True), (first, last, one_value_between), (last, m, True)]


def _weak_step_slow(plant: LinearPlant) -> _Stepper:
    """``plant._step_slow`` without a strong reference to ``plant``."""
    ref = weakref.ref(plant)

    def step_slow(mode: int, u: float = 0.0, u_dot: float = 0.0, f: float = 0.0) -> tuple[float, float]:
        target = ref()
        if target is None:  # only the plant itself holds this function
            raise ParameterError("the plant this step belongs to no longer exists")
        return target._step_slow(mode, u, u_dot, f)

    return step_slow


class LinearPlant:
    """The linear pantograph with the shaker, stepped exactly at a fixed sample time.

    Args:
        params: the model parameters.
        dt_s: the step, s.
        coupling: the shaker's position-mode coupling.
        initial_state: ``(x_p, x_s, v_p, v_s)`` (m, m/s) at the first step.
        head_gain: the simulated head holder's target per metre of the frame's command in position mode (None: no
            holder, the head free on its springs, as on the rig; :func:`~pantomon_core.rig.shaker.head_hold_gain`).
    """

    def __init__(self, params: PantographParams, dt_s: float, coupling: ShakerCoupling | None = None,
                 initial_state: FloatArray | None = None, head_gain: float | None = None) -> None:
        if not (np.isfinite(dt_s) and dt_s > 0):
            raise ParameterError(f"sample time must be positive, got {dt_s!r}")
        self.params = params
        self.dt_s = float(dt_s)
        self.coupling = coupling or ShakerCoupling()
        self.head_gain = head_gain
        c = self.coupling
        self._forms = {
            False: _modal_form(state_matrix(params), input_matrix(params, c, False), dt_s),
            True: _modal_form(coupled_state_matrix(params, c, head_gain), input_matrix(params, c, True, head_gain),
                              dt_s),
        }
        self._coupled = False
        self._powers_cache: dict[tuple[bool, int], tuple[int, int, int, FloatArray, ComplexArray, ComplexArray]] = {}
        self._eta: ComplexArray = np.zeros(self._forms[False].mu.shape[0], complex)
        # the streaming hot path: a closure over Python scalars holding the modal state of the current
        # configuration (see _load_fast); _step_slow when none is loaded. Both reach _step_slow through a weak
        # reference: a bound method kept on the instance would make a reference cycle, and a process that builds
        # a plant per request (the exciter's limit check) would hold each plant, cached powers and all, until a
        # full garbage collection.
        self._slow: _Stepper = _weak_step_slow(self)
        self._fast: _Stepper = self._slow
        self._fast_state: Callable[[], tuple[complex, complex]] | None = None
        self.set_state(np.zeros(4) if initial_state is None else np.asarray(initial_state, float))

    # --- state -----------------------------------------------------------------------------------------
    @property
    def state(self) -> FloatArray:
        """The current state ``(x_p, x_s, v_p, v_s)``."""
        self._sync_from_fast()
        return np.real(self._forms[self._coupled].to_state @ self._eta)

    def set_state(self, state: FloatArray) -> None:
        self._sync_from_fast()
        self._eta = self._forms[self._coupled].from_state @ np.asarray(state, float)

    def _set_coupled(self, coupled: bool) -> None:
        if coupled != self._coupled:
            z = self.state
            self._coupled = coupled
            self._eta = self._forms[coupled].from_state @ z

    # --- streaming: one sample --------------------------------------------------------------------------
    def step(self, mode: int, u: float = 0.0, u_dot: float = 0.0, f: float = 0.0) -> tuple[float, float]:
        """Advance one sample with the command held over it.

        Returns the accelerations ``(a_p, a_s)`` (m/s^2) at the start of the step (the sample instant),
        consistent with :attr:`state` before the call.
        """
        return self._fast(mode, u, u_dot, f)

    def _step_slow(self, mode: int, u: float = 0.0, u_dot: float = 0.0, f: float = 0.0
                   ) -> tuple[float, float]:
        """A step that first switches the configuration (if the mode asks) and loads the fast path."""
        coupled = bool(mode == _POSITION)
        if coupled != self._coupled:
            self._set_coupled(coupled)
        self._load_fast()
        if self._fast_state is None:
            return self._step_generic(u, u_dot, f)
        return self._fast(mode, u, u_dot, f)

    def _load_fast(self) -> None:
        """Bind the modal form (two complex modes) into a closure over Python scalars: the per-sample
        hot path, a handful of complex multiplications without attribute lookups. The closure steps only
        in its own configuration; another mode goes through :meth:`_step_slow`. In the free configuration
        the position inputs have exactly zero gains, and the closure leaves those terms out (the same
        numbers: adding an exact zero changes nothing)."""
        self._sync_from_fast()
        form = self._forms[self._coupled]
        if form.mu.shape[0] != 2:
            return
        g = form.gain
        c = form.accel_c
        d = form.accel_d
        mu1, mu2 = complex(form.mu[0]), complex(form.mu[1])
        g1u, g1d, g1f = complex(g[0, 0]), complex(g[0, 1]), complex(g[0, 2])
        g2u, g2d, g2f = complex(g[1, 0]), complex(g[1, 1]), complex(g[1, 2])
        c11, c12, c21, c22 = complex(c[0, 0]), complex(c[0, 1]), complex(c[1, 0]), complex(c[1, 1])
        d0u, d0d, d0f = float(d[0, 0]), float(d[0, 1]), float(d[0, 2])
        d1u, d1d, d1f = float(d[1, 0]), float(d[1, 1]), float(d[1, 2])
        e1 = complex(self._eta[0])
        e2 = complex(self._eta[1])
        switch = self._slow

        def state() -> tuple[complex, complex]:
            return e1, e2

        if self._coupled:
            def fast(mode: int, u: float = 0.0, u_dot: float = 0.0, f: float = 0.0) -> tuple[float, float]:
                nonlocal e1, e2
                if mode != _POSITION:
                    return switch(mode, u, u_dot, f)
                ap = (c11 * e1 + c12 * e2).real + d0u * u + d0d * u_dot + d0f * f
                as_ = (c21 * e1 + c22 * e2).real + d1u * u + d1d * u_dot + d1f * f
                e1 = mu1 * e1 + g1u * u + g1d * u_dot + g1f * f
                e2 = mu2 * e2 + g2u * u + g2d * u_dot + g2f * f
                return ap, as_
        elif not any((g1u, g1d, g2u, g2d, d0u, d0d, d1u, d1d)):
            def fast(mode: int, u: float = 0.0, u_dot: float = 0.0, f: float = 0.0) -> tuple[float, float]:
                nonlocal e1, e2
                if mode == _POSITION:
                    return switch(mode, u, u_dot, f)
                ap = (c11 * e1 + c12 * e2).real + d0f * f
                as_ = (c21 * e1 + c22 * e2).real + d1f * f
                e1 = mu1 * e1 + g1f * f
                e2 = mu2 * e2 + g2f * f
                return ap, as_
        else:  # pragma: no cover - the free configuration has no position gains
            def fast(mode: int, u: float = 0.0, u_dot: float = 0.0, f: float = 0.0) -> tuple[float, float]:
                nonlocal e1, e2
                if mode == _POSITION:
                    return switch(mode, u, u_dot, f)
                ap = (c11 * e1 + c12 * e2).real + d0u * u + d0d * u_dot + d0f * f
                as_ = (c21 * e1 + c22 * e2).real + d1u * u + d1d * u_dot + d1f * f
                e1 = mu1 * e1 + g1u * u + g1d * u_dot + g1f * f
                e2 = mu2 * e2 + g2u * u + g2d * u_dot + g2f * f
                return ap, as_

        self._fast = fast
        self._fast_state = state

    def _sync_from_fast(self) -> None:
        """Take the modal state back from the fast path (before anything else reads or changes it)."""
        if self._fast_state is not None:
            self._eta = np.array(self._fast_state())
            self._fast_state = None
            self._fast = self._slow

    def _step_generic(self, u: float, u_dot: float, f: float) -> tuple[float, float]:
        form = self._forms[self._coupled]
        w = np.array([u, u_dot, f])
        a = np.real(form.accel_c @ self._eta) + form.accel_d @ w
        self._eta = form.mu * self._eta + form.gain @ w
        return float(a[0]), float(a[1])

    # --- batch: a block of samples ----------------------------------------------------------------------
    def advance(self, modes: npt.NDArray[np.integer], inputs: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Advance ``n`` samples.

        Args:
            modes: shaker mode per sample, shape (n,).
            inputs: ``(u, u_dot, f)`` per sample, shape (n, 3).

        Returns:
            ``(states, accelerations)``: the state at each sample instant, shape (n, 4), and the
            accelerations ``(a_p, a_s)`` there, shape (n, 2).
        """
        modes = np.asarray(modes)
        inputs = np.asarray(inputs, float)
        n = modes.shape[0]
        if inputs.shape != (n, 3):
            raise ValueError(f"inputs must have shape ({n}, 3), got {inputs.shape}")
        self._sync_from_fast()
        states = np.empty((n, 4))
        accels = np.empty((n, 2))
        coupled = modes == _POSITION
        if n and (coupled.all() or not coupled.any()) and (inputs == inputs[0]).all():
            # one configuration and one input throughout (a hold, a released block): the single piece that the
            # splitting below finds, without looking for it
            self._set_coupled(bool(coupled[0]))
            self._advance_constant(inputs[0], states, accels)
            return states, accels
        bounds = [0, *(np.flatnonzero(coupled[1:] != coupled[:-1]) + 1).tolist(), n]
        for seg_start, seg_stop in itertools.pairwise(bounds):
            if seg_stop == seg_start:
                continue
            self._set_coupled(bool(coupled[seg_start]))
            w_seg = inputs[seg_start:seg_stop]
            for a, b, constant in _pieces(w_seg):
                if b > a:
                    piece = slice(seg_start + a, seg_start + b)
                    if constant:
                        self._advance_constant(w_seg[a], states[piece], accels[piece])
                    else:
                        self._advance_varying(w_seg[a:b], states[piece], accels[piece])
        return states, accels

    def _advance_constant(self, w: FloatArray, states: FloatArray, accels: FloatArray) -> None:
        """Samples with one input held throughout, in closed form: ``eta[i] = s + mu^i (eta[0] - s)``
        about the fixed point ``s = G w / (1 - mu)`` (the same recursion, without running it).

        Written as real matrix products on chunks of ``C`` samples: with a table of ``mu^i`` for ``i < C``
        (interleaved real and imaginary parts, and a column of ones for the constant part), chunk ``c``
        is ``table @ R_c`` where ``R_c`` folds in ``mu^(c C)``, the offset and the output weights. The powers
        of ``mu`` depend only on the configuration and the length: they are kept for the last few lengths
        (the live node advances blocks of one length, where building them is most of the cost).
        """
        form = self._forms[self._coupled]
        m = states.shape[0]
        k = form.mu.shape[0]
        chunk, n_chunks, rem, table, starts, mu_m = self._powers(m)
        fixed = (form.gain @ w) / form.one_minus_mu
        offset = self._eta - fixed
        outputs = (
            (states, form.to_state * offset, np.real(form.to_state @ fixed)),
            (accels, form.accel_c * offset, np.real(form.accel_c @ fixed) + form.accel_d @ w),
        )
        for out, weights, constant in outputs:
            p = out.shape[1]
            v = starts[:, :, None] * weights.T[None, :, :]                  # (n_chunks + 1, k, p)
            r = np.empty((n_chunks + 1, 2 * k + 1, p))
            r[:, 0:2 * k:2] = v.real
            r[:, 1:2 * k:2] = -v.imag
            r[:, 2 * k] = constant
            if n_chunks:
                np.matmul(table, r[:n_chunks], out=out[:n_chunks * chunk].reshape(n_chunks, chunk, p))
            if rem:
                np.matmul(table[:rem], r[n_chunks], out=out[n_chunks * chunk:])
        self._eta = fixed + mu_m * offset

    def _powers(self, m: int) -> tuple[int, int, int, FloatArray, ComplexArray, ComplexArray]:
        """``(chunk, n_chunks, rem, table, starts, mu^m)`` of :meth:`_advance_constant` for ``m`` samples in
        the current configuration (computed as there, and kept for the last few lengths)."""
        key = (self._coupled, m)
        hit = self._powers_cache.get(key)
        if hit is not None:
            return hit
        mu = self._forms[self._coupled].mu
        k = mu.shape[0]
        chunk = min(m, _CHUNK)
        n_chunks, rem = divmod(m, chunk)
        fine = mu[None, :] ** np.arange(chunk)[:, None]                     # (chunk, k)
        table = np.empty((chunk, 2 * k + 1))
        table[:, 0:2 * k:2] = fine.real
        table[:, 1:2 * k:2] = fine.imag
        table[:, 2 * k] = 1.0
        starts = mu[None, :] ** (chunk * np.arange(n_chunks + 1))[:, None]  # (n_chunks + 1, k)
        out = (chunk, n_chunks, rem, table, starts, mu ** m)
        if len(self._powers_cache) >= _POWERS_KEPT:
            self._powers_cache.clear()
        self._powers_cache[key] = out
        return out

    def _advance_varying(self, w: FloatArray, states: FloatArray, accels: FloatArray) -> None:
        """Samples with varying inputs: a first-order complex IIR filter per mode."""
        form = self._forms[self._coupled]
        m, k = w.shape[0], form.mu.shape[0]
        g = np.empty((w.shape[1], 2 * k))
        g[:, 0::2] = form.gain.real.T
        g[:, 1::2] = form.gain.imag.T
        drive = (w @ g).view(np.complex128)  # w @ gain.T, (m, k)
        eta = np.empty((m, k), complex)
        for j, mu in enumerate(form.mu):
            y = first_order_recursion(complex(mu), drive[:, j], complex(self._eta[j]))
            eta[0, j] = self._eta[j]
            eta[1:, j] = y[:-1]
            self._eta[j] = y[-1]
        view = eta.view(np.float64)
        np.matmul(view, _real_rows(form.to_state), out=states)
        np.matmul(view, _real_rows(form.accel_c), out=accels)
        accels += w @ form.accel_d.T
