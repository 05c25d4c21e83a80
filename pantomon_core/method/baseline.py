"""Baselines: what a healthy pantograph looks like, with the spread healthy ones show.

A baseline holds the healthy mean of the identified parameters (c_p, k_p, k_s, m_s) and their relative
spread across healthy units and tests. From the model (:func:`model_baseline`) the mean is the parameter
set and the spread an assumed unit-to-unit spread (default 2 % on each); from healthy recordings
(:func:`baseline_from_identifications`, ``pantomon baseline``) both are measured. The file (JSON, schema
``msgs_json/baseline.schema.json``) records its provenance and is refused, with the reason, when it does
not fit the recording it is asked to judge.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pantomon_core import __version__
from pantomon_core.errors import BaselineError, MessageError, ParameterError
from pantomon_core.io import messages
from pantomon_core.model.params import FITTED, PantographParams

if TYPE_CHECKING:
    from pantomon_core.method.identification import Identification

SCHEMA_ID = "pantomon/baseline/1"
DEFAULT_UNIT_SPREAD = 0.02
DEFAULT_FALSE_ALARM_RATE = 0.01
RATE_TOLERANCE = 0.01


def software_version() -> str:
    """The software version a baseline or verdict records."""
    return __version__


def params_digest(params: PantographParams) -> str:
    """A short hash of a parameter set, to tell whether a baseline was made for it."""
    text = json.dumps(params.as_dict(), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Baseline:
    """A healthy reference with its spread.

    Attributes:
        kind: ``model`` or ``recordings``.
        params: the healthy parameter set (reference responses, identification start).
        param_mean: healthy mean of c_p, k_p, k_s, m_s (SI units).
        param_spread: relative 1-sigma spread of each across healthy units and tests.
        n_recordings: how many healthy recordings the spread comes from (0: assumed, model baseline).
        false_alarm_rate: the stated probability of calling a healthy pantograph faulty.
        rate_hz: the sample rate of the recordings it was made from (None: any).
        topics: the (frame, head) topics of those recordings (None: any).
        features: spread of other features (paper's indices, frequency shifts), for the report.
        provenance: where it comes from: source bags or parameters, software version, date.
    """

    kind: str
    params: PantographParams
    param_mean: dict[str, float]
    param_spread: dict[str, float]
    n_recordings: int = 0
    false_alarm_rate: float = DEFAULT_FALSE_ALARM_RATE
    rate_hz: float | None = None
    topics: tuple[str, str] | None = None
    features: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not 0.0 < self.false_alarm_rate < 0.5:
            raise BaselineError(f"false-alarm rate must be in (0, 0.5), got {self.false_alarm_rate!r}")
        for k in FITTED:
            if k not in self.param_mean or k not in self.param_spread:
                raise BaselineError(f"baseline lacks the healthy mean or spread of {k}")
            if not (math.isfinite(self.param_mean[k]) and self.param_mean[k] > 0):
                raise BaselineError(f"baseline mean of {k} must be positive, got {self.param_mean[k]!r}")
            if not (math.isfinite(self.param_spread[k]) and self.param_spread[k] >= 0):
                raise BaselineError(f"baseline spread of {k} must be >= 0, got {self.param_spread[k]!r}")

    # --- compatibility --------------------------------------------------------------------------------
    def check_fits(self, rate_hz: float | None = None, topics: tuple[str, str] | None = None,
                   params: PantographParams | None = None) -> None:
        """Refuse (:class:`BaselineError`) a recording this baseline was not made for."""
        if rate_hz is not None and self.rate_hz is not None and abs(rate_hz / self.rate_hz - 1) > RATE_TOLERANCE:
            raise BaselineError(f"baseline made from {self.rate_hz:.4g} Hz recordings; this one is at {rate_hz:.4g} Hz")
        if topics is not None and self.topics is not None and tuple(topics) != tuple(self.topics):
            raise BaselineError(f"baseline made from topics {self.topics[0]}, {self.topics[1]}; this recording "
                                f"uses {topics[0]}, {topics[1]}")
        if params is not None and params_digest(params) != params_digest(self.params):
            raise BaselineError("baseline made for another parameter set (--params differs from the "
                                "baseline's parameters)")

    # --- file -----------------------------------------------------------------------------------------
    def as_dict(self) -> dict[str, Any]:
        return {
            "schema": SCHEMA_ID,
            "kind": self.kind,
            "params": self.params.as_dict(),
            "params_digest": params_digest(self.params),
            "param_mean": dict(self.param_mean),
            "param_spread": dict(self.param_spread),
            "n_recordings": self.n_recordings,
            "false_alarm_rate": self.false_alarm_rate,
            "rate_hz": self.rate_hz,
            "topics": list(self.topics) if self.topics else None,
            "features": self.features,
            "provenance": self.provenance,
        }

    def summary(self) -> dict[str, Any]:
        """What a verdict quotes of its baseline."""
        return {"kind": self.kind, "n_recordings": self.n_recordings, "false_alarm_rate": self.false_alarm_rate,
                "param_spread": dict(self.param_spread), "provenance": self.provenance}

    def save(self, path: str | Path) -> None:
        data = self.as_dict()
        messages.validate("baseline", data)
        Path(path).write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")


def load_baseline(path: str | Path) -> Baseline:
    """Read a baseline file; a missing, corrupt or invalid one is refused with the reason."""
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        raise BaselineError(f"cannot read baseline {file}: {exc.strerror or exc}") from None
    try:
        data = messages.decode("baseline", text)
    except MessageError as exc:
        raise BaselineError(f"baseline {file} is corrupt: {exc}") from None
    try:
        params = PantographParams.from_mapping(data["params"], source=f"baseline {file}")
    except ParameterError as exc:
        raise BaselineError(str(exc)) from None
    if data.get("params_digest") not in (None, params_digest(params)):
        raise BaselineError(f"baseline {file} is corrupt: its parameters do not match their digest")
    topics = data.get("topics")
    return Baseline(
        kind=data["kind"], params=params, param_mean={k: float(v) for k, v in data["param_mean"].items()},
        param_spread={k: float(v) for k, v in data["param_spread"].items()}, n_recordings=int(data["n_recordings"]),
        false_alarm_rate=float(data["false_alarm_rate"]), rate_hz=data.get("rate_hz"),
        topics=(str(topics[0]), str(topics[1])) if topics else None, features=data.get("features") or {},
        provenance=data.get("provenance") or {},
    )


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()


def model_baseline(params: PantographParams | None = None, unit_spread: float = DEFAULT_UNIT_SPREAD,
                   false_alarm_rate: float = DEFAULT_FALSE_ALARM_RATE, params_source: str = "default") -> Baseline:
    """A baseline from the model: the parameter set as healthy mean, an assumed relative unit spread."""
    p = params or PantographParams()
    return Baseline(
        kind="model", params=p, param_mean={k: getattr(p, k) for k in FITTED},
        param_spread={k: unit_spread for k in FITTED}, n_recordings=0, false_alarm_rate=false_alarm_rate,
        provenance={"source": "model", "params": params_source, "assumed_unit_spread": unit_spread,
                    "software_version": software_version(), "created": _now()},
    )


def baseline_from_identifications(idents: Sequence[Identification], params: PantographParams,
                                  sources: Sequence[str], rate_hz: float, topics: tuple[str, str],
                                  features: dict[str, Any] | None = None,
                                  false_alarm_rate: float = DEFAULT_FALSE_ALARM_RATE,
                                  min_spread: float = 0.0) -> Baseline:
    """A baseline from the identified parameters of healthy recordings (at least 3)."""
    if len(idents) < 3:
        raise BaselineError(f"a baseline needs at least 3 healthy recordings, got {len(idents)}")
    values = np.array([[getattr(i.params, k) for k in FITTED] for i in idents])
    mean = values.mean(axis=0)
    spread = np.maximum(values.std(axis=0, ddof=1) / mean, min_spread)
    return Baseline(
        kind="recordings", params=params, param_mean={k: float(v) for k, v in zip(FITTED, mean, strict=True)},
        param_spread={k: float(v) for k, v in zip(FITTED, spread, strict=True)}, n_recordings=len(idents),
        false_alarm_rate=false_alarm_rate, rate_hz=rate_hz, topics=topics, features=features or {},
        provenance={"source": "recordings", "bags": list(sources), "software_version": software_version(),
                    "created": _now()},
    )
