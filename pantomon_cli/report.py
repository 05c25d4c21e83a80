"""``pantomon report``: one self-contained HTML report of judged tests (``pantomon_core.report.html``)."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pantomon_cli.analyse import Progress, expand_bags, load_baseline_option
from pantomon_core.errors import EXIT_ERROR, EXIT_OK, PantomonError
from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC
from pantomon_core.model.params import PantographParams, load_params


@dataclass(frozen=True)
class ReportJob:
    index: int
    bag: str
    params: PantographParams
    baseline: Any
    frame_topic: str
    head_topic: str


def report_one(job: ReportJob) -> dict[str, Any]:
    """Judge one bag and draw its figure (in a worker process)."""
    from pantomon_core.method.pipeline import analyse_bag
    from pantomon_core.report.html import figure_png

    try:
        kwargs = {"baseline": job.baseline} if job.baseline is not None else {}
        result = analyse_bag(job.bag, job.params, job.frame_topic, job.head_topic, **kwargs)
        d = json.loads(json.dumps(result.as_dict(), allow_nan=False, default=float))
        return {"index": job.index, "bag": job.bag, "result": d, "png": figure_png(result, title=job.bag)}
    except PantomonError as exc:
        return {"index": job.index, "bag": job.bag, "error": " ".join(str(exc).split())}
    except Exception as exc:  # one bad bag must not cost the others their place in the report
        return {"index": job.index, "bag": job.bag,
                "error": f"{job.bag}: unexpected {type(exc).__name__} during analysis: {' '.join(str(exc).split())}"}


def _run(jobs: list[ReportJob], workers: int) -> Iterator[dict[str, Any]]:
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            yield report_one(job)
        return
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
        for fut in as_completed([pool.submit(report_one, job) for job in jobs]):
            yield fut.result()


def cmd_report(args: argparse.Namespace) -> int:
    from pantomon_core.report.html import ReportEntry, write_report

    out = Path(args.out)
    if out.exists() and not args.force:
        raise PantomonError(f"{out} exists already; use --force to replace it")
    params = load_params(args.params) if args.params else PantographParams()
    baseline = load_baseline_option(args.baseline)
    bags, arg_errors = expand_bags(args.bags)
    for line in arg_errors:
        print(f"pantomon report: error: {line}", file=sys.stderr)
    if not bags:
        raise PantomonError("no bags to report on")
    jobs = [ReportJob(i, str(b), params, baseline, args.frame_topic, args.head_topic) for i, b in enumerate(bags)]
    progress = Progress(len(jobs), sys.stderr)
    progress.draw()
    outcomes: dict[int, dict[str, Any]] = {}
    for o in _run(jobs, args.jobs):
        outcomes[o["index"]] = o
        progress.advance()
    progress.clear()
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
    features = getattr(baseline, "features", None) if baseline is not None else None
    write_report(entries, out, args.title, features if isinstance(features, dict) else None)
    verdicts = ", ".join(f"{sum(1 for e in entries if (e.result or {}).get('verdict') == v)} {v}"
                         for v in ("HEALTHY", "FAULTY", "UNKNOWN"))
    print(f"wrote {out}: {len(entries)} test(s) ({verdicts}{f', {failed} not judged' if failed else ''}), "
          f"{out.stat().st_size / 1e6:.1f} MB")
    return EXIT_ERROR if failed else EXIT_OK


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "report", help="one self-contained HTML report of judged tests, for the depot's files",
        description="Judge each bag as `pantomon analyse` does and write one HTML file (figures embedded, no "
                    "external resources): per test the verdict and reason, the fault and its severity, the phase "
                    "plots with the reference points, the index table against the healthy reference, the "
                    "frequency-shift comparison, the identified parameters and the baseline's provenance. "
                    "Exit code 0 when every bag was judged, 2 when a bag could not be read (it is listed in the "
                    "report with the reason).")
    p.add_argument("bags", nargs="+", metavar="DIR_OR_BAG", help="rosbag2 bags, or directories holding bags")
    p.add_argument("--out", required=True, metavar="HTML", help="the report file to write")
    p.add_argument("--force", action="store_true", help="replace an existing report")
    p.add_argument("--title", default="pantomon test report", help="the report's title")
    p.add_argument("--params", metavar="FILE", help="healthy model parameters (YAML/JSON); default: the paper's")
    p.add_argument("--baseline", metavar="FILE", help="baseline file from `pantomon baseline`")
    p.add_argument("--frame-topic", default=FRAME_ACCEL_TOPIC, help=f"frame Imu topic (default {FRAME_ACCEL_TOPIC})")
    p.add_argument("--head-topic", default=HEAD_ACCEL_TOPIC, help=f"pan-head Imu topic (default {HEAD_ACCEL_TOPIC})")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, metavar="N",
                   help="worker processes (default: one per core)")
    p.set_defaults(func=cmd_report)
