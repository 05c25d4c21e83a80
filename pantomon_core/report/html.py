"""The depot report: one self-contained HTML file for a set of judged tests.

Per test: the verdict and its reason, the fault found (component, severity), when the verdict became firm,
the paper's figures (time histories and phase plots with the reference points, :func:`plot_analysis`,
embedded as base64 PNG), the index table (pair distances against the healthy reference's, discrepancy, and
the healthy spread of the baseline's recordings when known), the frequency-shift comparison, the
identified parameters against the baseline, and the baseline's provenance. No scripts, no external
resources: the file can be filed, mailed and opened anywhere.

The tables are built from ``AnalysisResult.as_dict()`` (the JSON of ``pantomon analyse --json``); only the
figure needs the result object itself (:func:`report_entry`).
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import math
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pantomon_core import __version__
from pantomon_core.method.analysis import AnalysisResult
from pantomon_core.method.phase_plot import label_symbol
from pantomon_core.method.verdict import Verdict
from pantomon_core.report.text import severity_text, verdict_style

MAX_PAIRS = 8
_PARAM_UNITS = {"c_p": "N s/m", "k_p": "N/m", "k_s": "N/m", "m_s": "kg", "m_p": "kg", "c_s": "N s/m"}


@dataclass(frozen=True)
class ReportEntry:
    """One test in the report: its bag, ``AnalysisResult.as_dict()`` (None: the bag could not be judged,
    see ``error``) and the figure (PNG bytes)."""

    bag: str
    result: dict[str, Any] | None
    figure_png: bytes | None = None
    error: str | None = None


def figure_png(result: AnalysisResult, title: str = "") -> bytes:
    """The paper's figures of one result (:func:`pantomon_core.report.plots.plot_analysis`) as PNG bytes."""
    from pantomon_core.report.plots import plot_analysis

    with tempfile.TemporaryDirectory() as tmp:
        path = plot_analysis(result, Path(tmp) / "figure.png", title=title)
        return path.read_bytes()


def report_entry(result: AnalysisResult, bag: str | None = None) -> ReportEntry:
    """A report entry from a result (the figure drawn now)."""
    name = bag if bag is not None else result.source
    return ReportEntry(name, result.as_dict(), figure_png(result, title=name))


# --- formatting -------------------------------------------------------------------------------------------
def _e(x: object) -> str:
    return html.escape(str(x), quote=True)


def _num(x: object, fmt: str = ".4g", scale: float = 1.0, none: str = "–") -> str:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(float(x)):
        return none
    return format(float(x) * scale, fmt)


def _pair_labels(points: list[dict[str, Any]], n: int) -> list[str]:
    labels = [label_symbol(str(p.get("label", ""))) for p in points]
    out = []
    for k in range(n):
        if 2 * k + 1 < len(labels):
            out.append(f"{labels[2 * k]}–{labels[2 * k + 1]}")
        else:
            out.append(f"pair {k + 1}")
    return out


Cell = str | tuple[str, str]
"""A table cell: HTML, or (HTML, CSS class)."""


def _cell(c: Cell) -> str:
    return f'<td class="{c[1]}">{c[0]}</td>' if isinstance(c, tuple) else f"<td>{c}</td>"


def _table(header: Sequence[str], rows: Sequence[Sequence[Cell]], cls: str = "") -> str:
    head = "".join(f"<th>{h}</th>" for h in header)
    body = "".join("<tr>" + "".join(_cell(c) for c in r) + "</tr>" for r in rows)
    return f'<table class="{cls}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _index_table(d: dict[str, Any], dof: str, features: dict[str, Any]) -> str:
    dd = d.get("dofs", {}).get(dof)
    if not dd:
        return f"<p>No reference points on the {dof} DOF.</p>"
    meas = dd.get("pair_distances_m") or []
    ref = dd.get("reference_pair_distances_m") or []
    disc = dd.get("discrepancy_percent") or []
    spread = features.get(f"{dof}_discrepancy_percent") or {}
    s_mean, s_std = spread.get("mean") or [], spread.get("std") or []
    n = min(max(len(meas), len(ref)), MAX_PAIRS)
    labels = _pair_labels(dd.get("reference_points") or [], n)
    rows = []
    for k in range(n):
        healthy = (f"{_num(s_mean[k], '.1f')} ± {_num(s_std[k], '.1f')}" if k < len(s_mean) and k < len(s_std)
                   else "–")
        rows.append([_e(labels[k]), _num(meas[k] if k < len(meas) else None, ".3f", 1e3),
                     _num(ref[k] if k < len(ref) else None, ".3f", 1e3),
                     _num(disc[k] if k < len(disc) else None, ".1f"), healthy])
    header = ["pair", "distance (mm)", "healthy reference (mm)", "discrepancy (%)",
              "healthy recordings' discrepancy (%)"]
    more = max(len(meas), len(ref)) - n
    note = f"<p class='small'>{more} later pairs not shown.</p>" if more > 0 else ""
    return _table(header, rows, "num") + note


def _frequency_table(d: dict[str, Any], features: dict[str, Any]) -> str:
    modes = d.get("frequency_shift") or []
    if not modes:
        return "<p>The damped frequencies could not be identified from this response.</p>"
    spread = features.get("frequency_shift_percent") or {}
    s_mean, s_std = spread.get("mean") or [], spread.get("std") or []
    rows = []
    for k, m in enumerate(modes):
        healthy = (f"{_num(s_mean[k], '+.2f')} ± {_num(s_std[k], '.2f')}" if k < len(s_mean) and k < len(s_std)
                   else "–")
        rows.append([str(k + 1), _num(m.get("damped_frequency_hz"), ".4f"),
                     _num(m.get("reference_damped_frequency_hz"), ".4f"), _num(m.get("shift_percent"), "+.2f"),
                     healthy, _num(m.get("damping_ratio"), ".4f"), _num(m.get("reference_damping_ratio"), ".4f")])
    return _table(["mode", "f_d identified (Hz)", "f_d healthy (Hz)", "shift (%)",
                   "healthy recordings' shift (%)", "ζ identified", "ζ healthy"], rows, "num")


def _identification_table(d: dict[str, Any]) -> str:
    ident = d.get("identification")
    if not isinstance(ident, dict):
        return ""
    params = ident.get("params") or {}
    rel = ident.get("relative_std") or {}
    z = ident.get("z") or {}
    base = (d.get("baseline") or {})
    spread = base.get("param_spread") or {}
    limits = ident.get("thresholds") or {}
    rows: list[list[Cell]] = [[_e(k), _num(v, ".5g"), _e(_PARAM_UNITS.get(k, "")), _num(rel.get(k), ".2f", 100),
             _num(spread.get(k), ".2f", 100), _num(z.get(k), "+.2f"), _num(limits.get(k), ".2f")]
                              for k, v in params.items()]
    thr = ident.get("threshold")
    check = ident.get("threshold_of") or ""
    decided = (f"the threshold that decided: |z| &gt; {_num(thr, '.2f')} on {_e(check)}" if check else
               f"threshold |z| &gt; {_num(thr, '.2f')}")
    if limits.get("joint") is not None:
        decided += f"; the joint check at the normal-equivalent |z| {_num(limits.get('joint'), '.2f')}"
    releases = ident.get("releases")
    window = (f"{_e(releases)} releases fitted together; the first's window {_num(ident.get('window_s'), '.1f')} s"
              if releases else f"fit window {_num(ident.get('window_s'), '.1f')} s")
    caption = (f"<p class='small'>Each fault signature has its own threshold (the same 95 % detectable change for "
               f"every fault kind at the stated false-alarm rate); {decided}; {window} after the release.</p>")
    return _table(["parameter", "identified", "unit", "± (this test, %)", "healthy spread (%)", "z",
                   "threshold |z|"], rows, "num") + caption


def _provenance(d: dict[str, Any]) -> str:
    base = d.get("baseline")
    if not isinstance(base, dict):
        return "<p>model, default parameters</p>"
    prov = base.get("provenance") or {}
    rows: list[list[Cell]] = [["kind", _e(base.get("kind", "?"))],
            ["healthy recordings", _e(base.get("n_recordings", 0))],
            ["stated false-alarm rate", _num(base.get("false_alarm_rate"), ".3g")]]
    for k, v in prov.items():
        value = "<br>".join(_e(x) for x in v) if isinstance(v, list) else _e(v)
        rows.append([_e(k.replace("_", " ")), value])
    return _table(["", ""], rows, "kv")


def _test_facts(d: dict[str, Any]) -> str:
    t = d.get("test")
    if not isinstance(t, dict):
        return ""
    x0 = t.get("initial_displacement_m") or []
    noise = t.get("noise_std_mps2") or []
    rows: list[list[Cell]] = [["sample rate", f"{_num(t.get('rate_hz'), '.4g')} Hz"],
            ["release", f"{_num(t.get('release_s'), '.3f')} s ("
                        f"{'detected in the data' if t.get('release_detected') else 'from the test event'})"],
            ["hold before the release", f"{_num(t.get('hold_s'), '.2f')} s"],
            ["settled after", f"{_num(t.get('settle_s'), '.1f')} s"],
            ["initial displacement (frame, head)", ", ".join(f"{_num(x, '.2f', 1e3)} mm" for x in x0)],
            ["accelerometer noise (frame, head)", ", ".join(f"{_num(x, '.2g')} m/s²" for x in noise)]]
    releases = d.get("releases") or []
    if releases:  # a test of several releases: the facts above are its first release's
        used = [r for r in releases if isinstance(r, dict) and r.get("used")]
        rows.insert(0, ["releases", f"{len(used)} of {len(releases)} judged together (the rows below: the first)"])
        for r in releases:
            if isinstance(r, dict) and not r.get("used"):
                rows.append([f"release {_e(r.get('release'))}", f"left out: {_e(r.get('note'))}"])
    return _table(["", ""], rows, "kv")


def _fault_text(d: dict[str, Any]) -> str:
    f = d.get("fault")
    if not isinstance(f, dict):
        return "none"
    text = f"{_e(f.get('component') or f.get('type'))} (<code>{_e(f.get('type'))}</code>)"
    severity = severity_text(f, plus_minus="±")
    return text + (f", severity {_e(severity)}" if severity else "")


def _verdict_class(verdict: str) -> str:
    """The colour class of a verdict word (anything else, such as a bag not read: grey)."""
    return verdict_style(Verdict(verdict)) if verdict in Verdict.__members__ else "unknown"


def _anchor(i: int) -> str:
    return f"test-{i + 1}"


def _section(i: int, entry: ReportEntry, features: dict[str, Any]) -> str:
    parts = [f'<section id="{_anchor(i)}"><h2>{i + 1}. {_e(entry.bag)}</h2>']
    if entry.result is None:
        parts.append(f'<p class="verdict unknown">ERROR</p><p class="reason">{_e(entry.error or "not judged")}</p>')
        return "".join(parts) + "</section>"
    d = entry.result
    verdict = str(d.get("verdict", "UNKNOWN"))
    parts.append(f'<p class="verdict {_verdict_class(verdict)}" data-verdict="{_e(verdict)}">'
                 f"{_e(verdict)}</p>")
    parts.append(f'<p class="reason">{_e(d.get("reason", ""))}</p>')
    facts: list[list[Cell]] = [["fault", _fault_text(d)],
             ["verdict firm after", f"{_num(d.get('decided_after_s'), '.1f')} s of response"
              if isinstance(d.get("decided_after_s"), (int, float)) else "–"],
             ["paper's index test (discrepancy &gt; 10 %, first 3 pairs)", _e(d.get("phase_plot_verdict") or "–")]]
    parts.append(_table(["", ""], facts, "kv"))
    parts.append("<h3>The test</h3>" + _test_facts(d))
    if entry.figure_png:
        data = base64.b64encode(entry.figure_png).decode("ascii")
        parts.append("<h3>Phase plots and time histories</h3>"
                     f'<img alt="time histories and phase plots of {_e(entry.bag)}" '
                     f'src="data:image/png;base64,{data}">')
    parts.append("<h3>Phase-plot indices against the healthy reference</h3>"
                 "<p class='small'>Distance between the reference points (zero velocity) of each pair in the "
                 "phase plane, against the healthy model's response to the same test; discrepancy "
                 "|d − d<sub>healthy</sub>| / d<sub>healthy</sub> × 100.</p>")
    for dof, name in (("frame", "Frame DOF (x<sub>p</sub>)"), ("head", "Pan-head DOF (x<sub>s</sub>)")):
        parts.append(f"<h4>{name}</h4>" + _index_table(d, dof, features))
    parts.append("<h3>Frequency-shift comparison</h3>" + _frequency_table(d, features))
    ident = _identification_table(d)
    if ident:
        parts.append("<h3>Identified parameters against the baseline</h3>" + ident)
    parts.append("<h3>Baseline</h3>" + _provenance(d))
    return "".join(parts) + "</section>"


_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:2em auto;max-width:72em;
padding:0 1em;color:#222}
h1{font-size:1.6em}h2{border-top:2px solid #ccc;padding-top:.8em;margin-top:2em;font-size:1.3em;
word-break:break-all}h3{font-size:1.1em;margin-top:1.4em}h4{font-size:1em;margin:.8em 0 .3em}
table{border-collapse:collapse;margin:.4em 0}td,th{border:1px solid #ccc;padding:.2em .6em;text-align:left}
table.num td{text-align:right}table.num td:first-child{text-align:left}table.kv thead{display:none}
th{background:#f2f2f2}.verdict{display:inline-block;font-size:1.4em;font-weight:bold;padding:.15em .6em;
border-radius:.3em;color:#fff;margin:.3em 0}.ok{background:#2e7d32}.warn{background:#b26a00}.bad{background:#c62828}
.unknown{background:#757575}.reason{font-size:1.05em}.small{font-size:.85em;color:#555}
img{max-width:100%;border:1px solid #ddd}td.ok,td.warn,td.bad,td.unknown{color:#fff;font-weight:bold}
"""


def render_report(entries: Sequence[ReportEntry], title: str = "pantomon test report",
                  baseline_features: dict[str, Any] | None = None, generated: str | None = None,
                  sections: Sequence[str] = ()) -> str:
    """The report as one HTML document (UTF-8 text); ``sections``: more HTML sections after the summary (the units'
    histories, :func:`pantomon_core.report.history_view.history_section`)."""
    features = baseline_features or {}
    when = generated or _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()
    software = f"pantomon {__version__}"
    rows: list[list[Cell]] = []
    for i, e in enumerate(entries):
        d = e.result or {}
        verdict = str(d.get("verdict", "UNKNOWN")) if e.result is not None else "ERROR"
        f = d.get("fault") if isinstance(d.get("fault"), dict) else None
        sev = f.get("severity") if f else None
        rows.append([f'<a href="#{_anchor(i)}">{_e(e.bag)}</a>', (_e(verdict), _verdict_class(verdict)),
                     _e(f.get("type")) if f else "–",
                     _num(sev, ".1f", 100) + (" %" if isinstance(sev, (int, float)) else ""),
                     _num(d.get("decided_after_s"), ".1f")])
    summary = _table(["bag", "verdict", "fault", "severity", "decided after (s)"], rows, "summary")
    tests = "".join(_section(i, e, features) for i, e in enumerate(entries))
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{_e(title)}</title><style>{_CSS}</style></head><body>"
            f"<h1>{_e(title)}</h1><p class='small'>Generated {_e(when)} by {_e(software)}; {len(entries)} "
            f"test(s). Method: Santamato, Solazzi, Frisoli, dynamic phase plots of a 2-DOF pantograph model.</p>"
            f"<h2 id='summary'>Summary</h2>{summary}{''.join(sections)}{tests}</body></html>\n")


def write_report(entries: Sequence[ReportEntry], out: str | Path, title: str = "pantomon test report",
                 baseline_features: dict[str, Any] | None = None, sections: Sequence[str] = ()) -> Path:
    """Write the report to ``out`` (HTML); return the path."""
    path = Path(out)
    path.write_text(render_report(entries, title, baseline_features, sections=sections), encoding="utf-8")
    return path


__all__ = ["ReportEntry", "figure_png", "render_report", "report_entry", "write_report"]
