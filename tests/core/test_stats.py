"""The distribution quantiles against scipy.stats and scipy.special (the independent references)."""

from __future__ import annotations

import pytest
from scipy import special, stats

from pantomon_core.stats import (
    chi2_ppf,
    chi2_sf,
    f_ppf,
    f_sf,
    normal_isf,
    normal_ppf,
    normal_sf,
    regularized_beta,
    regularized_gamma,
    student_t_ppf,
    student_t_sf,
)

PROBABILITIES = (1e-6, 0.01, 0.3, 0.5, 0.9, 0.99, 1 - 0.05 / 8, 1 - 1e-7)
DEGREES = (1, 2, 3.5, 9, 30, 200)


@pytest.mark.parametrize("p", PROBABILITIES)
def test_normal_quantile(p: float) -> None:
    assert normal_ppf(p) == pytest.approx(stats.norm.ppf(p), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("df", DEGREES)
@pytest.mark.parametrize("p", PROBABILITIES)
def test_student_t_quantile(p: float, df: float) -> None:
    assert student_t_ppf(p, df) == pytest.approx(stats.t.ppf(p, df), rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("df", DEGREES)
@pytest.mark.parametrize("p", PROBABILITIES)
def test_chi2_quantile_and_tail(p: float, df: float) -> None:
    x = chi2_ppf(p, df)
    assert x == pytest.approx(stats.chi2.ppf(p, df), rel=1e-9, abs=1e-12)
    assert chi2_sf(x, df) == pytest.approx(stats.chi2.sf(x, df), rel=1e-8, abs=1e-15)


@pytest.mark.parametrize("dfd", (3, 7, 40))
@pytest.mark.parametrize("dfn", (1, 4, 10))
@pytest.mark.parametrize("p", (0.01, 0.5, 0.95, 0.9999))
def test_f_quantile(p: float, dfn: float, dfd: float) -> None:
    assert f_ppf(p, dfn, dfd) == pytest.approx(stats.f.ppf(p, dfn, dfd), rel=1e-9)


@pytest.mark.parametrize("x", (0.0, 0.001, 0.2, 0.7, 0.999, 1.0))
@pytest.mark.parametrize(("a", "b"), [(0.5, 0.5), (2, 3), (10, 40), (40, 10), (0.5, 100)])
def test_incomplete_beta(a: float, b: float, x: float) -> None:
    assert regularized_beta(a, b, x) == pytest.approx(special.betainc(a, b, x), rel=1e-12, abs=1e-14)


@pytest.mark.parametrize("x", (0.0, 0.001, 0.2, 3.0, 20.0, 80.0))
@pytest.mark.parametrize("a", (0.5, 2, 10, 50))
def test_incomplete_gamma(a: float, x: float) -> None:
    assert regularized_gamma(a, x) == pytest.approx(special.gammainc(a, x), rel=1e-12, abs=1e-14)


@pytest.mark.parametrize("p", (0.0, 1.0, -0.1, float("nan")))
def test_probability_outside_the_open_interval_is_refused(p: float) -> None:
    with pytest.raises(ValueError, match="probability"):
        student_t_ppf(p, 3)


@pytest.mark.parametrize("z", (-8.0, -1.0, 0.0, 2.9, 12.0, 35.0))
def test_normal_tail_and_its_inverse(z: float) -> None:
    assert normal_sf(z) == pytest.approx(stats.norm.sf(z), rel=1e-12, abs=1e-300)
    p = stats.norm.sf(z)
    if 0 < p <= 0.5:  # (near 1 the tail itself has lost the digits)
        assert normal_isf(p) == pytest.approx(z, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("df", (1, 2.5, 11, 60, 1e4, 1e6, float("inf")))
@pytest.mark.parametrize("t", (-30.0, -3.0, 0.0, 0.7, 2.94, 9.0, 40.0))
def test_student_t_tail(t: float, df: float) -> None:
    ref = stats.norm.sf(t) if df == float("inf") else stats.t.sf(t, df)
    assert student_t_sf(t, df) == pytest.approx(ref, rel=1e-8, abs=1e-300)


@pytest.mark.parametrize(("dfn", "dfd"), [(4, 1), (4, 8), (1, 30), (4, 200)])
@pytest.mark.parametrize("x", (0.0, 0.3, 2.0, 9.0, 80.0))
def test_f_tail(x: float, dfn: float, dfd: float) -> None:
    assert f_sf(x, dfn, dfd) == pytest.approx(stats.f.sf(x, dfn, dfd), rel=1e-9, abs=1e-300)
