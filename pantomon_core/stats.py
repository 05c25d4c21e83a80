"""The few distribution quantiles and tail probabilities the judgement needs (normal, Student-t, F, chi-square),
from the regularized incomplete beta and gamma functions.

scipy.stats computes the same (the tests compare them to 1e-9); importing it takes about a second and tens of MB,
more than ``pantomon analyse`` may spend on a whole bag, so these few functions are written here on the standard
library: continued fractions evaluated by the modified Lentz method, quantiles by bisection on the CDF (to the
last bit; cached, as the judgement asks for the same few quantiles again and again).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import lru_cache
from statistics import NormalDist

_EPS = 1e-15
_TINY = 1e-300
_MAX_TERMS = 10_000


def normal_ppf(p: float) -> float:
    """The standard normal quantile of probability ``p`` in (0, 1)."""
    return NormalDist().inv_cdf(p)


def normal_sf(z: float) -> float:
    """The probability that a standard normal variable exceeds ``z`` (accurate far into the upper tail)."""
    return 0.5 * math.erfc(z / math.sqrt(2.0))


def normal_isf(p: float) -> float:
    """The ``z`` a standard normal variable exceeds with probability ``p`` in (0, 1) (down to 1e-300)."""
    return -NormalDist().inv_cdf(p)


def _beta_continued_fraction(a: float, b: float, x: float) -> float:
    c, d = 1.0, 1.0 - (a + b) * x / (a + 1.0)
    d = 1.0 / (d if abs(d) > _TINY else _TINY)
    h = d
    for m in range(1, _MAX_TERMS):
        m2 = 2 * m
        for numerator in (m * (b - m) * x / ((a + m2 - 1.0) * (a + m2)),
                          -(a + m) * (a + b + m) * x / ((a + m2) * (a + m2 + 1.0))):
            d = 1.0 + numerator * d
            d = 1.0 / (d if abs(d) > _TINY else _TINY)
            c = 1.0 + numerator / c
            c = c if abs(c) > _TINY else _TINY
            h *= d * c
        if abs(d * c - 1.0) < _EPS:
            break
    return h


def regularized_beta(a: float, b: float, x: float) -> float:
    """``I_x(a, b)``, the regularized incomplete beta function, for ``a, b > 0`` and ``0 <= x <= 1``."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    log_front = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(log_front) * _beta_continued_fraction(a, b, x) / a
    return 1.0 - math.exp(log_front) * _beta_continued_fraction(b, a, 1.0 - x) / b


def regularized_gamma(a: float, x: float) -> float:
    """``P(a, x)``, the regularized lower incomplete gamma function, for ``a > 0`` and ``x >= 0``."""
    if x <= 0.0:
        return 0.0
    log_front = a * math.log(x) - x - math.lgamma(a)
    if x < a + 1.0:  # the series
        term = total = 1.0 / a
        n = a
        for _ in range(_MAX_TERMS):
            n += 1.0
            term *= x / n
            total += term
            if abs(term) < abs(total) * _EPS:
                break
        return math.exp(log_front) * total
    # the continued fraction of Q(a, x)
    b = x + 1.0 - a
    c = 1.0 / _TINY
    d = 1.0 / b
    h = d
    for i in range(1, _MAX_TERMS):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = 1.0 / (d if abs(d) > _TINY else _TINY)
        c = b + an / c
        c = c if abs(c) > _TINY else _TINY
        h *= d * c
        if abs(d * c - 1.0) < _EPS:
            break
    return 1.0 - math.exp(log_front) * h


def _invert_increasing(cdf: Callable[[float], float], p: float, lo: float, hi: float) -> float:
    """The ``x`` in ``[lo, hi]`` with ``cdf(x) = p`` by bisection to the last representable bit."""
    for _ in range(2000):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if cdf(mid) < p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _check_probability(p: float) -> None:
    if not 0.0 < p < 1.0:
        raise ValueError(f"a probability strictly between 0 and 1 is needed, got {p!r}")


@lru_cache(maxsize=256)
def student_t_ppf(p: float, df: float) -> float:
    """The quantile of probability ``p`` of Student's t with ``df > 0`` degrees of freedom."""
    _check_probability(p)
    if p == 0.5:
        return 0.0
    upper = p > 0.5
    q = 2.0 * (1.0 - p if upper else p)  # two-sided tail: I_{df/(df+t^2)}(df/2, 1/2) = q
    y = _invert_increasing(lambda v: regularized_beta(0.5 * df, 0.5, v), q, 0.0, 1.0)
    t = math.sqrt(df * (1.0 - y) / y) if y > 0 else math.inf
    return t if upper else -t


@lru_cache(maxsize=256)
def f_ppf(p: float, dfn: float, dfd: float) -> float:
    """The quantile of probability ``p`` of Fisher's F with ``dfn`` and ``dfd`` degrees of freedom."""
    _check_probability(p)
    y = _invert_increasing(lambda v: regularized_beta(0.5 * dfn, 0.5 * dfd, v), p, 0.0, 1.0)
    return dfd * y / (dfn * (1.0 - y)) if y < 1.0 else math.inf


@lru_cache(maxsize=256)
def chi2_ppf(p: float, df: float) -> float:
    """The quantile of probability ``p`` of the chi-square distribution with ``df`` degrees of freedom."""
    _check_probability(p)
    hi = max(1.0, df)
    while regularized_gamma(0.5 * df, 0.5 * hi) < p:
        hi *= 2.0
    return _invert_increasing(lambda v: regularized_gamma(0.5 * df, 0.5 * v), p, 0.0, hi)


NORMAL_DOF = 1e7
"""Beyond this many degrees of freedom a Student-t tail is taken as the normal one (they agree to 1e-7)."""


def student_t_sf(t: float, df: float) -> float:
    """The probability that Student's t with ``df > 0`` degrees of freedom (``inf``: the normal) exceeds ``t``;
    accurate far into the upper tail."""
    if not df < NORMAL_DOF:
        return normal_sf(t)
    tail = 0.5 * regularized_beta(0.5 * df, 0.5, df / (df + t * t)) if t != 0 else 0.5
    return tail if t >= 0 else 1.0 - tail


def f_sf(x: float, dfn: float, dfd: float) -> float:
    """The probability that Fisher's F with ``dfn`` and ``dfd`` degrees of freedom exceeds ``x``."""
    if x <= 0:
        return 1.0
    return regularized_beta(0.5 * dfd, 0.5 * dfn, dfd / (dfd + dfn * x))


def chi2_sf(x: float, df: float) -> float:
    """The probability that a chi-square variable with ``df`` degrees of freedom exceeds ``x``."""
    return 1.0 - regularized_gamma(0.5 * df, 0.5 * x) if x > 0 else 1.0


__all__ = ["NORMAL_DOF", "chi2_ppf", "chi2_sf", "f_ppf", "f_sf", "normal_isf", "normal_ppf", "normal_sf",
           "regularized_beta", "regularized_gamma", "student_t_ppf", "student_t_sf"]
