"""The identification's model, its exact Jacobian and the fit, against independent references (scipy's matrix
exponential and finite differences)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize._numdiff import approx_derivative

from pantomon_core.method import identification
from pantomon_core.method.identification import (
    FitData,
    _divided_exponentials,
    _exponentials,
    _FreeResponseFit,
    free_response_accel,
    identify,
)
from pantomon_core.model.lumped import state_matrix, state_matrix_log_derivatives, state_matrix_of
from pantomon_core.model.params import FITTED, PantographParams

CASES = {
    "paper": PantographParams(),
    "leaking dashpot": PantographParams(c_p=5.3),
    "overdamped frame, damped head": PantographParams(c_p=2500.0, c_s=40.0),
}


@pytest.mark.parametrize("params", CASES.values(), ids=CASES.keys())
def test_free_response_is_the_matrix_exponential(params: PantographParams) -> None:
    t = np.linspace(0.0, 20.0, 401)
    a = state_matrix(params)
    z0 = np.array([0.02, 0.021, 0.0, 0.0])
    expected = np.array([(a @ expm(a * tk) @ z0)[2:] for tk in t])
    np.testing.assert_allclose(free_response_accel(params, (0.02, 0.021), t), expected, rtol=1e-9,
                               atol=1e-12 * np.abs(expected).max())


def test_log_derivatives_of_the_state_matrix_match_finite_differences() -> None:
    values = {"m_p": 8.0, "m_s": 15.0, "k_p": 257.0, "k_s": 3242.0, "c_p": 52.8, "c_s": 3.0}
    derivatives = state_matrix_log_derivatives(**values)
    h = 1e-6
    for name, value in values.items():
        up = state_matrix_of(**{**values, name: value * np.exp(h)})
        down = state_matrix_of(**{**values, name: value * np.exp(-h)})
        np.testing.assert_allclose(derivatives[name], (up - down) / (2 * h), rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("params", CASES.values(), ids=CASES.keys())
def test_fit_jacobian_matches_finite_differences(params: PantographParams) -> None:
    t = np.arange(0.0, 75.0, 0.02)
    model = _FreeResponseFit(params, t, 0.02, np.array([0.01, 0.02]))
    theta = np.array([0.1, -0.05, 0.02, 0.03, 1.0, 1.1, 0.5, -0.3, 0.2])
    _, jac = model.evaluate(theta, t.size, jacobian=True)
    assert jac is not None
    numeric = approx_derivative(lambda th: model.evaluate(th, t.size, jacobian=False)[0].ravel(), theta,
                                method="3-point")
    analytic = jac.reshape(-1, theta.size)
    scale = np.abs(numeric).max(axis=0)
    assert np.all(scale > 0)
    np.testing.assert_array_less(np.abs(analytic - numeric).max(axis=0) / scale, 1e-6)


def test_fit_of_a_noise_free_response_finds_the_parameters() -> None:
    truth = PantographParams(c_p=5.3, k_s=0.8 * 3242.0)
    t = np.arange(0.02, 30.0, 0.02)
    accel = free_response_accel(truth, (0.02, 0.0205), t)
    data = FitData(t, accel, np.array([1e-4, 1e-4]))
    fit = identify(data, PantographParams(), (0.018, 0.019))
    found = np.array([getattr(fit.params, k) for k in FITTED])
    np.testing.assert_allclose(found, [getattr(truth, k) for k in FITTED], rtol=1e-6)
    np.testing.assert_allclose(fit.initial_displacement_m, (0.02, 0.0205), rtol=1e-6)
    assert fit.fit_ratio < 1e-3


def _direct_divided(lam: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(e_i - e_j) / (lambda_i - lambda_j) as written, t e_i for i == j: exact enough over a short time."""
    i, j = np.triu_indices(4)
    e = np.exp(np.outer(t, lam))
    out = np.empty((t.size, i.size), complex)
    for p, (a, b) in enumerate(zip(i, j, strict=True)):
        out[:, p] = t * e[:, a] if a == b else (e[:, a] - e[:, b]) / (lam[a] - lam[b])
    return out


@pytest.mark.parametrize("c_p_factor", [1.0, 0.1, 60.0])  # healthy, a leak, overdamped (two real poles)
def test_divided_exponentials_equal_the_direct_formula(c_p_factor: float) -> None:
    p = PantographParams()
    lam = np.linalg.eigvals(state_matrix(p.replace(c_p=p.c_p * c_p_factor)))
    t = np.linspace(0.0, 2.0, 401)
    e = _exponentials(lam, t)
    assert np.allclose(e, np.exp(np.outer(t, lam)), rtol=1e-14, atol=0.0)
    phi = _divided_exponentials(lam, t, e)
    ref = _direct_divided(lam, t)
    scale = np.max(np.abs(ref), axis=0)
    assert np.all(np.abs(phi - ref) <= 1e-9 * scale)


@pytest.mark.parametrize("params", CASES.values(), ids=CASES.keys())
def test_modal_jacobian_equals_the_divided_exponentials(params: PantographParams, monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    """For poles apart the Jacobian is formed from the single exponentials; the divided exponentials' own form
    (taken for close poles) gives the same columns."""
    t = np.arange(0.02, 75.0, 0.02)
    model = _FreeResponseFit(params, t, 0.02, np.array([0.01, 0.02]))
    for theta in (np.array([0.1, -0.05, 0.02, 0.03, 1.0, 1.1, 0.5, -0.3, 0.2]),
                  np.array([6.5, -0.05, 0.02, 0.03, 1.0, 1.1, 0.5, -0.3, 0.2])):  # c_p clipped
        lam = np.linalg.eigvals(state_matrix_of(**model.values(theta)))
        if not identification._separated(lam):
            continue
        modal = model.evaluate(theta, t.size, jacobian=True)[1]
        with monkeypatch.context() as patched:
            patched.setattr(identification, "SEPARATION", np.inf)
            divided = model.evaluate(theta, t.size, jacobian=True)[1]
        assert modal is not None and divided is not None
        scale = np.maximum(np.abs(divided).max(axis=(0, 1)), 1e-300)
        assert np.all(np.abs(modal - divided).max(axis=(0, 1)) <= 1e-12 * scale)


def test_close_poles_are_not_separated() -> None:
    assert identification._separated(np.array([-1 + 5j, -1 - 5j, -2 + 30j, -2 - 30j]))
    assert not identification._separated(np.array([-1 + 5j, -1 - 5j, -1 + 5.001j, -1 - 5.001j]))
    assert not identification._separated(np.array([-3.0, -3.0, -1 + 5j, -1 - 5j]))  # a repeated real pole
