"""A unit's earlier tests from the fleet store, as the console's page shows them: each test's verdict and fault,
its identified parameters against the healthy band, and the drift of its healthy tests, by the same calls as
``pantomon history`` (:func:`pantomon_core.method.fleet_judgement.unit_baseline`, ``unit_trend``, and
:func:`pantomon_core.report.history_view.band`). Read in the console's worker thread, never in a callback.
"""

from __future__ import annotations

import math
from typing import Any

from pantomon_core.errors import PantomonError
from pantomon_core.io.fleet import open_store, redact
from pantomon_core.method.baseline import Baseline
from pantomon_core.method.fleet_judgement import unit_baseline, unit_trend
from pantomon_core.model.params import FITTED
from pantomon_core.report.history_view import PARAM_UNITS, band, trend_line
from pantomon_core.report.text import severity_text

MAX_TESTS = 50
"""The newest tests shown (the band and the drift come from all of them)."""


def unit_history(location: str, unit_id: str, prior: Baseline, prior_description: str, min_history: int
                 ) -> dict[str, Any]:
    """The page's history of ``unit_id`` in the store at ``location`` (never created here), or the reason it could
    not be read (``error``)."""
    where = redact(location)
    try:
        with open_store(location, create=False) as store:
            records = store.history(unit_id)
            healthy = store.healthy_history(unit_id)
            nxt = unit_baseline(store, unit_id, math.inf, prior, prior_description, min_history)
        trend = unit_trend(healthy)
    except PantomonError as exc:
        return {"unit_id": unit_id, "store": where, "error": " ".join(str(exc).split())}
    bands = band(nxt, records)
    tests = []
    for r in records[-MAX_TESTS:]:
        fault = r.fault()
        params = {k: {"value": r.params[k], "sigma": r.sigmas.get(k),
                      "in_band": bands[k][0] <= r.params[k] <= bands[k][2]} for k in FITTED if k in r.params}
        tests.append({"test_id": r.test_id, "time": r.started, "verdict": r.verdict, "reason": r.reason,
                      "fault": fault["type"] if fault else None, "severity": severity_text(fault, "±"),
                      "params": params})
    return {"unit_id": unit_id, "store": where, "tests": tests, "count": len(records), "healthy": len(healthy),
            "band": {k: list(bands[k]) for k in FITTED}, "units": dict(PARAM_UNITS),
            "drift": trend_line(trend, len(healthy)), "drifting": trend is not None,
            "next_baseline": nxt.description}


__all__ = ["MAX_TESTS", "unit_history"]
