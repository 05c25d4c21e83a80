"""Levenberg-Marquardt against scipy.optimize.least_squares (the independent reference)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from pantomon_core.method.lsq import _damped_step, forward_difference, levenberg_marquardt

T = np.linspace(0.0, 4.0, 200)
TRUTH = np.array([2.0, 1.3, 9.0, 0.4])


def decay(x: np.ndarray) -> np.ndarray:
    """A damped sine: amplitude, decay rate, angular frequency, phase."""
    return np.asarray(x[0] * np.exp(-x[1] * T) * np.sin(x[2] * T + x[3]))


def data(noise: float) -> np.ndarray:
    return decay(TRUTH) + noise * np.random.default_rng(4).normal(size=T.shape)


def residual_and_jacobian(y: np.ndarray):  # type: ignore[no-untyped-def]
    def both(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        e = np.exp(-x[1] * T)
        s, c = np.sin(x[2] * T + x[3]), np.cos(x[2] * T + x[3])
        jac = np.column_stack([e * s, -x[0] * T * e * s, x[0] * e * c * T, x[0] * e * c])
        return x[0] * e * s - y, jac
    return both


@pytest.mark.parametrize("noise", [0.0, 0.05])
def test_same_minimum_as_scipy(noise: float) -> None:
    y = data(noise)
    start = np.array([1.5, 1.0, 8.5, 0.0])
    fun = residual_and_jacobian(y)
    ours = levenberg_marquardt(fun, start)
    ref = least_squares(lambda x: fun(x)[0], start, jac=lambda x: fun(x)[1], method="lm", x_scale="jac")
    assert ours.success
    np.testing.assert_allclose(ours.x, ref.x, rtol=1e-7, atol=1e-9)
    assert ours.cost == pytest.approx(ref.cost, rel=1e-9, abs=1e-20)
    if noise == 0.0:
        np.testing.assert_allclose(ours.x, TRUTH, rtol=1e-9)


def test_forward_difference_jacobian_reaches_the_same_minimum() -> None:
    y = data(0.05)
    start = np.array([1.5, 1.0, 8.5, 0.0])
    ours = levenberg_marquardt(forward_difference(lambda x: decay(x) - y), start)
    exact = levenberg_marquardt(residual_and_jacobian(y), start)
    np.testing.assert_allclose(ours.x, exact.x, rtol=1e-6)


def test_budget_runs_out_without_success() -> None:
    y = data(0.05)
    out = levenberg_marquardt(residual_and_jacobian(y), np.array([1.5, 1.0, 8.5, 0.0]), max_nfev=2)
    assert not out.success and out.nfev == 2


def test_scaled_unknowns_converge_alike() -> None:
    """Rescaling an unknown (a unit change) does not change the solution: the steps are scale invariant."""
    y = data(0.05)
    scale = np.array([1e-3, 1.0, 1e3, 1.0])
    base = residual_and_jacobian(y)

    def scaled(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r, j = base(x * scale)
        return r, j * scale

    start = np.array([1.5, 1.0, 8.5, 0.0])
    plain = levenberg_marquardt(base, start)
    rescaled = levenberg_marquardt(scaled, start / scale)
    np.testing.assert_allclose(rescaled.x * scale, plain.x, rtol=1e-7)


def test_damped_step_is_the_stacked_least_squares_solution() -> None:
    """The step from the normal equations equals the least-squares solution of ``[J; sqrt(mu) I] s = [-r; 0]``, and
    an ill-conditioned Jacobian takes that least-squares route itself."""
    rng = np.random.default_rng(7)
    for cond in (1.0, 1e3, 1e9):
        u, _ = np.linalg.qr(rng.normal(size=(300, 5)))
        v, _ = np.linalg.qr(rng.normal(size=(5, 5)))
        js = u @ np.diag(np.geomspace(1.0, 1.0 / cond, 5)) @ v.T
        r = rng.normal(size=300)
        for mu in (0.0, 1e-3, 10.0):
            ref = np.linalg.lstsq(np.vstack([js, np.sqrt(mu) * np.eye(5)]), np.concatenate([-r, np.zeros(5)]),
                                  rcond=None)[0]
            step = _damped_step(js, r, js.T @ r, js.T @ js, mu)
            if cond > 1e5 and mu == 0.0:  # too ill-conditioned for the normal equations: least squares itself
                np.testing.assert_array_equal(step, ref)
            else:
                np.testing.assert_allclose(step, ref, rtol=1e-8, atol=1e-12 * np.abs(ref).max())
