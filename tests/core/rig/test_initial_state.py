"""Any initial state of a release test: the paper's (pan head at its equilibrium), the rig's (head at the frame's
offset) and anything between, simulated (the head holder), checked (the linear range from both accelerometers),
analysed (the reference from the same state) and written by ``pantomon simulate``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from pantomon_cli.main import main
from pantomon_core.errors import AnalysisError
from pantomon_core.io.validation import check_excitation_size, implied_initial_state, release_accelerations
from pantomon_core.live.simulated_rig import Pacing, SimulatedRig
from pantomon_core.method.analysis import analyse_signals
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.plan import TestPlan
from pantomon_core.rig.shaker import PAPER_HEAD_OFFSET, RIG_HEAD_OFFSET, Release, ShakerLimits
from pantomon_core.rig.simulation import SimulationConfig, simulate_test

X0 = 0.02


@pytest.mark.parametrize("approach_s", [0.0, 5.0], ids=["held", "approach"])
@pytest.mark.parametrize("head_offset", [PAPER_HEAD_OFFSET, 0.5, RIG_HEAD_OFFSET])
def test_the_hold_puts_the_head_where_asked_and_the_release_follows_the_model(
        head_offset: float, approach_s: float, spec_model) -> None:  # type: ignore[no-untyped-def]
    plan = TestPlan(Release(X0, 2.0, head_offset=head_offset), approach_s, 3.0)
    r = simulate_test(apply_faults(PantographParams()), plan, SimulationConfig(duration_s=approach_s + 5.0))
    i = round((approach_s + 2.0) * r.rate_hz)
    held = r.true_states[i - 1]
    # (the rig's approach leaves the free head ringing below 1e-5 of the preload, docs/physics.md)
    tol = 2e-5 if approach_s and head_offset == RIG_HEAD_OFFSET else 1e-6
    np.testing.assert_allclose(held[:2], (X0, head_offset * X0), atol=tol * X0)
    np.testing.assert_allclose(held[2:], 0.0, atol=tol)
    # from the release on: the free response of the model in docs/physics.md from that state at rest
    a, _ = spec_model().state_space()
    t = r.t_s[i:i + 2000] - (approach_s + 2.0)
    expected = np.array([expm(a * tau) @ np.array([X0, head_offset * X0, 0.0, 0.0]) for tau in t[::100]])
    np.testing.assert_allclose(r.true_states[i:i + 2000:100], expected, atol=5 * tol * X0)


def test_the_head_holder_is_simulated_with_friction_too() -> None:
    plant = apply_faults(PantographParams(), [Fault.parse("hinge_friction=0.05")])
    r = simulate_test(plant, Release(X0, 1.0, head_offset=PAPER_HEAD_OFFSET), SimulationConfig(duration_s=2.0))
    np.testing.assert_allclose(r.true_states[999, :2], (X0, 0.0), atol=2e-3 * X0)


def test_the_plan_asks_for_the_holder_only_away_from_the_frames_offset() -> None:
    assert TestPlan(Release(X0, 1.0)).head_gain is None
    paper = TestPlan(Release(X0, 1.0, head_offset=PAPER_HEAD_OFFSET))
    assert paper.head_gain is not None
    # the frame's command takes up the stretched head spring: k_s x0 more than against k_p alone
    p = PantographParams()
    k_c = paper.coupling.stiffness_n_per_m
    assert paper.hold_command_m == pytest.approx(X0 * (1 + (p.k_p + p.k_s) / k_c), rel=1e-12)
    assert "head_offset" not in Release(X0, 1.0).describe()
    assert Release(X0, 1.0, head_offset=0.0).describe()["head_offset"] == 0.0
    with pytest.raises(Exception, match="head_offset"):
        Release(X0, 1.0, head_offset=5.0).check_commands(ShakerLimits())


def test_the_live_plant_holds_the_head_like_the_batch_simulation() -> None:
    config = SimulationConfig(duration_s=10.0)
    plan = TestPlan(Release(X0, 1.0, head_offset=PAPER_HEAD_OFFSET), 0.0, 1.0)
    rig = SimulatedRig(apply_faults(PantographParams()), config, ShakerLimits(), Pacing(),
                       head_offset=PAPER_HEAD_OFFSET)
    assert rig.sim.linear is not None
    rig.sim.linear.set_state(plan.initial_state())
    t = np.arange(4000) * rig.sim.dt_internal_s
    cmd = plan.commands(t)
    states, _, _, _ = rig.sim.advance(cmd.mode, cmd.inputs())
    np.testing.assert_allclose(states[3999, :2], (X0, 0.0), atol=1e-9)


def _vertical(head_offset: float, rate: float = 1000.0, hold_s: float = 2.0, x0: float = X0, noise: float = 0.0
              ) -> tuple[np.ndarray, np.ndarray]:
    sensor = AccelerometerModel.with_noise_std(noise, rate) if noise else None
    sensors = {"frame_sensor": sensor, "head_sensor": sensor} if sensor else {}
    r = simulate_test(apply_faults(PantographParams()), Release(x0, hold_s, head_offset=head_offset),
                      SimulationConfig(rate_hz=rate, duration_s=10.0, seed=1, **sensors))
    return r.frame_specific_force[:, 2], r.head_specific_force[:, 2]


@pytest.mark.parametrize("noise", [0.0, 0.02], ids=["noise-free", "noisy"])
@pytest.mark.parametrize("rate", [1000.0, 200.0, 100.0])
@pytest.mark.parametrize("hold_s", [2.0, 0.0], ids=["hold", "from-release"])
@pytest.mark.parametrize("head_offset", [PAPER_HEAD_OFFSET, 0.5, RIG_HEAD_OFFSET])
def test_both_accelerometers_imply_the_initial_state(head_offset: float, hold_s: float, rate: float,
                                                     noise: float) -> None:
    """K x0 = -M a0 from the first accelerations: the frame's step is (k_p + k_s) x0 / m_p with the head at its
    equilibrium, k_p x0 / m_p with the head at the frame's offset. Within 10 % of the preload (20 % with 0.02 m/s^2
    of noise) at every rate down to the sample bags' 100 Hz, where the anti-alias filter's smear of the step lasts
    45 ms (the readings inside it once made the paper's 20 mm read as 33 mm): the factor-two pre-check holds with
    room; the reconstruction measures x0."""
    f, h = _vertical(head_offset, rate, hold_s, noise=noise)
    a0 = release_accelerations(f, h, rate, PantographParams())
    p = PantographParams()
    expected_a0 = -np.linalg.solve(np.diag([p.m_p, p.m_s]),
                                   np.array([[p.k_p + p.k_s, -p.k_s], [-p.k_s, p.k_s]]) @ [X0, head_offset * X0])
    np.testing.assert_allclose(a0, expected_a0, atol=0.1 * max(abs(expected_a0)) + 5 * noise)
    np.testing.assert_allclose(implied_initial_state(a0, p), (X0, head_offset * X0), atol=(0.1 + 5 * noise) * X0)


@pytest.mark.parametrize("rate", [1000.0, 100.0])
@pytest.mark.parametrize("head_offset", [PAPER_HEAD_OFFSET, RIG_HEAD_OFFSET])
def test_the_linear_range_check_passes_20_mm_and_refuses_a_027_m_preload(head_offset: float, rate: float) -> None:
    """The paper's 20 mm (8.68 m/s^2 at the frame) and the rig's pass; the 0.27 m preload a frame-only check once
    read into the paper's test is refused, with the initial state both accelerometers imply as the reason."""
    f, h = _vertical(head_offset, rate, noise=0.02)
    check_excitation_size(f, head_vertical=h, rate_hz=rate)
    limits = ShakerLimits(stroke_m=0.5)  # beyond the real stroke: simulated from the state itself
    r = simulate_test(apply_faults(PantographParams()), TestPlan(Release(0.27, 2.0, head_offset=head_offset),
                                                                 limits=limits),
                      SimulationConfig(rate_hz=rate, duration_s=10.0, limits=limits))
    with pytest.raises(AnalysisError, match=r"imply a release from x_p = 0\.2[5-9]\d* m, x_s = (-?0\.0\d*|0\.2[5-9]"
                       r"\d*) m: for a release test that is a preload of about 0\.2[5-9]\d* m, beyond the linear "
                       r"range of the model \(0\.05 m\)") as refused:
        check_excitation_size(r.frame_specific_force[:, 2], head_vertical=r.head_specific_force[:, 2],
                              rate_hz=rate)
    head = float(str(refused.value).split("x_s = ")[1].split(" m")[0])
    assert head == pytest.approx(head_offset * 0.27, abs=0.03)


@pytest.mark.parametrize("head_offset", [PAPER_HEAD_OFFSET, 0.5])
def test_the_reference_starts_from_the_tests_initial_state(head_offset: float) -> None:
    r = simulate_test(apply_faults(PantographParams()), Release(X0, 0.0, head_offset=head_offset),
                      SimulationConfig(duration_s=30.0))
    result = analyse_signals(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2])
    assert result.verdict == "HEALTHY"
    assert result.reconstruction is not None and result.reference is not None
    np.testing.assert_allclose(result.reconstruction.initial_displacement_m, (X0, head_offset * X0), atol=1e-4 * X0)
    np.testing.assert_allclose(result.reference[0].x_m[0], X0, rtol=1e-3)
    np.testing.assert_allclose(result.reference[1].x_m[0], head_offset * X0, atol=1e-3 * X0)
    for dof in result.dofs.values():
        assert len(dof.discrepancy_percent) >= 3 and max(dof.discrepancy_percent) < 0.1
    assert result.phase_plot_verdict == "HEALTHY"


def test_simulate_writes_the_papers_test(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "paper"
    assert main(["simulate", "--out", str(bag), "--head-offset", "paper", "--hold", "0", "--duration", "30"]) == 0
    capsys.readouterr()
    assert main(["analyse", str(bag), "--json"]) == 0
    d = json.loads(capsys.readouterr().out.splitlines()[0])
    assert d["verdict"] == "HEALTHY"
    np.testing.assert_allclose(d["test"]["initial_displacement_m"], (X0, 0.0), atol=1e-4 * X0)
    assert d["test"]["hold_s"] == 0.0
    assert main(["simulate", "--out", str(tmp_path / "x"), "--head-offset", "halfway"]) == 2
    assert capsys.readouterr().err == ("pantomon simulate: error: argument --head-offset: expected rig, paper or a "
                                       "fraction of the preload, got 'halfway'\n")
