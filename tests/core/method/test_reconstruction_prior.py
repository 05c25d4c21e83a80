"""The initial state the test's plan states (the frame at the commanded preload, the pan head where the test's kind
puts it), fused into the reconstruction: read from the test events, fused when the data agree, left out with the
reason when they do not, and what it buys against the simulator's truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pantomon_cli.main import main
from pantomon_core.io import messages
from pantomon_core.method.analysis import phase_analysis
from pantomon_core.method.reconstruction import HOLD_POSITION_FLOOR_M, InitialStatePrior
from pantomon_core.model.faults import apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import PAPER_HEAD_OFFSET, RIG_HEAD_OFFSET, Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test

X0 = 0.02


def _start(excitation: dict[str, object] | None) -> dict[str, object]:
    return messages.test_event("t-1", "start", 1.0, excitation)


def test_the_prior_comes_from_the_start_events_release() -> None:
    rig = InitialStatePrior.from_events([_start({"kind": "release", "amplitude_m": X0, "hold_s": 2.0})])
    assert rig is not None and rig.displacement_m == (X0, X0)
    assert rig.std_m == pytest.approx((1e-3 * X0, 1e-3 * X0))
    paper = InitialStatePrior.from_events([_start({"kind": "release", "amplitude_m": X0, "head_offset": 0.0})])
    assert paper is not None and paper.displacement_m == (X0, 0.0)
    small = InitialStatePrior.from_plan(1e-3, 0.5)
    assert small.displacement_m == (1e-3, 5e-4) and small.std_m == (HOLD_POSITION_FLOOR_M, HOLD_POSITION_FLOOR_M)
    # nothing stated, or not one release test: no prior
    assert InitialStatePrior.from_events([]) is None
    assert InitialStatePrior.from_events([_start(None)]) is None
    assert InitialStatePrior.from_events([_start({"kind": "impulse", "peak_force_n": 50.0})]) is None
    assert InitialStatePrior.from_events([_start({"kind": "release"})]) is None
    two = [_start({"kind": "release", "amplitude_m": X0}), _start({"kind": "release", "amplitude_m": X0})]
    assert InitialStatePrior.from_events(two) is None
    with pytest.raises(ValueError, match="positive standard deviations"):
        InitialStatePrior((X0, X0), (0.0, 1e-5))


def _noisy(head_offset: float, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    sensor = AccelerometerModel.with_noise_std(0.02, 1000.0, bias_mps2=(0.0, 0.0, 0.05))
    r = simulate_test(apply_faults(PantographParams()), Release(X0, 2.0, head_offset=head_offset),
                      SimulationConfig(duration_s=40.0, seed=seed, frame_sensor=sensor, head_sensor=sensor))
    return r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2], r.true_states


@pytest.mark.parametrize("head_offset", [RIG_HEAD_OFFSET, PAPER_HEAD_OFFSET], ids=["rig", "paper"])
def test_the_plan_pins_the_initial_displacement_a_healthy_response_leaves_open(head_offset: float) -> None:
    """A healthy response dies out within seconds: from the accelerometers alone the initial displacement is known
    to about 0.7 % of the preload (its Cramer-Rao bound), with the plan's 0.1 % far better, and the whole
    trajectory with it."""
    t, f, h, truth = _noisy(head_offset, seed=0)
    alone = phase_analysis(t, f, h, PantographParams())
    planned = phase_analysis(t, f, h, PantographParams(), prior=InitialStatePrior.from_plan(X0, head_offset))
    assert alone.identification is not None and alone.identification.initial_prior == ""
    assert planned.identification is not None and planned.identification.initial_prior == "fused"
    true_x0 = truth[planned.reconstruction.release_index - 1, :2]
    np.testing.assert_allclose(true_x0, (X0, head_offset * X0), atol=1e-6)
    err_alone = np.max(np.abs(np.asarray(alone.reconstruction.initial_displacement_m) - true_x0))
    err_planned = np.max(np.abs(np.asarray(planned.reconstruction.initial_displacement_m) - true_x0))
    assert err_planned < 2e-3 * X0 < err_alone
    rec = planned.reconstruction
    i, m = rec.release_index, rec.frame.t_s.shape[0]
    window = rec.frame.t_s <= 10.0
    for dof, traj in enumerate((rec.frame, rec.head)):
        x_true = truth[i:i + m, dof]
        assert np.max(np.abs(traj.x_m[window] - x_true[window])) < 0.01 * np.max(np.abs(x_true))
    # the fit ratio is still the accelerations' alone: the plan is no evidence of a linear response
    assert planned.identification.fit_ratio == pytest.approx(alone.identification.fit_ratio, rel=0.01)


def test_a_plan_the_data_contradict_is_left_out_with_the_reason() -> None:
    """The events say the rig's test (the head at the frame's offset) of a test that held the head at its
    equilibrium: 20 mm off on the head, hundreds of standard deviations; the accelerometers' own answer stays."""
    t, f, h, _ = _noisy(PAPER_HEAD_OFFSET, seed=1)
    alone = phase_analysis(t, f, h, PantographParams())
    wrong = phase_analysis(t, f, h, PantographParams(), prior=InitialStatePrior.from_plan(X0, RIG_HEAD_OFFSET))
    assert wrong.identification is not None
    assert wrong.identification.initial_prior.startswith("not fused: the plan's initial displacements (0.02, 0.02 m)")
    assert "standard deviations from the accelerations'" in wrong.identification.initial_prior
    assert wrong.reconstruction.initial_displacement_m == alone.reconstruction.initial_displacement_m


def test_analyse_fuses_the_plan_its_test_events_state(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "paper"
    assert main(["simulate", "--out", str(bag), "--head-offset", "paper", "--duration", "30", "--noise", "0.02"]) == 0
    capsys.readouterr()
    assert main(["analyse", str(bag), "--json"]) == 0
    d = json.loads(capsys.readouterr().out.splitlines()[0])
    assert d["verdict"] == "HEALTHY"
    assert d["test"]["initial_state_prior"] == "fused"
    np.testing.assert_allclose(d["test"]["initial_displacement_m"], (X0, 0.0), atol=2e-3 * X0)
