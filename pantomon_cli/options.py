"""Options several verbs share, and their parsing into core objects (imported when a verb runs)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import TYPE_CHECKING

from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC
from pantomon_core.method.defaults import MIN_HISTORY_TESTS as DEFAULT_MIN_HISTORY

if TYPE_CHECKING:
    from pantomon_core.io.sensors import Sensors
    from pantomon_core.method.baseline import Baseline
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


def add_baseline(p: argparse.ArgumentParser) -> None:
    p.add_argument("--baseline", metavar="FILE",
                   help="baseline file from `pantomon baseline` (healthy mean and spread); default: the model with "
                        "its default spread")


def add_jobs(p: argparse.ArgumentParser) -> None:
    from pantomon_cli.bags import DEFAULT_JOBS

    p.add_argument("--jobs", type=int, default=DEFAULT_JOBS, metavar="N",
                   help="worker processes (default: one per core, at most one per bag)")


def add_unit_id(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--unit-id", metavar="ID", help=f"the pantograph's serial {what}")


def add_db(p: argparse.ArgumentParser, what: str, required: bool = False) -> None:
    p.add_argument("--db", metavar="PATH", required=required,
                   help=f"the fleet store: an SQLite file, or a postgresql:// URL (with the fleet extra); {what}")


def add_min_history(p: argparse.ArgumentParser) -> None:
    p.add_argument("--min-history", type=int, default=DEFAULT_MIN_HISTORY, metavar="N",
                   help="healthy tests of a unit in the store from which it is judged against its own history "
                        f"(default {DEFAULT_MIN_HISTORY})")


def add_topics(p: argparse.ArgumentParser) -> None:
    p.add_argument("--frame-topic", default=FRAME_ACCEL_TOPIC, help=f"frame Imu topic (default {FRAME_ACCEL_TOPIC})")
    p.add_argument("--head-topic", default=HEAD_ACCEL_TOPIC, help=f"pan-head Imu topic (default {HEAD_ACCEL_TOPIC})")


def add_sensors(p: argparse.ArgumentParser) -> None:
    """Each accelerometer's mount and delay (over the ``--params`` file's ``sensors`` section)."""
    g = p.add_argument_group(
        "accelerometers", "how each accelerometer is mounted and how late its stamps are (default: the --params "
        "file's sensors section, else upright, +z, with no delay). A MOUNT is the sensor's axis that points up "
        "(+x, -x, +y, -y, +z, -z) or the rotation from the sensor's frame to the pantograph's (z up) as a static "
        "transform gives it: rpy:ROLL,PITCH,YAW (radians) or quat:QX,QY,QZ,QW. A tilt of up to 15 deg from the "
        "mount's up is measured from gravity at rest and projected out")
    for role in ("frame", "head"):
        g.add_argument(f"--{role}-mount", metavar="MOUNT", help=f"the {role} accelerometer's mount")
        g.add_argument(f"--{role}-delay", type=float, metavar="S",
                       help=f"the {role} accelerometer's stamps are this late (a latency its driver leaves in them), "
                            "s")


def sensors(args: argparse.Namespace) -> Sensors:
    """The accelerometers as the options (and the ``--params`` file) say."""
    from pantomon_core.io.sensors import resolve_sensors

    return resolve_sensors(getattr(args, "params", None), args.frame_mount, args.head_mount, args.frame_delay,
                           args.head_delay)


def params(path: str | None) -> PantographParams:
    from pantomon_core.model.params import PantographParams, load_params

    return load_params(path) if path else PantographParams()


def baseline(path: str | None) -> Baseline | None:
    """The ``--baseline`` file loaded, or None (the model's, by default)."""
    if not path:
        return None
    from pantomon_core.method.baseline import load_baseline

    return load_baseline(path)


def faults(specs: Sequence[str] | None) -> list[Fault]:
    from pantomon_core.model.faults import Fault

    return [Fault.parse(s) for s in specs or ()]


def require_ros(verb: str) -> None:
    """Refuse (one line) a verb that needs rclpy where it is not installed."""
    from pantomon_core.errors import PantomonError

    try:
        import rclpy  # noqa: F401
    except ImportError as exc:
        raise PantomonError(f"pantomon {verb} needs rclpy (the `ros` extra, or a sourced ROS 2 Jazzy): {exc}") \
            from None
