"""Matrices and modal analysis against the paper's table (docs/physics.md) and independent references (scipy)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.lumped import (
    damping_matrix,
    force_input_matrix,
    mass_matrix,
    mechanical_energy,
    modal_analysis,
    state_matrix,
    stiffness_matrix,
)
from pantomon_core.model.params import PantographParams

# the paper's reference modal results (healthy; docs/physics.md): pole real, pole imag, f_n (Hz), zeta, f_d (Hz)
PAPER_TABLE = [
    (-1.0862, 3.1236, 0.5263, 0.3284, 0.4971),
    (-2.1889, 24.9973, 3.9937, 0.0872, 3.9784),
]
REL = 1e-3  # "agree to within 0.1 %"


def test_matrices_are_the_spec_chain_form(spec_model) -> None:
    p = PantographParams(c_s=2.0)
    ref = spec_model(c_s=2.0)
    m, c, k = ref.mck()
    np.testing.assert_array_equal(mass_matrix(p), m)
    np.testing.assert_array_equal(damping_matrix(p), c)
    np.testing.assert_array_equal(stiffness_matrix(p), k)
    np.testing.assert_array_equal(stiffness_matrix(PantographParams()),
                                  [[256.99 + 3242.0, -3242.0], [-3242.0, 3242.0]])
    np.testing.assert_array_equal(damping_matrix(PantographParams()), [[52.81, 0.0], [0.0, 0.0]])


def test_state_and_input_matrices(spec_model) -> None:
    p = PantographParams()
    a, b = spec_model().state_space()
    np.testing.assert_allclose(state_matrix(p), a, rtol=1e-15, atol=0)
    np.testing.assert_allclose(force_input_matrix(p)[:, 0], b[:, 2], rtol=1e-15)
    a_c, _ = spec_model().state_space(k_c=1e6, c_c=4000.0)
    np.testing.assert_allclose(state_matrix(p, 1e6, 4000.0), a_c, rtol=1e-15, atol=0)


def test_modal_results_reproduce_the_spec_table() -> None:
    result = modal_analysis(PantographParams())
    assert len(result.modes) == 2 and result.real_poles == ()
    for mode, (re, im, f_n, zeta, f_d) in zip(result.modes, PAPER_TABLE, strict=True):
        assert mode.pole.real == pytest.approx(re, rel=REL)
        assert mode.pole.imag == pytest.approx(im, rel=REL)
        assert mode.natural_frequency_hz == pytest.approx(f_n, rel=REL)
        assert mode.damping_ratio == pytest.approx(zeta, rel=REL)
        assert mode.damped_frequency_hz == pytest.approx(f_d, rel=REL)


def test_modal_definitions_against_independent_eigenvalues(spec_model) -> None:
    a, _ = spec_model().state_space()
    lam = scipy.linalg.eigvals(a)
    upper = sorted((x for x in lam if x.imag > 0), key=abs)
    result = modal_analysis(PantographParams())
    for mode, ref in zip(result.modes, upper, strict=True):
        assert mode.pole == pytest.approx(ref, rel=1e-12)
        assert mode.natural_frequency_hz == pytest.approx(abs(ref) / (2 * np.pi), rel=1e-12)
        assert mode.damped_frequency_hz == pytest.approx(ref.imag / (2 * np.pi), rel=1e-12)
        assert mode.damping_ratio == pytest.approx(-ref.real / abs(ref), rel=1e-12)


def test_ninety_percent_dashpot_leak_moves_damped_frequencies_as_the_paper_says() -> None:
    healthy = modal_analysis(PantographParams())
    leaking = modal_analysis(apply_faults(PantographParams(), [Fault.parse("dashpot_leak=0.9")]).params)
    f_d = [m.damped_frequency_hz for m in leaking.modes]
    assert f_d[0] == pytest.approx(0.5221, rel=REL)
    assert f_d[1] == pytest.approx(4.0238, rel=REL)
    shifts = [100 * (d.damped_frequency_hz / h.damped_frequency_hz - 1)
              for d, h in zip(leaking.modes, healthy.modes, strict=True)]
    assert shifts[0] == pytest.approx(5.03, abs=0.05)
    assert shifts[1] == pytest.approx(1.14, abs=0.05)


def test_undamped_natural_frequencies_from_the_generalised_eigenproblem(spec_model) -> None:
    m, _, k = spec_model().mck()
    w2 = scipy.linalg.eigh(k, m, eigvals_only=True)
    result = modal_analysis(PantographParams(c_p=0.0))
    for mode, ref in zip(result.modes, np.sqrt(w2) / (2 * np.pi), strict=True):
        assert mode.natural_frequency_hz == pytest.approx(ref, rel=1e-10)
        assert mode.damped_frequency_hz == pytest.approx(ref, rel=1e-10)
        assert mode.damping_ratio == pytest.approx(0.0, abs=1e-12)


def test_overdamped_poles_are_reported_as_real_poles(spec_model) -> None:
    p = PantographParams(c_p=5000.0)
    result = modal_analysis(p)
    ref = scipy.linalg.eigvals(spec_model(c_p=5000.0).state_space()[0])
    real_ref = sorted(x.real for x in ref if abs(x.imag) < 1e-9)
    assert len(real_ref) == 2
    assert len(result.modes) == 1
    np.testing.assert_allclose(result.real_poles, real_ref, rtol=1e-10)
    assert all(r < 0 for r in result.real_poles)
    assert result.as_dict()["real_poles"] == list(result.real_poles)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.5, 50), st.floats(0.5, 50), st.floats(10, 1e4), st.floats(10, 1e4), st.floats(0, 100))
def test_modes_sorted_and_complete(m_p: float, m_s: float, k_p: float, k_s: float, c_p: float) -> None:
    result = modal_analysis(PantographParams(m_p, m_s, k_p, k_s, c_p))
    f_n = [m.natural_frequency_hz for m in result.modes]
    assert f_n == sorted(f_n)
    assert 2 * len(result.modes) + len(result.real_poles) == 4
    for m in result.modes:
        assert m.pole.imag > 0 and -1e-12 <= m.damping_ratio < 1
        assert m.damped_frequency_hz <= m.natural_frequency_hz


def test_modal_json_shape() -> None:
    d = modal_analysis(PantographParams()).as_dict()
    assert set(d["modes"][0]) == {"pole_real", "pole_imag", "natural_frequency_hz", "damped_frequency_hz",
                                  "damping_ratio"}
    assert d["modes"][1]["pole_imag"] == pytest.approx(24.9973, rel=REL)


def test_mechanical_energy() -> None:
    p = PantographParams()
    x, v = 0.02, 0.3
    states = np.array([
        [x, 0.0, 0.0, 0.0],   # both springs stretched by x
        [x, x, 0.0, 0.0],     # head spring unstretched
        [0.0, 0.0, v, 0.0],
        [0.0, 0.0, 0.0, v],
    ])
    expected = [0.5 * (256.99 + 3242.0) * x**2, 0.5 * 256.99 * x**2, 0.5 * 8.0621 * v**2, 0.5 * 15.0 * v**2]
    np.testing.assert_allclose(mechanical_energy(p, states), expected, rtol=1e-14)
    assert mechanical_energy(p, states.reshape(2, 2, 4)).shape == (2, 2)
