"""``pantomon analyse --db``: judge the bags' tests in the order of their start times and record each in the fleet
store, each unit judged against its own history once the store holds enough of its healthy tests (the tests
judged before it in the same command included), else against the fleet's baseline
(:mod:`pantomon_core.method.fleet_judgement`).

The tests are judged one after another (each one's baseline may depend on the verdicts before it); a bag that
cannot be read, or whose events name another unit than ``--unit-id``, is reported and left out, the others go on.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from pantomon_cli import options
from pantomon_cli.bags import ANALYSE_S_PER_BAG, Progress
from pantomon_cli.outcomes import ERROR_PREFIX, Job, analyse_one, plot_name, print_in_order, print_summary, tagged
from pantomon_core.errors import EXIT_ERROR, EXIT_OK, PantomonError

if TYPE_CHECKING:
    from pathlib import Path

    from pantomon_core.io.events import TestIdentity
    from pantomon_core.io.fleet import FleetStore
    from pantomon_core.method.baseline import Baseline
    from pantomon_core.model.params import PantographParams


def fleet_baseline(baseline_file: str | None, params: PantographParams) -> tuple[Baseline, str]:
    """The fleet's baseline (``--baseline``, else the model's) and its words."""
    from pantomon_core.method.baseline import load_baseline, model_baseline

    if baseline_file:
        b = load_baseline(baseline_file)
        extra = f" ({b.n_recordings} healthy recordings)" if b.n_recordings else ""
        return b, f"{b.kind} baseline from {baseline_file}{extra}"
    return model_baseline(params), "model baseline (default unit spread)"


def _judge(store: FleetStore, index: int, bag: Path, test: TestIdentity, digest: str, args: argparse.Namespace,
           params: PantographParams, prior: Baseline, prior_words: str, plot: str | None) -> dict[str, Any]:
    """Judge one test against its unit's baseline and record it: the outcome as :func:`analyse_one`'s, the result
    tagged, with ``recorded`` (new in the store?)."""
    from pantomon_core.method.fleet_judgement import test_record, unit_baseline, unit_trend

    used = unit_baseline(store, test.unit_id, test.start_s, prior, prior_words, args.min_history, digest)
    outcome = analyse_one(Job(index, str(bag), params, used.baseline, args.frame_topic, args.head_topic, plot,
                              sensors=args.sensors))
    if "error" in outcome:
        return outcome
    d = tagged(outcome["result"], test, used)
    rec = test_record(outcome["result"], unit_id=test.unit_id, test_id=test.test_id, started_s=test.start_s,
                      baseline=used, source=str(bag), digest=digest)
    d["recorded"] = store.record(rec)
    if not d["recorded"]:
        same = store.existing(rec)
        d["recorded_as"] = same.source if same is not None else None
        if same is not None:
            d["recorded_as_unit_id"] = same.unit_id
            d["recorded_as_test_id"] = same.test_id
    if test.unit_id is not None:
        trend = unit_trend(store.healthy_history(test.unit_id))
        if trend is not None:
            d["trend"] = trend.as_dict() | {"text": trend.describe()}
    return {"index": index, "bag": str(bag), "result": d}


def _store_line(d: dict[str, Any]) -> str:
    unit = d.get("unit_id") or "no unit"
    what = "recorded" if d.get("recorded") else \
        f"already in the store (from {d.get('recorded_as')}), not recorded again"
    kept_unit, kept_test = d.get("recorded_as_unit_id"), d.get("recorded_as_test_id")
    if not d.get("recorded") and kept_test is not None:
        kept = f"unit {kept_unit}" if kept_unit is not None else "no unit"
        what = f"already in the store as test {kept_test} of {kept} (from {d.get('recorded_as')}), not recorded again"
        if kept_unit != d.get("unit_id"):
            what += f"; the store keeps it as {kept}'s test, not as {'unit ' + unit if d.get('unit_id') else unit}'s"
    base = d.get("baseline") or {}
    against = (f"judged against its own history ({base.get('n_tests')} healthy tests)"
               if base.get("kind") == "unit_history" else f"judged against the {base.get('kind', 'model')} baseline")
    line = f"  store: {what}: unit {unit}, test {d.get('test_id')} at {d.get('time')}; {against}"
    if "trend" in d:
        line += f"\n  drift: {d['trend']['text']}"
    return line


def analyse_into_store(args: argparse.Namespace, params: PantographParams, bags: list[Path],
                       arg_errors: list[str]) -> int:
    """``pantomon analyse ... --db PATH`` (see the module docstring)."""
    from pantomon_core.io.fleet import bag_digest, bag_identity

    args.sensors = options.sensors(args)
    prior, prior_words = fleet_baseline(args.baseline, params)
    failed = len(arg_errors)
    tests: list[tuple[float, int, Path, TestIdentity, str]] = []
    for i, bag in enumerate(bags):
        try:
            test = bag_identity(bag, args.unit_id)
            tests.append((test.start_s, i, bag, test, bag_digest(bag)))
        except PantomonError as exc:
            failed += 1
            print(f"{ERROR_PREFIX} {' '.join(str(exc).split())}", file=sys.stderr)
    tests.sort(key=lambda t: (t[0], t[1]))
    with options.open_db(args.db) as store:
        if store.migrated_from is not None:
            print(f"note: fleet store {store.location} migrated from schema version {store.migrated_from} to "
                  f"{store.schema_version} (a pantomon older than this one now refuses it as newer)", file=sys.stderr)
        progress = Progress(len(tests), sys.stderr, "pantomon analyse", "judged and recorded",
                            seconds_per_bag=ANALYSE_S_PER_BAG)
        progress.draw()
        try:
            outcomes = print_in_order(_judge_all(store, tests, bags, args, params, prior, prior_words), args.json,
                                      progress, more=_store_line)
        finally:
            progress.close()
    failed += sum(1 for o in outcomes if "error" in o)
    if not args.json:
        print_summary(outcomes)
    return EXIT_ERROR if failed else EXIT_OK


def _judge_all(store: FleetStore, tests: list[tuple[float, int, Path, TestIdentity, str]], bags: list[Path],
               args: argparse.Namespace, params: PantographParams, prior: Baseline, prior_words: str
               ) -> Iterator[dict[str, Any]]:
    """Judge and record the tests one after another, the outcomes as they are done."""
    for k, (_, i, bag, test, digest) in enumerate(tests):
        plot = plot_name(args.plot, i, len(bags) > 1)
        try:
            outcome = _judge(store, k, bag, test, digest, args, params, prior, prior_words, plot)
        except PantomonError as exc:  # this test's history cannot be read (a damaged row): the others go on
            outcome = {"index": k, "bag": str(bag), "error": " ".join(str(exc).split())}
        yield outcome


__all__ = ["analyse_into_store", "fleet_baseline"]
