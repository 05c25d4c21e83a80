"""Baselines from few recordings with a prior, judged in the joint space of the four parameters.

The statistics are checked on synthetic identified-parameter vectors drawn from the stated distribution (fast, many
seeded units), against independent references (scipy.stats: multivariate t, F, t), and end to end on a few
simulated tests."""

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
from pantomon_core.method.baseline import (
    SCHEMA_V1,
    Baseline,
    baseline_from_identifications,
    combine_with_prior,
    load_baseline,
    model_baseline,
    tolerance_covariance,
)
from pantomon_core.method.identification import Identification
from pantomon_core.method.judgement import (
    CHECKS,
    decide,
    has_joint_check,
    joint_test,
    signature_thresholds,
    t2_threshold,
)
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import FITTED, PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test

P = PantographParams()
REF = np.log(np.array([getattr(P, k) for k in FITTED]))
# a 1 kHz, 40 s, 20 mm, 0.02 m/s^2 test's identification covariance (relative; from the fit's Jacobian)
STD = np.array([0.0058, 0.0058, 0.0025, 0.0067])
CORR = np.array([[1.0, 0.15, 0.21, 0.19], [0.15, 1.0, 0.64, 0.76], [0.21, 0.64, 1.0, 0.86], [0.19, 0.76, 0.86, 1.0]])
S = CORR * np.outer(STD, STD)
S_CHOL = np.linalg.cholesky(S)


def ident(log_params: np.ndarray, cov: np.ndarray = S) -> Identification:
    """An identification with the given log-parameters and covariance (a linear fit explaining the data)."""
    p = P.replace(**{k: float(np.exp(v)) for k, v in zip(FITTED, log_params, strict=True)})
    return Identification(p, np.sqrt(np.diag(cov)), cov, (0.02, 0.02), 1.0, 40.0, 2000)


def unit(rng: np.random.Generator, spread: float = 0.02) -> np.ndarray:
    """A healthy unit's identified log-parameters before noise: each physical parameter (m_p first) off by
    ``spread``; the identification divides the four by m_p."""
    phys = spread * rng.standard_normal(5)
    return REF + phys[1:] - phys[0]


def noisy(rng: np.random.Generator, u: np.ndarray) -> np.ndarray:
    return u + S_CHOL @ rng.standard_normal(4)


def alarm(log_params: np.ndarray, b: Baseline) -> bool:
    return decide(ident(log_params), b).verdict != "HEALTHY"


# --- the prior and the joint covariance ----------------------------------------------------------------------------

def test_tolerance_covariance_holds_the_common_m_p() -> None:
    """A unit whose m_p is off moves all four identified parameters together: simulate units, compare."""
    rng = np.random.default_rng(3)
    draws = np.array([unit(rng) - REF for _ in range(20000)])
    np.testing.assert_allclose(np.cov(draws.T), tolerance_covariance(0.02), atol=2e-5)
    assert tolerance_covariance(0.02, 0.0) == pytest.approx(0.02 ** 2 * np.eye(4))


def test_model_baseline_false_alarm_rate_is_the_stated_one() -> None:
    """Units from the stated tolerance, judged against the model baseline (known spread): the six checks at their
    calibrated common threshold keep the rate at the stated one."""
    b = model_baseline(false_alarm_rate=0.05)
    rng = np.random.default_rng(11)
    n = 3000
    rate = np.mean([alarm(noisy(rng, unit(rng)), b) for _ in range(n)])
    assert 0.03 < rate <= 0.05 + 3 * math.sqrt(0.05 * 0.95 / n), rate


@pytest.mark.parametrize("n_recordings", [5, 3])
def test_recordings_with_prior_false_alarm_rate_over_many_baselines(n_recordings: int) -> None:
    """Baselines from a few healthy recordings and the model's prior, each judged on fresh healthy units: the
    measured rate is at most the stated one, over many seeded baselines and units."""
    rng = np.random.default_rng(100 + n_recordings)
    prior = model_baseline()
    alarms = []
    for _ in range(150):
        idents = [ident(noisy(rng, unit(rng))) for _ in range(n_recordings)]
        b = baseline_from_identifications(idents, P, ["sim"] * n_recordings, 1000.0, ("/f", "/h"),
                                          false_alarm_rate=0.05, prior=prior, prior_strength=10)
        alarms += [alarm(noisy(rng, unit(rng)), b) for _ in range(20)]
    rate = float(np.mean(alarms))
    assert rate <= 0.05, rate


@pytest.mark.parametrize(("k", "change", "kind"), [(0, 0.8, "dashpot_leak"), (1, 0.8, "principal_spring_loss"),
                                                   (2, 0.8, "head_spring_loss"), (3, 1.2, "head_mass_change"),
                                                   (3, 0.8, "head_mass_change")])
def test_twenty_percent_faults_found_and_named_against_five_recordings(k: int, change: float, kind: str) -> None:
    rng = np.random.default_rng(7 + k)
    prior = model_baseline()
    found = named = 0
    n = 0
    for _ in range(40):
        idents = [ident(noisy(rng, unit(rng))) for _ in range(5)]
        b = baseline_from_identifications(idents, P, ["sim"] * 5, 1000.0, ("/f", "/h"), prior=prior)
        for _ in range(5):
            y = noisy(rng, unit(rng))
            y[k] += math.log(change)
            d = decide(ident(y), b)
            n += 1
            found += d.verdict in ("DEGRADED", "FAULTY")
            named += d.fault is not None and d.fault.type == kind
    assert found / n >= 0.95 and named / n >= 0.95, (found / n, named / n)


def test_recordings_alone_are_known_to_few_degrees_of_freedom() -> None:
    """Five recordings without a prior estimate a 4 x 4 covariance to 4 degrees of freedom: the baseline says so,
    and the prior's pseudo-recordings add theirs."""
    rng = np.random.default_rng(5)
    idents = [ident(noisy(rng, unit(rng))) for _ in range(5)]
    alone = baseline_from_identifications(idents, P, ["sim"] * 5, 1000.0, ("/f", "/h"))
    with_prior = baseline_from_identifications(idents, P, ["sim"] * 5, 1000.0, ("/f", "/h"), prior=model_baseline(),
                                               prior_strength=10)
    assert alone.dof < 5 and 5 < with_prior.dof < 15
    assert alone.prior is None and with_prior.prior is not None and with_prior.prior["strength"] == 10
    with pytest.raises(BaselineError, match="at least 3"):
        baseline_from_identifications(idents[:2], P, ["sim"] * 2, 1000.0, ("/f", "/h"))
    one = baseline_from_identifications(idents[:1], P, ["sim"], 1000.0, ("/f", "/h"), prior=model_baseline())
    assert one.n_recordings == 1


def test_prior_and_recordings_weighted_by_their_strength() -> None:
    """Without identification noise the variation is the conjugate update ``(m Sigma_0 + (n - 1) E) / (m + n - 1)``,
    and the mean the weighted mean of the prior (kappa pseudo-recordings) and the recordings."""
    rng = np.random.default_rng(8)
    y = rng.standard_normal((6, 4)) * 0.03
    sigma0 = tolerance_covariance(0.02)
    post = combine_with_prior(y, np.zeros((6, 4, 4)), np.zeros(4), sigma0 / 2.0, sigma0, 10.0)
    e = np.cov(y.T)
    np.testing.assert_allclose(post.covariance, (10 * sigma0 + 5 * e) / 15, rtol=1e-9, atol=1e-12)
    # the generalised least-squares mean with the prior as 2 recordings' worth (P0 = Sigma / 2) is not simply
    # (2 mu0 + n ybar) / (2 + n) unless Sigma is the same in both; check it is between the two and closer to ybar
    ybar = y.mean(axis=0)
    assert np.linalg.norm(post.mean - ybar) < np.linalg.norm(ybar)
    # known prior: the recordings do not move the variation
    known = combine_with_prior(y, np.zeros((6, 4, 4)), np.zeros(4), None, sigma0, math.inf)
    np.testing.assert_allclose(known.covariance, sigma0)
    assert not np.any(known.uncertainty)


def test_identification_noise_of_the_recordings_is_not_counted_as_variation() -> None:
    """Recordings whose identified parameters scatter only by their identification noise: the variation the
    recordings alone give is about zero, not the noise."""
    rng = np.random.default_rng(9)
    y = np.array([S_CHOL @ rng.standard_normal(4) for _ in range(400)])
    post = combine_with_prior(y, np.repeat(S[None], 400, axis=0), np.zeros(4), None, S, 0.0)
    assert np.max(np.abs(post.covariance)) < 0.15 * np.max(S)


# --- the joint statistic against independent references ------------------------------------------------------------

def _wishart_baseline(sigma: np.ndarray, nu: float, alpha: float = 0.05) -> Baseline:
    """A baseline whose predictive covariance ``sigma`` is a Wishart estimate with ``nu`` degrees of freedom."""
    spread = np.sqrt(np.diag(sigma))
    return Baseline(kind="recordings", params=P, param_mean={k: getattr(P, k) for k in FITTED},
                    param_spread={k: float(v) for k, v in zip(FITTED, spread, strict=True)}, n_recordings=int(nu) + 1,
                    false_alarm_rate=alpha, covariance=tuple(map(tuple, sigma)),
                    mean_covariance=tuple(map(tuple, np.zeros((4, 4)))),
                    spread_uncertainty=tuple(map(tuple, sigma / math.sqrt(nu))))


def test_joint_statistic_is_hotelling_with_its_f_quantile() -> None:
    """T2 = d' V^-1 d and its tail against scipy's F, and the threshold against scipy's F quantile."""
    sigma = tolerance_covariance(0.02)
    nu = 12.0
    b = _wishart_baseline(sigma, nu)
    rng = np.random.default_rng(2)
    for _ in range(5):
        d = rng.standard_normal(4) * 0.04
        jt = joint_test(b.mean_log + d, np.zeros((4, 4)), b)
        assert jt.t2 == pytest.approx(float(d @ np.linalg.solve(sigma, d)), rel=1e-9)
        assert jt.t2_dof == pytest.approx(nu)
        ref = stats.f.sf(jt.t2 * (nu - 3) / (4 * nu), 4, nu - 3)
        assert jt.t2_p == pytest.approx(ref, rel=1e-8)
    assert t2_threshold(0.01, nu) == pytest.approx(stats.f.ppf(0.99, 4, nu - 3) * 4 * nu / (nu - 3), rel=1e-9)
    assert t2_threshold(0.01, math.inf) == pytest.approx(stats.chi2.ppf(0.99, 4), rel=1e-9)


def test_signatures_and_joint_statistic_against_the_multivariate_t_predictive() -> None:
    """Healthy tests drawn from the multivariate-t predictive of a normal-inverse-Wishart posterior
    (scipy.stats.multivariate_t, nu - 3 degrees of freedom, scale V nu / (nu - 3)): each one-sided signature and the
    joint statistic fail with their share of the stated rate."""
    sigma = tolerance_covariance(0.02)
    nu = 15.0
    alpha = 0.06
    b = _wishart_baseline(sigma, nu, alpha)
    draws = stats.multivariate_t(loc=np.zeros(4), shape=sigma * nu / (nu - 3), df=nu - 3, seed=4).rvs(6000)
    z = np.array([joint_test(b.mean_log + d, np.zeros((4, 4)), b) for d in draws], dtype=object)
    share = alpha / CHECKS
    threshold = stats.norm.isf(share)
    low = np.array([jt.z for jt in z])
    se = 3 * math.sqrt(share / len(draws))
    for k in range(4):
        assert abs(np.mean(low[:, k] < -threshold) - share) < se, k
    assert abs(np.mean([jt.t2_p < share for jt in z]) - share) < se


def test_normal_equivalent_z_and_known_spread() -> None:
    """With a known spread (the model) a signature's z is the GLR's normal statistic, checked by hand."""
    b = model_baseline()
    d = np.array([-0.05, 0.01, 0.0, 0.005])
    jt = joint_test(b.mean_log + d, S, b)
    v = b.predictive_covariance + S
    w = np.linalg.inv(v)
    np.testing.assert_allclose(jt.z, (w @ d) / np.sqrt(np.diag(w)), rtol=1e-6)
    np.testing.assert_allclose(jt.change, (w @ d) / np.diag(w), rtol=1e-9)
    assert math.isinf(jt.t2_dof)


def test_the_common_m_p_is_not_blamed_on_one_component() -> None:
    """A unit with m_p 3 % heavy and a 10 % dashpot leak: the signature's estimate of the leak takes out the common
    shift the other three show, so it is closer to the truth than the plain ratio."""
    b = model_baseline()
    rng = np.random.default_rng(12)
    errors_joint, errors_plain = [], []
    for _ in range(200):
        y = REF - math.log(1.03) + S_CHOL @ rng.standard_normal(4)
        y[0] += math.log(0.9)
        d = decide(ident(y), b)
        assert d.fault is not None and d.fault.type == "dashpot_leak"
        assert d.fault.severity is not None
        errors_joint.append(d.fault.severity - 0.1)
        errors_plain.append(-math.expm1(float(y[0] - REF[0])) - 0.1)
    assert np.sqrt(np.mean(np.square(errors_joint))) < 0.5 * np.sqrt(np.mean(np.square(errors_plain)))


# --- the file -----------------------------------------------------------------------------------------------------

def test_version_2_file_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(13)
    idents = [ident(noisy(rng, unit(rng))) for _ in range(5)]
    b = baseline_from_identifications(idents, P, [f"bag{i}" for i in range(5)], 1000.0, ("/f", "/h"),
                                      prior=model_baseline(), prior_strength=7)
    b.save(tmp_path / "b.json")
    data = json.loads((tmp_path / "b.json").read_text())
    assert data["schema"] == "pantomon/baseline/2" and len(data["covariance"]) == 4 and data["dof"] > 0
    back = load_baseline(tmp_path / "b.json")
    np.testing.assert_allclose(back.covariance_matrix, b.covariance_matrix, rtol=1e-12)
    np.testing.assert_allclose(back.uncertainty_matrix, b.uncertainty_matrix, rtol=1e-12)
    assert back.prior == b.prior and back.dof == pytest.approx(b.dof)


def test_version_1_file_still_loads_with_its_meaning(tmp_path: Path) -> None:
    """A version-1 recordings file: independent spreads from n recordings, known to n - 1 degrees of freedom."""
    data = {"schema": SCHEMA_V1, "kind": "recordings", "params": P.as_dict(),
            "param_mean": {k: getattr(P, k) for k in FITTED}, "param_spread": {k: 0.02 for k in FITTED},
            "n_recordings": 5, "false_alarm_rate": 0.01, "rate_hz": 1000.0, "topics": ["/f", "/h"], "features": {},
            "provenance": {"source": "recordings"}}
    (tmp_path / "v1.json").write_text(json.dumps(data))
    b = load_baseline(tmp_path / "v1.json")
    np.testing.assert_allclose(b.covariance_matrix, 0.02 ** 2 * np.eye(4))
    np.testing.assert_allclose(b.mean_covariance_matrix, 0.02 ** 2 * np.eye(4) / 5)
    assert b.dof == pytest.approx(4.0)
    # no correlations were estimated: no joint statistic, the five signatures share the rate
    assert not has_joint_check(b)
    assert signature_thresholds(b).signature == pytest.approx({k: stats.norm.isf(0.01 / 5) for k in FITTED})
    assert signature_thresholds(b).joint_tail is None
    assert decide(ident(REF.copy()), b).verdict == "HEALTHY"
    assert decide(ident(REF.copy()), b).statistic_threshold is None
    y = REF.copy()
    y[0] += math.log(0.7)
    assert decide(ident(y), b).fault is not None


def test_corrupt_matrix_refused(tmp_path: Path) -> None:
    data = model_baseline().as_dict()
    data["covariance"][0][0] = -1.0
    (tmp_path / "b.json").write_text(json.dumps(data))
    with pytest.raises(BaselineError, match="corrupt.*positive semi-definite"):
        load_baseline(tmp_path / "b.json")
    data = model_baseline().as_dict()
    data["covariance"] = [[0.0] * 3] * 4
    (tmp_path / "b.json").write_text(json.dumps(data))
    with pytest.raises(BaselineError, match="corrupt"):
        load_baseline(tmp_path / "b.json")


# --- end to end -----------------------------------------------------------------------------------------------------

def _bag(tmp_path: Path, name: str, seed: int, extra: tuple[str, ...] = ()) -> str:
    bag = tmp_path / name
    assert main(["simulate", "--out", str(bag), "--duration", "20", "--rate", "250", "--noise", "0.01", "--seed",
                 str(seed), *extra]) == 0
    return str(bag)


def test_pantomon_baseline_with_a_prior_from_two_recordings(tmp_path: Path) -> None:
    bags = [_bag(tmp_path, f"h{i}", i) for i in range(2)]
    out = tmp_path / "b.json"
    assert main(["baseline", *bags, "--out", str(out), "--unit-spread", "0.03", "--prior-strength", "8"]) == 0
    b = load_baseline(out)
    assert b.kind == "recordings" and b.n_recordings == 2 and b.prior is not None
    assert b.prior["strength"] == 8 and b.prior["param_spread"]["c_p"] == pytest.approx(0.03 * math.sqrt(2))
    assert main(["baseline", *bags, "--out", str(tmp_path / "c.json"), "--prior-strength", "0"]) == 2
    # judged against it: a healthy test passes, a 30 % leak is found and named
    sensor = AccelerometerModel.with_noise_std(0.01, 250.0)
    for faults, verdict in (([], "HEALTHY"), ([Fault.parse("dashpot_leak=0.3")], "FAULTY")):
        r = simulate_test(apply_faults(P, faults), Release(hold_s=1.0),
                          SimulationConfig(rate_hz=250.0, duration_s=20.0, seed=9, frame_sensor=sensor,
                                           head_sensor=sensor))
        res = analyse_signals(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2], baseline=b,
                              early=False)
        assert res.verdict == verdict, res.reason
        d = res.as_dict()
        assert d["baseline"]["kind"] == "recordings" and d["baseline"]["dof"] > 0
        assert len(d["identification"]["relative_cov"]) == 4 and d["identification"]["joint_t2"] >= 0


def test_version_1_spreads_keep_the_stated_rate() -> None:
    """Independent spreads from ten recordings (a version-1 file) of units whose m_p varies too: the signatures
    alone, Student-t, keep the false-alarm rate at or below the stated one."""
    rng = np.random.default_rng(14)
    alarms = []
    for _ in range(100):
        values = np.exp(np.array([noisy(rng, unit(rng)) for _ in range(10)]))
        mean, spread = values.mean(axis=0), values.std(axis=0, ddof=1) / values.mean(axis=0)
        b = Baseline(kind="recordings", params=P, param_mean={k: float(v) for k, v in zip(FITTED, mean, strict=True)},
                     param_spread={k: float(v) for k, v in zip(FITTED, spread, strict=True)}, n_recordings=10,
                     false_alarm_rate=0.05)
        alarms += [alarm(noisy(rng, unit(rng)), b) for _ in range(20)]
    assert np.mean(alarms) <= 0.05 + 3 * math.sqrt(0.05 * 0.95 / len(alarms)), np.mean(alarms)
