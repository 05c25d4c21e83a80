"""bench/baseline_rows.py's rows of several releases: its pieces against independent computations, and its quick
table run end to end (in seconds)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

BENCH = Path(__file__).resolve().parents[2] / "bench"
sys.path.insert(0, str(BENCH))
import baseline_rows as rows  # noqa: E402


def test_the_severity_found_in_95_percent_is_the_probit_interpolation() -> None:
    """Found rates drawn from a known probit curve (scipy's normal), at two severities: the interpolation returns
    the curve's 95 % point; without a slope, or far outside the bracket, it says it cannot tell."""
    s95, slope = 0.021, 300.0  # found = Phi(slope (s - s95) + 1.645)
    severities = (0.018, 0.025)
    per_sev = []
    for s in severities:
        p = float(stats.norm.cdf(slope * (s - s95) + stats.norm.isf(0.05)))
        hits = round(p * 100_000)
        per_sev.append([[True] * hits + [False] * (100_000 - hits)])
    assert rows._s95(severities, per_sev) == pytest.approx(s95, abs=2e-5)
    assert math.isnan(rows._s95(severities, [[[True] * 10], [[True] * 10]]))
    assert rows._severity("dashpot_leak", math.log(1 / 0.98)) == pytest.approx(0.02)
    assert rows._severity("head_mass_change", math.log(1.02)) == pytest.approx(0.02)


def test_a_bench_test_of_two_releases_is_identified_jointly_and_knows_its_truth() -> None:
    ident, truth = rows.run_releases(rows.ReleaseJob(3, 11, 2, 0.003, ("dashpot_leak=0.05",)))
    assert ident is not None and len(ident.releases) == 2
    assert rows.release_plan(2).duration_s == pytest.approx(42.0) and rows.release_plan(1).duration_s == 40.0
    estimate = np.log([getattr(ident.params, k) / getattr(rows.NOMINAL, k) for k in rows.FITTED])
    # within four of the joint fit's 1-sigma of the unit's true ratios (its m_p, variation and leak in them)
    assert np.all(np.abs(estimate - truth) < 4 * ident.relative_std), (estimate - truth, ident.relative_std)


def test_the_quick_table_runs(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, str(BENCH / "baseline_rows.py"), "releases", "--quick"],
                         capture_output=True, text=True, check=False, timeout=900)
    assert out.returncode == 0, out.stderr
    text = out.stdout
    for needed in ("CRB 1-sigma", "the severity found in 95 %", "2-release tests against 8 own tests",
                   "fleet baselines (2 release(s))", "fleet baselines (1 release(s))", "expected about"):
        assert needed in text, needed


def test_a_synthetic_test_scatters_as_its_fit_covariance_and_the_variation() -> None:
    """The judgement-alone rows' tests: their log-parameters scatter about the unit's truth with the fit's
    covariance plus the 0.3 % test-to-test variation (numpy's sample covariance of 6000 draws), and a leak moves
    c_p alone by log(1 - leak)."""
    rng = np.random.default_rng(5)
    truth = np.log([getattr(rows.NOMINAL, k) for k in rows.FITTED])
    sd = np.array([0.0034, 0.0031, 0.0016, 0.0041])
    corr = np.array([[1.0, 0.3, 0.1, -0.2], [0.3, 1.0, 0.5, 0.6], [0.1, 0.5, 1.0, 0.4], [-0.2, 0.6, 0.4, 1.0]])
    cov = corr * np.outer(sd, sd)
    draws = np.array([np.log([getattr(x.params, k) for k in rows.FITTED])
                      for x in (rows._synthetic_test(rng, truth, [cov]) for _ in range(6000))])
    expected = cov + 0.003 ** 2 * np.eye(4)
    assert np.allclose(np.cov(draws.T), expected, atol=0.08 * float(np.max(np.diag(expected))))
    assert np.allclose(draws.mean(axis=0), truth, atol=4 * math.sqrt(float(np.max(np.diag(expected))) / 6000))
    leaky = np.array([np.log([getattr(x.params, k) for k in rows.FITTED])
                      for x in (rows._synthetic_test(rng, truth, [cov], 0.02) for _ in range(6000))])
    shift = leaky.mean(axis=0) - draws.mean(axis=0)
    se = 4 * math.sqrt(2 * float(np.max(np.diag(expected))) / 6000)
    assert shift[0] == pytest.approx(math.log(0.98), abs=se) and np.all(np.abs(shift[1:]) < se)


def test_the_quick_leak_head_and_judgement_rows_run() -> None:
    """The issue's headline at size, where the head is held, the judgement alone: their quick runs print their rows;
    the paper's test (the head at its equilibrium, a simulated head holder) knows c_p far better than the rig's
    (it rings the head's mode, whose accelerations are larger by its squared frequency)."""
    out = subprocess.run([sys.executable, str(BENCH / "baseline_rows.py"), "releases-leak", "head-offset",
                          "releases-decision", "--quick"], capture_output=True, text=True, check=False, timeout=900)
    assert out.returncode == 0, out.stderr
    text = out.stdout
    for needed in ("2-release tests against 8 own tests: false alarms", "others: false alarms",
                   "where the pan head is held at a release", "the judgement alone, 2-release tests"):
        assert needed in text, needed
    sigma = {}
    for line in text.splitlines():
        parts = line.split()
        if len(parts) > 5 and parts[0] in ("1", "0") and parts[5].endswith("%"):
            sigma[parts[0]] = float(parts[1])
    assert set(sigma) == {"1", "0"}, text
    assert 0.3 < sigma["1"] < 1.0 and sigma["0"] < 0.25 * sigma["1"], sigma
