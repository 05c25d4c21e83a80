"""Typed builders of the live graph's JSON messages (``std_msgs/String``), each checked against its schema in
``msgs_json/`` when it is encoded (:func:`pantomon_core.io.messages.encode`).

A message begins with what happened, so that the first line an operator sees (``ros2 topic echo`` cuts strings
at 128 characters) says it: a verdict message starts with the verdict, the unit (the pantograph's serial, or null),
the test id, then the fault's type and severity (rounded to 1e-4: the first 128 characters hold all five for a
unit id of up to 8 characters and the exciter's test ids); a phase message with the test id, its status and the
sample count; a test event (:func:`pantomon_core.io.messages.test_event`) with the event, the test id and the
unit.
"""

from __future__ import annotations

from typing import Any

from pantomon_core.io import messages
from pantomon_core.live.judging import Judged
from pantomon_core.method.decision import Look
from pantomon_core.method.verdict import FaultEstimate, Verdict

VERDICT_SCHEMA_ID = "pantomon/verdict/1"
PHASE_SCHEMA_ID = "pantomon/phase/1"


def _fault(fault: FaultEstimate | None) -> dict[str, Any] | None:
    if fault is None:
        return None
    return fault.as_dict()


def verdict_message(*, test_id: str, stamp_s: float, status: str, verdict: Verdict, reason: str,
                    fault: FaultEstimate | None, decided_after_s: float | None, baseline: str,
                    samples: int | None = None, analysis_s: float | None = None,
                    analysis: dict[str, Any] | None = None, unit_id: str | None = None,
                    threshold: float | None = None, threshold_of: str = "",
                    decided_release: int | None = None) -> dict[str, Any]:
    """A verdict message (``msgs_json/verdict.schema.json``): ``status`` is ``firm`` (during the test) or
    ``final`` (at its end, the record); ``stamp_s`` ROS time, s; ``unit_id`` the pantograph judged (None: not
    named); ``threshold`` the threshold that decided, on the check ``threshold_of`` (a parameter's fault signature,
    or ``joint``); ``decided_release`` the release ``decided_after_s`` counts from (a test of several releases)."""
    msg: dict[str, Any] = {"verdict": str(verdict), "unit_id": unit_id, "test_id": test_id, "fault": _fault(fault),
                           "status": status,
                           "decided_after_s": decided_after_s,
                           "reason": reason[:2000], "stamp_s": max(0.0, stamp_s), "baseline": baseline,
                           "schema": VERDICT_SCHEMA_ID}
    if threshold is not None and threshold_of:
        msg["threshold"] = {"check": threshold_of, "z": round(float(threshold), 4)}
    if decided_release is not None:
        msg["decided_release"] = int(decided_release)
    if samples is not None:
        msg["samples"] = int(samples)
    if analysis_s is not None:
        msg["analysis_s"] = round(max(0.0, analysis_s), 3)
    if analysis is not None:
        msg["analysis"] = analysis
    return msg


def final_verdict(test_id: str, stamp_s: float, baseline: str, judged: Judged, samples: int,
                  analysis_s: float) -> dict[str, Any]:
    """The end-of-test verdict of a judged test (of its unit; against its unit's history when it was judged so,
    else against ``baseline``)."""
    ident = (judged.analysis or {}).get("identification") or {}
    threshold = ident.get("threshold") if isinstance(ident.get("threshold"), (int, float)) else None
    release = (judged.analysis or {}).get("decided_release")
    return verdict_message(test_id=test_id, stamp_s=stamp_s, status="final", verdict=judged.verdict,
                           reason=judged.reason, fault=judged.fault, decided_after_s=judged.decided_after_s,
                           baseline=(judged.baseline or baseline)[:1000], samples=samples, analysis_s=analysis_s,
                           analysis=judged.analysis, unit_id=judged.unit_id, threshold=threshold,
                           threshold_of=str(ident.get("threshold_of") or ""),
                           decided_release=release if isinstance(release, int) else None)


def firm_verdict(test_id: str, stamp_s: float, baseline: str, firm: Look, unit_id: str | None = None
                 ) -> dict[str, Any]:
    """The verdict published during a test as soon as it is firm (the look that made it firm)."""
    of_release = f" of release {firm.release}" if firm.release > 1 else ""
    return verdict_message(test_id=test_id, stamp_s=stamp_s, status="firm", verdict=firm.verdict,
                           reason=f"{firm.reason} (firm after {firm.after_release_s:.1f} s of response{of_release}; "
                                  "the test goes on)",
                           fault=firm.fault, decided_after_s=firm.after_release_s, baseline=baseline[:1000],
                           unit_id=unit_id, threshold=firm.threshold, threshold_of=firm.threshold_of,
                           decided_release=firm.release if firm.release > 1 else None)


def phase_message(*, test_id: str, stamp_s: float, status: str, samples: int, session: str,
                  body: dict[str, Any] | None = None, reason: str | None = None) -> dict[str, Any]:
    """A phase-space message (``msgs_json/phase.schema.json``): ``recording`` (a heartbeat), ``final`` (with
    ``body``: the trajectories and reference points) or ``failed`` (with the ``reason``)."""
    msg: dict[str, Any] = {"test_id": test_id, "status": status, "samples": int(samples)}
    if reason is not None:
        msg["reason"] = " ".join(reason.split())[:2000]
    msg |= {"stamp_s": max(0.0, stamp_s), "session": session, "schema": PHASE_SCHEMA_ID}
    if body is not None:
        msg |= body
    return msg


def prepare_schemas(*names: str) -> None:
    """Build the validators of the message kinds ``names`` (``test_event``, ``phase``, ``verdict``) now, and check a
    message of each: the first message of a kind otherwise pays for reading its schema, and the first one refused
    for importing jsonschema and compiling the schema, tenths of a second in a node's callback."""
    samples = {"test_event": lambda: messages.test_event("warm-up", "start", 0.0),
               "phase": lambda: phase_message(test_id="warm-up", stamp_s=0.0, status="recording", samples=0,
                                              session="warm-up"),
               "verdict": lambda: final_verdict("warm-up", 0.0, "warm-up", Judged.unknown("warm-up"), 0, 0.0)}
    for name in names:
        messages.prepare(name)
        messages.decode(name, messages.encode(name, samples[name]()))


__all__ = ["PHASE_SCHEMA_ID", "VERDICT_SCHEMA_ID", "final_verdict", "firm_verdict", "phase_message",
           "prepare_schemas", "verdict_message"]
