"""`pantomon analyse DIR_OR_BAGS...`: many bags at once, in parallel, with a summary table or JSON lines."""

from __future__ import annotations

import io
import json
import os
import pty
import select
import subprocess
import sys
from pathlib import Path

import pytest

from pantomon_cli.bags import Progress, expand_bags
from pantomon_cli.main import main
from pantomon_cli.outcomes import format_table, summary_rows
from pantomon_core.io.recording_bag import write_recording
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test

PANTOMON = [sys.executable, "-m", "pantomon_cli.main"]
RATE = 100.0


@pytest.fixture(scope="module")
def fleet(tmp_path_factory) -> Path:
    """fleet/ with two healthy units (one nested a level deeper), a dashpot leak, and a file that is no bag."""
    root = tmp_path_factory.mktemp("fleet")
    sensor = AccelerometerModel.with_noise_std(0.005, RATE)
    for name, faults, seed in (("unit_a", (), 1), ("deeper/unit_b", (), 2), ("unit_c_leak", ("dashpot_leak=0.9",), 3)):
        plant = apply_faults(PantographParams(), [Fault.parse(f) for f in faults])
        r = simulate_test(plant, Release(0.02, 2.0), SimulationConfig(rate_hz=RATE, duration_s=30.0 if not faults
                                                                      else 60.0, seed=seed, frame_sensor=sensor,
                                                                      head_sensor=sensor))
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        write_recording(r, root / name, test_id=name.replace("/", "_"))
    (root / "notes.txt").write_text("not a bag")
    return root


def test_expand_bags(fleet: Path, tmp_path: Path) -> None:
    bags, errors = expand_bags([str(fleet)])
    assert [b.relative_to(fleet).as_posix() for b in bags] == ["deeper/unit_b", "unit_a", "unit_c_leak"]
    assert errors == []
    # a bag as given (not searched inside), a bare storage file, a missing path (reported by the analysis)
    mcap = next((fleet / "unit_a").glob("*.mcap"))
    bags, errors = expand_bags([str(fleet / "unit_a"), str(mcap), str(tmp_path / "missing")])
    assert bags == [fleet / "unit_a", mcap, tmp_path / "missing"] and errors == []
    (tmp_path / "empty").mkdir()
    bags, errors = expand_bags([str(tmp_path / "empty")])
    assert bags == [] and "no rosbag2 bags" in errors[0]


def test_directory_in_parallel_with_summary_table(fleet: Path) -> None:
    out = subprocess.run([*PANTOMON, "analyse", str(fleet), "--jobs", "2"], capture_output=True, text=True,
                         check=False)
    assert out.returncode == 0, out.stderr
    assert out.stderr == ""  # not a terminal: no progress bar, the result lines are the progress
    lines = out.stdout.splitlines()
    # results in the order of the bags, then the table
    firsts = [ln for ln in lines if ln.startswith(str(fleet)) and " — " in ln]
    assert [ln.split(":")[0] for ln in firsts] == [str(fleet / "deeper/unit_b"), str(fleet / "unit_a"),
                                                    str(fleet / "unit_c_leak")]
    header = next(i for i, ln in enumerate(lines) if ln.startswith("bag "))
    assert lines[header].split() == ["bag", "verdict", "fault", "severity", "decided_after_s"]
    rows = [ln.split() for ln in lines[header + 2:]]
    assert [(r[0], r[1], r[2]) for r in rows] == [(str(fleet / "deeper/unit_b"), "HEALTHY", "-"),
                                                   (str(fleet / "unit_a"), "HEALTHY", "-"),
                                                   (str(fleet / "unit_c_leak"), "FAULTY", "dashpot_leak")]
    assert float(rows[2][3]) == pytest.approx(90.0, abs=5.0)  # severity, %
    assert "\r" not in out.stdout


def test_json_lines_same_in_parallel_and_serial(fleet: Path) -> None:
    runs = []
    for jobs in ("1", "2"):
        out = subprocess.run([*PANTOMON, "analyse", str(fleet), "--json", "--jobs", jobs], capture_output=True,
                             text=True, check=False)
        assert out.returncode == 0, out.stderr
        runs.append([json.loads(ln) for ln in out.stdout.splitlines()])
    serial, parallel = runs
    assert [d["bag"] for d in parallel] == [str(fleet / "deeper/unit_b"), str(fleet / "unit_a"),
                                            str(fleet / "unit_c_leak")]
    for a, b in zip(serial, parallel, strict=True):
        for key in ("verdict", "fault", "decided_after_s"):
            assert a[key] == b[key], key
        assert a["dofs"] == b["dofs"]
    leak = parallel[2]
    assert leak["verdict"] == "FAULTY" and leak["fault"]["type"] == "dashpot_leak"
    assert {"fault", "decided_after_s", "verdict", "reason"} <= set(leak)


def test_unreadable_bags_are_rows_and_exit_2(fleet: Path, tmp_path: Path) -> None:
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "metadata.yaml").write_text("not: [a bag")
    (tmp_path / "nobags").mkdir()
    out = subprocess.run([*PANTOMON, "analyse", str(fleet / "unit_a"), str(tmp_path / "junk"),
                          str(tmp_path / "nobags")], capture_output=True, text=True, check=False)
    assert out.returncode == 2
    err = out.stderr.strip().splitlines()
    assert len(err) == 2 and "Traceback" not in out.stderr  # one line per problem
    assert "no rosbag2 bags" in err[0] and "junk" in err[1]
    table = out.stdout.splitlines()[-2:]
    assert table[0].split()[:2] == [str(fleet / "unit_a"), "HEALTHY"]
    assert table[1].split()[:2] == [str(tmp_path / "junk"), "ERROR"]


def test_baseline_option(fleet: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # a missing or corrupt baseline: exit 2 with one line, before any analysis
    for content in (None, "{not json", json.dumps({"schema": "pantomon/baseline/1"})):
        path = tmp_path / "b.json"
        if content is None:
            path.unlink(missing_ok=True)
        else:
            path.write_text(content)
        assert main(["analyse", str(fleet / "unit_a"), "--baseline", str(path)]) == 2
        captured = capsys.readouterr()
        assert captured.out == "" and len(captured.err.strip().splitlines()) == 1
        assert captured.err.startswith("pantomon analyse: error:") and "baseline" in captured.err
    # a model baseline file: judged against it, quoted in the result
    path = tmp_path / "model.json"
    assert main(["baseline", "--from-model", "--out", str(path)]) == 0
    capsys.readouterr()
    assert main(["analyse", str(fleet / "unit_c_leak"), "--baseline", str(path), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["verdict"] == "FAULTY" and d["baseline"]["kind"] == "model"


def test_progress_bar_on_a_terminal_only() -> None:
    plain = io.StringIO()
    p = Progress(3, plain)
    p.draw()
    p.advance()
    p.clear()
    assert plain.getvalue() == ""
    master, slave = pty.openpty()
    try:
        with os.fdopen(slave, "w", closefd=False) as tty:
            p = Progress(2, tty)
            assert p.enabled
            p.advance()
            p.advance()
            p.clear()
        data = ""
        # the terminal hands the output over in chunks: read until nothing more is waiting
        while select.select([master], [], [], 0.5)[0]:
            chunk = os.read(master, 10_000)
            if not chunk:
                break
            data += chunk.decode()
    finally:
        os.close(master)
        os.close(slave)
    assert "[###############...............] 1/2 bags" in data and "2/2 bags" in data and "\r" in data


def test_summary_table_format() -> None:
    outcomes = [
        {"bag": "a", "result": {"verdict": "FAULTY", "fault": {"type": "dashpot_leak", "severity": 0.9,
                                                               "uncertainty": 0.04}, "decided_after_s": 3.5}},
        {"bag": "bb", "result": {"verdict": "FAULTY", "fault": {"type": "nonlinear", "severity": None,
                                                                "uncertainty": None}, "decided_after_s": None}},
        {"bag": "c", "error": "c: no such bag"},
    ]
    rows = summary_rows(outcomes)
    assert rows == [("a", "FAULTY", "dashpot_leak", "90.0 % ± 4.0 %", "3.5"), ("bb", "FAULTY", "nonlinear", "-", "-"),
                    ("c", "ERROR", "-", "-", "-")]
    table = format_table(rows).splitlines()
    assert table[0].startswith("bag") and set(table[1]) <= {"-", " "}
    assert len({len(line) for line in table}) == 1  # aligned columns
