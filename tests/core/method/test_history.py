"""A unit judged against its own history, the drift test, the simulated test-to-test variation, and what an UNKNOWN
or DEGRADED verdict carries."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pantomon_cli.main import main
from pantomon_core.errors import BaselineError, MessageError, ParameterError
from pantomon_core.io import messages
from pantomon_core.method.analysis import analyse_signals
from pantomon_core.method.baseline import combine_with_prior, load_baseline, model_baseline, pooled_scatter
from pantomon_core.method.history import (
    MIN_HISTORY_TESTS,
    TrendResult,
    fleet_scatter,
    trend,
    trend_fits,
    unit_history_baseline,
)
from pantomon_core.method.identification import Identification
from pantomon_core.method.judgement import decide
from pantomon_core.method.pipeline import check_result
from pantomon_core.method.verdict import Verdict
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import FITTED, PantographParams
from pantomon_core.report.text import verdict_style
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test
from pantomon_core.rig.variation import vary_params

P = PantographParams()
REF = np.log(np.array([getattr(P, k) for k in FITTED]))
# a 1 kHz, 40 s, 20 mm, 0.02 m/s^2 test's identification covariance (relative; as the fit reports it, which is the
# scatter of its estimates over noise seeds)
STD = np.array([0.0062, 0.0061, 0.0027, 0.0070])
CORR = np.array([[1.0, 0.17, 0.25, 0.22], [0.17, 1.0, 0.66, 0.77], [0.25, 0.66, 1.0, 0.88], [0.22, 0.77, 0.88, 1.0]])
S = CORR * np.outer(STD, STD)
S_CHOL = np.linalg.cholesky(S)


def ident(log_params: np.ndarray, cov: np.ndarray = S) -> Identification:
    """An identification with the given log-parameters and covariance (a linear fit explaining the data)."""
    p = P.replace(**{k: float(np.exp(v)) for k, v in zip(FITTED, log_params, strict=True)})
    return Identification(p, np.sqrt(np.diag(cov)), cov, (0.02, 0.02), 1.0, 40.0, 2000)


def unit(rng: np.random.Generator, spread: float = 0.02) -> np.ndarray:
    """A unit's identified log-parameters before noise: each physical parameter (m_p first) off by ``spread``."""
    phys = spread * rng.standard_normal(5)
    return REF + phys[1:] - phys[0]

DAY = 86400.0
FLEET = model_baseline()


def history_of(tests: list[np.ndarray], cov: np.ndarray = S, **kw: float):  # type: ignore[no-untyped-def]
    params = [{k: float(np.exp(v)) for k, v in zip(FITTED, y, strict=True)} for y in tests]
    sigmas = [{k: float(s) for k, s in zip(FITTED, np.sqrt(np.diag(cov)), strict=True)} for _ in tests]
    return unit_history_baseline(params, sigmas, [DAY * i for i in range(len(tests))], FLEET,
                                 covariances=[cov.tolist()] * len(tests), unit_id="PX-1", **kw)


def unit_test(rng: np.random.Generator, u: np.ndarray, variation: float = 0.003) -> np.ndarray:
    return u + variation * rng.standard_normal(4) + S_CHOL @ rng.standard_normal(4)


def test_history_baseline_kind_count_and_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    u = unit(rng)
    b = history_of([unit_test(rng, u) for _ in range(8)])
    assert b.kind == "unit_history" and b.n_recordings == 8 and MIN_HISTORY_TESTS == 5
    assert b.provenance["unit_id"] == "PX-1" and b.provenance["n_tests"] == 8
    assert b.prior is not None and b.prior["test_variation"] == 0.003
    # its mean is the unit's, not the fleet's: far closer to the unit than the fleet's spread
    assert np.max(np.abs(b.mean_log - u)) < 0.006
    b.save(tmp_path / "h.json")
    back = load_baseline(tmp_path / "h.json")
    assert back.kind == "unit_history" and back.summary()["n_tests"] == 8
    with pytest.raises(BaselineError, match="times"):
        unit_history_baseline([{k: 1.0 for k in FITTED}], [{k: 0.01 for k in FITTED}], [], FLEET)
    with pytest.raises(BaselineError, match="c_p, k_p, k_s, m_s"):
        unit_history_baseline([{"c_p": 1.0}], [{k: 0.01 for k in FITTED}], [0.0], FLEET)


@pytest.mark.parametrize("n_tests", [5, 8])
def test_history_false_alarm_rate_over_many_units(n_tests: int) -> None:
    """Many seeded units, each with its own history and fresh healthy tests: at most the stated rate."""
    rng = np.random.default_rng(20 + n_tests)
    alarms = []
    for _ in range(200):
        u = unit(rng)
        b = history_of([unit_test(rng, u) for _ in range(n_tests)])
        b = b.__class__(**{**b.__dict__, "false_alarm_rate": 0.05})
        alarms += [decide(ident(unit_test(rng, u)), b).verdict != "HEALTHY" for _ in range(10)]
    assert np.mean(alarms) <= 0.05, np.mean(alarms)


def test_leak_found_against_history_and_missed_against_the_fleet() -> None:
    """A 4 % leak of one unit: inside the fleet's 2 % spread (the model baseline seldom sees it), well outside its
    own 8 tests."""
    rng = np.random.default_rng(30)
    own = fleet = 0
    n = 0
    for _ in range(60):
        u = unit(rng)
        b = history_of([unit_test(rng, u) for _ in range(8)])
        for _ in range(3):
            y = unit_test(rng, u)
            y[0] += math.log(0.96)
            d = decide(ident(y), b)
            own += d.fault is not None and d.fault.type == "dashpot_leak"
            fleet += decide(ident(y), FLEET).verdict != "HEALTHY"
            n += 1
    assert own / n >= 0.9 and fleet / n <= 0.3, (own / n, fleet / n)


def series(tests: list[np.ndarray], cov: np.ndarray = S) -> tuple[list[dict[str, float]], list[dict[str, float]],
                                                                   list[list[list[float]]]]:
    """A unit's tests as the history's functions take them."""
    return ([{k: float(np.exp(v)) for k, v in zip(FITTED, y, strict=True)} for y in tests],
            [{k: float(s) for k, s in zip(FITTED, np.sqrt(np.diag(cov)), strict=True)} for _ in tests],
            [cov.tolist()] * len(tests))


def test_the_pooled_scatter_is_the_within_unit_variation() -> None:
    """Over many sets of units, the pooled excess averages to the true variation (an independent draw: each test
    its unit's mean + the variation + its identification noise), with ``sum (n_u - 1)`` degrees of freedom."""
    rng = np.random.default_rng(41)
    true = np.diag([0.004, 0.003, 0.005, 0.002]) ** 2
    root = np.linalg.cholesky(true)
    estimates = []
    for _ in range(300):
        groups = []
        for n in (8, 5, 1, 12):
            u = unit(rng)
            y = np.array([u + root @ rng.standard_normal(4) + S_CHOL @ rng.standard_normal(4) for _ in range(n)])
            groups.append((y, np.repeat(S[None], n, axis=0)))
        pooled = pooled_scatter(groups)
        assert pooled is not None and (pooled.dof, pooled.units, pooled.tests) == (7 + 4 + 11, 3, 25)
        estimates.append(pooled.excess)
    mean = np.mean(estimates, axis=0)
    # each estimate's diagonal scatters by about sqrt(2 / dof) (S + variation): 300 of them within 4 sigma of it
    sd = np.sqrt(2.0 / 22) * (np.diag(S) + np.diag(true)) / np.sqrt(300)
    assert np.all(np.abs(np.diag(mean) - np.diag(true)) < 4 * sd), (np.diag(mean), np.diag(true), sd)
    assert pooled_scatter([(np.zeros((1, 4)), np.zeros((1, 4, 4)))]) is None
    assert fleet_scatter([]) is None


def test_a_pooled_scatter_of_many_tests_outweighs_the_stated_variation() -> None:
    """With the variation measured to many degrees of freedom the posterior follows it, whatever was stated; with none
    it is the stated one (bit for bit the same posterior as without the argument)."""
    rng = np.random.default_rng(42)
    y = np.array([0.001 * rng.standard_normal(4) for _ in range(6)])
    noise = np.repeat(S[None], 6, axis=0)
    measured = np.diag([0.006, 0.004, 0.003, 0.005]) ** 2
    stated = 0.003 ** 2 * np.eye(4)
    from pantomon_core.method.baseline import PooledScatter

    post = combine_with_prior(y, noise, np.zeros(4), None, stated, 5.0, PooledScatter(measured, 100_000, 5000, 1e5))
    np.testing.assert_allclose(np.sqrt(np.diag(post.covariance)), np.sqrt(np.diag(measured)), rtol=0.02)
    plain = combine_with_prior(y, noise, np.zeros(4), None, stated, 5.0)
    same = combine_with_prior(y, noise, np.zeros(4), None, stated, 5.0, None)
    np.testing.assert_array_equal(plain.covariance, same.covariance)


def test_the_other_units_hold_the_false_alarm_rate_when_the_variation_is_understated() -> None:
    """Units that vary by 0.6 % where 0.3 % is stated: against their own 8 tests alone the stated rate is broken;
    with the variation measured on 100 other units' histories it holds again (within its sampling error)."""
    rng = np.random.default_rng(43)
    variation = 0.006
    others = []
    for _ in range(100):
        u = unit(rng)
        others.append(series([unit_test(rng, u, variation) for _ in range(8)]))
    pooled = fleet_scatter(others)
    assert pooled is not None and pooled.dof == 100 * 7
    alone, measured = [], []
    for _ in range(150):
        u = unit(rng)
        tests = [unit_test(rng, u, variation) for _ in range(8)]
        b_alone = history_of(tests)
        b_measured = history_of(tests, fleet_scatter=pooled)  # type: ignore[arg-type]
        b_alone = b_alone.__class__(**{**b_alone.__dict__, "false_alarm_rate": 0.05})
        b_measured = b_measured.__class__(**{**b_measured.__dict__, "false_alarm_rate": 0.05})
        for _ in range(10):
            x = ident(unit_test(rng, u, variation))
            alone.append(decide(x, b_alone).verdict != "HEALTHY")
            measured.append(decide(x, b_measured).verdict != "HEALTHY")
    assert np.mean(alone) > 0.08, np.mean(alone)
    # 1500 judgements: the measured rate's sampling error is 0.56 %; alone the understated variation breaks the rate
    # by more than three times that (the signatures' own thresholds spend less of it on the best known parameters,
    # which an understated variation hurts most: 8.3 % here, 9.7 % at one common threshold)
    assert np.mean(measured) <= 0.06 and np.mean(measured) < np.mean(alone) - 0.02, (np.mean(measured),
                                                                                      np.mean(alone))


def test_a_history_shrinks_towards_the_stated_variation_while_it_is_short() -> None:
    """Two tests: the test-to-test variation is the stated one; many tests scattering more: it follows them."""
    rng = np.random.default_rng(31)
    u = unit(rng)
    short = history_of([unit_test(rng, u) for _ in range(2)], test_variation=0.004)
    assert short.param_spread["k_s"] == pytest.approx(0.004, rel=0.5)
    wide = history_of([unit_test(rng, u, 0.02) for _ in range(60)], test_variation=0.004)
    assert wide.param_spread["k_s"] > 0.012


def test_history_end_to_end_on_simulated_tests() -> None:
    """Eight simulated healthy tests of one unit (0.3 % test-to-test variation, 1 kHz, 40 s): its 6 % leak is found
    against its history, while the fleet's model baseline calls it healthy."""
    unit_params = P.replace(c_p=P.c_p * 1.02, k_p=P.k_p * 0.985, m_p=P.m_p * 1.01)
    sensor = AccelerometerModel.with_noise_std(0.02, 1000.0)

    def run(seed: int, faults: list[Fault]):  # type: ignore[no-untyped-def]
        r = simulate_test(apply_faults(vary_params(unit_params, 0.003, seed), faults), Release(hold_s=1.0),
                          SimulationConfig(rate_hz=1000.0, duration_s=40.0, seed=seed, frame_sensor=sensor,
                                           head_sensor=sensor))
        return analyse_signals(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2], early=False)

    past = [run(s, []) for s in range(8)]
    assert all(r.verdict == "HEALTHY" and r.identification is not None for r in past)
    idents = [r.identification for r in past if r.identification is not None]
    b = unit_history_baseline([{k: getattr(i.params, k) for k in FITTED} for i in idents],
                              [{k: float(s) for k, s in zip(FITTED, i.relative_std, strict=True)} for i in idents],
                              [DAY * i for i in range(8)], FLEET, covariances=[i.relative_cov.tolist() for i in idents])
    leak = run(100, [Fault.parse("dashpot_leak=0.06")])
    assert leak.verdict == "HEALTHY", leak.reason
    assert leak.identification is not None
    d = decide(leak.identification, b)
    assert d.verdict == "DEGRADED" and d.fault is not None and d.fault.type == "dashpot_leak", d.reason
    assert d.fault.severity is not None and abs(d.fault.severity - 0.06) < 0.025
    healthy = run(101, [])
    assert healthy.identification is not None and decide(healthy.identification, b).verdict == "HEALTHY"


# --- drift --------------------------------------------------------------------------------------------------------

def _series(rng: np.random.Generator, n: int, rate_per_test: float, variation: float = 0.003
            ) -> tuple[list[dict[str, float]], list[dict[str, float]], list[float]]:
    u = unit(rng)
    tests = []
    for i in range(n):
        y = unit_test(rng, u, variation)
        y[0] += math.log1p(rate_per_test * i)
        tests.append(y)
    params = [{k: float(np.exp(v)) for k, v in zip(FITTED, y, strict=True)} for y in tests]
    sigmas = [{k: float(s) for k, s in zip(FITTED, STD, strict=True)} for _ in tests]
    return params, sigmas, [7 * DAY * i for i in range(n)]


def test_drift_caught_with_its_parameter_and_rate() -> None:
    rng = np.random.default_rng(40)
    params, sigmas, times = _series(rng, 15, -0.004)
    found = trend(params, sigmas, times, covariances=[S.tolist()] * 15)
    assert isinstance(found, TrendResult) and found.significant
    assert found.parameter == "c_p" and found.fault_type == "dashpot_leak"
    assert found.rate_per_day is not None and found.rate_std_per_day is not None
    assert abs(found.rate_per_day - (-0.004 / 7)) < 3 * found.rate_std_per_day
    assert found.rate_per_test == pytest.approx(found.rate_per_day * 7)
    assert found.n_tests == 15 and found.span_days == pytest.approx(98.0)
    assert "c_p falling" in found.describe()
    assert set(found.as_dict()) >= {"parameter", "rate_per_day", "rate_per_test", "significant"}


def test_drift_false_alarm_rate_over_many_units() -> None:
    rng = np.random.default_rng(41)
    n = 600
    alarms = [trend(*_series(rng, 10, 0.0), false_alarm_rate=0.05) is not None for _ in range(n)]
    assert np.mean(alarms) <= 0.05 + 3 * math.sqrt(0.05 * 0.95 / n), np.mean(alarms)


def test_drift_needs_tests_and_falls_back_to_the_order() -> None:
    rng = np.random.default_rng(42)
    params, sigmas, _ = _series(rng, 12, -0.006)
    assert trend(params[:4], sigmas[:4], [0.0, 1.0, 2.0, 3.0]) is None
    fits = trend_fits(params, sigmas, [0.0] * 12)
    c_p = next(f for f in fits if f.parameter == "c_p")
    assert c_p.rate_per_day is None and c_p.rate_per_test < 0 and c_p.significant
    with pytest.raises(BaselineError):
        trend_fits(params, sigmas[:3], [0.0] * 12)


# --- the simulated test-to-test variation ------------------------------------------------------------------------

def test_variation_is_seeded_and_of_the_stated_size() -> None:
    assert vary_params(P, 0.003, 1) == vary_params(P, 0.003, 1) != vary_params(P, 0.003, 2)
    assert vary_params(P, 0.0, 5) == P
    draws = np.array([[getattr(vary_params(P, 0.01, s), k) / getattr(P, k) - 1 for k in FITTED] for s in range(2000)])
    assert np.std(draws, axis=0) == pytest.approx(np.full(4, 0.01), rel=0.08)
    assert {vary_params(P, 0.01, s).m_p for s in range(5)} == {P.m_p}
    for bad in (-0.1, 0.5, float("nan")):
        with pytest.raises(ParameterError, match="test-to-test variation"):
            vary_params(P, bad, 0)


def test_the_plant_node_takes_the_test_variation_as_a_parameter() -> None:
    """The simulated plant's ``test_variation`` and ``variation_seed``: declared with their ranges, settable while it
    runs (a new seed per test), the draw the core's (the node passes them to :func:`vary_params`)."""
    from pantomon_ros import parameters

    table = parameters.table("plant_sim")
    variation, seed = table["test_variation"], table["variation_seed"]
    assert (variation.default, variation.low, variation.high, variation.read_only) == (0.0, 0.0, 0.2, False)
    assert (seed.default, seed.low, seed.read_only) == (0, 0, False)
    source = (Path(__file__).resolve().parents[3] / "pantomon_ros" / "plant_sim.py").read_text()
    assert "vary_params(" in source and "default_rng" not in source


def test_pantomon_simulate_test_variation(tmp_path: Path) -> None:
    args = ["simulate", "--duration", "5", "--rate", "100", "--seed", "3"]
    assert main([*args, "--out", str(tmp_path / "a"), "--test-variation", "0.01"]) == 0
    assert main([*args, "--out", str(tmp_path / "b"), "--test-variation", "0.3"]) == 2


# --- what a verdict carries -----------------------------------------------------------------------------------------

def test_a_verdict_turned_unknown_carries_no_fault_and_no_decided_time() -> None:
    sensor = AccelerometerModel.with_noise_std(0.01, 250.0)
    r = simulate_test(apply_faults(P, [Fault.parse("dashpot_leak=0.5")]), Release(hold_s=1.0),
                      SimulationConfig(rate_hz=250.0, duration_s=20.0, seed=2, frame_sensor=sensor, head_sensor=sensor))
    result = analyse_signals(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2])
    assert result.verdict == "FAULTY" and result.fault is not None and result.decided_after_s is not None
    refused = check_result(result, limit_m=0.001)
    assert refused.verdict == "UNKNOWN" and "linear range" in refused.reason
    assert refused.fault is None and refused.decided_after_s is None and refused.decision is None
    d = refused.as_dict()
    assert d["fault"] is None and d["decided_after_s"] is None and d["identification"]["z"] == {}
    with pytest.raises(ValueError, match="no fault"):
        result.__class__(verdict=Verdict.UNKNOWN, reason="x", fault=result.fault)
    # the verdict message's schema refuses an UNKNOWN or HEALTHY verdict with a fault, or an UNKNOWN one decided
    message = {"schema": "pantomon/verdict/1", "test_id": "t1", "stamp_s": 1.0, "status": "final",
               "verdict": "UNKNOWN", "reason": "x", "fault": None, "decided_after_s": None}
    messages.validate("verdict", message)
    for change in ({"fault": result.fault.as_dict()}, {"decided_after_s": 3.0},
                   {"verdict": "HEALTHY", "fault": result.fault.as_dict()}):
        with pytest.raises(MessageError):
            messages.validate("verdict", {**message, **change})


def test_degraded_has_its_own_colour() -> None:
    styles = {v: verdict_style(v) for v in Verdict}
    assert len(set(styles.values())) == 4
    assert styles[Verdict.DEGRADED] == "warn" and styles[Verdict.FAULTY] == "bad"
