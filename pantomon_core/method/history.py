"""Judging a pantograph against its own history, and the slow drift of its parameters over many tests.

A unit tested again and again differs from its own past by far less than it differs from the fleet: its m_p, its
springs and its dashpot are the same ones, and only the test-to-test variation (temperature, mounting) and each
test's identification noise remain. :func:`unit_history_baseline` turns a unit's past HEALTHY tests into a
:class:`~pantomon_core.method.baseline.Baseline` of kind ``unit_history``: the unit's mean, and as its spread the
test-to-test variation plus each test's own identification uncertainty, shrunk towards the fleet (the prior)
while the tests are few (:func:`pantomon_core.method.baseline.combine_with_prior`). ``decide`` judges a test
against it exactly as against a fleet baseline.

:func:`trend` looks for a slow drift: per parameter, a weighted least-squares line of its logarithm on the test
time, each test weighted by ``1 / (test variation**2 + its identification variance)``, the residual scatter
blended with the stated one, Student-t with a two-sided false-alarm rate split over the four parameters.

Inputs are what a fleet store keeps of each test: the identified parameters (SI units, :data:`FITTED` keys), their
relative standard uncertainties (``identification.relative_std`` of the verdict JSON), optionally their full
relative covariances (``identification.relative_cov``) and the test's time (s, any epoch, e.g. POSIX).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pantomon_core.errors import BaselineError
from pantomon_core.method.baseline import (
    Baseline,
    PooledScatter,
    baseline_from_posterior,
    combine_with_prior,
    pooled_scatter,
    software_version,
)
from pantomon_core.method.defaults import MIN_HISTORY_TESTS
from pantomon_core.model.params import FITTED
from pantomon_core.stats import student_t_ppf, student_t_sf
from pantomon_core.typing import FloatArray

DEFAULT_TEST_VARIATION = 0.003
"""The stated test-to-test variation of each identified parameter of one unit (relative 1-sigma): the prior of the
unit's history."""
DEFAULT_PRIOR_TESTS = 5.0
"""Pseudo-tests the stated test-to-test variation counts as against the unit's own scatter."""
MIN_TREND_TESTS = 5
"""Fewest tests a drift is looked for in."""
DEFAULT_TREND_FALSE_ALARM_RATE = 0.01
"""The probability that a unit without drift is reported drifting, per call of :func:`trend` (all four
parameters together)."""
SECONDS_PER_DAY = 86400.0
FAULT_OF_FALL = {"c_p": "dashpot_leak", "k_p": "principal_spring_loss", "k_s": "head_spring_loss",
                 "m_s": "head_mass_change"}
_P = len(FITTED)


def _arrays(params: Sequence[Mapping[str, float]], sigmas: Sequence[Mapping[str, float]],
            covariances: Sequence[Sequence[Sequence[float]]] | None) -> tuple[FloatArray, FloatArray]:
    """The tests' log-parameters (n, 4) and identification covariances (n, 4, 4)."""
    n = len(params)
    if len(sigmas) != n or (covariances is not None and len(covariances) != n):
        raise BaselineError(f"{n} tests but {len(sigmas)} uncertainties"
                            + ("" if covariances is None else f" and {len(covariances)} covariances"))
    try:
        values = np.array([[float(p[k]) for k in FITTED] for p in params], float).reshape(n, _P)
        if covariances is not None:
            noise = np.array(covariances, float).reshape(n, _P, _P)
        else:
            noise = np.array([np.diag([float(s[k]) ** 2 for k in FITTED]) for s in sigmas]).reshape(n, _P, _P)
    except (KeyError, TypeError, ValueError) as exc:
        raise BaselineError(f"each test needs c_p, k_p, k_s, m_s and their uncertainties: {exc}") from exc
    if not (np.all(np.isfinite(values)) and np.all(values > 0) and np.all(np.isfinite(noise))):
        raise BaselineError("a test's identified parameters must be positive and finite, and their uncertainties "
                            "finite")
    return np.log(values), 0.5 * (noise + np.transpose(noise, (0, 2, 1)))


def unit_history_baseline(params: Sequence[Mapping[str, float]], sigmas: Sequence[Mapping[str, float]],
                          times_s: Sequence[float], prior: Baseline, *,
                          covariances: Sequence[Sequence[Sequence[float]]] | None = None,
                          test_variation: float = DEFAULT_TEST_VARIATION,
                          prior_tests: float = DEFAULT_PRIOR_TESTS, false_alarm_rate: float | None = None,
                          unit_id: str | None = None, fleet_scatter: PooledScatter | None = None) -> Baseline:
    """A unit's own baseline (kind ``unit_history``) from its past healthy tests.

    Parameters
    ----------
    params : sequence of mapping of str to float
        Each test's identified c_p (N s/m), k_p (N/m), k_s (N/m) and m_s (kg).
    sigmas : sequence of mapping of str to float
        Each test's relative 1-sigma uncertainties of the same (``identification.relative_std``).
    times_s : sequence of float
        Each test's time, s since the epoch (only recorded in the provenance: the first and the last).
    prior : Baseline
        The fleet baseline the unit belongs to: the prior of the unit's mean (its mean, and its unit-to-unit
        variation plus the uncertainty of its mean) and the reference parameter set.
    covariances : sequence of (4, 4) nested sequences of float, optional
        Each test's full relative covariance (``identification.relative_cov``); better than the sigmas alone, as
        the identification correlates k_p, k_s and m_s strongly.
    test_variation : float
        The stated test-to-test variation of each parameter (relative 1-sigma).
    prior_tests : float
        How many tests the stated variation counts as (0: the unit's scatter alone).
    false_alarm_rate : float, optional
        The stated false-alarm rate; None: the prior's.
    unit_id : str, optional
        The unit's serial, for the provenance.
    fleet_scatter : PooledScatter, optional
        The test-to-test variation measured on other units' histories (:func:`fleet_scatter`): with the unit's own
        scatter it updates the stated variation, so that the variation is measured, not only stated, once the
        store holds enough tests.

    Returns
    -------
    Baseline
        The unit's baseline, of kind ``unit_history``.

    Raises
    ------
    BaselineError
        No test, a time missing, a variation that is not positive, or a test's values or uncertainties that are
        not positive numbers.

    Notes
    -----
    Only HEALTHY tests belong in a history: a test judged DEGRADED or FAULTY never does.
    """
    n = len(params)
    if n < 1:
        raise BaselineError("a unit history needs at least one healthy test")
    if len(times_s) != n:
        raise BaselineError(f"{n} tests but {len(times_s)} times")
    if not (math.isfinite(test_variation) and test_variation > 0):
        raise BaselineError(f"test-to-test variation must be positive, got {test_variation!r}")
    logs, noise = _arrays(params, sigmas, covariances)
    ref = np.log(np.array([getattr(prior.params, k) for k in FITTED]))
    post = combine_with_prior(logs - ref, noise, prior.mean_log - ref, prior.predictive_covariance,
                              test_variation ** 2 * np.eye(_P), prior_tests, fleet_scatter)
    times = [float(t) for t in times_s]
    desc: dict[str, Any] = {"kind": "fleet", "fleet_kind": prior.kind, "fleet_n_recordings": prior.n_recordings,
                            "fleet_param_mean": dict(prior.param_mean), "fleet_param_spread": dict(prior.param_spread),
                            "test_variation": test_variation, "strength": prior_tests,
                            "fleet_provenance": dict(prior.provenance)}
    if fleet_scatter is not None:
        desc["pooled_units"] = fleet_scatter.units
        desc["pooled_tests"] = fleet_scatter.tests
        desc["pooled_variation"] = {k: math.copysign(math.sqrt(abs(float(v))), float(v))
                                    for k, v in zip(FITTED, np.diag(fleet_scatter.excess), strict=True)}
    provenance: dict[str, Any] = {"source": "unit_history", "unit_id": unit_id, "n_tests": n,
                                  "first_test_time_s": min(times), "last_test_time_s": max(times),
                                  "software_version": software_version()}
    return baseline_from_posterior(post, "unit_history", prior.params, n,
                                   prior.false_alarm_rate if false_alarm_rate is None else false_alarm_rate, desc,
                                   provenance, prior.rate_hz, prior.topics, prior.features)


def fleet_scatter(units: Sequence[tuple[Sequence[Mapping[str, float]], Sequence[Mapping[str, float]],
                                        Sequence[Sequence[Sequence[float]]] | None]]) -> PooledScatter | None:
    """The test-to-test variation measured on the histories of other units.

    Parameters
    ----------
    units : sequence of (params, sigmas, covariances)
        Each unit's healthy tests' parameters, uncertainties and, where known (else None), covariances, as
        :func:`unit_history_baseline` takes them.

    Returns
    -------
    PooledScatter or None
        Every unit's scatter about its own mean less its tests' identification noise, pooled (the units of one
        type on one rig are taken to vary alike); None when no unit has two tests.

    Raises
    ------
    pantomon_core.errors.BaselineError
        A test's values or uncertainties that are not positive numbers.
    """
    return pooled_scatter([_arrays(p, s, c) for p, s, c in units])


@dataclass(frozen=True)
class TrendResult:
    """A parameter's drift over a unit's tests.

    Parameters
    ----------
    parameter : str
        c_p, k_p, k_s or m_s.
    fault_type : str
        The fault a fall of it (for m_s: a change) names.
    rate_per_day : float or None
        Its fitted relative change per day (a fraction per day); None when the tests share one time.
    rate_per_test : float
        The same per test (the rate times the mean interval between tests; on the test index when the tests share
        one time).
    rate_std_per_day : float or None
        The 1-sigma of ``rate_per_day``; None with it.
    change : float
        The fitted relative change from the first test to the last.
    statistic : float
        The slope's t.
    dof : float
        Its degrees of freedom.
    p_value : float
        Two-sided, this parameter alone.
    threshold : float
        The |t| beyond which it is a drift (the false-alarm rate split over the four parameters).
    significant : bool
        ``|statistic| > threshold``.
    n_tests : int
        The tests fitted.
    span_days : float
        From the first to the last, days.
    false_alarm_rate : float
        For the four parameters together.
    """

    parameter: str
    fault_type: str
    rate_per_day: float | None
    rate_per_test: float
    rate_std_per_day: float | None
    change: float
    statistic: float
    dof: float
    p_value: float
    threshold: float
    significant: bool
    n_tests: int
    span_days: float
    false_alarm_rate: float

    def as_dict(self) -> dict[str, Any]:
        """The drift as the JSON results carry it.

        Returns
        -------
        dict of str to object
            Every field, by name.
        """
        return {"parameter": self.parameter, "fault_type": self.fault_type, "rate_per_day": self.rate_per_day,
                "rate_per_test": self.rate_per_test, "rate_std_per_day": self.rate_std_per_day,
                "change": self.change, "statistic": self.statistic, "dof": self.dof, "p_value": self.p_value,
                "threshold": self.threshold, "significant": self.significant, "n_tests": self.n_tests,
                "span_days": self.span_days, "false_alarm_rate": self.false_alarm_rate}

    def describe(self) -> str:
        """The drift in words.

        Returns
        -------
        str
            One line: ``c_p falling 0.41 %/day (t -5.2, 12 tests over 30 days)``.
        """
        way = "falling" if self.rate_per_test < 0 else "rising"
        rate = (f"{100 * abs(self.rate_per_day):.3g} %/day" if self.rate_per_day is not None
                else f"{100 * abs(self.rate_per_test):.3g} %/test")
        return (f"{self.parameter} {way} {rate} (t {self.statistic:+.1f}, {self.n_tests} tests over "
                f"{self.span_days:.3g} days)")


def trend_fits(params: Sequence[Mapping[str, float]], sigmas: Sequence[Mapping[str, float]],
               times_s: Sequence[float], *, covariances: Sequence[Sequence[Sequence[float]]] | None = None,
               test_variation: float = DEFAULT_TEST_VARIATION, prior_tests: float = DEFAULT_PRIOR_TESTS,
               false_alarm_rate: float = DEFAULT_TREND_FALSE_ALARM_RATE) -> list[TrendResult]:
    """Each parameter's drift line over the tests, significant or not.

    Parameters
    ----------
    params : sequence of mapping of str to float
        Each test's identified c_p (N s/m), k_p (N/m), k_s (N/m) and m_s (kg).
    sigmas : sequence of mapping of str to float
        Each test's relative 1-sigma uncertainties of the same (``identification.relative_std``).
    times_s : sequence of float
        Each test's time, s since the epoch.
    covariances : sequence of (4, 4) nested sequences of float, optional
        Each test's full relative covariance.
    test_variation : float
        As :func:`trend`.
    prior_tests : float
        As :func:`trend`.
    false_alarm_rate : float
        As :func:`trend`.

    Returns
    -------
    list of TrendResult
        One per parameter, in :data:`~pantomon_core.model.params.FITTED`'s order.

    Raises
    ------
    BaselineError
        Fewer than three tests, a time missing or not finite, a false-alarm rate outside (0, 0.5), or a test's
        values or uncertainties that are not positive numbers.
    """
    n = len(params)
    if n < 3:
        raise BaselineError(f"a drift needs at least 3 tests, got {n}")
    if len(times_s) != n:
        raise BaselineError(f"{n} tests but {len(times_s)} times")
    if not 0.0 < false_alarm_rate < 0.5:
        raise BaselineError(f"false-alarm rate must be in (0, 0.5), got {false_alarm_rate!r}")
    logs, noise = _arrays(params, sigmas, covariances)
    t = np.asarray(times_s, float)
    if not np.all(np.isfinite(t)):
        raise BaselineError("test times must be finite")
    span_s = float(np.max(t) - np.min(t))
    on_time = span_s > 0
    x = (t - np.min(t)) / SECONDS_PER_DAY if on_time else np.arange(n, dtype=float)
    per_test_days = span_s / SECONDS_PER_DAY / (n - 1) if on_time else 1.0
    dof = prior_tests + n - 2
    threshold = student_t_ppf(1.0 - false_alarm_rate / (2 * _P), dof)
    out = []
    for k, name in enumerate(FITTED):
        w = 1.0 / (test_variation ** 2 + noise[:, k, k])
        xm = float(np.sum(w * x) / np.sum(w))
        ym = float(np.sum(w * logs[:, k]) / np.sum(w))
        sxx = float(np.sum(w * (x - xm) ** 2))
        slope = float(np.sum(w * (x - xm) * (logs[:, k] - ym)) / sxx)
        resid = logs[:, k] - ym - slope * (x - xm)
        birge = float(np.sum(w * resid ** 2)) / (n - 2)
        factor = (prior_tests + (n - 2) * birge) / dof
        std = math.sqrt(factor / sxx)
        stat = slope / std if std > 0 else math.copysign(math.inf, slope)
        p_value = min(1.0, 2.0 * student_t_sf(abs(stat), dof))
        rate_day = slope if on_time else None
        out.append(TrendResult(
            parameter=name, fault_type=FAULT_OF_FALL[name], rate_per_day=rate_day,
            rate_per_test=slope * per_test_days, rate_std_per_day=std if on_time else None,
            change=float(math.expm1(slope * (float(np.max(x)) - float(np.min(x))))), statistic=stat, dof=dof,
            p_value=p_value, threshold=threshold, significant=abs(stat) > threshold, n_tests=n,
            span_days=span_s / SECONDS_PER_DAY, false_alarm_rate=false_alarm_rate))
    return out


def trend(params: Sequence[Mapping[str, float]], sigmas: Sequence[Mapping[str, float]], times_s: Sequence[float],
          *, covariances: Sequence[Sequence[Sequence[float]]] | None = None,
          test_variation: float = DEFAULT_TEST_VARIATION, prior_tests: float = DEFAULT_PRIOR_TESTS,
          false_alarm_rate: float = DEFAULT_TREND_FALSE_ALARM_RATE,
          min_tests: int = MIN_TREND_TESTS) -> TrendResult | None:
    """The most significant drift over a unit's tests.

    Parameters
    ----------
    params : sequence of mapping of str to float
        As :func:`unit_history_baseline`: the unit's tests (normally its healthy ones, the newest included), in any
        order.
    sigmas : sequence of mapping of str to float
        As :func:`unit_history_baseline`.
    times_s : sequence of float
        Each test's time, s (the rate is per day; with all tests at one time, per test on their order).
    covariances : sequence of (4, 4) nested sequences of float, optional
        As :func:`unit_history_baseline`.
    test_variation : float
        The stated test-to-test variation (relative 1-sigma) that scatters the tests about the line besides their
        identification noise.
    prior_tests : float
        Pseudo-tests the stated scatter counts as against the residual scatter.
    false_alarm_rate : float
        The probability that a unit without drift is reported drifting on any of the four.
    min_tests : int
        The fewest tests a drift is looked for in (at least 3).

    Returns
    -------
    TrendResult or None
        The drift of the largest |t| among the significant ones; None when there is none, or fewer than
        ``min_tests`` tests.

    Raises
    ------
    pantomon_core.errors.BaselineError
        As :func:`trend_fits`.
    """
    if len(params) < max(3, min_tests):
        return None
    fits = trend_fits(params, sigmas, times_s, covariances=covariances, test_variation=test_variation,
                      prior_tests=prior_tests, false_alarm_rate=false_alarm_rate)
    found = [f for f in fits if f.significant]
    return max(found, key=lambda f: abs(f.statistic)) if found else None


__all__ = [
    "DEFAULT_PRIOR_TESTS",
    "DEFAULT_TEST_VARIATION",
    "DEFAULT_TREND_FALSE_ALARM_RATE",
    "MIN_HISTORY_TESTS",
    "MIN_TREND_TESTS",
    "TrendResult",
    "fleet_scatter",
    "trend",
    "trend_fits",
    "unit_history_baseline",
]
