"""Lumped 2-DOF pantograph parameters (SI units) and their file format.

The default is the operating point of Santamato et al. (s_p = 2.166 m, pantograph raised).
A parameter file is YAML or JSON, a mapping of the field names below to numbers; fields left out
keep their defaults. Example::

    m_p: 8.0621   # kg
    k_p: 256.99   # N/m

A rig's file may also say how its accelerometers are mounted (a ``sensors`` section, read by
:mod:`pantomon_core.io.sensors` and left out here).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pantomon_core.errors import ParameterError

_FIELD_DOC = {
    "m_p": "frame equivalent mass, kg",
    "m_s": "suspended (pan-head) mass, kg",
    "k_p": "principal suspension equivalent stiffness (frame to ground), N/m",
    "k_s": "secondary (pan-head) suspension stiffness, both springs together, N/m",
    "c_p": "principal dashpot equivalent damping (frame to ground), N s/m",
    "c_s": "pan-head suspension damping (frame to head), N s/m; 0 in the paper",
}
FITTED = ("c_p", "k_p", "k_s", "m_s")
"""The parameters a free response identifies once m_p is known (it fixes only ratios to m_p); c_s is taken as
given (0 in the paper)."""
OTHER_SECTIONS = ("sensors",)
"""Sections of a rig's parameter file that are not model parameters (the accelerometers' mounts and delays:
:mod:`pantomon_core.io.sensors`)."""
_POSITIVE = ("m_p", "m_s", "k_p", "k_s")
_NON_NEGATIVE = ("c_p", "c_s")


@dataclass(frozen=True)
class PantographParams:
    """Parameters of the lumped model ``M q'' + C q' + K q = f``, ``q = (x_p, x_s)``.

    Attributes:
        m_p: frame equivalent mass, kg.
        m_s: suspended (pan-head) mass, kg.
        k_p: principal suspension stiffness, frame to ground, N/m.
        k_s: pan-head suspension stiffness (both springs), frame to head, N/m.
        c_p: principal dashpot damping, frame to ground, N s/m.
        c_s: pan-head damping, frame to head, N s/m (0 in the paper).
    """

    m_p: float = 8.0621
    m_s: float = 15.0
    k_p: float = 256.99
    k_s: float = 3242.0
    c_p: float = 52.81
    c_s: float = 0.0

    def __post_init__(self) -> None:
        for name in _POSITIVE + _NON_NEGATIVE:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"parameter {name} ({_FIELD_DOC[name]}) must be a number, got {value!r}")
            try:
                finite = math.isfinite(value)
            except OverflowError:
                finite = False
            if not finite:
                raise ParameterError(f"parameter {name} ({_FIELD_DOC[name]}) must be finite, got {value!r}")
            if name in _POSITIVE and value <= 0.0:
                raise ParameterError(f"parameter {name} ({_FIELD_DOC[name]}) must be positive, got {value!r}")
            if name in _NON_NEGATIVE and value < 0.0:
                raise ParameterError(
                    f"parameter {name} ({_FIELD_DOC[name]}) must not be negative, got {value!r}"
                )
            object.__setattr__(self, name, float(value))

    def replace(self, **changes: float) -> PantographParams:
        """A copy with some fields changed (validated like the original)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """The parameters as a plain mapping (the file format)."""
        return {f.name: float(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def from_mapping(cls, data: Any, source: str = "parameters") -> PantographParams:
        """Parameters from a mapping of field names to numbers; unknown keys are refused."""
        if not isinstance(data, dict):
            raise ParameterError(f"{source}: expected a mapping of parameter names to numbers")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(str(k) for k in data if k not in known)
        if unknown:
            raise ParameterError(
                f"{source}: unknown parameter(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}"
            )
        try:
            return cls(**data)
        except ParameterError as exc:
            raise ParameterError(f"{source}: {exc}") from exc


def load_params(path: str | Path) -> PantographParams:
    """Load a parameter set from a YAML or JSON file.

    Raises:
        ParameterError: the file is missing, unparsable, or holds an invalid value (the message names
            the field).
    """
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError(f"cannot read parameter file {file}: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise ParameterError(f"parameter file {file} is not UTF-8 text") from exc
    import yaml  # here: the analysis of a bag with the paper's parameters does not read YAML

    try:
        data = json.loads(text) if file.suffix.lower() == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError, ValueError, RecursionError) as exc:
        kind = file.suffix[1:] or "YAML"
        raise ParameterError(f"parameter file {file} is not valid {kind}: {exc}") from exc
    if data is None:
        data = {}
    if isinstance(data, dict):
        data = {k: v for k, v in data.items() if k not in OTHER_SECTIONS}
    return PantographParams.from_mapping(data, source=f"parameter file {file}")


def save_params(params: PantographParams, path: str | Path) -> None:
    """Write a parameter set as YAML (or JSON when the name ends in .json)."""
    file = Path(path)
    data = params.as_dict()
    if file.suffix.lower() == ".json":
        file.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    else:
        import yaml

        file.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
