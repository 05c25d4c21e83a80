"""The phase-plot figure (pantomon_core.report.plots, the demo's OUT/healthy.png and the report's figures): its title
inside the figure however long the verdict's reason, and every reference point labelled with a label that
overlaps no other label and no other point's marker (a healthy response's late points crowd the origin)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import pytest
from matplotlib.text import Text

from pantomon_cli.main import main
from pantomon_core.method.analysis import PhaseAnalysis
from pantomon_core.method.pipeline import analyse_bag
from pantomon_core.report.plots import MARKER_PX, MAX_LABELS, phase_figure, wrapped_title

LONG_REASON = ("live verdict HEALTHY: every identified parameter inside the healthy spread (largest |z| 0.32 on m_s, "
               "threshold 2.90; joint T2 0.1, threshold 17.1; for 1 % false alarms)")


@pytest.fixture(scope="module", params=["healthy", "dashpot_leak=0.9"])
def phase(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> PhaseAnalysis:
    """A test as the live exciter runs it (approach, hold, release), healthy and with the paper's leak."""
    bag = tmp_path_factory.mktemp("figure") / "test.bag"
    fault = [] if request.param == "healthy" else ["--fault", request.param]
    assert main(["simulate", "--out", str(bag), "--approach", "5", "--hold", "3", "--duration", "40", "--rate", "500",
                 "--noise", "0.02", "--seed", "4", *fault]) == 0
    r = analyse_bag(bag)
    assert r.reconstruction is not None and r.reference is not None
    return PhaseAnalysis(r.reconstruction, r.reference, r.dofs)


def test_the_title_is_inside_the_figure(phase: PhaseAnalysis) -> None:
    fig = phase_figure(phase, "healthy test live-0001", LONG_REASON)
    try:
        fig.canvas.draw()
        title = fig._suptitle
        assert title is not None
        box = title.get_window_extent(fig.canvas.get_renderer())
        assert box.x0 >= 0 and box.x1 <= fig.bbox.x1 and box.y1 <= fig.bbox.y1, (box, fig.bbox)
        assert title.get_text().count("\n") >= 1  # wrapped: on one line it is wider than the figure
        assert "".join(title.get_text().split()) == "".join(f"healthy test live-0001  —  {LONG_REASON}".split())
        for ax in fig.axes:  # the wrapped title overlaps no axes' title
            assert not ax.title.get_window_extent(fig.canvas.get_renderer()).overlaps(box)
    finally:
        plt.close(fig)


def test_every_reference_point_has_a_label_that_overlaps_nothing(phase: PhaseAnalysis) -> None:
    fig = phase_figure(phase, "test", "verdict")
    try:
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        for ax, dof in zip(fig.axes[2:], ("frame", "head"), strict=True):
            points = phase.dofs[dof].reference_points[:MAX_LABELS]
            labels = [c for c in ax.texts]
            assert len(points) >= 5 and len(labels) == len(points)
            boxes = [Text.get_window_extent(t, renderer) for t in labels]
            for i, a in enumerate(boxes):
                for b in boxes[i + 1:]:
                    assert not a.overlaps(b), (dof, a, b)
            markers = [ax.transData.transform((p.x_m * 1e3, p.v_mps * 1e3)) for p in points]
            for label, box, p in zip(labels, boxes, points, strict=True):
                assert label.xy == pytest.approx((p.x_m * 1e3, p.v_mps * 1e3))  # each label points at its point
                for (x, y), q in zip(markers, points, strict=True):
                    if q is not p:
                        assert not (box.x0 - MARKER_PX < x < box.x1 + MARKER_PX
                                    and box.y0 - MARKER_PX < y < box.y1 + MARKER_PX), (dof, p.label, q.label)
    finally:
        plt.close(fig)


def test_the_title_wraps_to_the_figures_width() -> None:
    assert wrapped_title("short") == "short"
    lines = wrapped_title(LONG_REASON * 2, width_in=13.0, points=10.0).splitlines()
    assert len(lines) >= 2 and max(len(line) for line in lines) <= 13.0 * 72 / (10 * 0.6)


def test_a_figure_without_a_phase_plot_says_why(tmp_path: Path) -> None:
    from pantomon_core.report.plots import plot_phase

    out = plot_phase(None, tmp_path / "none.png", "test", "no phase plot: " + LONG_REASON)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
