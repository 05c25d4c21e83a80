"""The words of a judgement, light to import (no numerical libraries).

The verdicts, the fault estimate and the components a fault type names.
"""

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

    Parameters
    ----------
    type : str
        The fault type: dashpot_leak, principal_spring_loss, head_spring_loss, head_mass_change or nonlinear (a
        key of :data:`COMPONENT`).
    severity : float or None
        The fraction (loss for the first three, signed change for the mass); None for nonlinear.
    uncertainty : float or None
        95 % half-width of the severity (healthy spread and this test's noise); None for nonlinear.
    """

    type: str
    severity: float | None
    uncertainty: float | None

    def as_dict(self) -> dict[str, object]:
        """The estimate as the JSON results carry it.

        Returns
        -------
        dict of str to object
            ``type``, ``severity`` and ``uncertainty`` (None where the estimate has none) and ``component`` (the
            words of :data:`COMPONENT`).

        Notes
        -----
        Severity and uncertainty are rounded to 1e-4 (0.01 %, far below any test's uncertainty), so that a
        message's first line holds them.

        Examples
        --------
        >>> FaultEstimate("dashpot_leak", 0.312345, 0.04).as_dict()
        {'type': 'dashpot_leak', 'severity': 0.3123, 'uncertainty': 0.04, 'component': 'principal suspension: dashpot'}
        """
        return {"type": self.type, "severity": None if self.severity is None else round(self.severity, 4),
                "uncertainty": None if self.uncertainty is None else round(self.uncertainty, 4),
                "component": COMPONENT[self.type]}


VerdictKey = tuple[Verdict, str | None]
"""A verdict with its fault type: what two judgements must share to agree."""
