"""The paper's figures: time histories of both DOFs and their phase plots with the reference points.

The figure's title (the test and its verdict with the reason, often longer than the figure is wide) is wrapped to
the figure's width, and the layout (matplotlib's constrained layout) leaves room for all its lines. The reference
points' labels (A, B, C, ... on the frame; alpha, beta, ... on the head) are placed one by one where they overlap
no label placed before: the late points of a damped response crowd the origin.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from pantomon_core.method.analysis import AnalysisResult, PhaseAnalysis
from pantomon_core.method.phase_plot import label_symbol

MAX_LABELS = 12
FIGSIZE_IN = (13.0, 9.0)
TITLE_POINTS = 10.0
_CHAR_WIDTH_EM = 0.6
"""A wide character's width in the title font, in ems (DejaVu Sans' widest letters; digits are 0.64)."""
NEAR_OFFSETS_PT = ((4, 5), (4, -13), (-12, 5), (-12, -13))
"""Where the label of a point with no other near it may go, from the point, in points (tried in this order)."""
FAR_OFFSETS_PT = tuple((dx, sign * dy) for dy in (20, 32, 44, 56, 68, 80) for dx in (0, -12, 12, -24, 24)
                       for sign in (1, -1))
"""Where else a label may go, with a line to its point (tried in this order)."""
CROWDED_PX = 16.0
"""A point with another this close (display pixels) has its label on a line."""
MARKER_PX = 3.0
"""A marker's half-width (pixels): no label covers another point's marker."""


def plot_analysis(result: AnalysisResult, out: str | Path, title: str = "") -> Path:
    """Write a PNG of a result: x(t) of both DOFs (measured and healthy reference), and each DOF's phase plot."""
    phase = None
    if result.reconstruction is not None and result.reference is not None:
        phase = PhaseAnalysis(result.reconstruction, result.reference, result.dofs)
    return plot_phase(phase, out, title, f"verdict {result.verdict}: {result.reason}")


def plot_phase(phase: PhaseAnalysis | None, out: str | Path, title: str = "", headline: str = "") -> Path:
    """Write a PNG of a test's phase analysis (None: the ``headline`` alone, why there is none)."""
    path = Path(out)
    fig = phase_figure(phase, title, headline)
    try:
        fig.savefig(path, dpi=90)
    finally:
        plt.close(fig)
    return path


def wrapped_title(text: str, width_in: float = FIGSIZE_IN[0], points: float = TITLE_POINTS) -> str:
    """``text`` broken into lines that fit ``width_in`` inches of a ``points``-point font."""
    chars = max(20, int(width_in * 72.0 / (points * _CHAR_WIDTH_EM)) - 4)
    return "\n".join(textwrap.wrap(text, chars)) if text else ""


def phase_figure(phase: PhaseAnalysis | None, title: str = "", headline: str = "") -> Figure:
    """The figure :func:`plot_phase` writes (the caller closes it)."""
    fig, axes = plt.subplots(2, 2, figsize=FIGSIZE_IN, layout="constrained")
    text = "  —  ".join(t for t in (title, headline) if t)
    if phase is None:
        for ax in axes.flat:
            ax.axis("off")
        fig.suptitle(wrapped_title(text), fontsize=TITLE_POINTS)
        return fig
    rec = phase.reconstruction
    points: list[tuple[Any, Sequence[Any]]] = []
    for col, (name, meas, ref) in enumerate((("frame", rec.frame, phase.reference[0]),
                                              ("head", rec.head, phase.reference[1]))):
        ax = axes[0, col]
        ax.plot(ref.t_s, ref.x_m * 1e3, color="0.6", lw=1.2, label="healthy model, same test")
        ax.plot(meas.t_s, meas.x_m * 1e3, color="C0" if col == 0 else "C3", lw=1.0, label="reconstructed")
        ax.set_xlabel("time from release (s)")
        ax.set_ylabel(f"x_{'p' if col == 0 else 's'} (mm)")
        ax.set_title(f"{name} DOF: displacement")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        ax = axes[1, col]
        ax.plot(ref.x_m * 1e3, ref.v_mps * 1e3, color="0.6", lw=1.2, label="healthy model")
        ax.plot(meas.x_m * 1e3, meas.v_mps * 1e3, color="C0" if col == 0 else "C3", lw=1.0, label="reconstructed")
        pts = phase.dofs[name].reference_points[:MAX_LABELS] if name in phase.dofs else []
        for p in pts:
            ax.plot(p.x_m * 1e3, p.v_mps * 1e3, "ko", ms=4)
        points.append((ax, pts))
        ax.set_xlabel(f"x_{'p' if col == 0 else 's'} (mm)")
        ax.set_ylabel(f"v_{'p' if col == 0 else 's'} (mm/s)")
        disc = phase.dofs[name].discrepancy_percent[:4] if name in phase.dofs else []
        ax.set_title(f"{name} phase plot; discrepancy of first pairs: "
                     + ", ".join(f"{d:.0f}%" for d in disc))
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    fig.suptitle(wrapped_title(text), fontsize=TITLE_POINTS)
    fig.canvas.draw()  # the layout and the axes' scales are final: the labels are placed in display space
    for ax, shown in points:
        label_points(ax, shown)
    return fig


def label_points(ax: Any, points: Sequence[Any]) -> list[Any]:
    """Label each reference point (its ``label``, at ``x_m``, ``v_mps``) where the label overlaps neither a label
    placed before nor another point's marker: beside the point (:data:`NEAR_OFFSETS_PT`) when no other point is
    within :data:`CROWDED_PX`, else above or below it with a line to it (:data:`FAR_OFFSETS_PT`), so that each
    label is read as its own point's. Returns the labels (matplotlib annotations), kept out of the layout so that
    placing them moves nothing."""
    import math

    from matplotlib.text import Text
    from matplotlib.transforms import Bbox

    renderer = ax.figure.canvas.get_renderer()
    where = [ax.transData.transform((p.x_m * 1e3, p.v_mps * 1e3)) for p in points]
    r = MARKER_PX
    boxes = [Bbox.from_extents(x - r, y - r, x + r, y + r) for x, y in where]
    placed: list[Any] = []
    for i, p in enumerate(points):
        crowded = any(math.dist(where[i], where[j]) < CROWDED_PX for j in range(len(points)) if j != i)
        others = [b for j, b in enumerate(boxes) if j != i]
        for k, (dx, dy) in enumerate(((), NEAR_OFFSETS_PT)[not crowded] + FAR_OFFSETS_PT):
            far = crowded or k >= len(NEAR_OFFSETS_PT)
            ann = ax.annotate(label_symbol(p.label), (p.x_m * 1e3, p.v_mps * 1e3), textcoords="offset points",
                              xytext=(dx, dy), fontsize=9, ha="center" if far else "left",
                              arrowprops={"arrowstyle": "-", "lw": 0.6, "color": "0.35", "shrinkA": 1,
                                          "shrinkB": 3} if far else None)
            ann.set_in_layout(False)
            ann.update_positions(renderer)
            box = Text.get_window_extent(ann, renderer).expanded(1.2, 1.2)  # the text, not its line
            if not any(box.overlaps(b) for b in others):
                others.append(box)
                boxes.append(box)
                placed.append(ann)
                break
            ann.remove()
    return placed
