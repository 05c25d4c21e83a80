"""``pantomon report``: one self-contained HTML report of judged tests (``pantomon_core.report.html``)."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pantomon_cli import options
from pantomon_cli.bags import REPORT_S_PER_BAG, Progress, expand_bags, failure, run_parallel
from pantomon_core.errors import EXIT_ERROR, EXIT_OK, PantomonError
from pantomon_core.method.verdict import Verdict

if TYPE_CHECKING:
    from pantomon_core.io.sensors import Sensors
    from pantomon_core.method.baseline import Baseline
    from pantomon_core.model.params import PantographParams


@dataclass(frozen=True)
class ReportJob:
    index: int
    bag: str
    params: PantographParams
    baseline: Baseline | None
    frame_topic: str
    head_topic: str
    sensors: Sensors | None = None


def report_one(job: ReportJob) -> dict[str, Any]:
    """Judge one bag and draw its figure (in a worker process)."""
    from pantomon_core.method.pipeline import analyse_bag
    from pantomon_core.report.html import figure_png

    try:
        result = analyse_bag(job.bag, job.params, job.frame_topic, job.head_topic, job.baseline, sensors=job.sensors)
        d = json.loads(json.dumps(result.as_dict(), allow_nan=False, default=float))
        return {"index": job.index, "bag": job.bag, "result": d, "png": figure_png(result, title=job.bag)}
    except Exception as exc:  # one bad bag must not cost the others their place in the report
        return failure(job.index, job.bag, exc)


def unit_baselines(bags: list[Path], args: argparse.Namespace, fallback: Baseline | None
                   ) -> tuple[list[Baseline | None], list[str]]:
    """``--db``: each bag's baseline as ``pantomon analyse --db`` judges it (its unit's history before it, when the
    store holds enough of it), and the units the bags' test events name (the store is only read)."""
    from pantomon_cli.store import fleet_baseline
    from pantomon_core.io.fleet import bag_digest, bag_identity
    from pantomon_core.method.fleet_judgement import unit_baseline

    prior, words = fleet_baseline(args.baseline, options.params(args.params))
    out: list[Baseline | None] = []
    units: list[str] = []
    with options.open_db(args.db, read_only=True) as store:  # only read: never created, migrated or locked
        for bag in bags:
            try:
                test = bag_identity(bag)
                used = unit_baseline(store, test.unit_id, test.start_s, prior, words, args.min_history,
                                     exclude_digest=bag_digest(bag))
            except PantomonError:  # the bag's entry reports why it cannot be read
                out.append(fallback)
                continue
            out.append(used.baseline if used.unit_history else fallback)
            if test.unit_id is not None and test.unit_id not in units:
                units.append(test.unit_id)
    return out, units


def unit_sections(units: list[str], args: argparse.Namespace) -> list[str]:
    """``--db``: each unit's history from the fleet store, as report sections."""
    import math

    from pantomon_cli.store import fleet_baseline
    from pantomon_core.method.fleet_judgement import unit_baseline, unit_trend
    from pantomon_core.report.history_view import history_png, history_section

    sections = []
    prior, words = fleet_baseline(args.baseline, options.params(args.params))
    with options.open_db(args.db, read_only=True) as store:
        for unit in units:
            records = store.history(unit)
            nxt = unit_baseline(store, unit, math.inf, prior, words, args.min_history)
            png = history_png(records, nxt, f"unit {unit}") if records else None
            sections.append(history_section(unit, records, nxt, unit_trend(store.healthy_history(unit)), png))
    return sections


def cmd_report(args: argparse.Namespace) -> int:
    from pantomon_core.report.html import ReportEntry, write_report

    out = Path(args.out)
    if out.exists() and not args.force:
        raise PantomonError(f"{out} exists already; use --force to replace it")
    params = options.params(args.params)
    sensors = options.sensors(args)
    baseline = options.baseline(args.baseline)
    bags, arg_errors = expand_bags(args.bags)
    if not bags:
        raise PantomonError(f"no bags to report on: {'; '.join(arg_errors)}" if arg_errors else "no bags to report on")
    for line in arg_errors:
        print(f"pantomon report: error: {line}", file=sys.stderr)
    baselines, units = unit_baselines(bags, args, baseline) if args.db else ([baseline] * len(bags), [])
    jobs = [ReportJob(i, str(b), params, baselines[i], args.frame_topic, args.head_topic, sensors)
            for i, b in enumerate(bags)]
    progress = Progress(len(jobs), sys.stderr, "pantomon report", "judged and drawn",
                        workers=min(args.jobs, len(jobs)), seconds_per_bag=REPORT_S_PER_BAG)
    progress.draw()
    outcomes: dict[int, dict[str, Any]] = {}
    try:
        for o in run_parallel(report_one, jobs, args.jobs):
            outcomes[o["index"]] = o
            progress.advance()
    finally:
        progress.close()
    entries = []
    failed = len(arg_errors)
    for i in range(len(jobs)):
        o = outcomes[i]
        if "error" in o:
            failed += 1
            print(f"pantomon report: error: {o['error']}", file=sys.stderr)
            entries.append(ReportEntry(o["bag"], None, None, o["error"]))
        else:
            entries.append(ReportEntry(o["bag"], o["result"], o["png"]))
    sections = unit_sections(units, args) if units else []
    options.written("--out", out, lambda: write_report(entries, out, args.title,
                                                      baseline.features if baseline is not None else None, sections))
    verdicts = ", ".join(f"{sum(1 for e in entries if (e.result or {}).get('verdict') == v)} {v}" for v in Verdict)
    print(f"wrote {out}: {len(entries)} test(s) ({verdicts}{f', {failed} not judged' if failed else ''}), "
          f"{out.stat().st_size / 1e6:.1f} MB")
    return EXIT_ERROR if failed else EXIT_OK


def add_parser(sub: argparse._SubParsersAction, help: str) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "report", help=help,
        description="Judge each bag as `pantomon analyse` does and write one HTML file (figures embedded, no "
                    "external resources): per test the verdict and reason, the fault and its severity, the phase "
                    "plots with the reference points, the index table against the healthy reference, the "
                    "frequency-shift comparison, the identified parameters and the baseline's provenance. "
                    "Exit code 0 when every bag was judged, 2 when a bag could not be read (it is listed in the "
                    "report with the reason).")
    p.add_argument("bags", nargs="+", metavar="DIR_OR_BAG", type=options.bag_argument,
                   help="rosbag2 bags, or directories holding bags")
    p.add_argument("--out", required=True, metavar="HTML", type=options.output_file(".html", ".htm"),
                   help="the report file to write (.html)")
    p.add_argument("--force", action="store_true", help="replace an existing report")
    p.add_argument("--title", default="pantomon test report", type=options.non_empty, help="the report's title")
    options.add_params(p, healthy=True)
    options.add_baseline(p)
    options.add_topics(p)
    options.add_sensors(p)
    options.add_jobs(p)
    options.add_db(p, "judge each test as `pantomon analyse --db` does (against its unit's own history when the "
                      "store holds enough of it) and show the history of each unit the bags' test events name (the "
                      "store is only read)")
    options.add_min_history(p)
    p.set_defaults(func=cmd_report)
