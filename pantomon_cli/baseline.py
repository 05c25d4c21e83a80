"""``pantomon baseline``: what healthy looks like, from healthy recordings or from the model."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from pantomon_cli import options
from pantomon_cli.bags import BASELINE_S_PER_BAG, Progress
from pantomon_core.errors import BaselineError, PantomonError
from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC
from pantomon_core.method.baseline import (
    DEFAULT_FALSE_ALARM_RATE,
    DEFAULT_PRIOR_MEAN_STRENGTH,
    DEFAULT_PRIOR_STRENGTH,
    DEFAULT_UNIT_SPREAD,
)
from pantomon_core.signals import median


def _spread(value: float) -> object:
    """The model baseline's own rule for a unit tolerance (``model_baseline``)."""
    from pantomon_core.method.baseline import model_baseline
    from pantomon_core.model.params import PantographParams

    return model_baseline(PantographParams(), value)


def _false_alarm_rate(value: float) -> object:
    from pantomon_core.method.baseline import model_baseline
    from pantomon_core.model.params import PantographParams

    return model_baseline(PantographParams(), false_alarm_rate=value)


def _feature_spread(results: list[Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for dof in ("frame", "head"):
        rows = [r.dofs[dof].discrepancy_percent[:3] for r in results if dof in r.dofs]
        k = min((len(x) for x in rows), default=0)
        if k:
            arr = np.array([x[:k] for x in rows])
            out[f"{dof}_discrepancy_percent"] = {"mean": arr.mean(axis=0).tolist(),
                                                 "std": arr.std(axis=0, ddof=1).tolist()}
    shifts = [[m.shift_percent for m in r.frequency_shift] for r in results if len(r.frequency_shift) == 2]
    if shifts:
        arr = np.array(shifts)
        out["frequency_shift_percent"] = {"mean": arr.mean(axis=0).tolist(), "std": arr.std(axis=0, ddof=1).tolist()}
    return out


def _healthy_recording(bag: str, params: Any, reference: Any, sensors: Any, args: argparse.Namespace) -> Any:
    """One healthy recording's analysis, refused when it cannot serve (not identified, nonlinear)."""
    from pantomon_core.method.pipeline import analyse_bag

    r = analyse_bag(bag, params, args.frame_topic, args.head_topic, baseline=reference, early=False,
                    sensors=sensors)
    if r.identification is None or r.reconstruction is None:
        raise BaselineError(f"{bag} cannot serve as a healthy recording: {r.reason}")
    if r.fault is not None and r.fault.type == "nonlinear":
        raise BaselineError(f"{bag} cannot serve as a healthy recording: {r.reason}")
    if r.verdict != "HEALTHY":
        print(f"note: {bag} differs from the model ({r.reason}); kept, the baseline follows the recordings",
              file=sys.stderr)
    return r


def cmd_baseline(args: argparse.Namespace) -> int:
    from pantomon_core.method.baseline import baseline_from_identifications, model_baseline

    params = options.params(args.params)
    sensors = options.sensors(args)
    out = Path(args.out)
    if out.exists() and not args.force:
        raise PantomonError(f"{out} exists already; use --force to replace it")
    model = model_baseline(params, args.unit_spread, args.false_alarm_rate, args.params or "default",
                           mass_spread=args.mass_spread)
    if args.from_model:
        if args.bags:
            raise PantomonError("--from-model takes no bags")
        options.written("--out", out, lambda: model.save(out))
        print(f"wrote {out}: model baseline, unit tolerance {100 * args.unit_spread:g} % on each parameter "
              f"(m_p {100 * model.provenance['assumed_mass_spread']:g} %)")
        return 0
    with_prior = args.prior_strength > 0
    if len(args.bags) < (1 if with_prior else 3):
        raise PantomonError("give at least 1 healthy recording (with --prior-strength 0: at least 3)")
    reference = model
    results = []
    rates = []
    progress = Progress(len(args.bags), sys.stderr, "pantomon baseline", "identified", workers=1,
                        seconds_per_bag=BASELINE_S_PER_BAG)
    try:
        for bag in args.bags:
            results.append(_healthy_recording(bag, params, reference, sensors, args))
            progress.advance()
    finally:
        progress.close()
    rates = [r.reconstruction.rate_hz for r in results]
    if max(rates) / min(rates) - 1 > 0.01:

        raise BaselineError(f"the recordings have different sample rates ({min(rates):g} to {max(rates):g} Hz)")
    idents = [r.identification for r in results if r.identification is not None]
    b = baseline_from_identifications(
        idents, params, [str(x) for x in args.bags], median(rates),
        (args.frame_topic, args.head_topic), _feature_spread(results), args.false_alarm_rate,
        prior=model if with_prior else None, prior_strength=args.prior_strength,
        prior_mean_strength=args.prior_mean_strength)
    options.written("--out", out, lambda: b.save(out))
    spread = ", ".join(f"{k} {100 * v:.2f} %" for k, v in b.param_spread.items())
    prior = (f"; prior: the model, {100 * args.unit_spread:g} % tolerance as {args.prior_strength:g} recordings"
             if with_prior else "; no prior")
    print(f"wrote {out}: {len(results)} healthy recordings at {b.rate_hz:.4g} Hz; spread {spread}{prior}; "
          f"{b.dof:.3g} degrees of freedom")
    if b.dof < 5:
        print(f"note: {out} knows the healthy spread to only {b.dof:.2g} degrees of freedom: the verdicts will see "
              "only gross faults; combine the recordings with the model's tolerance (--prior-strength) or add "
              "recordings", file=sys.stderr)
    return 0


def add_parser(sub: argparse._SubParsersAction, help: str) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "baseline", help=help,
        description="Identify c_p, k_p, k_s and m_s in each healthy recording and store their healthy mean and "
                    "the covariance of their variation (unit-to-unit and test-to-test; each recording's own "
                    "identification noise taken out), combined with a prior: the model with a stated unit "
                    "tolerance, counting as --prior-strength recordings. With --from-model: the parameter set "
                    "as the healthy mean and the tolerance as the spread. The verdicts judge the four parameters "
                    "jointly, at the stated false-alarm rate.")
    p.add_argument("bags", nargs="*", metavar="BAG", type=options.bag_argument,
                   help="healthy recordings (rosbag2 bags)")
    p.add_argument("--out", required=True, metavar="FILE", type=options.output_file(".json"),
                   help="the baseline file to write (JSON, a .json file)")
    p.add_argument("--params", metavar="FILE", type=options.input_file,
                   help="model parameters (YAML/JSON); default: the paper's")
    p.add_argument("--from-model", action="store_true", help="a model baseline, no recordings")
    p.add_argument("--unit-spread", type=options.checked(options.number(), _spread), default=DEFAULT_UNIT_SPREAD,
                   metavar="FRACTION",
                   help="the model's unit tolerance: relative 1-sigma spread of each physical parameter across "
                        f"healthy units (the prior, or with --from-model the spread; default {DEFAULT_UNIT_SPREAD:g})")
    p.add_argument("--mass-spread", type=options.checked(options.number(), _spread), default=None,
                   metavar="FRACTION",
                   help="the same for m_p, which moves all four identified parameters together (default: "
                        "--unit-spread)")
    p.add_argument("--prior-strength", type=options.number(0, infinite=True), default=DEFAULT_PRIOR_STRENGTH,
                   metavar="N",
                   help="how many healthy recordings the model's tolerance counts as against the recordings' "
                        f"scatter (default {DEFAULT_PRIOR_STRENGTH:g}; 0: the recordings alone, at least 3; inf: the "
                        "tolerance taken as known)")
    p.add_argument("--prior-mean-strength", type=options.number(0), default=DEFAULT_PRIOR_MEAN_STRENGTH,
                   metavar="N",
                   help="how many healthy recordings the model's parameters count as for the healthy mean (default "
                        f"{DEFAULT_PRIOR_MEAN_STRENGTH:g}; 0: the recordings' mean alone)")
    p.add_argument("--false-alarm-rate", type=options.checked(options.number(), _false_alarm_rate),
                   default=DEFAULT_FALSE_ALARM_RATE, metavar="P",
                   help=f"stated probability of calling a healthy pantograph faulty (default "
                        f"{DEFAULT_FALSE_ALARM_RATE:g})")
    p.add_argument("--frame-topic", default=FRAME_ACCEL_TOPIC, type=options.topic_name, help="frame Imu topic")
    p.add_argument("--head-topic", default=HEAD_ACCEL_TOPIC, type=options.topic_name, help="pan-head Imu topic")
    options.add_sensors(p)
    p.add_argument("--force", action="store_true", help="replace an existing file")
    p.set_defaults(func=cmd_baseline)
