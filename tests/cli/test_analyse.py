"""The paper's indices, the frequency-shift method and `pantomon analyse`."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pantomon_cli.main import main
from pantomon_core.io.bag import BagWriter
from pantomon_core.method.analysis import analyse_signals
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.lumped import modal_analysis
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test

PANTOMON = [sys.executable, "-m", "pantomon_cli.main"]


def _analyse(faults: tuple[str, ...], hold_s: float = 2.0, duration_s: float = 75.0):
    plant = apply_faults(PantographParams(), [Fault.parse(f) for f in faults])
    r = simulate_test(plant, Release(hold_s=hold_s), SimulationConfig(duration_s=duration_s))
    return analyse_signals(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2])


def test_healthy_recording_matches_its_reference() -> None:
    result = _analyse((), duration_s=30.0)
    assert result.verdict == "HEALTHY"
    for dof in result.dofs.values():
        assert max(dof.discrepancy_percent[:3]) < 2.0


def test_dashpot_leak_phase_indices_far_above_frequency_shift() -> None:
    result = _analyse(("dashpot_leak=0.9",))
    assert result.verdict == "FAULTY"
    shifts = [abs(m.shift_percent) for m in result.frequency_shift]
    # the identified shifts are the model's (the paper: +5.03 % and +1.14 %)
    faulty = modal_analysis(apply_faults(PantographParams(), [Fault.parse("dashpot_leak=0.9")]).params).modes
    healthy = modal_analysis(PantographParams()).modes
    expected = [100 * (f.damped_frequency_hz - h.damped_frequency_hz) / h.damped_frequency_hz
                for f, h in zip(faulty, healthy, strict=True)]
    np.testing.assert_allclose([m.shift_percent for m in result.frequency_shift], expected, atol=0.05)
    for name in ("frame", "head"):
        disc = result.dofs[name].discrepancy_percent
        assert len(disc) >= 3
        assert min(disc[:3]) > 5 * max(shifts)  # far above the frequency shift
        assert disc[2] > disc[0]  # growing with time


def test_recording_without_events_from_another_writer_is_analysed_the_same(tmp_path: Path) -> None:
    plant = apply_faults(PantographParams(), [Fault.parse("dashpot_leak=0.9")])
    r = simulate_test(plant, Release(hold_s=1.5), SimulationConfig(duration_s=75.0))
    bag = tmp_path / "other_writer"
    stamps = 1_700_000_000_000_000_000 + np.round(r.t_s * 1e9).astype(np.int64)
    with BagWriter(bag, "sqlite3") as w:  # only the two Imu topics, other frame ids, no events
        w.write_imu_batch("/rig2/imu_frame", "imu_a", stamps, r.frame_specific_force)
        w.write_imu_batch("/rig2/imu_head", "imu_b", stamps, r.head_specific_force)
    out = subprocess.run([*PANTOMON, "analyse", str(bag), "--frame-topic", "/rig2/imu_frame", "--head-topic",
                          "/rig2/imu_head", "--json"], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout.splitlines()[0])
    direct = analyse_signals(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2])
    assert d["verdict"] == "FAULTY"
    assert d["test"]["release_detected"] is True
    # the same analysis (the fits stop within their tolerances on the stamps' rounding)
    np.testing.assert_allclose(d["dofs"]["frame"]["discrepancy_percent"][:3],
                               direct.dofs["frame"].discrepancy_percent[:3], rtol=1e-3)


def test_cli_json_fields(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "healthy"
    assert main(["simulate", "--out", str(bag), "--duration", "30"]) == 0
    capsys.readouterr()
    png = tmp_path / "p.png"
    assert main(["analyse", str(bag), "--json", "--plot", str(png)]) == 0
    d = json.loads(capsys.readouterr().out.splitlines()[0])
    assert d["bag"] == str(bag) and d["verdict"] == "HEALTHY" and d["reason"]
    pts = d["dofs"]["frame"]["reference_points"]
    assert [p["label"] for p in pts[:2]] == ["A", "B"]
    assert set(pts[0]) == {"label", "t_s", "x_m", "v_mps"}
    assert d["dofs"]["head"]["reference_points"][0]["label"] == "alpha"
    assert len(d["frequency_shift"]) == 2
    assert {"damped_frequency_hz", "damping_ratio", "shift_percent"} <= set(d["frequency_shift"][0])
    assert d["test"]["release_detected"] is False  # taken from the recorded release event
    assert png.stat().st_size > 20_000


def test_bad_data_gives_unknown() -> None:
    plant = apply_faults(PantographParams())
    r = simulate_test(plant, Release(hold_s=1.0), SimulationConfig(duration_s=3.0))  # never settles
    result = analyse_signals(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2])
    assert result.verdict == "UNKNOWN" and "short" in result.reason


def test_unreadable_bag_exit_code_and_one_line(tmp_path: Path) -> None:
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "metadata.yaml").write_text("not: [a bag")
    out = subprocess.run([*PANTOMON, "analyse", str(tmp_path / "junk"), str(tmp_path / "missing")],
                         capture_output=True, text=True, check=False)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 2
