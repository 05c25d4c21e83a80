"""What the console draws while a release test's response comes in, and the healthy model's curves beside it.

**The live phase curve** of a DOF is a preview: its vertical specific force less the gravity level measured in
the hold (the samples the judge's looks take, :func:`pantomon_core.method.reconstruction.release_and_hold`), integrated
(trapezoids, as :func:`pantomon_core.method.reconstruction.reconstruct` integrates) from the hold's end, where the
DOF is at its preload (the test event's excitation: :meth:`pantomon_core.rig.shaker.Release.initial_state`). While
the shaker holds the frame, the pan head can still swing on its spring, at ``sqrt(k_s / m_s)`` (the frame held
still), left over from the approach: a plain mean over the hold then misses the level by a part of that swing,
which integrated twice is millimetres after a few seconds (3e-5 m/s^2, 7 mm after 15 s on the simulated rig). So
the level is fitted together with a swing at that frequency (:func:`rest_level`), and the swing's velocity at the
hold's end starts the integration.
Integration walks away with a real sensor's noise and bias (``method/reconstruction.py`` says how far), so at the
test's end the phase-space node's trajectories (the Kalman/RTS smoother on the identified model) replace it: the
preview is for the operator's eye, never for a decision.

**The healthy model's curves**: the free response of the model (``params``, the paper's by default) from the same
initial state (:func:`pantomon_core.method.identification.free_response_states`), as a phase curve and as the
acceleration each accelerometer would read (the hold's gravity level added).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pantomon_core.errors import PantomonError
from pantomon_core.method.identification import free_response_accel, free_response_states
from pantomon_core.method.reconstruction import release_and_hold
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.shaker import make_excitation
from pantomon_core.signals import median, robust_noise_std
from pantomon_core.typing import FloatArray

DOFS = ("frame", "head")
RECENT_S = 6.0
"""Samples kept before the release is resolved (the hold the level is measured in lies within them), s."""
MODEL_RATE_HZ = 50.0
MODEL_HORIZON_S = 60.0
MODEL_DIED_OUT = 2e-3
"""The model's curve is drawn until its displacement stays below this fraction of the preload (at most
``MODEL_HORIZON_S``)."""


def release_state(excitation: dict[str, Any] | None) -> FloatArray | None:
    """The initial state ``(x_p, x_s, v_p, v_s)`` (m, m/s) of a release test from its start event's excitation;
    None for another profile or an excitation that is not a valid release."""
    if not excitation or excitation.get("kind") != "release":
        return None
    options = {k: float(v) for k, v in excitation.items()
               if k in ("amplitude_m", "hold_s", "head_offset") and isinstance(v, (int, float))}
    try:
        return np.asarray(make_excitation("release", **options).initial_state(), float)
    except (PantomonError, TypeError, ValueError):
        return None


@dataclass(frozen=True)
class ModelCurves:
    """The healthy model's free response from the release: times from it (s), states (n, 4)."""

    t_s: FloatArray
    states: FloatArray


def model_curves(params: PantographParams, z0: FloatArray) -> ModelCurves:
    """The healthy model's free response from ``z0`` at :data:`MODEL_RATE_HZ`, until it has died out."""
    t = np.arange(0.0, MODEL_HORIZON_S, 1.0 / MODEL_RATE_HZ)
    states = free_response_states(params, z0, t)
    scale = max(float(np.max(np.abs(z0[:2]))), 1e-12)
    moving = np.flatnonzero(np.max(np.abs(states[:, :2]), axis=1) > MODEL_DIED_OUT * scale)
    stop = min(t.size, int(moving[-1]) + 2) if moving.size else 2
    return ModelCurves(t[:stop], states[:stop])


def model_accel(params: PantographParams, z0: FloatArray, t_s: FloatArray) -> FloatArray:
    """The healthy model's accelerations (n, 2) of the free response from ``z0`` (at rest) at ``t_s`` (s)."""
    return free_response_accel(params, (float(z0[0]), float(z0[1])), t_s)


def held_head_rad_s(params: PantographParams) -> float:
    """The pan head's angular frequency on its spring while the frame is held still, rad/s."""
    return float(np.sqrt(params.k_s / params.m_s))


def rest_level(t_s: FloatArray, a_mps2: FloatArray, omega_rad_s: float | None) -> tuple[float, float]:
    """The level of ``a_mps2`` (m/s^2) at rest with a swing at ``omega_rad_s`` on it (least squares: a constant and
    the swing's cosine and sine), and the swing's velocity at the last sample (m/s); without a frequency (or with
    too few samples for it) the mean and 0."""
    if omega_rad_s is None or t_s.size < 16:
        return float(np.mean(a_mps2)), 0.0
    tau = t_s - t_s[-1]
    design = np.column_stack([np.ones_like(tau), np.cos(omega_rad_s * tau), np.sin(omega_rad_s * tau)])
    (level, _cos, sin), *_ = np.linalg.lstsq(design, a_mps2, rcond=None)
    return float(level), float(-sin / omega_rad_s)  # v = (C sin(w tau) - S cos(w tau)) / w at tau = 0


class LivePhase:
    """One DOF's live phase curve (see the module docstring): feed it the DOF's samples as they come.
    ``swing_rad_s``: the frequency of the swing the hold may carry (:func:`held_head_rad_s`); None: none."""

    def __init__(self, x0_m: float, swing_rad_s: float | None = None) -> None:
        self.x0_m = x0_m
        self.swing_rad_s = swing_rad_s
        self.release_s: float | None = None
        self.level_mps2: float | None = None
        self.noise_mps2: float | None = None
        self.failed: str | None = None
        self._t: list[FloatArray] = []
        self._a: list[FloatArray] = []
        self._last: tuple[float, float, float, float] | None = None  # t, a, v, x of the last sample integrated

    def released(self, release_s: float) -> None:
        self.release_s = release_s

    def add(self, t_s: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The new points of the curve: times from the release (s; the first a few ms before it, at rest),
        displacements (m), velocities (m/s)."""
        empty = np.zeros(0)
        if self.failed is not None or t_s.size == 0:
            return empty, empty, empty
        if self._last is not None:
            return self._integrate(t_s, y)
        self._t.append(np.asarray(t_s, float))
        self._a.append(np.asarray(y, float))
        t, a = np.concatenate(self._t), np.concatenate(self._a)
        if self.release_s is None or t[-1] < self.release_s + 0.05:
            keep = t >= t[-1] - RECENT_S
            self._t, self._a = [t[keep]], [a[keep]]
            return empty, empty, empty
        self._t, self._a = [], []
        steps = np.diff(t)
        rate = 1.0 / float(median(steps[steps > 0])) if np.any(steps > 0) else 0.0
        if rate <= 0:
            self.failed = "no sample rate in the stamps"
            return empty, empty, empty
        _, hold = release_and_hold(t, self.release_s, rate)
        if hold is None:
            self.failed = "no rest before the release to measure gravity"
            return empty, empty, empty
        # from the hold's end, before the release: the anti-alias filter spreads the release's step over both
        # sides of it, and what it puts before the release makes up for what it delays after
        first = hold.stop
        self.level_mps2, v0 = rest_level(t[hold.start:first + 1], a[hold.start:first + 1], self.swing_rad_s)
        self.noise_mps2 = robust_noise_std(a[hold])
        self._last = (float(t[first]), float(a[first]) - self.level_mps2, v0, self.x0_m)
        rel, x, v = self._integrate(t[first + 1:], a[first + 1:])
        return (np.concatenate([[float(t[first]) - self.release_s], rel]), np.concatenate([[self.x0_m], x]),
                np.concatenate([[v0], v]))

    def _integrate(self, t_s: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        if self._last is None or self.level_mps2 is None or self.release_s is None:
            raise PantomonError("the phase preview integrates only after the release and its rest level")
        t_prev, a_prev, v_prev, x_prev = self._last
        t = np.asarray(t_s, float)
        if t[0] <= t_prev:  # (repeats or disorder: only the samples after the last one integrated)
            later = t > t_prev
            t, y = t[later], np.asarray(y)[later]
            if t.size == 0:
                return np.zeros(0), np.zeros(0), np.zeros(0)
        acc = np.asarray(y, float) - self.level_mps2
        dt = np.empty_like(t)
        dt[0] = t[0] - t_prev
        np.subtract(t[1:], t[:-1], out=dt[1:])
        mean_a = np.empty_like(acc)  # trapezoids: the mean of each step's two ends
        mean_a[0] = a_prev + acc[0]
        np.add(acc[1:], acc[:-1], out=mean_a[1:])
        v = v_prev + np.cumsum(0.5 * mean_a * dt)
        mean_v = np.empty_like(v)
        mean_v[0] = v_prev + v[0]
        np.add(v[1:], v[:-1], out=mean_v[1:])
        x = x_prev + np.cumsum(0.5 * mean_v * dt)
        self._last = (float(t[-1]), float(acc[-1]), float(v[-1]), float(x[-1]))
        return t - self.release_s, x, v


__all__ = ["DOFS", "LivePhase", "ModelCurves", "held_head_rad_s", "model_accel", "model_curves", "release_state",
           "rest_level"]
