"""What the analysis is told about each accelerometer: how it is mounted and how late its stamps are.

One :class:`SensorSpec` per accelerometer (:class:`Sensors`): its :class:`~pantomon_core.rig.accelerometer.Mount`
(the rotation from its frame to the pantograph's, REP 103: an axis and sign such as ``+x``, or ``rpy:...``,
``quat:...``) and its ``delay_s`` (a latency its driver leaves in the stamps: each stamp is taken that much
after the instant the sample describes). They come from the command line (``--frame-mount``, ``--head-delay``),
from a node's parameters (``frame_sensor.mount``, ...) or from the rig's parameter file's ``sensors`` section::

    sensors:
      frame: {mount: "+x", delay_s: 0.002}
      head: {mount: "rpy:0.0,0.1,0.0"}

in that order of precedence; unsaid, a sensor is upright (``+z``) with no delay.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pantomon_core.errors import PantomonError, ParameterError
from pantomon_core.rig.accelerometer import AXIS_MOUNTS, Mount

MAX_DELAY_S = 1.0
"""The largest delay a sensor's stamps may be given, s."""
SENSOR_SECTION = "sensors"
"""The parameter file's section read here (:func:`pantomon_core.model.params.load_params` leaves it out)."""


@dataclass(frozen=True)
class SensorSpec:
    """One accelerometer: its mount and the delay of its stamps.

    Parameters
    ----------
    mount : pantomon_core.rig.accelerometer.Mount
        The rotation from its frame to the pantograph's (upright, ``+z``, by default).
    delay_s : float
        The latency its driver leaves in the stamps, s, from 0 to :data:`MAX_DELAY_S`.

    Raises
    ------
    ParameterError
        A delay out of that range, or not a number.
    """

    mount: Mount = field(default_factory=Mount)
    delay_s: float = 0.0

    def __post_init__(self) -> None:
        """Refuse a delay out of range (see Raises), and keep it as a float."""
        if isinstance(self.delay_s, bool) or not isinstance(self.delay_s, (int, float)) or \
                not (math.isfinite(self.delay_s) and 0.0 <= self.delay_s <= MAX_DELAY_S):
            raise ParameterError(f"a sensor's delay must be from 0 to {MAX_DELAY_S:g} s, got {self.delay_s!r}")
        object.__setattr__(self, "delay_s", float(self.delay_s))

    def as_dict(self) -> dict[str, Any]:
        """The sensor as the JSON results carry it.

        Returns
        -------
        dict of str to object
            ``mount`` (its text), ``up`` (the sensor axis that points up) and ``delay_s``.
        """
        return {"mount": self.mount.text, "up": list(self.mount.up), "delay_s": self.delay_s}


@dataclass(frozen=True)
class Sensors:
    """Both accelerometers (see the module docstring).

    Parameters
    ----------
    frame : SensorSpec
        The frame accelerometer.
    head : SensorSpec
        The head accelerometer.
    """

    frame: SensorSpec = field(default_factory=SensorSpec)
    head: SensorSpec = field(default_factory=SensorSpec)

    @classmethod
    def of(cls, value: Sensors | str | None) -> Sensors:
        """Sensors as given, or both mounted with one axis up.

        Parameters
        ----------
        value : Sensors or str or None
            Sensors, returned as given; or the axis up of both (``+x`` ... ``-z``: the former ``vertical_axis``),
            ``+z`` for None or empty.

        Returns
        -------
        Sensors
            The sensors.

        Raises
        ------
        ParameterError
            An axis that is not one of :data:`~pantomon_core.rig.accelerometer.AXIS_MOUNTS`.
        """
        if isinstance(value, Sensors):
            return value
        axis = (value or "+z").strip()
        if axis not in AXIS_MOUNTS:
            raise ParameterError(f"unknown vertical axis {axis!r}; use one of {', '.join(AXIS_MOUNTS)}")
        spec = SensorSpec(Mount.parse(axis))
        return cls(spec, spec)

    def spec(self, role: str) -> SensorSpec:
        """One of the two sensors.

        Parameters
        ----------
        role : str
            ``frame``, else the head's.

        Returns
        -------
        SensorSpec
            That sensor.
        """
        return self.frame if role == "frame" else self.head

    def with_options(self, frame_mount: str | None = None, head_mount: str | None = None,
                     frame_delay_s: float | None = None, head_delay_s: float | None = None) -> Sensors:
        """These sensors with what is given changed.

        Parameters
        ----------
        frame_mount : str, optional
            The frame sensor's mount (``+x``, ``rpy:...``, ``quat:...``); None or empty: unchanged.
        head_mount : str, optional
            The head sensor's, likewise.
        frame_delay_s : float, optional
            The frame sensor's delay, s; None: unchanged.
        head_delay_s : float, optional
            The head sensor's, likewise.

        Returns
        -------
        Sensors
            The changed sensors.
        """
        def one(spec: SensorSpec, mount: str | None, delay: float | None) -> SensorSpec:
            return SensorSpec(Mount.parse(mount) if mount else spec.mount,
                              spec.delay_s if delay is None else delay)

        return Sensors(one(self.frame, frame_mount, frame_delay_s), one(self.head, head_mount, head_delay_s))

    def as_dict(self) -> dict[str, Any]:
        """Both sensors as the JSON results carry them.

        Returns
        -------
        dict of str to object
            ``frame`` and ``head``, each :meth:`SensorSpec.as_dict`.
        """
        return {"frame": self.frame.as_dict(), "head": self.head.as_dict()}


def sensors_from_mapping(data: Any, source: str = "sensors") -> Sensors:
    """Sensors from a mapping.

    Parameters
    ----------
    data : object
        ``{frame: {mount, delay_s}, head: {...}}``, either sensor, and either key, left out at will; None: the
        default sensors.
    source : str
        Where it comes from, in the refusals' words.

    Returns
    -------
    Sensors
        The sensors it says.

    Raises
    ------
    ParameterError
        Not a mapping of that form, an unknown key, or an invalid mount or delay.
    """
    if data is None:
        return Sensors()
    if not isinstance(data, dict):
        raise ParameterError(f"{source}: expected a mapping with frame and head")
    unknown = sorted(str(k) for k in data if k not in ("frame", "head"))
    if unknown:
        raise ParameterError(f"{source}: unknown sensor(s) {', '.join(unknown)}; known: frame, head")
    specs = {}
    for role in ("frame", "head"):
        entry = data.get(role) or {}
        if not isinstance(entry, dict):
            raise ParameterError(f"{source}.{role}: expected a mapping with mount and delay_s")
        bad = sorted(str(k) for k in entry if k not in ("mount", "delay_s"))
        if bad:
            raise ParameterError(f"{source}.{role}: unknown key(s) {', '.join(bad)}; known: mount, delay_s")
        try:
            specs[role] = SensorSpec(Mount.parse(str(entry.get("mount", "+z"))), entry.get("delay_s", 0.0))
        except PantomonError as exc:
            raise ParameterError(f"{source}.{role}: {exc}") from exc
    return Sensors(specs["frame"], specs["head"])


def load_sensors(path: str | Path) -> Sensors:
    """The ``sensors`` section of a parameter file.

    Parameters
    ----------
    path : str or pathlib.Path
        The parameter file, YAML or JSON (:func:`pantomon_core.model.params.load_params` reads its parameters).

    Returns
    -------
    Sensors
        The sensors its section says; the default sensors when it has none.

    Raises
    ------
    ParameterError
        The file cannot be read or parsed, or its section is invalid.
    """
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"cannot read parameter file {file}: {exc}") from exc
    import yaml

    try:
        data = json.loads(text) if file.suffix.lower() == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError, ValueError, RecursionError) as exc:
        raise ParameterError(f"parameter file {file} is not valid: {exc}") from exc
    section = data.get(SENSOR_SECTION) if isinstance(data, dict) else None
    return sensors_from_mapping(section, f"parameter file {file}, {SENSOR_SECTION}")


def resolve_sensors(params_file: str | None = None, frame_mount: str | None = None, head_mount: str | None = None,
                    frame_delay_s: float | None = None, head_delay_s: float | None = None,
                    vertical_axis: str | None = None) -> Sensors:
    """The sensors as the command line and the nodes are told them.

    Parameters
    ----------
    params_file : str, optional
        A parameter file whose ``sensors`` section comes first.
    frame_mount : str, optional
        The frame sensor's mount, over everything else.
    head_mount : str, optional
        The head sensor's mount, likewise.
    frame_delay_s : float, optional
        The frame sensor's delay, s, likewise.
    head_delay_s : float, optional
        The head sensor's delay, s, likewise.
    vertical_axis : str, optional
        The former single axis up of both sensors, over the file's section.

    Returns
    -------
    Sensors
        The file's section, over it ``vertical_axis``, over that each sensor's own mount and delay.

    Raises
    ------
    pantomon_core.errors.ParameterError
        The file, an axis, a mount or a delay is invalid.
    """
    base = load_sensors(params_file) if params_file else Sensors()
    if vertical_axis:
        both = Sensors.of(vertical_axis)
        base = Sensors(SensorSpec(both.frame.mount, base.frame.delay_s), SensorSpec(both.head.mount, base.head.delay_s))
    return base.with_options(frame_mount, head_mount, frame_delay_s, head_delay_s)


def node_sensors(values: Mapping[str, Any], params_file: str = "") -> Sensors:
    """The sensors a node's parameters say.

    Parameters
    ----------
    values : mapping of str to object
        The node's parameters: ``vertical_axis``, ``frame_sensor.mount``, ``frame_sensor.delay_s`` and
        ``head_sensor.*`` (empty or 0 leave each to the one before it, :func:`resolve_sensors`).
    params_file : str
        The node's parameter file; empty: none.

    Returns
    -------
    Sensors
        The sensors.

    Raises
    ------
    pantomon_core.errors.ParameterError
        As :func:`resolve_sensors`.
    """
    def text(name: str) -> str | None:
        return str(values.get(name) or "").strip() or None

    def delay(name: str) -> float | None:
        value = values.get(name)
        return float(value) if isinstance(value, (int, float)) and value else None

    return resolve_sensors(params_file or None, text("frame_sensor.mount"), text("head_sensor.mount"),
                           delay("frame_sensor.delay_s"), delay("head_sensor.delay_s"), text("vertical_axis"))


__all__ = ["MAX_DELAY_S", "SENSOR_SECTION", "SensorSpec", "Sensors", "load_sensors", "node_sensors", "resolve_sensors",
           "sensors_from_mapping"]
