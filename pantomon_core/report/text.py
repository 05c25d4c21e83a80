"""The words a person reads about a verdict, written once for the command line, the demo and the HTML report."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, assert_never

from pantomon_core.method.verdict import Verdict

NO_FAULT = "no fault"


def _number(x: object) -> float | None:
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) else None


def severity_text(fault: Mapping[str, Any] | None, plus_minus: str = "+-") -> str:
    """``90.0 % +- 3.9 %`` (the severity as a percentage, with its 95 % uncertainty); empty when there is none."""
    if not fault:
        return ""
    sev = _number(fault.get("severity"))
    if sev is None:
        return ""
    text = f"{100 * sev:.1f} %"
    unc = _number(fault.get("uncertainty"))
    if unc is not None:
        text += f" {plus_minus} {100 * unc:.1f} %"
    return text


def fault_text(fault: Mapping[str, Any] | None) -> str:
    """``dashpot_leak 90.0 % +- 3.9 %``, ``nonlinear``, or ``no fault`` (a verdict message's or a result's
    ``fault``)."""
    if not fault:
        return NO_FAULT
    severity = severity_text(fault)
    return f"{fault.get('type')}" + (f" {severity}" if severity else "")


def verdict_style(verdict: Verdict) -> str:
    """The report's colour class of a verdict: ``ok`` (green), ``warn`` (amber), ``bad`` (red), ``unknown`` (grey)."""
    match verdict:
        case Verdict.HEALTHY:
            return "ok"
        case Verdict.DEGRADED:
            return "warn"
        case Verdict.FAULTY:
            return "bad"
        case Verdict.UNKNOWN:
            return "unknown"
        case _:
            assert_never(verdict)


__all__ = ["NO_FAULT", "fault_text", "severity_text", "verdict_style"]
