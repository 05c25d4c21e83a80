"""The paper's detector made usable: the discrepancy index only for pairs clear of the noise, its healthy spread
from the baseline and the identification, the threshold at the stated false-alarm rate."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from pantomon_core.method.analysis import analyse_signals, pair_sensitivities, reference_response
from pantomon_core.method.baseline import model_baseline
from pantomon_core.method.identification import params_from_modes
from pantomon_core.method.phase_plot import (
    MIN_PAIRS,
    PAIR_SNR,
    DofResult,
    index_test,
    index_threshold,
    pair_distances,
    reference_points,
)
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.lumped import modal_analysis
from pantomon_core.model.params import FITTED, PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import PAPER_HEAD_OFFSET, RIG_HEAD_OFFSET, Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test


def _analyse(fault: str, head_offset: float, noise: float = 0.02, seed: int = 7, duration_s: float = 40.0,
             unit_spread: float = 0.02):  # type: ignore[no-untyped-def]
    sensor = AccelerometerModel.with_noise_std(noise, 1000.0)
    r = simulate_test(apply_faults(PantographParams(), [Fault.parse(fault)] if fault else []),
                      Release(hold_s=2.0, head_offset=head_offset),
                      SimulationConfig(duration_s=duration_s, seed=seed, frame_sensor=sensor, head_sensor=sensor))
    return analyse_signals(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2],
                           baseline=model_baseline(unit_spread=unit_spread), early=False)


def test_threshold_is_the_bonferroni_normal_quantile() -> None:
    for alpha, m in ((0.01, 1), (0.01, 8), (0.001, 4)):
        assert index_threshold(alpha, m) == pytest.approx(norm.isf(alpha / (2 * m)), rel=1e-9)


@pytest.mark.parametrize("head_offset", [PAPER_HEAD_OFFSET, RIG_HEAD_OFFSET], ids=["paper", "rig"])
def test_a_healthy_unit_under_noise_is_healthy_and_no_pair_is_lost_in_the_noise(head_offset: float) -> None:
    result = _analyse("", head_offset)
    assert result.phase_plot_verdict == "HEALTHY", result.index_test
    for dof in result.dofs.values():
        defined = len(dof.discrepancy_percent)
        assert defined >= 1
        # every defined pair's healthy distance is clear of the noise; the first undefined one is not
        assert all(d >= PAIR_SNR * dof.pair_noise_m for d in dof.reference_pair_distances_m[:defined])
        if defined < len(dof.reference_pair_distances_m):
            assert dof.reference_pair_distances_m[defined] < PAIR_SNR * dof.pair_noise_m
        assert max(dof.discrepancy_percent) < 10.0  # not the 10^4 % of a pair lost in the noise
        assert len(dof.z) == len(dof.healthy_spread_percent) <= defined
        assert all(abs(z) < 3.0 for z in dof.z)


@pytest.mark.parametrize("head_offset", [PAPER_HEAD_OFFSET, RIG_HEAD_OFFSET], ids=["paper", "rig"])
def test_the_papers_fault_is_found_under_noise(head_offset: float) -> None:
    result = _analyse("dashpot_leak=0.9", head_offset)
    assert result.phase_plot_verdict == "FAULTY", result.index_test
    assert result.index_test is not None and result.index_test.statistic is not None
    assert result.index_test.statistic > 3 * result.index_test.threshold


def test_the_healthy_spread_is_the_baselines_carried_through_the_sensitivities() -> None:
    """Each defined pair's healthy spread: the sensitivities of its log distance to the log-parameters (against
    sampled responses, central differences) with the baseline's covariance and the identification's."""
    p = PantographParams()
    x0 = (0.02, 0.0)
    t = np.arange(30000) / 1000.0
    ref = reference_response(p, x0, t)
    sens = pair_sensitivities(p, x0, ref)
    t_fine = np.arange(300000) / 10000.0
    for dof, name in enumerate(("frame", "head")):
        cols = []
        for k in FITTED:
            up, down = (pair_distances(reference_points(reference_response(
                p.replace(**{k: getattr(p, k) * np.exp(s)}), x0, t_fine)[dof], name))[:4] for s in (1e-3, -1e-3))
            cols.append((np.log(up) - np.log(down)) / 2e-3)
        np.testing.assert_allclose(sens[name], np.array(cols).T, rtol=2e-3, atol=2e-3)
    result = _analyse("", PAPER_HEAD_OFFSET, noise=0.0, duration_s=30.0, unit_spread=0.05)
    ident = result.identification
    assert ident is not None and result.baseline is not None
    cov = result.baseline.predictive_covariance + ident.relative_cov
    a = pair_sensitivities(p, result.reconstruction.initial_displacement_m, result.reference)["frame"]
    expected = 100 * np.sqrt(np.einsum("ij,jk,ik->i", a, cov, a))
    frame = result.dofs["frame"]
    np.testing.assert_allclose(frame.healthy_spread_percent, expected[:len(frame.healthy_spread_percent)], rtol=1e-2)


def _dof(z: list[float]) -> DofResult:
    return DofResult([], [0.01] * len(z), [0.01] * len(z), [abs(x) for x in z], [1.0] * len(z), z, 1e-6)


def test_index_test_rule() -> None:
    quiet = index_test({"frame": _dof([0.5, -1.0]), "head": _dof([0.2])}, 0.01)
    assert quiet.verdict == "HEALTHY" and quiet.pairs == 3
    assert quiet.threshold == pytest.approx(index_threshold(0.01, 3))
    loud = index_test({"frame": _dof([0.5, -4.0]), "head": _dof([0.2])}, 0.01)
    assert loud.verdict == "FAULTY" and loud.statistic == pytest.approx(4.0)
    assert "pair 2 of the frame" in loud.reason
    few = index_test({"frame": _dof([0.5]), "head": _dof([])}, 0.01)
    assert MIN_PAIRS > 1 and few.verdict == "UNKNOWN" and few.statistic is None


def test_parameters_from_the_modes_round_trip() -> None:
    for p in (PantographParams(), PantographParams().replace(c_p=5.281, k_s=1621.0, m_s=17.0)):
        modes = [(m.damped_frequency_hz, m.damping_ratio) for m in modal_analysis(p).modes]
        back = params_from_modes(modes, PantographParams())
        assert back is not None
        for k in FITTED:
            assert getattr(back, k) == pytest.approx(getattr(p, k), rel=1e-9)
    assert params_from_modes(modes, PantographParams().replace(c_s=1.0)) is None
