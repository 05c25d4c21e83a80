"""Options several verbs share, their parsing into core objects (imported when a verb runs), and the argument
types that refuse a malformed value when the command line is parsed (one line naming the option, exit 2:
``argument --rate: expected a number above 0, got 'nan'``), before any work starts."""

from __future__ import annotations

import argparse
import math
import os
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC
from pantomon_core.method.defaults import MIN_HISTORY_TESTS as DEFAULT_MIN_HISTORY

if TYPE_CHECKING:
    from pantomon_core.io.fleet import FleetStore
    from pantomon_core.io.sensors import Sensors
    from pantomon_core.method.baseline import Baseline
    from pantomon_core.model.faults import Fault
    from pantomon_core.model.params import PantographParams

T = TypeVar("T")

# --- argument types: each refuses a malformed value with the rule (argparse names the option) ---------------
def number(low: float | None = None, high: float | None = None, *, above: bool = False, below: bool = False,
           integer: bool = False, infinite: bool = False) -> Callable[[str], float]:
    """A finite number (an integer with ``integer``; ``infinite``: also ``inf``) from ``low`` (excluded with
    ``above``) to ``high`` (excluded with ``below``): NaN, infinities and values out of range are refused."""
    parts = []
    if low is not None:
        parts.append(f"{'above' if above else 'at least'} {low:g}")
    if high is not None:
        parts.append(f"{'below' if below else 'at most'} {high:g}")
    rule = f"{'an integer' if integer else 'a number'}{' ' + ' and '.join(parts) if parts else ''}"
    if infinite:
        rule += " (or inf)"

    def parse(text: str) -> float:
        try:
            value: float = int(text) if integer else float(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"expected {rule}, got {text!r}") from exc
        bad_low = low is not None and (value <= low if above else value < low)
        bad_high = high is not None and (value >= high if below else value > high)
        if math.isnan(value) or (math.isinf(value) and not (infinite and value > 0)) or bad_low or bad_high:
            raise argparse.ArgumentTypeError(f"expected {rule}, got {text!r}")
        return value

    parse.__name__ = "integer" if integer else "number"
    return parse


def checked(convert: Callable[[str], T], check: Callable[[T], object]) -> Callable[[str], T]:
    """A value converted by ``convert`` (an argument type), then checked by the core's own rule for it
    (``check(value)``, whose :class:`~pantomon_core.errors.PantomonError` is the refusal): the rule keeps its one
    home, and the refusal names the option."""
    from pantomon_core.errors import PantomonError

    def parse(text: str) -> T:
        value = convert(text)
        try:
            check(value)
        except PantomonError as exc:
            raise argparse.ArgumentTypeError(" ".join(str(exc).split())) from exc
        return value

    parse.__name__ = getattr(convert, "__name__", "value")
    return parse


def non_empty(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError("empty; expected a value")
    return text


def input_file(text: str) -> str:
    """A file to read: it exists, is a file and can be read."""
    path = Path(non_empty(text))
    if not path.exists():
        raise argparse.ArgumentTypeError(f"no such file: {text}")
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a directory, expected a file")
    if not os.access(path, os.R_OK):
        raise argparse.ArgumentTypeError(f"{text} cannot be read (permission denied)")
    return text


def _writable_parent(path: Path, text: str, create_parents: bool = False) -> None:
    parent = path.parent
    if create_parents:
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
    if not parent.exists():
        raise argparse.ArgumentTypeError(f"{text}: no directory {parent}")
    if not parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{text}: the directory {parent} is not writable")


def output_file(*suffixes: str) -> Callable[[str], str]:
    """A file to write, its name ending in one of ``suffixes`` (any case), in a writable directory that exists;
    not a directory."""
    shown = " or ".join(suffixes)

    def parse(text: str) -> str:
        path = Path(non_empty(text))
        if path.is_dir() or text.endswith(("/", os.sep)):
            raise argparse.ArgumentTypeError(f"{text} is a directory; expected a file name ending in {shown}")
        if path.suffix.lower() not in suffixes:
            raise argparse.ArgumentTypeError(f"{text}: expected a file name ending in {shown}")
        _writable_parent(path, text)
        return text

    parse.__name__ = "output file"
    return parse


def output_dir(create_parents: bool = False) -> Callable[[str], str]:
    """A directory to create (or fill): not an existing file, in a writable directory (with ``create_parents``:
    its nearest existing ancestor)."""

    def parse(text: str) -> str:
        path = Path(non_empty(text))
        if path.exists() and not path.is_dir():
            raise argparse.ArgumentTypeError(f"{text} is a file, expected a directory")
        _writable_parent(path.absolute(), text, create_parents)
        return text

    parse.__name__ = "output directory"
    return parse


def bag_argument(text: str) -> str:
    """A bag or a directory of bags (its checks come with the analysis, one bag's failure not stopping the
    others); an empty string is refused (it would stand for the current directory)."""
    return non_empty(text)


def db_location(text: str) -> str:
    """``--db``: an SQLite file's path or a PostgreSQL address; neither empty nor an existing directory."""
    from pantomon_core.io.store_address import is_postgres

    non_empty(text)
    if not is_postgres(text) and Path(text).is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a directory; expected an SQLite file or a postgresql:// URL")
    return text


_TOPIC = re.compile(r"~?/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")


def topic_name(text: str) -> str:
    """A ROS 2 topic name (``/pantograph/accel/frame``: tokens of letters, digits and ``_``, not starting with a
    digit, separated by single ``/``)."""
    if not _TOPIC.fullmatch(text):
        raise argparse.ArgumentTypeError(f"{text!r} is not a ROS topic name (e.g. {FRAME_ACCEL_TOPIC})")
    return text


def unit_id(text: str) -> str:
    """A pantograph's serial (:func:`pantomon_core.io.events.check_unit_id`)."""
    from pantomon_core.errors import MessageError
    from pantomon_core.io.events import check_unit_id

    try:
        return check_unit_id(text)
    except MessageError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def mount(text: str) -> str:
    """An accelerometer's mount as :meth:`pantomon_core.rig.accelerometer.Mount.parse` reads it."""
    from pantomon_core.errors import PantomonError
    from pantomon_core.rig.accelerometer import Mount

    try:
        Mount.parse(non_empty(text))
    except PantomonError as exc:
        raise argparse.ArgumentTypeError(" ".join(str(exc).split())) from exc
    return text


def fault_spec(text: str) -> str:
    """``KIND=SEVERITY``, checked as :meth:`pantomon_core.model.faults.Fault.parse` checks it."""
    from pantomon_core.errors import PantomonError
    from pantomon_core.model.faults import Fault

    try:
        Fault.parse(text)
    except PantomonError as exc:
        raise argparse.ArgumentTypeError(" ".join(str(exc).split())) from exc
    return text


def add_params(p: argparse.ArgumentParser, healthy: bool = False) -> None:
    what = "healthy model parameters" if healthy else "model parameters"
    p.add_argument("--params", metavar="FILE", type=input_file,
                   help=f"{what}, YAML or JSON (fields m_p, m_s, k_p, k_s, c_p, c_s in SI units); default: the "
                        "paper's operating point s_p = 2.166 m")


def add_fault(p: argparse.ArgumentParser) -> None:
    p.add_argument("--fault", action="append", metavar="KIND=SEVERITY", type=fault_spec,
                   help="apply a fault (repeatable; faults compose). KIND: dashpot_leak, principal_spring_loss, "
                        "head_spring_loss (fractions 0..1), head_mass_change (signed fraction), hinge_friction, "
                        "head_free_play (fractions of the 0.02 m reference), e.g. dashpot_leak=0.9")


def add_baseline(p: argparse.ArgumentParser) -> None:
    p.add_argument("--baseline", metavar="FILE", type=input_file,
                   help="baseline file from `pantomon baseline` (healthy mean and spread); default: the model with "
                        "its default spread")


def add_jobs(p: argparse.ArgumentParser) -> None:
    from pantomon_cli.bags import DEFAULT_JOBS

    p.add_argument("--jobs", type=number(1, integer=True), default=DEFAULT_JOBS, metavar="N",
                   help="worker processes (default: one per core, at most one per bag)")


def add_unit_id(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--unit-id", metavar="ID", type=unit_id, help=f"the pantograph's serial {what}")


def add_db(p: argparse.ArgumentParser, what: str, required: bool = False) -> None:
    p.add_argument("--db", metavar="PATH", required=required, type=db_location,
                   help=f"the fleet store: an SQLite file, or a postgresql:// URL (with the fleet extra); {what}")


def add_min_history(p: argparse.ArgumentParser) -> None:
    p.add_argument("--min-history", type=number(1, integer=True), default=DEFAULT_MIN_HISTORY, metavar="N",
                   help="healthy tests of a unit in the store from which it is judged against its own history "
                        f"(default {DEFAULT_MIN_HISTORY})")


def add_topics(p: argparse.ArgumentParser) -> None:
    p.add_argument("--frame-topic", default=FRAME_ACCEL_TOPIC, type=topic_name,
                   help=f"frame Imu topic (default {FRAME_ACCEL_TOPIC})")
    p.add_argument("--head-topic", default=HEAD_ACCEL_TOPIC, type=topic_name,
                   help=f"pan-head Imu topic (default {HEAD_ACCEL_TOPIC})")


def add_plot(p: argparse.ArgumentParser, help: str) -> None:
    p.add_argument("--plot", metavar="PNG", type=output_file(".png"), help=help)


def _sensor_delay(delay_s: float) -> None:
    from pantomon_core.io.sensors import SensorSpec

    SensorSpec(delay_s=delay_s)


def add_sensors(p: argparse.ArgumentParser) -> None:
    """Each accelerometer's mount and delay (over the ``--params`` file's ``sensors`` section)."""
    g = p.add_argument_group(
        "accelerometers", "how each accelerometer is mounted and how late its stamps are (default: the --params "
        "file's sensors section, else upright, +z, with no delay). A MOUNT is the sensor's axis that points up "
        "(+x, -x, +y, -y, +z, -z) or the rotation from the sensor's frame to the pantograph's (z up) as a static "
        "transform gives it: rpy:ROLL,PITCH,YAW (radians) or quat:QX,QY,QZ,QW. A tilt of up to 15 deg from the "
        "mount's up is measured from gravity at rest and projected out")
    for role in ("frame", "head"):
        g.add_argument(f"--{role}-mount", metavar="MOUNT", type=mount, help=f"the {role} accelerometer's mount")
        g.add_argument(f"--{role}-delay", type=checked(number(), _sensor_delay), metavar="S",
                       help=f"the {role} accelerometer's stamps are this late (a latency its driver leaves in them), "
                            "s")


def sensors(args: argparse.Namespace) -> Sensors:
    """The accelerometers as the options (and the ``--params`` file) say."""
    from pantomon_core.io.sensors import resolve_sensors

    return resolve_sensors(getattr(args, "params", None), args.frame_mount, args.head_mount, args.frame_delay,
                           args.head_delay)


def params(path: str | None) -> PantographParams:
    """The ``--params`` file loaded (its errors named with the option), or the paper's operating point."""
    from pantomon_core.errors import ParameterError
    from pantomon_core.model.params import PantographParams, load_params

    try:
        return load_params(path) if path else PantographParams()
    except ParameterError as exc:
        raise ParameterError(f"--params: {exc}") from exc


def baseline(path: str | None) -> Baseline | None:
    """The ``--baseline`` file loaded (its errors named with the option), or None (the model's, by default)."""
    if not path:
        return None
    from pantomon_core.errors import BaselineError
    from pantomon_core.method.baseline import load_baseline

    try:
        return load_baseline(path)
    except BaselineError as exc:
        raise BaselineError(f"--baseline: {exc}") from exc


def open_db(location: str, **kw: bool) -> FleetStore:
    """``--db``'s store (:func:`pantomon_core.io.fleet.open_store`), a refusal to open it named with the option."""
    from pantomon_core.errors import StoreError
    from pantomon_core.io.fleet import open_store

    try:
        return open_store(location, **kw)
    except StoreError as exc:
        raise StoreError(f"--db: {exc}") from exc


def written(option: str, path: str | Path, write: Callable[[], object]) -> None:
    """``write()``, an error writing ``path`` given with the option (a directory that became unwritable, a full
    disk) in one line."""
    from pantomon_core.errors import PantomonError

    try:
        write()
    except OSError as exc:
        raise PantomonError(f"{option} {path}: cannot write it: {exc.strerror or exc}") from exc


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
            from exc
