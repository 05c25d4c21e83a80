"""Benchmark: judging a recorded release test end to end, fast bag reading against rosbags' generic path.

Writes a release test (the rig's: 20 mm preload, the head at the frame's offset, 2 s hold; the paper's 90 % dashpot
leak) as a 75 s, 1 kHz two-topic bag
(150 000 ``sensor_msgs/Imu`` messages, plus shaker commands and test events) in mcap (zstd) and sqlite3,
and times, in this process, best of ``--repeat`` runs (the machine's other load only ever adds time):

- ``analyse_bag`` as ``pantomon analyse`` runs it: ``read_bag`` decodes the fixed-layout Imu records
  straight into numpy arrays (``pantomon_core.io.bag``), then the analysis;
- the same analysis on the bag read through rosbags' reader and ``typestore.deserialize_cdr`` per message
  (``read_bag(..., generic=True)``), the generic-deserialiser path;
- reading alone, both ways, so the analysis' own share shows;

and prints the times, the ratio generic / fast, and whether the targets hold. ``--cli`` also times
``pantomon analyse BAG`` as a fresh process (Python start-up and imports included), best of ``--repeat``, and
``pantomon analyse`` of five copies of the bag in one command (its worker processes, one per core), for the time
each bag adds to a batch, and what the command imports (one run under ``-X importtime``: the total and the largest
modules). Beside each wall-clock time the CPU time it took (this process', or the command's and its
workers'): on a machine shared with other work the wall-clock times grow with the load, the CPU times much less.
The analysis runs here as in ``pantomon analyse``: numpy's BLAS single-threaded and freed memory kept for reuse
(:data:`pantomon_cli.main.SINGLE_THREADED_BLAS`), each run without the looks the one before it took.

Targets: the analysis itself (judged - read) <= 0.25 s; ``pantomon analyse BAG`` <= 0.8 s as a new process; each
more bag of a batch <= 0.25 s.

Usage: ``.venv/bin/python bench/analyse.py [--repeat 3] [--storage mcap sqlite3] [--cli] [--quick]`` (``--quick``: a
40 s bag, mcap, once: that it runs, not its figures)
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any, TypeVar
from unittest import mock

from progress import expect

from pantomon_core.live.heap import reuse_freed_memory, single_threaded_blas

single_threaded_blas()  # as `pantomon analyse` runs the analysis (before numpy is first imported)
reuse_freed_memory()  # and keeps freed memory for its next blocks

from pantomon_core.io.bag import read_bag  # noqa: E402
from pantomon_core.io.recording_bag import write_recording  # noqa: E402
from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC  # noqa: E402
from pantomon_core.method import early  # noqa: E402
from pantomon_core.method import pipeline as bag_analysis  # noqa: E402
from pantomon_core.model.faults import Fault, apply_faults  # noqa: E402
from pantomon_core.model.params import PantographParams  # noqa: E402
from pantomon_core.rig.shaker import Release  # noqa: E402
from pantomon_core.rig.simulation import SimulationConfig, simulate_test  # noqa: E402

ANALYSIS_TARGET_S = 0.25
CLI_TARGET_S = 0.8
BATCH_TARGET_S = 0.25
BATCH = 5
DURATION_S = 75.0
RATE_HZ = 1000.0
IMU_TOPICS = (FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC)


SECONDS_PER_RUN = {"mcap": 17.0, "sqlite3": 17.0, "cli": 5.0}
"""About the wall time of one repeat of each storage's timings, and of the ``--cli`` ones, for a 75 s bag, s (the
expected run time)."""
T = TypeVar("T")

CPU = {"value": 0.0}
"""The CPU time (s) of the best run of the last :func:`_best`: this process' and its children's."""


def _cpu_s() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _best(fn: Callable[[], T], repeat: int) -> tuple[float, T]:
    """The best wall-clock time of ``repeat`` runs and the last result (:data:`CPU`: the least CPU time)."""
    best = float("inf")
    CPU["value"] = float("inf")
    for _ in range(repeat):
        c0 = _cpu_s()
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
        CPU["value"] = min(CPU["value"], _cpu_s() - c0)
    return best, out


def _analysed(bag: Path) -> Any:
    """``analyse_bag`` as a new process runs it: without the looks an earlier run of it took (a process keeps its
    last looks, for the health judge's final judgement; a repeat of the same bag would find them all)."""
    early.forget_looks()
    return bag_analysis.analyse_bag(bag)


def _generic_read(path: Any, imu_topics: Any, event_topic: Any = "/pantomon/test_events") -> Any:
    return read_bag(path, imu_topics, event_topic, generic=True)


def _cli(bags: list[Path]) -> None:
    done = subprocess.run([sys.executable, "-m", "pantomon_cli", "analyse", *map(str, bags)], capture_output=True)
    if done.returncode not in (0, 1):  # 1: a verdict other than HEALTHY
        raise SystemExit(f"pantomon analyse failed ({done.returncode}): {done.stderr.decode()[-500:]}")


def _import_times(bag: Path, shown: int = 6) -> str:
    """What ``pantomon analyse BAG`` imports, from one run under ``-X importtime``: the total of the modules it
    imports (the interpreter's own start-up, ``site``, left out) and the largest of them, cumulative."""
    done = subprocess.run([sys.executable, "-X", "importtime", "-m", "pantomon_cli", "analyse", str(bag)],
                          capture_output=True, text=True)
    top: list[tuple[float, str]] = []
    for line in done.stderr.splitlines():
        if not line.startswith("import time:") or "cumulative" in line:
            continue
        _, cumulative, name = line.split("|", 2)
        if not name.startswith("  ") and name.strip() not in ("site", "encodings"):  # a top-level import
            top.append((int(cumulative) * 1e-6, name.strip()))
    top.sort(reverse=True)
    total = sum(t for t, _ in top)
    return (f"imports of `pantomon analyse BAG` (one run, -X importtime, start-up's own left out): {total:.3f} s; "
            + ", ".join(f"{name} {t:.3f}" for t, name in top[:shown]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per measurement; the best counts (default 3)")
    parser.add_argument("--storage", nargs="+", choices=("mcap", "sqlite3"), default=["mcap", "sqlite3"])
    parser.add_argument("--cli", action="store_true", help="also time `pantomon analyse BAG` as a new process")
    parser.add_argument("--quick", action="store_true", help="a 40 s bag, mcap, once: that it runs, not its figures")
    args = parser.parse_args(argv)
    duration_s = 40.0 if args.quick else DURATION_S
    if args.quick:
        args.repeat, args.storage = 1, ["mcap"]
    expect("bench/analyse.py", duration_s / DURATION_S * args.repeat * (
        sum(SECONDS_PER_RUN[s] for s in args.storage) + args.cli * SECONDS_PER_RUN["cli"]),
        f"a {duration_s:g} s bag in {' and '.join(args.storage)}, each timing best of {args.repeat}")

    plant = apply_faults(PantographParams(), [Fault.parse("dashpot_leak=0.9")])
    recording = simulate_test(plant, Release(0.02, 2.0), SimulationConfig(rate_hz=RATE_HZ, duration_s=duration_s))
    n_msgs = 2 * recording.t_s.shape[0]
    print(f"bag: {duration_s:g} s at {RATE_HZ:g} Hz, 2 Imu topics ({n_msgs} messages), the rig's test of the paper's "
          f"90 % dashpot leak; best of {args.repeat}")
    print(f"{'storage':>8} {'size MB':>8} {'read fast s':>11} {'read generic s':>14} {'read ratio':>10} "
          f"{'judged fast s':>13} {'judged generic s':>16} {'ratio':>6} {'us/msg generic':>14} {'analysis s':>10}  "
          "verdict")
    ok = False
    cli_lines: list[str] = []
    cpu_lines: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        for storage in args.storage:
            bag = write_recording(recording, Path(tmp) / f"bag_{storage}", storage=storage)
            size = sum(p.stat().st_size for p in bag.iterdir()) / 1e6
            read_fast, _ = _best(partial(read_bag, bag, IMU_TOPICS), args.repeat)
            read_cpu = CPU["value"]
            read_generic, _ = _best(partial(read_bag, bag, IMU_TOPICS, generic=True), args.repeat)
            fast, result = _best(partial(_analysed, bag), args.repeat)
            fast_cpu = CPU["value"]
            with mock.patch.object(bag_analysis, "read_bag", _generic_read):
                generic, result_g = _best(partial(_analysed, bag), args.repeat)
            assert result_g.verdict == result.verdict and result_g.reason == result.reason
            analysis = fast - read_fast
            if storage == "mcap":
                ok = analysis <= ANALYSIS_TARGET_S
            print(f"{storage:>8} {size:8.1f} {read_fast:11.3f} {read_generic:14.3f} {read_generic / read_fast:10.1f} "
                  f"{fast:13.3f} {generic:16.3f} {generic / fast:6.1f} {1e6 * read_generic / n_msgs:14.1f} "
                  f"{analysis:10.3f}  {result.verdict}", flush=True)
            if storage == "mcap":
                cpu_lines.append(f"CPU time (mcap): read {read_cpu:.3f} s, judged {fast_cpu:.3f} s, the analysis "
                                 f"{fast_cpu - read_cpu:.3f} s")
            if args.cli and storage == "mcap":
                copies = [bag]
                for k in range(1, BATCH):
                    copy = Path(tmp) / f"copy{k}_{storage}"
                    shutil.copytree(bag, copy)
                    copies.append(copy)
                one, _ = _best(partial(_cli, [bag]), args.repeat)
                one_cpu = CPU["value"]
                many, _ = _best(partial(_cli, copies), args.repeat)
                many_cpu = CPU["value"]
                per_bag = (many - one) / (BATCH - 1)
                met = "met" if one <= CLI_TARGET_S else "NOT met"
                cli_lines.append(f"`pantomon analyse BAG` as a new process: {one:.3f} s wall, {one_cpu:.3f} s CPU "
                                 f"(start-up and imports included; target <= {CLI_TARGET_S:g} s: {met})")
                cli_lines.append(_import_times(bag))
                cli_lines.append(f"`pantomon analyse` of {BATCH} bags: {many:.3f} s wall, {many_cpu:.3f} s CPU; "
                                 f"{per_bag:.3f} s wall and {(many_cpu - one_cpu) / (BATCH - 1):.3f} s CPU per bag "
                                 f"beyond the first (target <= {BATCH_TARGET_S:g} s wall: "
                                 f"{'met' if per_bag <= BATCH_TARGET_S else 'NOT met'})")
    print(f"the analysis itself is 'judged fast' - 'read fast'; target (mcap, the default storage): <= "
          f"{ANALYSIS_TARGET_S:g} s: {'met' if ok else 'NOT met'}")
    for line in cpu_lines + cli_lines:
        print(line)
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
