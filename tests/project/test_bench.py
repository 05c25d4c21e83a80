"""Every benchmark runs: each script of ``bench/`` in its quick mode (seconds; the live-graph ones a short graph), to
its end, printing its expected run time first and then its figures' lines. What the figures are is the benchmark's
business (docs/benchmarks.md), not this test's: no timing is asserted, and an exit code of 1 (a target not met on
this machine, now) passes as long as the script finished."""

from __future__ import annotations

import io
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
BENCH = REPO / "bench"
sys.path.insert(0, str(BENCH))

from progress import Progress, Ticker, duration  # noqa: E402

QUICK = {
    # script: (its arguments, the figure lines it must print)
    "simulate.py": (["--quick"], [r"^ +1kHz +5000 \|", r"^ +10kHz +50000 \|", r"^target streaming", r"^target batch"]),
    "reconstruction.py": (["--quick"], [r"^8 simulated 40 s tests", r"smoother \+ the plan's x0 +[\d.]+ \[",
                                        r"all four targets met in \d+ %", r"^  90 % leak, rig +[\d.]+ /",
                                        r"^  model fit +[\d.]+"]),
    "analyse.py": (["--quick", "--cli"], [r"^ +mcap +[\d.]+ +[\d.]+ +[\d.]+", r"^the analysis itself",
                                          r"^`pantomon analyse BAG` as a new process: [\d.]+ s wall",
                                          r"^`pantomon analyse` of 5 bags"]),
    "detection.py": (["--quick", "--skip-baselines"], [r"^\d+ simulated tests \(40 s at 1 kHz",
                                                       r"^ +rig's +0\.020 +10%", r"^ +paper's +0\.020 +50%",
                                                       r"^fault type right", r"^spread of the c_p estimate",
                                                       r"^wrote .*detection\.png"]),
    "baseline_rows.py": (["--quick"], [r"^ +5 +10 +[\d.]+ % +\d+/\d+ \|", r"^0\.3 %, 0\.3 % \(5\) +8 ",
                                       r"^1 %, 1 % \(5\) +8 ", r"^  20 tests .*caught", r"^baseline rows: \d+ s"]),
    "firm.py": (["--quick"], [r"^healthy +0\.02 +[\d.]+ / [\d.]+ +\d/1", r"^dashpot_leak=0\.5 +0\.02 +[\d.]+ /"]),
    "clocks.py": (["--quick"], [r"^\d+ recordings \(\d+ with shared stamps\) simulated and judged",
                                r"^1 kHz / 1 kHz \+-200 ppm +\d+ +[\d.]+ Hz +(same|DIFFER)", r"^500 Hz / 2 kHz +\d+ "]),
    "startup.py": (["--quick"], [r"^pantomon --help +[\d.]+", r"^pantomon analyse --help +[\d.]+", r"^target: "]),
}
QUICK_ROS = {
    "graph.py": (["--quick"], [r"^1000 Hz \(imu\), real time: test", r"^ +health_judge +[\d.]+ ", r"^ +targets: "]),
    "record.py": (["--quick"], [r"^test-\S+ +/pantograph/accel/frame +\d+ +\d+ +\d+", r"^the plant published \d+",
                                r"^target: no sample missing"]),
    "demo.py": (["--quick"], [r"^run  1: exit \d", r"right \(exit 0.*\): \d of 1", r"wall time: median [\d.]+ s"]),
    "soak.py": (["--quick"], [r"^ran \d+ s: \d+ tests, \d+ verdicts", r"^ +health_judge +\d+ +[\d.]+",
                              r"^targets \("]),
}


def _run_quick(script: str, args: list[str], lines: list[str]) -> None:
    figure = (BENCH / "detection.png").read_bytes()  # a quick run writes its figure elsewhere
    done = subprocess.run([sys.executable, str(BENCH / script), *args], capture_output=True, text=True, timeout=600,
                          cwd=REPO)
    text = done.stdout + done.stderr
    assert done.returncode in (0, 1) and "Traceback" not in text, text
    first = done.stdout.splitlines()[0] if done.stdout else ""
    assert re.match(rf"bench/{re.escape(script)}: .*; expected run time about [\d.]+ (s|min|h) ", first), first
    for line in lines:
        assert re.search(line, done.stdout, re.M), f"bench/{script} printed no line like {line!r}:\n{done.stdout}"
    assert (BENCH / "detection.png").read_bytes() == figure


def test_every_benchmark_has_a_quick_test() -> None:
    scripts = {p.name for p in BENCH.glob("*.py")} - {"progress.py"}
    assert scripts == set(QUICK) | set(QUICK_ROS)


@pytest.mark.parametrize("script", sorted(QUICK))
def test_benchmark_runs_quick(script: str) -> None:
    _run_quick(script, *QUICK[script])


@pytest.mark.ros
@pytest.mark.parametrize("script", sorted(QUICK_ROS))
def test_live_graph_benchmark_runs_quick(script: str) -> None:
    pytest.importorskip("rclpy")
    _run_quick(script, *QUICK_ROS[script])


def test_progress_says_how_far_and_how_long_is_left() -> None:
    out = io.StringIO()
    progress = Progress("tests", 4, every_s=0.0, stream=out)
    progress.t0 -= 30.0  # as if the first step had taken 30 s
    progress.advance()
    progress.advance(2)
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("  ... tests: 1/4 (25 %), 30 s elapsed, about 1.5 min left")
    assert lines[1].startswith("  ... tests: 3/4 (75 %), 30 s elapsed, about 10 s left")
    quiet = io.StringIO()
    every = Progress("tests", 4, every_s=3600.0, stream=quiet)
    every.advance()
    assert quiet.getvalue() == ""  # at most one line per interval
    ticker_out = io.StringIO()
    ticker = Ticker("soak", 600.0, every_s=0.0, stream=ticker_out)
    ticker.tick("3 tests")
    assert re.match(r"  \.\.\. soak: 0 s of about 10\.0 min; 3 tests", ticker_out.getvalue())
    assert [duration(s) for s in (42, 210, 7200)] == ["42 s", "3.5 min", "2.0 h"]
