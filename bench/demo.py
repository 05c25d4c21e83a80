"""`pantomon demo` again and again: is the README's main job right every time on this machine?

Each run is the demo as a user runs it (a fresh process: the whole graph, a healthy test and a 90 % dashpot leak,
their bags judged offline). A run is right when the demo exits 0: both verdicts right (HEALTHY; FAULTY or DEGRADED
with the injected fault's type), live equal to `pantomon analyse` of each bag (verdict, fault type, decided time),
no test aborted or UNKNOWN, no sample lost by any node, no release of the shaker by the plant's command timeout.
From its output each run also gives: the wall time, whether the healthy pantograph's firm verdict came before the
test's end, and how long after each test's end the final verdict came. ``--load N`` runs N CPU-bound processes
beside the demo (one busy loop each), the machine a user may share with other work.

    .venv/bin/python bench/demo.py --runs 10
    .venv/bin/python bench/demo.py --runs 10 --load 1
    .venv/bin/python bench/demo.py --quick           # one run of 40 s responses: that it runs, not its figures

Targets: 10 of 10 runs right, the healthy firm verdict before the end in each, the demo within 30 s of wall time.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from progress import Ticker, expect

REPO = Path(__file__).resolve().parent.parent
SECONDS_PER_RUN = 26.0
"""About the wall time of one demo with its defaults on this project's quiet machine, s (the expected run time)."""


def _busy() -> None:  # pragma: no cover - runs in the competing processes
    while True:
        pass


@dataclass(frozen=True)
class Run:
    """One demo: its exit code and wall time, how long after each test's end its final verdict came, whether the
    healthy pantograph's firm verdict came before its test's end, the demo's failure lines and the verdicts."""

    code: int
    wall_s: float
    latencies: list[float]
    healthy_firm: bool
    failures: list[str]
    verdicts: list[tuple[str, str]]


def run_once(out: Path, extra: list[str], ticker: Ticker) -> Run:
    started = time.monotonic()
    with tempfile.TemporaryFile("w+") as stdout, tempfile.TemporaryFile("w+") as stderr:
        proc = subprocess.Popen([sys.executable, "-m", "pantomon_cli", "demo", "--out", str(out), *extra],
                                stdout=stdout, stderr=stderr, text=True, cwd=REPO)
        while proc.poll() is None and time.monotonic() - started < 600:
            time.sleep(0.5)
            ticker.tick()
        if proc.poll() is None:
            proc.kill()
        code = proc.wait()
        stdout.seek(0)
        stderr.seek(0)
        out_text, err_text = stdout.read(), stderr.read()
    wall = time.monotonic() - started
    text = out_text + err_text
    latencies = [float(x) for x in re.findall(r"verdict ([\d.]+) s after the test's end reached the judge", text)]
    firm = re.findall(r"live, during the test: (\w+) .* published ([\d.]+) s before the test's end", text)
    return Run(code=code, wall_s=wall, latencies=latencies,
               healthy_firm=any(v == "HEALTHY" and float(s) > 0 for v, s in firm),
               failures=[line for line in err_text.splitlines() if line.startswith("pantomon demo:")],
               verdicts=re.findall(r"^ *(healthy|faulty): (HEALTHY|DEGRADED|FAULTY|UNKNOWN)\b", out_text, re.M))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--load", type=int, default=0, help="competing CPU-bound processes beside the demo")
    ap.add_argument("--demo-args", default="", help="more arguments for pantomon demo, one string")
    ap.add_argument("--quick", action="store_true", help="one run of 40 s responses: that it runs, not its figures")
    args = ap.parse_args()
    if args.quick:
        args.runs, args.demo_args = 1, f"--duration 40 {args.demo_args}"
    expect("bench/demo.py", SECONDS_PER_RUN * args.runs, f"{args.runs} run(s) of `pantomon demo {args.demo_args}`, "
           f"{args.load} competing process(es)")
    busy = [multiprocessing.Process(target=_busy, daemon=True) for _ in range(args.load)]
    for p in busy:
        p.start()
    results: list[Run] = []
    ticker = Ticker("demo runs", SECONDS_PER_RUN * args.runs)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for k in range(args.runs):
                r = run_once(Path(tmp) / f"run{k}", args.demo_args.split(), ticker)
                results.append(r)
                print(f"run {k + 1:2d}: exit {r.code}, {r.wall_s:5.1f} s, verdicts {r.verdicts}, healthy firm "
                      f"before the end {'yes' if r.healthy_firm else 'NO'}, verdict after the end "
                      f"{', '.join(f'{x:.1f}' for x in r.latencies)} s"
                      + (f"; {'; '.join(r.failures)}" if r.failures else ""), flush=True)
    finally:
        for p in busy:
            p.terminate()
    right = sum(1 for r in results if r.code == 0)
    firm = sum(1 for r in results if r.healthy_firm)
    walls = [r.wall_s for r in results]
    lat = [x for r in results for x in r.latencies]
    load = os.getloadavg()[0]
    print(f"\n{args.runs} runs, {args.load} competing process(es), load average now {load:.1f}:")
    print(f"  right (exit 0: verdicts right, live = offline, nothing aborted or lost): {right} of {len(results)}")
    print(f"  healthy firm verdict before the test's end: {firm} of {len(results)}")
    print(f"  wall time: median {statistics.median(walls):.1f} s, max {max(walls):.1f} s (target 30 s)")
    if lat:
        print(f"  final verdict after the test's end: median {statistics.median(lat):.2f} s, max {max(lat):.2f} s")
    ok = right == len(results) and firm == len(results) and max(walls) <= 30.0
    print(f"targets (every run right, healthy firm before the end, <= 30 s): {'met' if ok else 'NOT met'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
