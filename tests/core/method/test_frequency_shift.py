"""The frequency-shift method's mode fit against independent references: the model's own modes, finite differences
of the projected cost, and the variable-projection fit solved by scipy with a finite-difference Jacobian."""

from __future__ import annotations

from typing import cast

import numpy as np
from scipy.optimize import least_squares

from pantomon_core.method.frequency_shift import _projected_residual, identify_modes
from pantomon_core.method.identification import FitData, fit_samples, free_response_accel
from pantomon_core.method.reconstruction import Reconstruction
from pantomon_core.model.lumped import modal_analysis
from pantomon_core.model.params import PantographParams

RATE_HZ = 1000.0
FAULTY = PantographParams(c_p=5.3, k_s=0.8 * 3242.0)


def _data(params: PantographParams, noise: float, seed: int = 3) -> FitData:
    t = np.arange(0.0, 30.0, 1.0 / RATE_HZ)
    accel = free_response_accel(params, (0.02, 0.0205), t)
    accel = accel + noise * np.random.default_rng(seed).normal(size=accel.shape)
    return fit_samples(t, accel, np.array([max(noise, 1e-6)] * 2), RATE_HZ)


def _modes(data: FitData) -> list[tuple[float, float]]:
    return identify_modes(cast(Reconstruction, None), PantographParams(), data)


def _weighted(data: FitData) -> tuple[np.ndarray, np.ndarray]:
    w = (data.weight[:, 0] / np.max(data.weight[:, 0]))[:, None]
    return w, data.accel_mps2 * w


def test_noise_free_response_gives_the_models_modes() -> None:
    """Within the low-pass's pass-band ripple (1e-4) of the fitted samples."""
    found = _modes(_data(FAULTY, 0.0))
    expected = sorted((m.damped_frequency_hz, m.damping_ratio) for m in modal_analysis(FAULTY).modes)
    np.testing.assert_allclose(found, expected, rtol=1e-4)


def test_gradient_is_that_of_the_projected_cost() -> None:
    """Kaufman's Jacobian leaves out a term orthogonal to the residual: ``J' r`` is the exact gradient of
    ``|r|^2 / 2``, here against central differences away from the minimum."""
    data = _data(FAULTY, 0.02)
    w, y = _weighted(data)
    p = np.array([0.3, 3.0, 1.2, 24.0])
    r, jac = _projected_residual(p, data.t_s, w, y, 1.0)
    numeric = np.empty(4)
    for k in range(4):
        h = 1e-6 * max(1.0, abs(p[k]))
        up, down = p.copy(), p.copy()
        up[k] += h
        down[k] -= h
        numeric[k] = (np.sum(_projected_residual(up, data.t_s, w, y, 1.0)[0] ** 2)
                      - np.sum(_projected_residual(down, data.t_s, w, y, 1.0)[0] ** 2)) / (4 * h)
    np.testing.assert_allclose(jac.T @ r, numeric, rtol=1e-6)


def test_same_modes_as_a_finite_difference_fit() -> None:
    """The fit stops where scipy's Levenberg-Marquardt on the same projected residual (amplitudes by lstsq, a
    finite-difference Jacobian) does, on a noisy response."""
    data = _data(FAULTY, 0.02)
    w, y = _weighted(data)
    t = data.t_s

    def residual(p: np.ndarray) -> np.ndarray:
        b = np.column_stack([np.exp(-p[k] * t) * f(p[k + 1] * t) for k in (0, 2) for f in (np.cos, np.sin)]) * w
        return np.asarray((b @ np.linalg.lstsq(b, y, rcond=None)[0] - y).ravel())

    start = np.array([v for m in modal_analysis(PantographParams()).modes for v in (-m.pole.real, m.pole.imag)])
    ref = least_squares(residual, start, method="lm", x_scale="jac", xtol=1e-12, ftol=1e-12).x
    expected = sorted((abs(ref[k + 1]) / (2 * np.pi), ref[k] / float(np.hypot(ref[k], ref[k + 1]))) for k in (0, 2))
    np.testing.assert_allclose(_modes(data), expected, rtol=1e-7)
