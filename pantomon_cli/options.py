"""Options several verbs share, and their parsing into core objects (imported when a verb runs)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import TYPE_CHECKING

from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC

if TYPE_CHECKING:
    from pantomon_core.model.faults import Fault
    from pantomon_core.model.params import PantographParams


def add_params(p: argparse.ArgumentParser, healthy: bool = False) -> None:
    what = "healthy model parameters" if healthy else "model parameters"
    p.add_argument("--params", metavar="FILE",
                   help=f"{what}, YAML or JSON (fields m_p, m_s, k_p, k_s, c_p, c_s in SI units); default: the "
                        "paper's operating point s_p = 2.166 m")


def add_fault(p: argparse.ArgumentParser) -> None:
    p.add_argument("--fault", action="append", metavar="KIND=SEVERITY",
                   help="apply a fault (repeatable; faults compose). KIND: dashpot_leak, principal_spring_loss, "
                        "head_spring_loss (fractions 0..1), head_mass_change (signed fraction), hinge_friction, "
                        "head_free_play (fractions of the 0.02 m reference), e.g. dashpot_leak=0.9")


def add_topics(p: argparse.ArgumentParser) -> None:
    p.add_argument("--frame-topic", default=FRAME_ACCEL_TOPIC, help=f"frame Imu topic (default {FRAME_ACCEL_TOPIC})")
    p.add_argument("--head-topic", default=HEAD_ACCEL_TOPIC, help=f"pan-head Imu topic (default {HEAD_ACCEL_TOPIC})")


def params(path: str | None) -> PantographParams:
    from pantomon_core.model.params import PantographParams, load_params

    return load_params(path) if path else PantographParams()


def faults(specs: Sequence[str] | None) -> list[Fault]:
    from pantomon_core.model.faults import Fault

    return [Fault.parse(s) for s in specs or ()]
