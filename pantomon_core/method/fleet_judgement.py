"""Judging a test with the fleet store (:mod:`pantomon_core.io.fleet`): which baseline, and what is kept.

A unit (a pantograph's serial) whose store holds at least ``min_history`` (default :data:`DEFAULT_MIN_HISTORY`)
tests judged HEALTHY, started before the test to judge, is judged against its own history
(:func:`pantomon_core.method.history.unit_history_baseline`, with the fleet's baseline as the prior; its kind
``unit_history``); any other test against the fleet's baseline (the model's, or a file from ``pantomon baseline``).
Only HEALTHY tests make the history: a DEGRADED, FAULTY or UNKNOWN test never joins it, and the test being judged
is never part of its own baseline (it is left out by its digest). The test-to-test variation is the stated one
updated with what the unit's own tests and the store's other units' healthy tests measure of it
(:func:`others_scatter`: each unit's scatter about its own mean less its tests' noise, pooled; one store is taken to
hold units of one type tested on one kind of rig, which vary alike). ``pantomon analyse --db`` and the health judge
with ``fleet_db`` both judge so, and record every judged test with :func:`test_record`.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from pantomon_core.errors import DamagedRecordError
from pantomon_core.io.fleet import FleetStore, TestRecord
from pantomon_core.method.baseline import Baseline, PooledScatter, software_version
from pantomon_core.method.history import MIN_HISTORY_TESTS, TrendResult, fleet_scatter, trend, unit_history_baseline
from pantomon_core.model.params import FITTED

DEFAULT_MIN_HISTORY = MIN_HISTORY_TESTS
"""Healthy tests of a unit from which it is judged against its own history."""
UNIT_HISTORY = "unit_history"
"""The kind of a baseline made from a unit's own healthy tests."""


def baseline_digest(baseline: Baseline) -> str:
    """A short hash of what a baseline judges with: two judgements against the same numbers share it.

    Parameters
    ----------
    baseline : Baseline
        The baseline.

    Returns
    -------
    str
        16 hex digits of the SHA-256 of its kind, healthy parameters, mean, spread, covariances (the variation, the
        uncertainty of the mean and how well the two are known), number of recordings, false-alarm rate, rate and
        topics; not its provenance or creation time.
    """
    data = {"kind": baseline.kind, "params": baseline.params.as_dict(), "param_mean": dict(baseline.param_mean),
            "param_spread": dict(baseline.param_spread), "n_recordings": baseline.n_recordings,
            "false_alarm_rate": baseline.false_alarm_rate, "rate_hz": baseline.rate_hz,
            "topics": list(baseline.topics) if baseline.topics else None,
            "covariance": [list(r) for r in baseline.covariance or ()],
            "mean_covariance": [list(r) for r in baseline.mean_covariance or ()],
            "spread_uncertainty": [list(r) for r in baseline.spread_uncertainty or ()]}
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class UnitBaseline:
    """The baseline a test is judged against, in words, and how many healthy tests of its unit it comes from.

    Parameters
    ----------
    baseline : Baseline
        The baseline.
    description : str
        It in words.
    tests : int
        The healthy tests of the unit it comes from; 0: the fleet's baseline.
    """

    baseline: Baseline
    description: str
    tests: int = 0

    @property
    def unit_history(self) -> bool:
        """Whether it is the unit's own history (not the fleet's baseline)."""
        return self.tests > 0


def usable(record: TestRecord) -> bool:
    """Whether a stored test can join a history.

    Parameters
    ----------
    record : TestRecord
        The stored test.

    Returns
    -------
    bool
        Whether it is healthy, with its four parameters identified and their uncertainties (a test recorded by a
        store of schema version 1 has none).
    """
    return set(FITTED) <= set(record.params) and set(FITTED) <= set(record.sigmas)


def unit_baseline(store: FleetStore, unit_id: str | None, before_s: float, prior: Baseline,
                  prior_description: str, min_history: int = DEFAULT_MIN_HISTORY,
                  exclude_digest: str | None = None) -> UnitBaseline:
    """The baseline for a test of a unit.

    Parameters
    ----------
    store : FleetStore
        The fleet store.
    unit_id : str or None
        The test's unit; None: not named (the fleet's baseline).
    before_s : float
        The test's start, s since the epoch: only tests started earlier count.
    prior : Baseline
        The fleet's baseline.
    prior_description : str
        It in words.
    min_history : int
        The fewest usable healthy tests of the unit its own history needs.
    exclude_digest : str, optional
        The digest of the test itself, left out.

    Returns
    -------
    UnitBaseline
        The unit's own history when the store holds ``min_history`` usable healthy tests of it started earlier,
        else ``prior``.

    Raises
    ------
    pantomon_core.errors.StoreError
        The store cannot be read.
    """
    if unit_id is None:
        return UnitBaseline(prior, prior_description)
    history = [r for r in store.healthy_history(unit_id, before_s) if r.digest != exclude_digest and usable(r)]
    if len(history) < max(1, min_history):
        return UnitBaseline(prior, prior_description)
    left_out: list[str] = []
    pooled = others_scatter(store, unit_id, before_s, exclude_digest, left_out)
    baseline = history_baseline(history, prior, unit_id, pooled)
    n = len(history)
    measured = ("" if pooled is None else
                f"; test-to-test variation also measured on {pooled.tests} tests of {pooled.units} other units")
    if left_out:
        measured += f"; left out, damaged in the store: {', '.join(left_out)}"
    description = (f"{UNIT_HISTORY} baseline: {n} healthy tests of unit {unit_id} ({history[0].started} to "
                   f"{history[-1].started}{measured}; prior: {prior_description})")
    return UnitBaseline(baseline, description[:1000], n)


def others_scatter(store: FleetStore, unit_id: str, before_s: float, exclude_digest: str | None = None,
                   left_out: list[str] | None = None) -> PooledScatter | None:
    """The test-to-test variation measured on the store's other units.

    Parameters
    ----------
    store : FleetStore
        The fleet store.
    unit_id : str
        The unit judged, left out.
    before_s : float
        Only tests started before this, s since the epoch, count.
    exclude_digest : str, optional
        The digest of the test judged, left out.
    left_out : list of str, optional
        Filled with the units left out because their healthy tests hold a damaged one (unit and test).

    Returns
    -------
    PooledScatter or None
        The variation of the usable healthy tests of each other unit
        (:func:`pantomon_core.method.history.fleet_scatter`); None when no other unit has two.

    Raises
    ------
    pantomon_core.errors.StoreError
        The store cannot be read.
    """
    groups = []
    for other in store.units():
        if other == unit_id:
            continue
        try:
            healthy = store.healthy_history(other, before_s)
        except DamagedRecordError as exc:
            if left_out is not None:
                left_out.append(f"unit {other} (its test {exc.test_id})")
            continue
        records = [r for r in healthy if r.digest != exclude_digest and usable(r)]
        if len(records) >= 2:
            params, sigmas, _, covs = _series(records)
            groups.append((params, sigmas, covs))
    return fleet_scatter(groups) if groups else None


def _series(records: Sequence[TestRecord]) -> tuple[list[dict[str, float]], list[dict[str, float]], list[float],
                                                    list[list[list[float]]] | None]:
    """The tests' parameters, uncertainties, times and (when every one has it) covariances.

    As the history's functions take them.
    """
    params = [{k: float(r.params[k]) for k in FITTED} for r in records]
    sigmas = [{k: float(r.sigmas[k]) for k in FITTED} for r in records]
    covs = [[list(row) for row in r.covariance] for r in records] if all(r.covariance for r in records) else None
    return params, sigmas, [float(r.started_s) for r in records], covs


def history_baseline(records: Sequence[TestRecord], prior: Baseline, unit_id: str | None = None,
                     pooled: PooledScatter | None = None) -> Baseline:
    """The baseline of a unit's healthy tests.

    Parameters
    ----------
    records : sequence of TestRecord
        The unit's usable healthy tests, in time order.
    prior : Baseline
        The fleet's baseline.
    unit_id : str, optional
        The unit, for the provenance.
    pooled : PooledScatter, optional
        The variation measured on other units.

    Returns
    -------
    Baseline
        :func:`pantomon_core.method.history.unit_history_baseline` of the tests.

    Raises
    ------
    pantomon_core.errors.BaselineError
        As :func:`pantomon_core.method.history.unit_history_baseline`.
    """
    params, sigmas, times, covs = _series(records)
    return unit_history_baseline(params, sigmas, times, prior, covariances=covs, unit_id=unit_id,
                                 fleet_scatter=pooled)


def unit_trend(records: Sequence[TestRecord]) -> TrendResult | None:
    """The most significant drift of a unit's healthy tests over time.

    Parameters
    ----------
    records : sequence of TestRecord
        The unit's tests (the usable healthy ones count).

    Returns
    -------
    TrendResult or None
        :func:`pantomon_core.method.history.trend` of them; None with too few tests, or no drift.
    """
    usable_records = [r for r in records if usable(r)]
    if not usable_records:
        return None
    params, sigmas, times, covs = _series(usable_records)
    return trend(params, sigmas, times, covariances=covs)


def _finite(values: Any) -> dict[str, float]:
    if not isinstance(values, Mapping):
        return {}
    return {str(k): float(v) for k, v in values.items()
            if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)}


def _covariance(rows: Any) -> tuple[tuple[float, ...], ...]:
    """A 4 x 4 relative covariance of finite numbers, else empty (unknown)."""
    try:
        m = tuple(tuple(float(x) for x in row) for row in rows)
    except (TypeError, ValueError):
        return ()
    ok = len(m) == len(FITTED) and all(len(r) == len(FITTED) and all(math.isfinite(x) for x in r) for r in m)
    return m if ok else ()


def _number(x: Any) -> float | None:
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) else None


def test_record(analysis: Mapping[str, Any], *, unit_id: str | None, test_id: str, started_s: float,
                baseline: UnitBaseline, source: str, digest: str) -> TestRecord:
    """The store's record of a judged test.

    Parameters
    ----------
    analysis : mapping of str to object
        Its analysis: ``AnalysisResult.as_dict()``, the JSON of ``pantomon analyse --json``.
    unit_id : str or None
        Its unit; None: not named.
    test_id : str
        Its id.
    started_s : float
        Its start, s since the epoch.
    baseline : UnitBaseline
        The baseline it was judged against.
    source : str
        The recording (a bag's path).
    digest : str
        The recording's digest (:func:`pantomon_core.io.fleet.bag_digest`).

    Returns
    -------
    TestRecord
        The record to store.
    """
    fault = analysis.get("fault") if isinstance(analysis.get("fault"), Mapping) else None
    found = analysis.get("identification")
    ident: Mapping[str, Any] = found if isinstance(found, Mapping) else {}
    return TestRecord(
        unit_id=unit_id, test_id=test_id, started_s=float(started_s), verdict=str(analysis["verdict"]),
        reason=str(analysis.get("reason", "")), fault_type=None if fault is None else str(fault.get("type")),
        fault_severity=None if fault is None else _number(fault.get("severity")),
        fault_uncertainty=None if fault is None else _number(fault.get("uncertainty")),
        params=_finite(ident.get("params")), sigmas=_finite(ident.get("relative_std")),
        covariance=_covariance(ident.get("relative_cov")), z=_finite(ident.get("z")),
        threshold=_number(ident.get("threshold")), baseline_kind=baseline.baseline.kind,
        baseline_digest=baseline_digest(baseline.baseline), baseline=baseline.description, source=source,
        digest=digest, software_version=software_version())


test_record.__test__ = False  # type: ignore[attr-defined]

__all__ = ["DEFAULT_MIN_HISTORY", "UNIT_HISTORY", "UnitBaseline", "baseline_digest", "history_baseline",
           "others_scatter", "test_record", "unit_baseline", "unit_trend", "usable"]
