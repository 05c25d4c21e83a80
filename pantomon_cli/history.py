"""``pantomon history``: a unit's tests from the fleet store, in time order, with its drift and its healthy band."""

from __future__ import annotations

import argparse
import json
import math
import sys

from pantomon_cli import options
from pantomon_core.errors import EXIT_OK


def _table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in [header, *rows]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def cmd_history(args: argparse.Namespace) -> int:
    from pantomon_cli.store import fleet_baseline
    from pantomon_core.method.fleet_judgement import unit_baseline, unit_trend
    from pantomon_core.report.history_view import TABLE_HEADER, plot_history, table_rows, trend_line

    unit = args.unit_id
    prior, prior_words = fleet_baseline(args.baseline, options.params(args.params))
    with options.open_db(args.db, read_only=True) as store:  # only read: never created, migrated or locked
        records = store.history(unit)
        healthy = store.healthy_history(unit)
        location = store.location
        nxt = unit_baseline(store, unit, math.inf, prior, prior_words, args.min_history)
    trend = unit_trend(healthy)
    if args.plot:
        options.written("--plot", args.plot, lambda: plot_history(
            records, nxt, args.plot, title=f"unit {unit}: {len(records)} tests ({location})"))
    if args.json:
        print(json.dumps([r.as_dict() for r in records], allow_nan=False))
    elif not records:
        print(f"no tests of unit {unit} in {location}")
    else:
        print(f"unit {unit}: {len(records)} test(s) in {location}, {len(healthy)} HEALTHY")
        print(_table(table_rows(records), TABLE_HEADER))
        print(trend_line(trend, len(healthy)))
        print(f"its next test is judged against: {nxt.description}")
    if args.plot:
        print(f"wrote {args.plot}", file=sys.stderr if args.json else sys.stdout)
    return EXIT_OK


def add_parser(sub: argparse._SubParsersAction, help: str) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "history", help=help,
        description="A unit's tests from the fleet store (written by `pantomon analyse --db` and by the health "
                    "judge's fleet_db), in the order of their start times: verdict, fault, the identified parameters "
                    "and the baseline each was judged against; the drift of its healthy tests over time (a trend "
                    "test per parameter), and what its next test is judged against. Exit code 0, also for a unit "
                    "with no tests; 2 when the store is missing, corrupt or not a pantomon store, or the unit's "
                    "tests hold a damaged one. The store is only read (one of an older schema as it is).")
    p.add_argument("unit_id", metavar="ID", type=options.unit_id, help="the unit (the pantograph's serial)")
    options.add_db(p, "the store to read (only read: a missing one is refused, nothing is created, migrated or "
                      "locked)", required=True)
    p.add_argument("--json", action="store_true",
                   help="print a JSON list of the tests (test_id, unit_id, time, verdict, fault, params, sigmas, z, "
                        "baseline, source, digest, ...)")
    options.add_plot(p, "draw each identified parameter over time with its healthy band (mean ± 2 sigma of the "
                        "baseline its next test is judged against, a test's noise included), a .png file")
    options.add_min_history(p)
    options.add_params(p, healthy=True)
    options.add_baseline(p)
    p.set_defaults(func=cmd_history)
