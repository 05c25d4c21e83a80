"""Bad baseline files, refused by pantomon_core.method.baseline with one line (exit code 2 from ``pantomon
analyse``): corrupt, tampered with (not matching its digest), made for another rate, other topics or another
parameter set. Rows of docs/bad-input.md's table (tests/bad_input.py)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from bad_input import Rec, _fails, _write, healthy, small_bag

from pantomon_core.rig.simulation import Recording

__all__ = ["healthy", "small_bag"]  # the fixtures of tests/bad_input.py, used here


# --- baseline files ---------------------------------------------------------------------------------------

def _baseline_file(path: Path, **changes: Any) -> Path:
    from pantomon_core.method.baseline import model_baseline

    data = model_baseline().as_dict()
    data.update(changes)
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize("text", ["", "{not json", "[]", '{"schema": "pantomon/baseline/1"}'])
def test_baseline_corrupt(tmp_path: Path, small_bag: Path, text: str) -> None:
    (tmp_path / "b.json").write_text(text)
    _fails(small_bag, "baseline", "corrupt", extra=("--baseline", str(tmp_path / "b.json")))


def test_baseline_tampered(tmp_path: Path, small_bag: Path) -> None:
    from pantomon_core.method.baseline import model_baseline

    data = model_baseline().as_dict()
    data["params"]["k_p"] = 300.0  # edited without its digest
    (tmp_path / "b.json").write_text(json.dumps(data))
    _fails(small_bag, "do not match their digest", extra=("--baseline", str(tmp_path / "b.json")))


def test_baseline_for_another_rate(tmp_path: Path, healthy: Recording) -> None:
    bag = _write(tmp_path / "bag", Rec.of(healthy))
    base = _baseline_file(tmp_path / "b.json", rate_hz=500.0)
    _fails(bag, "baseline made from 500 Hz recordings", "1000 Hz", extra=("--baseline", str(base)))


def test_baseline_for_other_topics(tmp_path: Path, small_bag: Path) -> None:
    base = _baseline_file(tmp_path / "b.json", topics=["/rig2/frame", "/rig2/head"])
    _fails(small_bag, "baseline made from topics /rig2/frame", extra=("--baseline", str(base)))


def test_baseline_for_other_params(tmp_path: Path, small_bag: Path) -> None:
    base = _baseline_file(tmp_path / "b.json")
    params = tmp_path / "p.yaml"
    params.write_text("k_p: 300.0\n")
    _fails(small_bag, "another parameter set", extra=("--baseline", str(base), "--params", str(params)))
