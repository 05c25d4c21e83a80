"""The paper's figures: time histories of both DOFs and their phase plots with the reference points."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from pantomon_core.method.analysis import AnalysisResult

_GREEK_SYMBOL = {"alpha": "α", "beta": "β", "gamma": "γ", "delta": "δ", "epsilon": "ε", "zeta": "ζ", "eta": "η",
                 "theta": "θ", "iota": "ι", "kappa": "κ", "lambda": "λ", "mu": "μ", "nu": "ν", "xi": "ξ",
                 "omicron": "ο", "pi": "π", "rho": "ρ", "sigma": "σ", "tau": "τ", "upsilon": "υ", "phi": "φ",
                 "chi": "χ", "psi": "ψ", "omega": "ω"}
MAX_LABELS = 12


def _symbol(label: str) -> str:
    base = label.rstrip("0123456789")
    return _GREEK_SYMBOL.get(base, base) + label[len(base):]


def plot_analysis(result: AnalysisResult, out: str | Path, title: str = "") -> Path:
    """Write a PNG: x(t) of both DOFs (measured and healthy reference), and each DOF's phase plot."""
    path = Path(out)
    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    rec = result.reconstruction
    if rec is None or result.reference is None:
        for ax in axes.flat:
            ax.axis("off")
        axes[0, 0].text(0, 0.5, f"{result.verdict}: {result.reason}", wrap=True)
        fig.savefig(path, dpi=90)
        plt.close(fig)
        return path
    for col, (name, meas, ref) in enumerate((("frame", rec.frame, result.reference[0]),
                                              ("head", rec.head, result.reference[1]))):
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
        pts = result.dofs[name].reference_points if name in result.dofs else []
        for p in pts[:MAX_LABELS]:
            ax.plot(p.x_m * 1e3, p.v_mps * 1e3, "ko", ms=4)
            ax.annotate(_symbol(p.label), (p.x_m * 1e3, p.v_mps * 1e3), textcoords="offset points",
                        xytext=(3, 5), fontsize=9)
        ax.set_xlabel(f"x_{'p' if col == 0 else 's'} (mm)")
        ax.set_ylabel(f"v_{'p' if col == 0 else 's'} (mm/s)")
        disc = result.dofs[name].discrepancy_percent[:4] if name in result.dofs else []
        ax.set_title(f"{name} phase plot; discrepancy of first pairs: "
                     + ", ".join(f"{d:.0f}%" for d in disc))
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    fig.suptitle(f"{title}  —  verdict {result.verdict}: {result.reason}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
