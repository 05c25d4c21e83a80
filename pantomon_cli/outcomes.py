"""One judged bag in the command line, shared by ``pantomon analyse`` and its ``--db`` mode
(:mod:`pantomon_cli.store`): the job a worker runs and its outcome, and the outcome's output (the verdict's
details, the ``--plot`` file's name, the printing in the order given, the summary table).

An outcome is ``{"index", "bag", "result"}`` (the result as JSON) or ``{"index", "bag", "error"}`` (the reason in
one line). Building the verbs' parsers imports this module: its numerical imports are made only when a bag is
judged.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from pantomon_cli import options
from pantomon_cli.bags import Progress, failure
from pantomon_core.method.defaults import PAIR_COUNT
from pantomon_core.report.text import severity_text

if TYPE_CHECKING:
    from pantomon_core.io.events import TestIdentity
    from pantomon_core.io.sensors import Sensors
    from pantomon_core.method.baseline import Baseline
    from pantomon_core.method.fleet_judgement import UnitBaseline
    from pantomon_core.model.params import PantographParams

ERROR_PREFIX = "pantomon analyse: error:"
"""How a bag that could not be judged is reported on stderr (the rest of the line is the outcome's reason)."""


@dataclass(frozen=True)
class Job:
    """One bag to judge in a worker process (:func:`analyse_one`)."""

    index: int
    """The bag's place in the order given (its outcome is printed in that place)."""
    bag: str
    params: PantographParams
    baseline: Baseline | None
    """What the test is judged against (None: the model's, with the default unit spread)."""
    frame_topic: str
    head_topic: str
    plot: str | None
    """The ``--plot`` file of this bag (:func:`plot_name`), or None for none."""
    unit_id: str | None = None
    tag: bool = False
    """Name the test and its unit in the result (``--unit-id``): a bag whose events name another unit is refused."""
    sensors: Sensors | None = None
    """Each accelerometer's mount and delay (None: upright, on time)."""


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
            d = tagged(d, test)
        return {"index": job.index, "bag": job.bag, "result": d}
    except Exception as exc:  # one bad bag must not cost the others their results
        return failure(job.index, job.bag, exc)


def tagged(d: dict[str, Any], test: TestIdentity, used: UnitBaseline | None = None) -> dict[str, Any]:
    """The JSON of one judged test with its identity: ``unit_id``, ``test_id``, ``time`` (ISO 8601 UTC), and with
    a unit-history baseline its ``kind`` and number of tests."""
    import datetime as dt

    out = dict(d)
    out["unit_id"] = test.unit_id
    out["test_id"] = test.test_id
    out["time"] = dt.datetime.fromtimestamp(test.start_s, dt.UTC).isoformat(timespec="milliseconds") \
        .replace("+00:00", "Z")
    if used is not None and used.unit_history and isinstance(out.get("baseline"), dict):
        from pantomon_core.method.fleet_judgement import UNIT_HISTORY

        out["baseline"] = dict(out["baseline"]) | {"kind": UNIT_HISTORY, "n_tests": used.tests,
                                                   "description": used.description}
    return out


def plot_name(plot: str | None, index: int, many: bool) -> str | None:
    """``--plot``'s file for the bag at ``index``: as given for one bag, ``NAME_<index>.png`` for several."""
    if not plot:
        return None
    out = Path(plot)
    return str(out.with_name(f"{out.stem}_{index}{out.suffix}") if many else out)


def print_details(d: dict[str, Any], out: TextIO) -> None:
    """A judged test's verdict and reason, each DOF's pair distances against the healthy model's, the phase-plot
    index test and the identified modes, as lines of text."""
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


def print_in_order(outcomes: Iterable[dict[str, Any]], as_json: bool, progress: Progress,
                   more: Callable[[dict[str, Any]], str] | None = None) -> list[dict[str, Any]]:
    """Print the outcomes in the order of their indices (0, 1, ...), each as soon as it and those before it are
    done, whatever order they come in: an error line on stderr, else one JSON line (``as_json``) or the details
    (:func:`print_details`) and the line ``more`` makes of the result, if any. The progress bar advances with each
    outcome and is cleared while one is printed. Returns the outcomes printed, in their order."""
    done: dict[int, dict[str, Any]] = {}
    printed: list[dict[str, Any]] = []
    for outcome in outcomes:
        done[outcome["index"]] = outcome
        progress.advance()
        while len(printed) in done:
            o = done.pop(len(printed))
            progress.clear()
            if "error" in o:
                print(f"{ERROR_PREFIX} {o['error']}", file=sys.stderr)
            elif as_json:
                print(json.dumps(o["result"], allow_nan=False), flush=True)
            else:
                print_details(o["result"], sys.stdout)
                if more is not None:
                    print(more(o["result"]))
                sys.stdout.flush()
            progress.draw()
            printed.append(o)
    return printed


def _fault_cells(d: dict[str, Any]) -> tuple[str, str]:
    fault = d.get("fault")
    if not isinstance(fault, dict):
        return "-", "-"
    return str(fault.get("type", "?")), severity_text(fault, plus_minus="±") or "-"


def summary_rows(outcomes: list[dict[str, Any]]) -> list[tuple[str, str, str, str, str]]:
    """The summary table's rows, one per outcome: bag, verdict (``ERROR`` when not judged), fault, severity and
    decided_after_s."""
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
    """The summary table as text: a header, a rule, the rows; columns padded, the last right-aligned."""
    header = ("bag", "verdict", "fault", "severity", "decided_after_s")
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(5)]
    lines = ["  ".join(c.ljust(w) if i < 4 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True)))
             for r in [header, *rows]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def print_summary(outcomes: list[dict[str, Any]]) -> None:
    """The summary table after a blank line (nothing for no outcomes)."""
    if outcomes:
        print()
        print(format_table(summary_rows(outcomes)))


__all__ = ["ERROR_PREFIX", "Job", "analyse_one", "format_table", "plot_name", "print_details", "print_in_order",
           "print_summary", "summary_rows", "tagged"]
