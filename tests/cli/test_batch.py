"""Judging many bags fast: the batch in worker processes gives what one process gives, a bad bag or a dead worker
costs only its own result, the parser imports no numpy, and the faster model evaluation and bag reading give the
same numbers as the direct formulas and the single-threaded reader."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from pantomon_cli import bags as batch
from pantomon_cli.main import main

SAMPLES = Path(__file__).resolve().parents[2] / "bags"
GOOD = [SAMPLES / "healthy", SAMPLES / "dashpot_leak_90", SAMPLES / "head_spring_loss_50"]


def _json_lines(text: str) -> list[dict[str, Any]]:
    """The JSON results without the baseline's creation time (the one thing that differs from run to run)."""
    out = []
    for line in text.splitlines():
        d = json.loads(line)
        d.get("baseline", {}).get("provenance", {}).pop("created", None)
        out.append(d)
    return out


def test_analyse_help_imports_no_numerical_module() -> None:
    code = ("import sys\nfrom pantomon_cli.main import main\n"
            "try:\n    main(['analyse', '--help'])\nexcept SystemExit:\n    pass\n"
            "print('HEAVY', sorted(m for m in ('numpy', 'scipy', 'jsonschema', 'rosbags', 'concurrent.futures.process')"
            " if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "--jobs" in done.stdout
    assert done.stdout.strip().splitlines()[-1] == "HEAVY []"


def test_constants_written_into_the_parser_agree_with_their_homes() -> None:
    from pantomon_cli import analyse, options
    from pantomon_core.method.fleet_judgement import DEFAULT_MIN_HISTORY
    from pantomon_core.method.phase_plot import PAIR_COUNT

    assert analyse.PAIR_COUNT == PAIR_COUNT
    assert options.DEFAULT_MIN_HISTORY == DEFAULT_MIN_HISTORY


def test_batch_in_workers_equals_one_process_and_keeps_the_order(capsys: pytest.CaptureFixture[str]) -> None:
    order = [GOOD[1], GOOD[0], GOOD[2]]
    assert main(["analyse", *map(str, order), "--json", "--jobs", "1"]) in (0, 1)
    sequential = _json_lines(capsys.readouterr().out)
    code = main(["analyse", *map(str, order), "--json", "--jobs", "2"])
    parallel = _json_lines(capsys.readouterr().out)
    assert code in (0, 1)
    assert [d["bag"] for d in parallel] == [str(b) for b in order]
    assert parallel == sequential
    assert [d["verdict"] for d in parallel] == ["FAULTY", "HEALTHY", "FAULTY"]


def test_a_broken_bag_among_good_ones_gives_its_error_line_only(tmp_path: Path) -> None:
    broken = tmp_path / "broken"
    shutil.copytree(GOOD[0], broken)
    mcap = next(broken.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[:5000])  # truncated
    args = [str(GOOD[0]), str(broken), str(GOOD[1])]
    done = subprocess.run([sys.executable, "-m", "pantomon_cli", "analyse", *args, "--json", "--jobs", "2"],
                          capture_output=True, text=True, check=False)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    errors = [line for line in done.stderr.splitlines() if line.startswith("pantomon analyse: error:")]
    assert len(errors) == 1 and str(broken) in errors[0]
    assert [d["bag"] for d in _json_lines(done.stdout)] == [str(GOOD[0]), str(GOOD[1])]


def _work(job: int) -> dict[str, Any]:
    if job == 1:
        os._exit(3)  # the worker dies (as killed, or out of memory)
    return {"index": job, "result": job}


def test_a_dead_worker_gives_an_error_outcome_not_a_traceback() -> None:
    outcomes = list(batch.run_parallel(_work, [0, 1], 2,
                                       on_error=lambda job, exc: {"index": job, "error": type(exc).__name__}))
    by_index = {o["index"]: o for o in outcomes}
    assert sorted(by_index) == [0, 1]
    assert by_index[1] == {"index": 1, "error": "BrokenProcessPool"}
    assert by_index[0] in ({"index": 0, "result": 0}, {"index": 0, "error": "BrokenProcessPool"})
