"""The words of a judgement, light to import (no numerical libraries): the verdicts, the fault estimate and the
components a fault type names."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class Verdict(StrEnum):
    """What a test says about the pantograph (the values are the words on the wire and in files)."""

    HEALTHY = "HEALTHY"
    DEGRADED = "DEGRADED"
    FAULTY = "FAULTY"
    UNKNOWN = "UNKNOWN"


COMPONENT = {"dashpot_leak": "principal suspension: dashpot", "principal_spring_loss": "principal suspension: spring",
             "head_spring_loss": "pan-head suspension: springs", "head_mass_change": "pan head: mass (strips)",
             "nonlinear": "hinges or pan-head guide (friction / free play)"}


@dataclass(frozen=True)
class FaultEstimate:
    """The faulty component and how badly.

    Attributes:
        type: dashpot_leak, principal_spring_loss, head_spring_loss, head_mass_change or nonlinear.
        severity: the fraction (loss for the first three, signed change for the mass); None for nonlinear.
        uncertainty: 95 % half-width of the severity (healthy spread and this test's noise); None for
            nonlinear.
    """

    type: str
    severity: float | None
    uncertainty: float | None

    def as_dict(self) -> dict[str, object]:
        """As the JSON results carry it: severity and uncertainty rounded to 1e-4 (0.01 %, far below any test's
        uncertainty), so that a message's first line holds them."""
        return {"type": self.type, "severity": None if self.severity is None else round(self.severity, 4),
                "uncertainty": None if self.uncertainty is None else round(self.uncertainty, 4),
                "component": COMPONENT[self.type]}


VerdictKey = tuple[Verdict, str | None]
"""A verdict with its fault type: what two judgements must share to agree."""
