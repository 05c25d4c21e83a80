"""Identification, baselines and verdicts."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from pantomon_cli.main import main
from pantomon_core.errors import BaselineError
from pantomon_core.method.analysis import analyse_signals
from pantomon_core.method.baseline import Baseline, load_baseline, model_baseline
from pantomon_core.method.identification import Identification
from pantomon_core.method.judgement import (
    FAULTY_SEVERITY,
    JOINT,
    decide,
    signature_correlation,
    signature_thresholds,
    t2_threshold,
)
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import FITTED, PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test

NOISE = 0.02  # m/s^2 per sample, the test condition


def _signals(params: PantographParams, faults: list[Fault], seed: int, rate: float = 1000.0,
             duration: float = 30.0, noise: float = NOISE):
    sensor = AccelerometerModel.with_noise_std(noise, rate)
    r = simulate_test(apply_faults(params, faults), Release(hold_s=1.0),
                      SimulationConfig(rate_hz=rate, duration_s=duration, seed=seed, frame_sensor=sensor,
                                       head_sensor=sensor))
    return r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2]


def test_false_alarm_rate_close_to_the_stated_one() -> None:
    """Healthy units differing by 2 % from nominal, noisy tests: the false alarms are as stated."""
    stated = 0.10  # large enough to be measured with 120 tests
    baseline = model_baseline(unit_spread=0.02, false_alarm_rate=stated)
    rng = np.random.default_rng(7)
    nominal = PantographParams()
    n = 120
    alarms = 0
    for seed in range(n):
        unit = nominal.replace(**{k: getattr(nominal, k) * (1 + 0.02 * rng.standard_normal()) for k in FITTED})
        t, f, h = _signals(unit, [], seed, rate=250.0, duration=20.0)
        result = analyse_signals(t, f, h, baseline=baseline, early=False)
        assert result.verdict in ("HEALTHY", "DEGRADED", "FAULTY")
        alarms += result.verdict != "HEALTHY"
    # binomial(120, 0.10): mean 12, sd 3.3; the checks' common threshold is calibrated to the stated rate
    assert 2 <= alarms <= 22, alarms


@pytest.mark.parametrize(("kind", "severity"), [("dashpot_leak", 0.3), ("principal_spring_loss", 0.3),
                                                ("head_spring_loss", 0.5), ("head_mass_change", -0.3),
                                                ("dashpot_leak", 0.9)])
def test_each_fault_kind_identified_with_severity_inside_its_uncertainty(kind: str, severity: float) -> None:
    t, f, h = _signals(PantographParams(), [Fault.parse(f"{kind}={severity}")], seed=11, duration=40.0)
    result = analyse_signals(t, f, h)
    assert result.verdict == "FAULTY"
    assert result.fault is not None and result.fault.type == kind
    assert result.fault.severity is not None and result.fault.uncertainty is not None
    assert abs(result.fault.severity - severity) <= result.fault.uncertainty
    # the uncertainty is the healthy spread (2 % of what remains of the parameter) and the noise, at 95 %: a few
    # percent of it, not tens
    remaining = 1 + severity if kind == "head_mass_change" else 1 - severity
    assert 0.02 < result.fault.uncertainty / remaining < 0.08


def test_small_fault_is_degraded_and_healthy_is_healthy() -> None:
    t, f, h = _signals(PantographParams(), [Fault.parse("dashpot_leak=0.12")], seed=5)
    small = analyse_signals(t, f, h)
    assert small.verdict == "DEGRADED" and small.fault is not None and small.fault.type == "dashpot_leak"
    assert small.fault.severity is not None and small.fault.severity < FAULTY_SEVERITY
    t, f, h = _signals(PantographParams(), [], seed=5)
    assert analyse_signals(t, f, h).verdict == "HEALTHY"


def test_friction_reported_as_nonlinear_not_forced_into_a_linear_type() -> None:
    t, f, h = _signals(PantographParams(), [Fault.parse("hinge_friction=0.1")], seed=2, duration=40.0)
    result = analyse_signals(t, f, h)
    assert result.verdict == "FAULTY"
    assert result.fault is not None and result.fault.type == "nonlinear"
    assert result.identification is not None and result.identification.fit_ratio > 1.5


def test_half_leak_decided_within_five_seconds() -> None:
    t, f, h = _signals(PantographParams(), [Fault.parse("dashpot_leak=0.5")], seed=4, duration=40.0)
    result = analyse_signals(t, f, h)
    assert result.verdict == "FAULTY" and result.decided_after_s is not None
    assert result.decided_after_s <= 5.0


def test_cramer_rao_level_uncertainty_on_c_p() -> None:
    """At 0.02 m/s^2, 1 kHz, 20 mm: the bound on c_p is about 0.54 %; the fit's 1-sigma is near it."""
    t, f, h = _signals(PantographParams(), [], seed=1, duration=40.0)
    result = analyse_signals(t, f, h, early=False)
    assert result.identification is not None
    assert 0.004 < result.identification.relative_std[0] < 0.008


def test_threshold_from_spread_and_rate() -> None:
    """Without a test's covariance every check has the equal split's threshold."""
    b1 = model_baseline(false_alarm_rate=0.01)
    b2 = model_baseline(false_alarm_rate=0.05)
    one = signature_thresholds(b1)
    assert one.signature == pytest.approx({k: 2.9352 for k in FITTED}, abs=1e-3)  # Phi^-1(1 - 0.01 / 6)
    assert one.joint_tail == pytest.approx(0.01 / 6) and one.detectable_log_change is None
    assert max(signature_thresholds(b2).signature.values()) < min(one.signature.values())


# a 1 kHz, 40 s, 20 mm, 0.02 m/s^2 test's relative identification covariance
_STD = np.array([0.0058, 0.0058, 0.0025, 0.0067])
_CORR = np.array([[1.0, 0.15, 0.21, 0.19], [0.15, 1.0, 0.64, 0.76], [0.21, 0.64, 1.0, 0.86],
                  [0.19, 0.76, 0.86, 1.0]])
_S = _CORR * np.outer(_STD, _STD)
_REF = np.log(np.array([getattr(PantographParams(), k) for k in FITTED]))


def _version_1(alpha: float) -> Baseline:
    """A baseline of independent spreads (no correlations: no joint check, five signatures)."""
    p = PantographParams()
    return Baseline(kind="recordings", params=p, param_mean={k: getattr(p, k) for k in FITTED},
                    param_spread={k: 0.004 for k in FITTED}, n_recordings=400, false_alarm_rate=alpha)


_SIDES = ((0, -1), (1, -1), (2, -1), (3, -1), (3, +1))  # the five signatures: parameter, direction of its fault


def _failures(v: np.ndarray, c: dict[str, float], joint_tail: float | None, d: np.ndarray) -> np.ndarray:
    """Which deviations ``d`` (n, 4) fail any check at the thresholds ``c`` (by parameter) and, when given, the
    joint check at the tail ``joint_tail`` (``T^2`` beyond scipy's chi-square quantile)."""
    w = np.linalg.inv(v)
    z = (d @ w) / np.sqrt(np.diag(w))
    fail = np.zeros(d.shape[0], bool)
    for k, sign in _SIDES:
        fail |= sign * z[:, k] > c[FITTED[k]]
    if joint_tail is not None:
        fail |= np.einsum("ij,jk,ik->i", d, w, d) > stats.chi2.isf(joint_tail, 4)
    return fail


def _healthy(v: np.ndarray, n: int, seed: int) -> np.ndarray:
    return np.asarray(stats.multivariate_normal(np.zeros(4), v, seed=seed).rvs(n))


def test_signature_thresholds_against_the_multivariate_normal_rectangle() -> None:
    """Five signatures alone (a version-1 baseline): at their thresholds the healthy test's signatures, normal with
    the correlation of ``V^-1``, all pass with probability ``1 - alpha``, by scipy's multivariate normal CDF over
    the rectangle; every threshold at least the single check's."""
    alpha = 0.01
    b = _version_1(alpha)
    v = b.predictive_covariance + _S
    t = signature_thresholds(b, v)
    c = t.signature
    w = np.linalg.inv(v)
    r = w / np.sqrt(np.outer(np.diag(w), np.diag(w)))
    np.testing.assert_allclose(signature_correlation(v), r, rtol=1e-12)
    inside = stats.multivariate_normal(np.zeros(4), r).cdf(
        np.array([np.inf, np.inf, np.inf, c["m_s"]]), lower_limit=np.array([-c["c_p"], -c["k_p"], -c["k_s"],
                                                                           -c["m_s"]]))
    assert 1.0 - inside == pytest.approx(alpha, rel=0.08)
    assert all(x >= stats.norm.isf(alpha) for x in c.values()) and t.joint_tail is None
    assert signature_thresholds(b, v) == t  # deterministic


@pytest.mark.parametrize("alpha", [0.01, 0.05])
def test_signature_thresholds_keep_the_family_rate_with_the_joint_check(alpha: float) -> None:
    """The model baseline (known spread, six checks): healthy deviations drawn by scipy fail any check at the
    signatures' thresholds and the joint check's ``alpha / 6`` with the stated rate."""
    b = model_baseline(false_alarm_rate=alpha)
    v = b.predictive_covariance + _S
    t = signature_thresholds(b, v)
    n = 200_000
    rate = float(np.mean(_failures(v, t.signature, t.joint_tail, _healthy(v, n, 3))))
    se = math.sqrt(alpha * (1 - alpha) / n)
    assert abs(rate - alpha) < 0.04 * alpha + 3 * se, rate
    assert t.joint_tail == pytest.approx(alpha / 6)
    # decide uses the same thresholds, and the joint check at its tail
    y = _REF.copy()
    y[0] -= 0.5 * t.signature["c_p"] * math.sqrt(v[0, 0])
    ident = Identification(PantographParams().replace(**{k: float(np.exp(x)) for k, x in zip(FITTED, y, strict=True)}),
                           _STD, _S, (0.02, 0.02), 1.0, 40.0, 2000)
    decision = decide(ident, b)
    assert decision.verdict == "HEALTHY" and decision.thresholds == t.as_dict()
    assert decision.thresholds[JOINT] == pytest.approx(stats.norm.isf(alpha / 6))
    assert decision.threshold == t.signature[decision.threshold_of]
    assert decision.statistic_threshold == pytest.approx(t2_threshold(alpha / 6, math.inf))


def _history_like_covariance() -> np.ndarray:
    """A unit's own history (8 tests, 0.3 % variation, the history mean known to a third of it) plus one test:
    the signatures' standard deviations differ by a factor of two (k_s the best known)."""
    variation = 0.003 ** 2 * np.eye(4)
    return variation * (1 + 1 / 8) + _S * (1 + 1 / 8)


def test_every_fault_kind_is_found_at_the_same_change_and_no_smaller_one_keeps_the_rate() -> None:
    """The thresholds' rule, checked by an independent Monte Carlo (scipy's sampler, another seed than the
    calibration's): (1) each fault kind's change of ``detectable_log_change`` (in the log of its parameter, in its
    direction) is found by its signature in 95 % of tests; (2) the family's rate is the stated one; (3) a change 4 %
    smaller cannot be found so by every kind at the same rate: thresholds made for it fail healthy tests more often
    (the rule is the smallest change the rate allows); (4) the leak, harder to see than the head springs, gets the
    lower threshold."""
    alpha = 0.01
    b = model_baseline(false_alarm_rate=alpha, unit_spread=1e-6)
    v = b.predictive_covariance + _history_like_covariance()
    t = signature_thresholds(b, v)
    change = t.detectable_log_change
    assert change is not None
    w = np.linalg.inv(v)
    sigma = 1.0 / np.sqrt(np.diag(w))
    n = 200_000
    noise = _healthy(v, n, 17)
    for k, sign in _SIDES:
        shifted = noise.copy()
        shifted[:, k] += sign * change
        z = (shifted @ w) / np.sqrt(np.diag(w))
        found = float(np.mean(sign * z[:, k] > t.signature[FITTED[k]]))
        assert found == pytest.approx(0.95, abs=0.006), (FITTED[k], sign, found)
        # the same in closed form: the signature's z moves by change / sigma_k
        assert stats.norm.sf(t.signature[FITTED[k]] - change / sigma[k]) == pytest.approx(0.95, abs=0.003)
    rate = float(np.mean(_failures(v, t.signature, t.joint_tail, noise)))
    assert abs(rate - alpha) < 0.04 * alpha + 3 * math.sqrt(alpha * (1 - alpha) / n), rate
    smaller = {name: max(stats.norm.isf(alpha), 0.96 * change / sigma[i] - stats.norm.isf(0.05))
               for i, name in enumerate(FITTED)}
    assert float(np.mean(_failures(v, smaller, t.joint_tail, noise))) > 1.15 * alpha
    assert t.signature["c_p"] < t.signature["k_s"] and sigma[0] > sigma[2]


def test_family_rate_kept_against_a_baseline_known_to_few_degrees_of_freedom() -> None:
    """Healthy tests from the multivariate-t predictive of a baseline known to 15 degrees of freedom (scipy's
    multivariate_t), judged with the threshold calibrated in the normal limit: the family's rate stays at or below
    the stated one."""
    alpha = 0.05
    p = PantographParams()
    sigma = 0.02 ** 2 * (np.eye(4) + np.ones((4, 4)))
    nu = 15.0
    b = Baseline(kind="recordings", params=p, param_mean={k: getattr(p, k) for k in FITTED},
                 param_spread={k: float(x) for k, x in zip(FITTED, np.sqrt(np.diag(sigma)), strict=True)},
                 n_recordings=16, false_alarm_rate=alpha, covariance=tuple(map(tuple, sigma)),
                 mean_covariance=tuple(map(tuple, np.zeros((4, 4)))),
                 spread_uncertainty=tuple(map(tuple, sigma / math.sqrt(nu))))
    draws = stats.multivariate_t(loc=np.zeros(4), shape=sigma * nu / (nu - 3), df=nu - 3, seed=8).rvs(4000)
    alarms = [decide(Identification(p.replace(**{k: float(np.exp(x)) for k, x in zip(FITTED, _REF + d, strict=True)}),
                                    np.zeros(4), np.zeros((4, 4)), (0.02, 0.02), 1.0, 40.0, 2000), b).verdict
              != "HEALTHY" for d in draws]
    assert np.mean(alarms) <= alpha + 3 * math.sqrt(alpha * (1 - alpha) / len(draws)), np.mean(alarms)


def _baseline_from_bags(tmp_path: Path) -> Path:
    bags = []
    for seed in range(4):
        bag = tmp_path / f"healthy{seed}"
        assert main(["simulate", "--out", str(bag), "--duration", "20", "--rate", "250", "--noise", "0.01",
                     "--seed", str(seed)]) == 0
        bags.append(str(bag))
    out = tmp_path / "baseline.json"
    assert main(["baseline", *bags, "--out", str(out)]) == 0
    return out


def test_baseline_from_recordings_round_trip_and_provenance(tmp_path: Path) -> None:
    path = _baseline_from_bags(tmp_path)
    b = load_baseline(path)
    assert b.kind == "recordings" and b.n_recordings == 4
    assert b.rate_hz == pytest.approx(250.0, rel=1e-3)
    assert len(b.provenance["bags"]) == 4 and b.provenance["software_version"] and b.provenance["created"]
    for k in FITTED:
        assert b.param_mean[k] == pytest.approx(getattr(PantographParams(), k), rel=0.03)
        assert 0 < b.param_spread[k] < 0.05
    # the spread from 4 recordings is known to a few degrees of freedom; the model's is taken as known
    assert 1.0 < b.dof < 50.0 and model_baseline().dof == float("inf")


def test_baseline_mismatch_refused(tmp_path: Path) -> None:
    b = load_baseline(_baseline_from_bags(tmp_path))
    t, f, h = _signals(PantographParams(), [], seed=3, rate=1000.0, duration=20.0, noise=0.01)
    with pytest.raises(BaselineError, match="250 Hz recordings; this one is at 1000"):
        analyse_signals(t, f, h, baseline=b)
    with pytest.raises(BaselineError, match="another parameter set"):
        analyse_signals(t, f, h, params=PantographParams(c_p=60.0), baseline=b)
    with pytest.raises(BaselineError, match="topics"):
        b.check_fits(topics=("/a", "/b"))


def test_missing_or_corrupt_baseline_refused(tmp_path: Path) -> None:
    with pytest.raises(BaselineError, match="cannot read"):
        load_baseline(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(BaselineError, match="corrupt"):
        load_baseline(bad)
    data = model_baseline().as_dict()
    data["param_spread"]["c_p"] = "wide"
    bad.write_text(json.dumps(data))
    with pytest.raises(BaselineError, match="corrupt"):
        load_baseline(bad)
    data = model_baseline().as_dict()
    data["params"]["c_p"] = 60.0  # edited by hand: no longer matches its digest
    bad.write_text(json.dumps(data))
    with pytest.raises(BaselineError, match="digest"):
        load_baseline(bad)


def test_model_baseline_file(tmp_path: Path) -> None:
    out = tmp_path / "model.json"
    assert main(["baseline", "--from-model", "--unit-spread", "0.03", "--out", str(out)]) == 0
    b = load_baseline(out)
    assert isinstance(b, Baseline) and b.kind == "model" and b.provenance["assumed_unit_spread"] == 0.03
    # the tolerance on each physical parameter, m_p's moving all four identified ones together
    assert b.param_spread["k_s"] == pytest.approx(0.03 * np.sqrt(2))
    assert b.covariance_matrix[0, 1] == pytest.approx(0.03 ** 2)
    assert main(["baseline", "--from-model", "--out", str(out)]) == 2  # exists: refused


def test_verdict_json_fields() -> None:
    t, f, h = _signals(PantographParams(), [Fault.parse("head_spring_loss=0.5")], seed=8, duration=20.0)
    d = analyse_signals(t, f, h).as_dict()
    assert d["verdict"] == "FAULTY"
    assert set(d["fault"]) >= {"type", "severity", "uncertainty"}
    assert d["fault"]["type"] == "head_spring_loss"
    assert isinstance(d["decided_after_s"], float)
    assert d["baseline"]["kind"] == "model" and d["baseline"]["false_alarm_rate"] == 0.01
    assert set(d["identification"]["params"]) == set(FITTED)


def test_the_verdict_message_the_store_and_the_report_show_the_threshold_that_decided() -> None:
    """A 10 % leak: decided by the leak's own threshold, which the analysis JSON, the final and firm verdict messages
    (schema-checked), the fleet store's record and the HTML report all carry."""
    from pantomon_core.io import messages
    from pantomon_core.live.judging import Judged
    from pantomon_core.live.message_builders import final_verdict, firm_verdict
    from pantomon_core.method.decision import Look
    from pantomon_core.method.fleet_judgement import UnitBaseline, test_record
    from pantomon_core.report.html import render_report, report_entry

    t, f, h = _signals(PantographParams(), [Fault.parse("dashpot_leak=0.1")], seed=4, duration=20.0)
    result = analyse_signals(t, f, h, early=False)
    assert result.decision is not None and result.fault is not None and result.fault.type == "dashpot_leak"
    d = result.as_dict()["identification"]
    assert d["threshold_of"] == "c_p" and d["threshold"] == d["thresholds"]["c_p"] == result.decision.threshold
    assert set(d["thresholds"]) == {*FITTED, JOINT}
    msg = final_verdict("t-1", 1.0, "model", Judged.of(result), 100, 0.1)
    assert messages.decode("verdict", messages.encode("verdict", msg))["threshold"] == {
        "check": "c_p", "z": round(d["threshold"], 4)}
    look = Look(3.0, result.verdict, result.reason, result.fault, False, (), 1, d["threshold"], "c_p")
    firm = firm_verdict("t-1", 1.0, "model", look)
    assert messages.decode("verdict", messages.encode("verdict", firm))["threshold"]["check"] == "c_p"
    record = test_record(result.as_dict(), unit_id="U1", test_id="t-1", started_s=0.0,
                         baseline=UnitBaseline(model_baseline(), "model"), source="test", digest="sha256:0")
    assert record.threshold == d["threshold"]
    html_text = render_report([report_entry(result, "leak")])
    assert f"the threshold that decided: |z| &gt; {d['threshold']:.2f} on c_p" in html_text
