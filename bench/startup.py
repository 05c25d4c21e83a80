"""Start-up: how long the `pantomon` command takes before it does anything, as a new process.

Times, as new processes (median of ``--runs`` after one warm-up run), `pantomon --help`, `pantomon analyse --help`
and a bare `python -c pass` (the interpreter's own floor, the reference the others are compared with), and prints
what each verb's module imports at start-up that it should not (numpy, scipy, rclpy, jsonschema, matplotlib).

    .venv/bin/python bench/startup.py [--runs 10] [--quick]      # --quick: one run each, that it runs

Targets: `pantomon --help` <= 0.3 s; `pantomon analyse --help` imports neither numpy nor scipy (a verb imports what
it needs when it runs, not to build its parser).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

from progress import expect

TARGET_S = 0.3
HEAVY = ("numpy", "scipy", "rclpy", "jsonschema", "matplotlib", "rosbags")
COMMANDS = (["--help"], ["analyse", "--help"], ["simulate", "--help"], ["demo", "--help"])
SECONDS_PER_START = 0.2
"""About the wall time of one start of a command here, s (the expected run time)."""


def _median_wall(cmd: list[str], runs: int) -> float:
    subprocess.run(cmd, capture_output=True)  # warm-up: the files in the page cache
    walls = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(cmd, capture_output=True)
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls)


def _imported(argv: list[str]) -> list[str]:
    code = ("import sys; sys.argv = ['pantomon', *sys.argv[1:]]\n"
            "from pantomon_cli.main import main\n"
            "try:\n    main()\nexcept SystemExit:\n    pass\n"
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules), file=sys.stderr)")
    done = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True)
    return [m for m in done.stderr.strip().splitlines()[-1].split(",") if m] if done.stderr.strip() else []


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--quick", action="store_true", help="one run each: that it runs, not its figures")
    args = ap.parse_args()
    if args.quick:
        args.runs = 1
    expect("bench/startup.py", SECONDS_PER_START * ((1 + len(COMMANDS)) * (args.runs + 1) + len(COMMANDS)),
           f"{1 + len(COMMANDS)} commands started {args.runs + 1} times each")
    floor = _median_wall([sys.executable, "-c", "pass"], args.runs)
    print(f"{'command':32} {'median s':>9} {'/ python -c pass':>17}  heavy modules imported")
    print(f"{'python -c pass':32} {floor:9.3f} {1.0:17.2f}")
    results = {}
    heavy_of: dict[str, list[str]] = {}
    for argv in COMMANDS:
        wall = _median_wall([sys.executable, "-m", "pantomon_cli", *argv], args.runs)
        results[" ".join(argv)] = wall
        heavy_of[" ".join(argv)] = _imported(argv)
        heavy = ", ".join(heavy_of[" ".join(argv)]) or "none"
        print(f"{'pantomon ' + ' '.join(argv):32} {wall:9.3f} {wall / floor:17.2f}  {heavy}")
    load = os.getloadavg()
    met = results["--help"] <= TARGET_S
    lean = not {"numpy", "scipy"} & set(heavy_of["analyse --help"])
    print(f"target: pantomon --help <= {TARGET_S:g} s: {'met' if met else 'NOT met'}; pantomon analyse --help "
          f"without numpy and scipy: {'met' if lean else 'NOT met'} "
          f"(load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f})")
    return 0 if met and lean else 1


if __name__ == "__main__":
    sys.exit(main())
