"""A unit's history from the fleet store, for a person: a table of its tests, its drift, and a figure of each
identified parameter over time with its healthy band (``pantomon history``, ``pantomon report --db``).

The healthy band is where a healthy test of the unit falls with 95 % probability, judged against the baseline its
next test is judged against (its own history once it has enough healthy tests, else the fleet's): the baseline's
mean +- 2 sigma, sigma the baseline's relative spread and a test's own identification noise (the median of its
healthy tests') together.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import math
import tempfile
from collections.abc import Sequence
from pathlib import Path

from pantomon_core.io.fleet import TestRecord
from pantomon_core.method.fleet_judgement import UnitBaseline
from pantomon_core.method.history import TrendResult
from pantomon_core.method.verdict import Verdict
from pantomon_core.model.params import FITTED
from pantomon_core.report.text import severity_text, verdict_style

BAND_SIGMAS = 2.0
"""Half-width of the healthy band drawn, in the baseline's relative spread (1-sigma)."""
PARAM_UNITS = {"c_p": "N s/m", "k_p": "N/m", "k_s": "N/m", "m_s": "kg"}
_STYLE_COLOUR = {"ok": "#2e7d32", "warn": "#b26a00", "bad": "#c62828", "unknown": "#757575"}


def verdict_colour(verdict: str) -> str:
    """The report's colour of a verdict word (grey for anything else)."""
    style = verdict_style(Verdict(verdict)) if verdict in Verdict.__members__ else "unknown"
    return _STYLE_COLOUR[style]


def band(baseline: UnitBaseline, records: Sequence[TestRecord] = ()) -> dict[str, tuple[float, float, float]]:
    """Each parameter's healthy band (see the module docstring): (low, mean, high), SI units."""
    b = baseline.baseline
    out = {}
    for k in FITTED:
        noise = sorted(r.sigmas[k] for r in records if r.healthy and k in r.sigmas)
        test = noise[len(noise) // 2] if noise else 0.0
        half = BAND_SIGMAS * math.hypot(b.param_spread[k], test)
        out[k] = (b.param_mean[k] * (1 - half), b.param_mean[k], b.param_mean[k] * (1 + half))
    return out


def trend_line(trend: TrendResult | None, healthy: int) -> str:
    """The drift in words."""
    if trend is None:
        return f"no drift found over its {healthy} healthy test(s)"
    return f"drift: {trend.describe()}: a {trend.fault_type} under way"


def table_rows(records: Sequence[TestRecord]) -> list[list[str]]:
    """One row per test: time, test id, verdict, fault, severity, the four parameters, baseline kind."""
    rows = []
    for r in records:
        fault = r.fault()
        rows.append([r.started, r.test_id, r.verdict, fault["type"] if fault else "-",
                     severity_text(fault, plus_minus="±") or "-",
                     *(f"{r.params[k]:.5g}" if k in r.params else "-" for k in FITTED), r.baseline_kind or "-"])
    return rows


TABLE_HEADER = ["time", "test_id", "verdict", "fault", "severity",
                *(f"{k} ({PARAM_UNITS[k]})" for k in FITTED), "baseline"]


def plot_history(records: Sequence[TestRecord], baseline: UnitBaseline, out: str | Path, title: str = "") -> Path:
    """A PNG of each identified parameter over the tests' times (markers coloured by verdict, error bars +- 1
    sigma of the test) with the healthy band (see the module docstring)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(out)
    bands = band(baseline, records)
    fig, axes = plt.subplots(len(FITTED), 1, figsize=(11, 2.3 * len(FITTED) + 0.8), sharex=True)
    times = [_dt.datetime.fromtimestamp(r.started_s, _dt.UTC) for r in records]
    what = (f"own history, {baseline.tests} healthy tests" if baseline.unit_history else "fleet baseline")
    for ax, k in zip(axes, FITTED, strict=True):
        low, mean, high = bands[k]
        if times:
            span = [min(times), max(times)]
            ax.fill_between(span, [low, low], [high, high], color="#2e7d32", alpha=0.12, lw=0,
                            label=f"healthy band ({what}; mean ± {BAND_SIGMAS:g} σ, a test's noise included)")
            ax.plot(span, [mean, mean], color="#2e7d32", lw=1, ls="--")
        for r, t in zip(records, times, strict=True):
            if k not in r.params:
                continue
            sigma = r.params[k] * r.sigmas.get(k, 0.0)
            ax.errorbar([t], [r.params[k]], yerr=[sigma], fmt="o", ms=5, color=verdict_colour(r.verdict),
                        mfc=verdict_colour(r.verdict) if r.healthy else "white", capsize=2)
        ax.set_ylabel(f"{k} ({PARAM_UNITS[k]})")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper left", fontsize=8)
    axes[-1].set_xlabel("test start (UTC)")
    fig.suptitle(title or "unit history")
    fig.autofmt_xdate()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def history_png(records: Sequence[TestRecord], baseline: UnitBaseline, title: str = "") -> bytes:
    """:func:`plot_history` as PNG bytes."""
    with tempfile.TemporaryDirectory() as tmp:
        return plot_history(records, baseline, Path(tmp) / "history.png", title).read_bytes()


def history_section(unit_id: str, records: Sequence[TestRecord], baseline: UnitBaseline,
                    trend: TrendResult | None, png: bytes | None) -> str:
    """The HTML section of a unit's history in the depot report."""
    e = html.escape
    healthy = sum(1 for r in records if r.healthy)
    head = "".join(f"<th>{e(h)}</th>" for h in TABLE_HEADER)
    body = "".join(
        "<tr>" + "".join(f'<td class="{verdict_style(Verdict(c))}">{e(c)}</td>' if i == 2 and c in Verdict.__members__
                         else f"<td>{e(c)}</td>" for i, c in enumerate(row)) + "</tr>"
        for row in table_rows(records))
    parts = [f'<section id="unit-{e(unit_id)}"><h2>Unit {e(unit_id)}: its history</h2>',
             f"<p>{len(records)} test(s) in the fleet store, {healthy} HEALTHY; {e(trend_line(trend, healthy))}. "
             f"Next test judged against: {e(baseline.description)}.</p>",
             f'<table class="num"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>']
    if png:
        data = base64.b64encode(png).decode("ascii")
        parts.append(f'<img alt="parameters of unit {e(unit_id)} over time" src="data:image/png;base64,{data}">')
    return "".join(parts) + "</section>"


__all__ = ["BAND_SIGMAS", "TABLE_HEADER", "band", "history_png", "history_section", "plot_history", "table_rows",
           "trend_line", "verdict_colour"]
