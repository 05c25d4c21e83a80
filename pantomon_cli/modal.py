"""``pantomon modal``: the modes of the lumped 2-DOF model."""

from __future__ import annotations

import argparse
import json

from pantomon_cli import options
from pantomon_core.errors import EXIT_OK


def cmd_modal(args: argparse.Namespace) -> int:
    from pantomon_core.model.faults import apply_faults
    from pantomon_core.model.lumped import modal_analysis

    plant = apply_faults(options.params(args.params), options.faults(args.fault))
    result = modal_analysis(plant.params)
    if args.json:
        print(json.dumps(result.as_dict()))
        return EXIT_OK
    if not plant.is_linear:
        print("note: nonlinear faults (friction, free play) do not enter the modal analysis")
    print(f"{'mode':>4} {'pole (1/s)':>24} {'f_n (Hz)':>9} {'zeta':>7} {'f_d (Hz)':>9}")
    for i, m in enumerate(result.modes, 1):
        pole = f"{m.pole.real:.4f} ± {m.pole.imag:.4f}i"
        print(f"{i:>4} {pole:>24} {m.natural_frequency_hz:9.4f} {m.damping_ratio:7.4f} {m.damped_frequency_hz:9.4f}")
    for r in result.real_poles:
        print(f"real pole {r:.4f} 1/s (overdamped)")
    return EXIT_OK


def add_parser(sub: argparse._SubParsersAction, help: str) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "modal", help=help,
                       description="Modal analysis of the lumped 2-DOF model, modes sorted by natural frequency: "
                                   "pole, natural frequency, damped frequency, damping ratio.")
    options.add_params(p)
    options.add_fault(p)
    p.add_argument("--json", action="store_true", help="print JSON: {\"modes\": [...]} in SI units")
    p.set_defaults(func=cmd_modal)
