"""``pantomon analyse``: judge recorded release tests offline, many bags at once.

Directories expand to the bags under them; the bags are judged in parallel (one process per core,
``concurrent.futures.ProcessPoolExecutor``); results print in the order given, each as soon as it and those
before it are done; a summary table ends the output (``--json``: one JSON object per bag per line instead).
On a terminal a progress bar runs on stderr.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from pantomon_cli import options
from pantomon_cli.bags import ANALYSE_S_PER_BAG, Progress, expand_bags, failure, run_parallel
from pantomon_cli.outcomes import ERROR_PREFIX, Job, analyse_one, plot_name, print_in_order, print_summary
from pantomon_core.errors import EXIT_ERROR, EXIT_OK
from pantomon_core.method.defaults import PAIR_COUNT


def _worker_failure(job: Job, exc: BaseException) -> dict[str, Any]:
    """The outcome of a bag whose worker process died (killed, out of memory) before it gave one."""
    return failure(job.index, job.bag, exc)


def cmd_analyse(args: argparse.Namespace) -> int:
    params = options.params(args.params)
    sensors = options.sensors(args)
    baseline = options.baseline(args.baseline)
    bags, arg_errors = expand_bags(args.bags)
    for line in arg_errors:
        print(f"{ERROR_PREFIX} {line}", file=sys.stderr)
    if args.db:
        from pantomon_cli.store import analyse_into_store

        return analyse_into_store(args, params, bags, arg_errors)
    jobs = [Job(i, str(bag), params, baseline, args.frame_topic, args.head_topic,
                plot_name(args.plot, i, len(bags) > 1), args.unit_id, args.unit_id is not None, sensors)
            for i, bag in enumerate(bags)]
    progress = Progress(len(jobs), sys.stderr, "pantomon analyse", "judged", workers=min(args.jobs, len(jobs)),
                        seconds_per_bag=ANALYSE_S_PER_BAG)
    progress.draw()
    try:
        outcomes = print_in_order(run_parallel(analyse_one, jobs, args.jobs, on_error=_worker_failure,
                                               preload=("pantomon_core.method.pipeline",
                                                        "pantomon_core.io.bag:prepare_reading")),
                                  args.json, progress)
    finally:
        progress.close()
    if not args.json:
        print_summary(outcomes)
    failed = len(arg_errors) + sum(1 for o in outcomes if "error" in o)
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
