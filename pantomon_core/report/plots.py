"""The paper's figures: time histories of both DOFs and their phase plots with the reference points."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from pantomon_core.method.analysis import AnalysisResult, PhaseAnalysis
from pantomon_core.method.phase_plot import label_symbol

MAX_LABELS = 12


def plot_analysis(result: AnalysisResult, out: str | Path, title: str = "") -> Path:
    """Write a PNG of a result: x(t) of both DOFs (measured and healthy reference), and each DOF's phase plot."""
    phase = None
    if result.reconstruction is not None and result.reference is not None:
        phase = PhaseAnalysis(result.reconstruction, result.reference, result.dofs)
    return plot_phase(phase, out, title, f"verdict {result.verdict}: {result.reason}")


def plot_phase(phase: PhaseAnalysis | None, out: str | Path, title: str = "", headline: str = "") -> Path:
    """Write a PNG of a test's phase analysis (None: the ``headline`` alone, why there is none)."""
    path = Path(out)
    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    if phase is None:
        for ax in axes.flat:
            ax.axis("off")
        axes[0, 0].text(0, 0.5, headline, wrap=True)
        fig.savefig(path, dpi=90)
        plt.close(fig)
        return path
    rec = phase.reconstruction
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
        pts = phase.dofs[name].reference_points if name in phase.dofs else []
        for p in pts[:MAX_LABELS]:
            ax.plot(p.x_m * 1e3, p.v_mps * 1e3, "ko", ms=4)
            ax.annotate(label_symbol(p.label), (p.x_m * 1e3, p.v_mps * 1e3), textcoords="offset points",
                        xytext=(3, 5), fontsize=9)
        ax.set_xlabel(f"x_{'p' if col == 0 else 's'} (mm)")
        ax.set_ylabel(f"v_{'p' if col == 0 else 's'} (mm/s)")
        disc = phase.dofs[name].discrepancy_percent[:4] if name in phase.dofs else []
        ax.set_title(f"{name} phase plot; discrepancy of first pairs: "
                     + ", ".join(f"{d:.0f}%" for d in disc))
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    fig.suptitle(f"{title}  —  {headline}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
