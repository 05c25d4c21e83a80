"""``pantomon analyse``: judge recorded release tests offline, many bags at once.

Directories expand to the bags under them; the bags are judged in parallel (one process per core,
``concurrent.futures.ProcessPoolExecutor``); results print in the order given, each as soon as it and those
before it are done; a summary table ends the output (``--json``: one JSON object per bag per line instead).
On a terminal a progress bar runs on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from pantomon_cli import options
from pantomon_cli.bags import ANALYSE_S_PER_BAG, Progress, expand_bags, failure, run_parallel
from pantomon_core.errors import EXIT_ERROR, EXIT_OK
from pantomon_core.method.defaults import PAIR_COUNT
from pantomon_core.model.params import PantographParams
from pantomon_core.report.text import severity_text


@dataclass(frozen=True)
class Job:
    index: int
    bag: str
    params: PantographParams
    baseline: Any
    frame_topic: str
    head_topic: str
    plot: str | None
    unit_id: str | None = None
    tag: bool = False
    """Name the test and its unit in the result (``--unit-id``): a bag whose events name another unit is refused."""
    sensors: Any = None
    """Each accelerometer's mount and delay (:class:`pantomon_core.io.sensors.Sensors`; None: upright, on time)."""


def analyse_one(job: Job) -> dict[str, Any]:
    """Judge one bag (in a worker process): ``{"index", "bag", "result"}`` or ``{"index", "bag", "error"}``."""
    from pantomon_core.method.pipeline import analyse_bag

    try:
        test = None
        if job.tag:
            from pantomon_core.io.fleet import bag_identity

            test = bag_identity(job.bag, job.unit_id)
        result = analyse_bag(job.bag, job.params, job.frame_topic, job.head_topic, job.baseline, sensors=job.sensors)
        if job.plot:
            from pantomon_core.report.plots import plot_analysis

            plot = job.plot
            options.written("--plot", plot, lambda: plot_analysis(result, plot, title=job.bag))
        d = json.loads(json.dumps(result.as_dict(), allow_nan=False, default=float))
        if test is not None:
            from pantomon_cli.store import tagged

            d = tagged(d, test)
        return {"index": job.index, "bag": job.bag, "result": d}
    except Exception as exc:  # one bad bag must not cost the others their results
        return failure(job.index, job.bag, exc)


def _worker_failure(job: Job, exc: BaseException) -> dict[str, Any]:
    """The outcome of a bag whose worker process died (killed, out of memory) before it gave one."""
    return failure(job.index, job.bag, exc)


def _fault_cells(d: dict[str, Any]) -> tuple[str, str]:
    fault = d.get("fault")
    if not isinstance(fault, dict):
        return "-", "-"
    return str(fault.get("type", "?")), severity_text(fault, plus_minus="±") or "-"


def summary_rows(outcomes: list[dict[str, Any]]) -> list[tuple[str, str, str, str, str]]:
    rows = []
    for o in outcomes:
        if "error" in o:
            rows.append((o["bag"], "ERROR", "-", "-", "-"))
            continue
        d = o["result"]
        fault, severity = _fault_cells(d)
        decided = d.get("decided_after_s")
        rows.append((o["bag"], str(d["verdict"]), fault, severity,
                     f"{decided:.1f}" if isinstance(decided, (int, float)) else "-"))
    return rows


def format_table(rows: list[tuple[str, str, str, str, str]]) -> str:
    header = ("bag", "verdict", "fault", "severity", "decided_after_s")
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(5)]
    lines = ["  ".join(c.ljust(w) if i < 4 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True)))
             for r in [header, *rows]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _print_details(d: dict[str, Any], out: TextIO) -> None:
    print(f"{d['bag']}: {d['verdict']} — {d['reason']}", file=out)
    for name in ("frame", "head"):
        if name in d["dofs"]:
            dof = d["dofs"][name]
            disc = dof["discrepancy_percent"]
            print(f"  {name}: {len(dof['reference_points'])} reference points; pair distances (mm): "
                  f"{', '.join(f'{1e3 * x:.3f}' for x in dof['pair_distances_m'][:PAIR_COUNT])}; healthy model: "
                  f"{', '.join(f'{1e3 * x:.3f}' for x in dof['reference_pair_distances_m'][:PAIR_COUNT])}; "
                  f"discrepancy: {', '.join(f'{x:.1f}%' for x in disc[:PAIR_COUNT]) or 'none clear of the noise'}",
                  file=out)
    index = d.get("phase_plot")
    if isinstance(index, dict):
        print(f"  phase-plot index test: {index['verdict']} — {index['reason']}", file=out)
    for k, m in enumerate(d["frequency_shift"], 1):
        print(f"  mode {k}: f_d {m['damped_frequency_hz']:.4f} Hz (healthy "
              f"{m['reference_damped_frequency_hz']:.4f}), shift {m['shift_percent']:+.2f} %, "
              f"zeta {m['damping_ratio']:.4f}", file=out)


def plot_name(plot: str | None, index: int, many: bool) -> str | None:
    """``--plot``'s file for the bag at ``index``: as given for one bag, ``NAME_<index>.png`` for several."""
    if not plot:
        return None
    out = Path(plot)
    return str(out.with_name(f"{out.stem}_{index}{out.suffix}") if many else out)


def cmd_analyse(args: argparse.Namespace) -> int:
    params = options.params(args.params)
    sensors = options.sensors(args)
    baseline = options.baseline(args.baseline)
    bags, arg_errors = expand_bags(args.bags)
    for line in arg_errors:
        print(f"pantomon analyse: error: {line}", file=sys.stderr)
    if args.db:
        from pantomon_cli.store import analyse_into_store

        return analyse_into_store(args, params, bags, arg_errors)
    jobs = [Job(i, str(bag), params, baseline, args.frame_topic, args.head_topic,
                plot_name(args.plot, i, len(bags) > 1), args.unit_id, args.unit_id is not None, sensors)
            for i, bag in enumerate(bags)]
    progress = Progress(len(jobs), sys.stderr, "pantomon analyse", "judged", workers=min(args.jobs, len(jobs)),
                        seconds_per_bag=ANALYSE_S_PER_BAG)
    progress.draw()
    done: dict[int, dict[str, Any]] = {}
    next_out = 0
    failed = len(arg_errors)
    try:
        for outcome in run_parallel(analyse_one, jobs, args.jobs, on_error=_worker_failure,
                                    preload=("pantomon_core.method.pipeline",
                                             "pantomon_core.io.bag:prepare_reading")):
            done[outcome["index"]] = outcome
            progress.advance()
            while next_out in done:  # print in the order given, as soon as possible
                o = done[next_out]
                progress.clear()
                if "error" in o:
                    failed += 1
                    print(f"pantomon analyse: error: {o['error']}", file=sys.stderr)
                elif args.json:
                    print(json.dumps(o["result"], allow_nan=False), flush=True)
                else:
                    _print_details(o["result"], sys.stdout)
                    sys.stdout.flush()
                progress.draw()
                next_out += 1
    finally:
        progress.close()
    if not args.json and jobs:
        print()
        print(format_table(summary_rows([done[i] for i in range(len(jobs))])))
    return EXIT_ERROR if failed else EXIT_OK


def add_parser(sub: argparse._SubParsersAction, help: str) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "analyse", help=help,
        description="Reconstruct displacement and velocity of both DOFs from the two accelerometer topics of "
                    "each bag, find the zero-velocity reference points (A, B, ... frame; alpha, beta, ... pan "
                    "head), and compare the distances of the pairs A-B, C-D, ... with the healthy model's "
                    "response to the same test; identify the damped frequencies (the frequency-shift method); "
                    "judge the identified parameters against the baseline (the model's by default). The paper's "
                    f"index test (the discrepancies of the first {PAIR_COUNT} pairs clear of the noise against a "
                    "healthy unit's spread, at the baseline's false-alarm rate) is reported beside the verdict, "
                    "with the pair distances. A directory argument "
                    "stands for the bags under it; bags are judged in parallel, one process per core. The output "
                    "ends with a summary table (bag, verdict, fault, severity, decided_after_s). Exit code 0 "
                    "when every bag was judged, 2 when a bag could not be read.")
    p.add_argument("bags", nargs="+", metavar="DIR_OR_BAG", type=options.bag_argument,
                   help="rosbag2 bags (directories with metadata.yaml, mcap or sqlite3), or directories holding "
                        "bags")
    options.add_params(p, healthy=True)
    options.add_baseline(p)
    options.add_topics(p)
    options.add_sensors(p)
    p.add_argument("--json", action="store_true", help="one JSON object per bag per line (no table)")
    options.add_plot(p, "draw time histories and phase plots into a .png file (one per bag: NAME_0.png, "
                        "NAME_1.png, ... for several)")
    options.add_jobs(p)
    options.add_unit_id(p, "for bags whose test events name none (a bag whose events name another unit is refused)")
    options.add_db(p, "judge the tests in the order of their times, each unit against its own history once the "
                      "store holds --min-history of its healthy tests, and record each (one after another)")
    options.add_min_history(p)
    p.set_defaults(func=cmd_analyse)
