"""The paper's pair-distance table, reproduced: the paper's test (frame displaced 0.02 m, pan head at its
equilibrium, released from rest, 75 s at 1 kHz) of a healthy pantograph and one with a 90 % dashpot leak, simulated
and judged by ``pantomon analyse``, against an independent computation of the same test's zero-velocity points:
scipy's ``solve_ivp`` (DOP853, tight tolerances) on the model as docs/physics.md writes it (tests/conftest.py), with
event detection on each DOF's velocity. Noise-free the first four pairs of each DOF agree within 0.05 %; with 0.02
m/s^2 of accelerometer noise within 2 % (the reconstruction's target; README, "The paper's pair distances")."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pantomon_cli.main import main

X0 = 0.02
PAIRS = 4
NOISE_FREE_RTOL = 5e-4
NOISY_RTOL = 0.02


def independent_pairs(spec_model, c_p_factor: float) -> dict[str, list[float]]:  # type: ignore[no-untyped-def]
    """The first pair distances of each DOF, |x_B - x_A|, |x_D - x_C|, ...: the zero-velocity points of the free
    response from (x_p, x_s) = (0.02, 0) at rest, found as events of an ODE integration."""
    model = spec_model(c_p=spec_model().c_p * c_p_factor)
    a, _ = model.state_space()

    def velocity(dof: int):  # type: ignore[no-untyped-def]
        def event(t: float, z: np.ndarray) -> float:
            return float(z[2 + dof])
        return event

    sol = solve_ivp(lambda t, z: a @ z, (0.0, 40.0), [X0, 0.0, 0.0, 0.0], method="DOP853", rtol=1e-12,
                    atol=1e-15, events=[velocity(0), velocity(1)])
    out = {}
    for dof, name in enumerate(("frame", "head")):
        after = sol.t_events[dof] > 1e-9  # the release itself (at rest) is not a reference point
        x = sol.y_events[dof][after, dof]
        out[name] = [float(abs(x[i + 1] - x[i])) for i in range(0, 2 * PAIRS, 2)]
    return out


@pytest.fixture(scope="module")
def analysed(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, float], dict[str, object]]:
    """``pantomon simulate`` then ``pantomon analyse --json`` of the paper's test, per (fault, noise)."""
    out = {}
    root = tmp_path_factory.mktemp("paper")
    for fault in ("", "dashpot_leak=0.9"):
        for noise in (0.0, 0.02):
            bag = root / f"{fault or 'healthy'}_{noise}"
            args = ["simulate", "--out", str(bag), "--head-offset", "paper", "--hold", "0", "--duration", "75",
                    "--rate", "1000", "--noise", str(noise), "--seed", "3"]
            assert main([*args, *(["--fault", fault] if fault else [])]) == 0
            out[(fault, noise)] = {"bag": bag}
    return out


def _json(bag: Path, capsys: pytest.CaptureFixture[str]) -> dict[str, object]:
    capsys.readouterr()
    assert main(["analyse", str(bag), "--json"]) == 0
    return json.loads(capsys.readouterr().out.splitlines()[0])  # type: ignore[no-any-return]


@pytest.mark.parametrize("noise", [0.0, 0.02], ids=["noise-free", "noise-0.02"])
@pytest.mark.parametrize("fault", ["", "dashpot_leak=0.9"], ids=["healthy", "leak90"])
def test_the_papers_pairs_against_an_independent_integration(fault: str, noise: float, analysed, spec_model,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    d = _json(analysed[(fault, noise)]["bag"], capsys)  # type: ignore[arg-type]
    expected = independent_pairs(spec_model, 0.1 if fault else 1.0)
    rtol = NOISE_FREE_RTOL if noise == 0.0 else NOISY_RTOL
    for name in ("frame", "head"):
        got = d["dofs"][name]["pair_distances_m"][:PAIRS]  # type: ignore[index]
        np.testing.assert_allclose(got, expected[name], rtol=rtol, err_msg=name)
    np.testing.assert_allclose(d["test"]["initial_displacement_m"], (X0, 0.0), atol=(1e-4 if noise == 0 else 1e-2)  # type: ignore[index]
                               * X0)


def test_the_leaks_discrepancies_against_the_independent_healthy_pairs(analysed, spec_model,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    d = _json(analysed[("dashpot_leak=0.9", 0.0)]["bag"], capsys)  # type: ignore[arg-type]
    healthy = independent_pairs(spec_model, 1.0)
    leak = independent_pairs(spec_model, 0.1)
    for name in ("frame", "head"):
        expected = [100 * abs(f - h) / h for f, h in zip(leak[name], healthy[name], strict=True)]
        got = d["dofs"][name]["discrepancy_percent"][:PAIRS]  # type: ignore[index]
        np.testing.assert_allclose(got, expected[:len(got)], rtol=2e-3)
        assert len(got) == PAIRS
    assert d["phase_plot_verdict"] == "FAULTY" and d["verdict"] == "FAULTY"


def test_pantomon_analyse_prints_the_papers_pairs(analysed, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    assert main(["analyse", str(analysed[("", 0.0)]["bag"])]) == 0
    text = capsys.readouterr().out
    assert "frame: " in text and "pair distances (mm): 19.36" in text
    assert "head: " in text and "pair distances (mm): 8.78" in text
    assert "phase-plot index test: HEALTHY" in text
