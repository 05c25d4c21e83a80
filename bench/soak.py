"""Soak: the live graph at 1 kHz in real time for a long while, a test every 30 s.

Prints the samples lost by each node, the verdicts given against the tests run, and the resident memory of each
node's process group (the judge's analysis worker included) at the start and the end.

    .venv/bin/python bench/soak.py                   # 10 minutes
    .venv/bin/python bench/soak.py --minutes 2 --stream batch
    .venv/bin/python bench/soak.py --quick           # one short test, in about 45 s: that it runs

Targets: no sample lost, every test judged, memory growth under 10 MB per node; the last line says whether they
were met (exit code 1 if not).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from graph import NODES, group_cpu_s, group_rss_mb, values_of
from progress import Ticker, expect

if TYPE_CHECKING:
    from pantomon_ros.graph.client import RigClient

GROWTH_TARGET_MB = 10.0
START_S = 25.0
"""About how long the graph takes to start and the last verdicts to come, s (beside the soak's own minutes)."""


def _group_cpu(pgid: int) -> float:
    """CPU time (s) of a node's process group: the node and its workers."""
    return sum(group_cpu_s(pgid).values())


def _group_rss(pgid: int) -> float:
    """Resident memory (MB) of a node's process group: the node and its workers."""
    return sum(group_rss_mb(pgid).values())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--minutes", type=float, default=10.0, help="how long, min (default 10)")
    p.add_argument("--period", type=float, default=30.0, help="a test every this many seconds (default 30)")
    p.add_argument("--rate", type=float, default=1000.0, help="sample rate, Hz (default 1000)")
    p.add_argument("--stream", choices=("imu", "batch"), default="imu")
    p.add_argument("--quick", action="store_true", help="15 s, one test: that it runs, not its figures")
    args = p.parse_args(argv)
    if args.quick:
        args.minutes, args.period = 0.25, 15.0

    from pantomon_ros.graph.client import RigClient
    from pantomon_ros.graph.processes import Rig, RigConfig

    # a test fills most of the period: 3 s approach, 2 s hold, then the response (the exciter's command lead is the
    # simulated rig's, from the graph's description)
    duration = max(5.0, args.period - 3.0 - 2.0 - 5.0)
    config = RigConfig(rate_hz=args.rate, stream=args.stream, realtime=True, approach_s=3.0, hold_s=2.0,
                       duration_s=duration)
    log_dir = Path(tempfile.mkdtemp(prefix="pantomon_soak_"))
    rig = Rig(config, log_dir=log_dir)  # the first domain id free on this host
    domain = rig.domain_id
    client = None
    expect("bench/soak.py", 60.0 * args.minutes + duration + START_S,
           f"{args.minutes:g} min at {args.rate:g} Hz ({args.stream}), a test every {args.period:g} s "
           f"({duration:g} s of response each); logs in {log_dir}")
    try:
        rig.start_all()
        client = RigClient(domain, use_sim_time=False, keep_commands=False)
        client.wait_ready(NODES, timeout_s=60.0)
        client.spin_for(2.0)
        rss0 = {n: _group_rss(proc.pid) for n, proc in rig.procs.items()}
        cpu0 = {n: _group_cpu(proc.pid) for n, proc in rig.procs.items()}
        lost0 = {n: _lost(client, n) for n in ("exciter", "phase_space", "health_judge")}
        t_start = time.monotonic()
        end = t_start + 60.0 * args.minutes
        tests: list[str] = []
        next_start = t_start
        rss_warm: dict[str, float] = {}
        ticker = Ticker("soak", 60.0 * args.minutes)
        while time.monotonic() < end:
            ticker.tick(f"{len(tests)} tests started, {sum(1 for t in tests if client.verdict_of(t))} judged")
            if not rss_warm and tests and client.verdict_of(tests[0]):
                rss_warm = {n: _group_rss(proc.pid) for n, proc in rig.procs.items()}
            if time.monotonic() >= next_start and (not tests or {"end", "abort"} & set(client.events_of(tests[-1]))):
                tests.append(client.start_test())
                next_start += args.period
            client.spin_for(0.2)
            dead = rig.dead()
            if dead:
                print(f"node(s) stopped: {', '.join(dead)}", flush=True)
                break
        if tests:
            client.wait_for(lambda: {"end", "abort"} & set(client.events_of(tests[-1])), duration + 60.0, "the end")
            client.wait_for(lambda: all(client.verdict_of(t) for t in tests if "end" in client.events_of(t)), 120.0,
                            "the verdicts")
        client.spin_for(1.5)
        wall = time.monotonic() - t_start
        rss1 = {n: _group_rss(proc.pid) for n, proc in rig.procs.items()}
        cpu1 = {n: _group_cpu(proc.pid) for n, proc in rig.procs.items()}
        lost1 = {n: _lost(client, n) for n in ("exciter", "phase_space", "health_judge")}
        verdicts = [client.verdict_of(t) for t in tests]
        judged = [v for v in verdicts if v is not None]
        kinds: dict[str, int] = {}
        for v in judged:
            kinds[v["verdict"]] = kinds.get(v["verdict"], 0) + 1
        published = values_of(client, "plant_sim:").get("samples_published", "?")
        print(f"\nran {wall:.0f} s: {len(tests)} tests, {len(judged)} verdicts "
              f"({', '.join(f'{k} {n}' for k, n in sorted(kinds.items()))}); plant published {published} samples "
              "per accelerometer", flush=True)
        rss_warm = rss_warm or rss1
        print(f"  {'node':<13} {'lost':>6} {'CPU % core':>10} {'RSS start MB':>13} {'after test 1':>13} "
              f"{'RSS end MB':>11} {'growth MB':>10} {'since test 1':>13}")
        for n in NODES:
            lost = "-" if n == "plant_sim" else str(lost1[n] - lost0[n])
            print(f"  {n:<13} {lost:>6} {100 * (cpu1[n] - cpu0[n]) / wall:>10.1f} {rss0[n]:>13.1f} "
                  f"{rss_warm[n]:>13.1f} {rss1[n]:>11.1f} {rss1[n] - rss0[n]:>10.1f} {rss1[n] - rss_warm[n]:>13.1f}",
                  flush=True)
        unknown = [v for v in judged if v["verdict"] != "HEALTHY"]
        for v in unknown[:5]:
            print(f"  {v['test_id']}: {v['verdict']} ({v['reason'][:160]})")
        stopped = rig.dead()
        missed = [f"node(s) stopped: {', '.join(stopped)}"] if stopped else []
        missed += [f"{n} lost {lost1[n] - lost0[n]} samples" for n in lost0 if lost1[n] != lost0[n]]
        missed += [f"{len(tests) - len(judged)} of {len(tests)} tests not judged"] if len(judged) < len(tests) else []
        missed += [f"{n} grew {rss1[n] - rss0[n]:.1f} MB" for n in NODES if rss1[n] - rss0[n] >= GROWTH_TARGET_MB]
        print(f"targets (no sample lost, every test judged, growth under {GROWTH_TARGET_MB:g} MB per node): "
              + ("met" if not missed else "missed: " + "; ".join(missed)), flush=True)
        return 1 if missed else 0
    finally:
        if client is not None:
            client.close()
        rig.close()


def _lost(client: RigClient, node: str) -> int:
    prefix = "health_judge: inputs" if node == "health_judge" else f"{node}:"
    v = values_of(client, prefix)
    return int(v.get("frame_lost", 0)) + int(v.get("head_lost", 0))


if __name__ == "__main__":
    sys.exit(main())
