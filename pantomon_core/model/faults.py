"""The fault library: what a damaged pantograph looks like in the lumped model.

Each fault has a severity, a fraction. Linear faults change the parameters; the two nonlinear
faults (hinge friction, pan-head free play) add forces the linear model cannot show. Faults compose:
linear ones multiply onto the parameters in order, nonlinear ones add up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from pantomon_core.errors import ParameterError
from pantomon_core.model.constants import REFERENCE_DISPLACEMENT_M
from pantomon_core.model.params import PantographParams


class FaultKind(StrEnum):
    """Kinds of fault, and what their severity means.

    - ``dashpot_leak``: c_p reduced by the fraction (0..1).
    - ``principal_spring_loss``: k_p reduced by the fraction (0..1, 1 excluded).
    - ``head_spring_loss``: k_s reduced by the fraction (0.5 = one of the two springs broken).
    - ``head_mass_change``: m_s changed by the signed fraction (> -1), e.g. worn or replaced strips.
    - ``hinge_friction``: dry (Coulomb) friction in the frame hinges, force = severity * k_p * 0.02 m
      (severity 1: friction equal to the principal spring force at the paper's preload).
    - ``head_free_play``: free play in the pan-head guide, a dead band of half-width severity * 0.02 m
      in the pan-head suspension.
    """

    DASHPOT_LEAK = "dashpot_leak"
    PRINCIPAL_SPRING_LOSS = "principal_spring_loss"
    HEAD_SPRING_LOSS = "head_spring_loss"
    HEAD_MASS_CHANGE = "head_mass_change"
    HINGE_FRICTION = "hinge_friction"
    HEAD_FREE_PLAY = "head_free_play"

    @property
    def is_linear(self) -> bool:
        return self not in (FaultKind.HINGE_FRICTION, FaultKind.HEAD_FREE_PLAY)


@dataclass(frozen=True)
class Fault:
    """A fault of a kind with a severity (a fraction; see :class:`FaultKind`)."""

    kind: FaultKind
    severity: float

    def __post_init__(self) -> None:
        if not isinstance(self.kind, FaultKind):
            object.__setattr__(self, "kind", parse_fault_kind(str(self.kind)))
        s = self.severity
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not math.isfinite(s):
            raise ParameterError(f"fault {self.kind.value}: severity must be a finite number, got {s!r}")
        object.__setattr__(self, "severity", float(s))
        if self.kind is FaultKind.HEAD_MASS_CHANGE:
            if s <= -1.0:
                raise ParameterError(f"fault head_mass_change: severity must be > -1, got {s!r}")
        elif not 0.0 <= s <= 1.0:
            raise ParameterError(f"fault {self.kind.value}: severity must be a fraction in [0, 1], got {s!r}")

    @classmethod
    def parse(cls, text: str) -> Fault:
        """A fault from ``KIND=SEVERITY``, e.g. ``dashpot_leak=0.9``."""
        kind, sep, value = text.partition("=")
        if not sep:
            raise ParameterError(f"fault {text!r}: expected KIND=SEVERITY, e.g. dashpot_leak=0.9")
        try:
            severity = float(value)
        except ValueError as exc:
            raise ParameterError(f"fault {text!r}: severity {value!r} is not a number") from exc
        return cls(parse_fault_kind(kind.strip()), severity)

    def __str__(self) -> str:
        return f"{self.kind.value}={self.severity:g}"


def parse_fault_kind(name: str) -> FaultKind:
    """The fault kind called ``name``; an unknown name is refused with the list of known ones."""
    try:
        return FaultKind(name)
    except ValueError as exc:
        raise ParameterError(
            f"unknown fault kind {name!r}; known: {', '.join(k.value for k in FaultKind)}"
        ) from exc


@dataclass(frozen=True)
class PlantModel:
    """A (possibly faulty) pantograph: linear parameters plus the nonlinear fault forces.

    Attributes:
        params: the linear parameters after linear faults.
        hinge_friction_n: Coulomb friction force on the frame DOF, N (0: none).
        head_free_play_m: half-width of the dead band in the pan-head suspension, m (0: none).
        faults: the faults that made it.
    """

    params: PantographParams
    hinge_friction_n: float = 0.0
    head_free_play_m: float = 0.0
    faults: tuple[Fault, ...] = ()

    @property
    def is_linear(self) -> bool:
        return self.hinge_friction_n == 0.0 and self.head_free_play_m == 0.0


def apply_faults(params: PantographParams, faults: tuple[Fault, ...] | list[Fault] = ()) -> PlantModel:
    """The plant a healthy parameter set becomes with the faults applied.

    Raises:
        ParameterError: the faults lead to an invalid parameter (e.g. k_p reduced to zero).
    """
    p = params
    friction = 0.0
    play = 0.0
    for fault in faults:
        s = fault.severity
        try:
            if fault.kind is FaultKind.DASHPOT_LEAK:
                p = p.replace(c_p=p.c_p * (1.0 - s))
            elif fault.kind is FaultKind.PRINCIPAL_SPRING_LOSS:
                p = p.replace(k_p=p.k_p * (1.0 - s))
            elif fault.kind is FaultKind.HEAD_SPRING_LOSS:
                p = p.replace(k_s=p.k_s * (1.0 - s))
            elif fault.kind is FaultKind.HEAD_MASS_CHANGE:
                p = p.replace(m_s=p.m_s * (1.0 + s))
            elif fault.kind is FaultKind.HINGE_FRICTION:
                friction += s * params.k_p * REFERENCE_DISPLACEMENT_M
            elif fault.kind is FaultKind.HEAD_FREE_PLAY:
                play += s * REFERENCE_DISPLACEMENT_M
        except ParameterError as exc:
            raise ParameterError(f"fault {fault}: {exc}") from exc
    return PlantModel(params=p, hinge_friction_n=friction, head_free_play_m=play, faults=tuple(faults))
