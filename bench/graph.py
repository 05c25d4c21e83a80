"""The live graph in real time: samples lost, CPU share of each node, latency from a sample's
stamp to its processing, time from a test's end to its verdict, and the highest sample rate sustained.

Each rate runs the whole graph (plant_sim on the system clock, exciter, phase_space, health_judge; a process
each, DDS on this host in a domain of its own) through one short release test and reads, from the nodes'
``/diagnostics``, how many samples each received and lost and the latency of its processing; the CPU share of each
node's process group (the judge's analysis worker included) comes from ``/proc``.

    .venv/bin/python bench/graph.py                       # 1 kHz and 5 kHz, then the sweep for the highest rate
    .venv/bin/python bench/graph.py --rates 1000 --no-sweep --stream batch
    .venv/bin/python bench/graph.py --quick               # one 3 s test at 1 kHz: that it runs, not its figures

``--load N`` runs N CPU-bound processes beside the graph (a busy loop each): the rig computer shared with other
work. The verdict's latency is the time from the end event's stamp to the verdict's stamp (both wall-clock time
here: the plant follows the system clock).

Targets: at 1 kHz, no sample lost; at most 12 % of a core per node and 45 % for the four together; at most
120 MB resident per node process (the judge's analysis worker counted on its own); the verdict within 0.5 s of
the test's end; and the highest rate sustained with no sample lost, printed.

The operator's console runs beside them with a page connected (a reader of its stream, as a browser reads it):
its CPU share (target: at most 5 % of a core at 1 kHz), the frames the page got per second during the test
(at least 10), frames dropped, and how soon the final verdict reached the page after its publication (at most
0.3 s; both stamps wall-clock time here).
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from progress import Ticker, expect

NODES = ("plant_sim", "exciter", "phase_space", "health_judge")
CLK = os.sysconf("SC_CLK_TCK")
START_S = 20.0
"""About the time a rate's graph takes to start, to give its verdict and to stop, s, beyond its test (the expected run
time)."""


def group_cpu_s(pgid: int) -> dict[int, float]:
    """CPU time (user + system, s) of each process in a process group, by pid (the group leader is the node)."""
    out: dict[int, float] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid:
            out[int(entry)] = (int(fields[11]) + int(fields[12])) / CLK
    return out


def group_rss_mb(pgid: int) -> dict[int, float]:
    """Resident memory (MB) of each process in a process group, by pid (the group leader is the node)."""
    out: dict[int, float] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            if int(fields[2]) != pgid:
                continue
            for line in Path(f"/proc/{entry}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    out[int(entry)] = int(line.split()[1]) / 1024.0
        except OSError:
            continue
    return out


def _busy() -> None:  # pragma: no cover - runs in the competing processes
    while True:
        pass


def values_of(client: Any, prefix: str) -> dict[str, str]:
    sts = client.statuses(prefix)
    return {kv.key: kv.value for kv in sts[-1].values} if sts else {}


def run_rate(rate_hz: float, stream: str, duration_s: float, domain: int | None, log_dir: Path) -> dict[str, Any]:
    from pantomon_core.console.reader import PageReader
    from pantomon_ros.graph.client import RigClient
    from pantomon_ros.graph.processes import Rig, RigConfig

    config = RigConfig(rate_hz=rate_hz, stream=stream, realtime=True, approach_s=2.0, hold_s=1.0,
                       duration_s=duration_s)
    rig = Rig(config, domain_id=domain, log_dir=log_dir)
    domain = rig.domain_id
    client = None
    try:
        rig.start_all()
        rig.start("console", port=0)
        client = RigClient(domain, use_sim_time=False, keep_commands=False)
        client.wait_ready(NODES, timeout_s=60.0)
        page = PageReader(client.wait_for(lambda: values_of(client, "console: page").get("url"), 30.0, "the page"))
        client.spin_for(1.0)
        base = {n: values_of(client, prefix) for n, prefix in (("exciter", "exciter:"),
                                                               ("phase_space", "phase_space:"),
                                                               ("health_judge", "health_judge: inputs"))}
        published0 = int(values_of(client, "plant_sim:").get("samples_published", "0"))
        cpu0 = {n: group_cpu_s(p.pid) for n, p in rig.procs.items()}
        t0 = time.monotonic()
        test_id = client.start_test()
        ticker = Ticker(f"{rate_hz:g} Hz test", 3.0 + duration_s)
        client.wait_for(ticker.watching(lambda: {"end", "abort"} & set(client.events_of(test_id))), duration_s + 60.0,
                        "the end")
        t1 = time.monotonic()
        cpu1 = {n: group_cpu_s(p.pid) for n, p in rig.procs.items()}
        rss = {n: group_rss_mb(p.pid) for n, p in rig.procs.items()}
        verdict = client.wait_verdict(test_id, 300.0)
        end_stamps = [e["stamp_s"] for e in client.events if e["test_id"] == test_id and e["event"] == "end"]
        verdict_after = float(verdict["stamp_s"]) - end_stamps[0] if end_stamps else math.nan
        client.spin_for(1.2)  # the next diagnostics: counts up to the end
        on_page = page.verdict_seen.get((test_id, "final"), math.nan) - float(verdict["stamp_s"])
        console = {"frames_per_s": page.frames_between(t0, t1) / (t1 - t0), "on_page_s": on_page,
                   "dropped": int(values_of(client, "console: page").get("frames_dropped", "-1"))}
        page.close()
        published1 = int(values_of(client, "plant_sim:").get("samples_published", "0"))
        nodes: dict[str, dict[str, Any]] = {}
        for n, prefix in (("exciter", "exciter:"), ("phase_space", "phase_space:"),
                          ("health_judge", "health_judge: inputs")):
            v = values_of(client, prefix)
            b = base[n]
            received = sum(int(v.get(f"{c}_received", 0)) - int(b.get(f"{c}_received", 0)) for c in ("frame", "head"))
            lost = sum(int(v.get(f"{c}_lost", 0)) - int(b.get(f"{c}_lost", 0)) for c in ("frame", "head"))
            lat = [float(s.get(k, "nan")) for s in (st_values(st) for st in client.statuses(prefix, t0))
                   for k in ("latency_mean_ms",)]
            lat_max = [float(s.get("latency_max_ms", "nan")) for s in (st_values(st)
                                                                        for st in client.statuses(prefix, t0))]
            nodes[n] = {"received": received, "lost": lost,
                        "latency_mean_ms": _nanmean(lat), "latency_max_ms": _nanmax(lat_max)}
        for n in (*NODES, "console"):
            leader = rig.procs[n].pid
            spent = {pid: cpu1[n][pid] - cpu0[n].get(pid, 0.0) for pid in cpu1[n]}
            nodes.setdefault(n, {})["cpu_percent"] = 100.0 * spent.get(leader, 0.0) / (t1 - t0)
            nodes[n]["children_cpu_percent"] = 100.0 * sum(v for pid, v in spent.items() if pid != leader) / (t1 - t0)
            nodes[n]["rss_mb"] = rss[n].get(leader, math.nan)
            nodes[n]["children_rss_mb"] = [v for pid, v in sorted(rss[n].items()) if pid != leader]
        return {"rate_hz": rate_hz, "stream": stream, "test_s": t1 - t0, "published": 2 * (published1 - published0),
                "verdict": verdict["verdict"], "verdict_after_s": verdict_after,
                "analysis_s": verdict.get("analysis_s"), "nodes": nodes, "dead": rig.dead(),
                "console": {**console, **nodes.pop("console")}}
    finally:
        if client is not None:
            client.close()
        rig.close()


def st_values(st: Any) -> dict[str, str]:
    return {kv.key: kv.value for kv in st.values}


def _nanmean(xs: list[float]) -> float:
    good = [x for x in xs if math.isfinite(x)]
    return sum(good) / len(good) if good else math.nan


def _nanmax(xs: list[float]) -> float:
    good = [x for x in xs if math.isfinite(x)]
    return max(good) if good else math.nan


CPU_PER_NODE_PERCENT = 12.0
CPU_TOTAL_PERCENT = 45.0
RSS_PER_PROCESS_MB = 120.0
VERDICT_AFTER_END_S = 0.5
CONSOLE_CPU_PERCENT = 5.0
PAGE_FRAMES_PER_S = 10.0
ON_PAGE_S = 0.3


def report(r: dict[str, Any]) -> None:
    print(f"\n{r['rate_hz']:g} Hz ({r['stream']}), real time: test {r['test_s']:.1f} s, verdict {r['verdict']} "
          f"{r['verdict_after_s']:.2f} s after the test's end (stamps; the judge: {r['analysis_s']} s after the end "
          "reached it)")
    print(f"  {'node':<13} {'CPU % core':>10} {'worker %':>8} {'RSS MB':>7} {'worker MB':>9} {'received':>9} "
          f"{'lost':>6} {'latency mean':>13} {'max':>9}")
    for n in NODES:
        v = r["nodes"][n]
        workers = ", ".join(f"{x:.0f}" for x in v["children_rss_mb"]) or "-"
        child_cpu = f"{v['children_cpu_percent']:.1f}" if v["children_rss_mb"] else "-"
        head = f"  {n:<13} {v['cpu_percent']:>10.1f} {child_cpu:>8} {v['rss_mb']:>7.0f} {workers:>9}"
        if n == "plant_sim":
            print(f"{head} {r['published']:>9} {'(sent)':>6}")
            continue
        print(f"{head} {v['received']:>9} {v['lost']:>6} {v['latency_mean_ms']:>10.2f} ms "
              f"{v['latency_max_ms']:>6.1f} ms")
    total = sum(r["nodes"][n]["cpu_percent"] + r["nodes"][n]["children_cpu_percent"] for n in NODES)
    worst = max(NODES, key=lambda n: r["nodes"][n]["cpu_percent"])  # a node's process; its worker's analysis apart
    rss = [x for n in NODES for x in (r["nodes"][n]["rss_mb"], *r["nodes"][n]["children_rss_mb"])]
    print(f"  targets: CPU per node <= {CPU_PER_NODE_PERCENT:g} % (highest {r['nodes'][worst]['cpu_percent']:.1f} % "
          f"{worst}): {_met(r['nodes'][worst]['cpu_percent'] <= CPU_PER_NODE_PERCENT)}; four together "
          f"<= {CPU_TOTAL_PERCENT:g} % ({total:.1f} %): {_met(total <= CPU_TOTAL_PERCENT)}; resident <= "
          f"{RSS_PER_PROCESS_MB:g} MB per process (largest {max(rss):.0f} MB): {_met(max(rss) <= RSS_PER_PROCESS_MB)}; "
          f"verdict <= {VERDICT_AFTER_END_S:g} s after the end: {_met(r['verdict_after_s'] <= VERDICT_AFTER_END_S)}; "
          f"no sample lost: {_met(sustained(r))}")
    c = r["console"]
    print(f"  console: CPU {c['cpu_percent']:.1f} % of a core, RSS {c['rss_mb']:.0f} MB; its page got "
          f"{c['frames_per_s']:.1f} frames/s during the test, {c['dropped']} dropped; the final verdict on the page "
          f"{c['on_page_s']:.3f} s after its publication; targets: CPU <= {CONSOLE_CPU_PERCENT:g} %: "
          f"{_met(c['cpu_percent'] <= CONSOLE_CPU_PERCENT)}; >= {PAGE_FRAMES_PER_S:g} frames/s: "
          f"{_met(c['frames_per_s'] >= PAGE_FRAMES_PER_S)}; verdict on the page <= {ON_PAGE_S:g} s: "
          f"{_met(c['on_page_s'] <= ON_PAGE_S)}")


def _met(ok: bool) -> str:
    return "met" if ok else "NOT met"


def sustained(r: dict[str, Any]) -> bool:
    return not r["dead"] and all(r["nodes"][n]["lost"] == 0 for n in ("phase_space", "health_judge", "exciter")) \
        and all(r["nodes"][n]["received"] > 0 for n in ("phase_space", "health_judge"))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rates", type=float, nargs="+", default=[1000.0, 5000.0], help="rates to report, Hz")
    p.add_argument("--stream", choices=("imu", "batch"), default="imu")
    p.add_argument("--duration", type=float, default=10.0, help="response recorded after each release, s")
    p.add_argument("--sweep", type=float, nargs="*", default=[2000.0, 3000.0, 8000.0, 10000.0],
                   help="further rates tried for the highest sustained one (ascending); stops at the first loss")
    p.add_argument("--no-sweep", action="store_true")
    p.add_argument("--load", type=int, default=0, help="competing CPU-bound processes beside the graph")
    p.add_argument("--quick", action="store_true", help="one 3 s test at 1 kHz: that it runs, not its figures")
    args = p.parse_args(argv)
    if args.quick:
        args.rates, args.no_sweep, args.duration = [1000.0], True, 3.0
    runs = len(args.rates) + (0 if args.no_sweep else len(set(args.sweep) - set(args.rates)))
    most = "" if args.no_sweep else " at most"
    expect("bench/graph.py", runs * (START_S + 3.0 + args.duration),
           f"{runs} live graph(s){most} in real time, a {args.duration:g} s test each")
    busy = [multiprocessing.Process(target=_busy, daemon=True) for _ in range(args.load)]
    for proc in busy:
        proc.start()
    try:
        return _run(args)
    finally:
        for proc in busy:
            proc.terminate()


def _run(args: argparse.Namespace) -> int:
    log_dir = Path(tempfile.mkdtemp(prefix="pantomon_bench_graph_"))
    domain = None  # the first domain id free on this host
    print(f"bench/graph.py: {os.cpu_count()} CPUs, {args.load} competing process(es), load average "
          f"{os.getloadavg()[0]:.1f}; logs in {log_dir}")
    results = {}
    for rate in args.rates:
        r = run_rate(rate, args.stream, args.duration, domain, log_dir / f"{rate:g}")
        results[rate] = r
        report(r)
    if not args.no_sweep:
        best = max((rate for rate, r in results.items() if sustained(r)), default=None)
        for rate in sorted(set(args.sweep) - set(results)):
            if best is not None and rate < best:
                continue
            r = run_rate(rate, args.stream, args.duration, domain, log_dir / f"{rate:g}")
            results[rate] = r
            report(r)
            if not sustained(r):
                break
            best = rate
        print(f"\nhighest rate sustained without loss ({args.stream}): "
              f"{'none' if best is None else f'{best:g} Hz'} (of {', '.join(f'{x:g}' for x in sorted(results))} Hz)")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    sys.exit(main())
