"""Bad input the command line refuses itself (pantomon_cli: its argument types and its search for bags): a
missing baseline or parameter file, a directory without bags; and no traceback from the command run as a user
runs it. Rows of docs/bad-input.md's table (tests/bad_input.py)."""

from __future__ import annotations

import subprocess
from pathlib import Path

from bad_input import PANTOMON, _copy, _fails, small_bag

__all__ = ["small_bag"]  # the fixtures of tests/bad_input.py, used here


# --- bag files --------------------------------------------------------------------------------------------

def test_empty_directory(tmp_path: Path) -> None:
    (tmp_path / "b").mkdir()
    _fails(tmp_path / "b", "no rosbag2 bags")


def test_no_traceback_from_the_command(tmp_path: Path, small_bag: Path) -> None:
    bag = _copy(small_bag, tmp_path / "b")
    (storage,) = bag.glob("*.mcap")
    storage.write_bytes(storage.read_bytes()[:1000])
    out = subprocess.run([*PANTOMON, "analyse", str(bag), "--jobs", "1"], capture_output=True, text=True,
                         check=False)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert out.stderr.strip().count("\n") == 0 and "cannot read bag" in out.stderr


# --- baseline files ---------------------------------------------------------------------------------------

def test_baseline_missing(tmp_path: Path, small_bag: Path) -> None:
    _fails(small_bag, "argument --baseline: no such file", extra=("--baseline", str(tmp_path / "none.json")))


# --- parameter files --------------------------------------------------------------------------------------

def test_missing_parameter_file(tmp_path: Path, small_bag: Path) -> None:
    _fails(small_bag, "argument --params: no such file", extra=("--params", str(tmp_path / "none.yaml")))
