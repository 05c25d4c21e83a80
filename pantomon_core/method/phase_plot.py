"""The paper's phase-plot features: reference points, pair distances and discrepancy indices.

A DOF's phase plot is the curve (x(t), x'(t)). Its *reference points* are the instants after the release where
the velocity is zero (the peaks of the displacement), labelled A, B, C, ... for the frame and alpha, beta, ...
for the pan head, in time order; the release itself is not one. The feature is the phase-plane distance between
the points of the disjoint pairs A-B, C-D, E-F, ... (at zero velocity, |dx|), and the discrepancy index of a pair
is ``|d - d_healthy| / d_healthy x 100 %`` against the healthy model's response to the same test.

:func:`phase_indices` is the one place these are computed for a reconstructed test, offline (``pantomon
analyse``) and live (the phase-space node), with the same noise band on the velocity.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # (importing this module must stay light: the command line names its constants in its help)
    from pantomon_core.method.reconstruction import DofTrajectory, Reconstruction

GREEK = ("alpha", "beta", "gamma", "delta", "epsilon", "zeta", "eta", "theta", "iota", "kappa", "lambda", "mu",
         "nu", "xi", "omicron", "pi", "rho", "sigma", "tau", "upsilon", "phi", "chi", "psi", "omega")
_GREEK_SYMBOLS = "αβγδεζηθικλμνξοπρστυφχψω"

DISCREPANCY_THRESHOLD_PERCENT = 10.0
"""The paper's plain index test: a pair whose distance differs from the healthy model's by more than this."""
PAIR_COUNT = 3
"""How many of the first pairs (A-B, C-D, E-F) of each DOF the plain index test looks at."""
MIN_RELATIVE_STEP = 1e-3
"""A zero crossing of the velocity counts once |v| has left a band of this fraction of its peak (or of the noise,
whichever is larger) since the previous one."""
VELOCITY_NOISE_WINDOW_S = 0.05
"""The velocity's jitter is that of the acceleration noise integrated over this long."""


def frame_labels(n: int) -> list[str]:
    """A, B, ..., Z, AA, AB, ... for the frame DOF."""
    out = []
    for i in range(n):
        s = ""
        k = i
        while True:
            s = chr(ord("A") + k % 26) + s
            k = k // 26 - 1
            if k < 0:
                break
        out.append(s)
    return out


def head_labels(n: int) -> list[str]:
    """alpha, beta, ..., omega, alpha2, ... for the pan-head DOF."""
    return [GREEK[i % 24] + ("" if i < 24 else str(i // 24 + 1)) for i in range(n)]


def label_symbol(label: str) -> str:
    """The label as printed: ``beta`` as β, ``alpha2`` as α2, frame labels as they are."""
    base = label.rstrip("0123456789")
    if base in GREEK:
        return _GREEK_SYMBOLS[GREEK.index(base)] + label[len(base):]
    return label


@dataclass(frozen=True)
class ReferencePoint:
    """A zero-velocity instant of a DOF after the release.

    Attributes:
        label: A, B, ... (frame) or alpha, beta, ... (pan head).
        t_s: time from the release, s (sub-sample interpolated).
        x_m: displacement there, m.
        v_mps: velocity there, m/s (zero up to interpolation).
    """

    label: str
    t_s: float
    x_m: float
    v_mps: float

    def as_dict(self) -> dict[str, Any]:
        return {"label": self.label, "t_s": self.t_s, "x_m": self.x_m, "v_mps": self.v_mps}


def reference_points(traj: DofTrajectory, labels: str = "frame", min_relative_step: float = MIN_RELATIVE_STEP,
                     noise_std_mps: float = 0.0) -> list[ReferencePoint]:
    """Zero-velocity instants after the release, sub-sample interpolated, labelled in time order.

    The release itself (where the velocity is zero too) is excluded. A crossing counts only after the
    velocity has left a band of ``max(4 noise_std_mps, min_relative_step * max|v|)`` since the previous one,
    so noise near rest adds no spurious points.
    """
    v = traj.v_mps
    x = traj.x_m
    t = traj.t_s
    band = max(4.0 * noise_std_mps, min_relative_step * float(np.max(np.abs(v))) if v.size else 0.0)
    points_t: list[float] = []
    points_x: list[float] = []
    # hysteresis: a crossing counts once |v| has left the band with the other sign since the last one
    outside = np.nonzero(np.abs(v) > band)[0]
    if outside.size:
        signs = np.sign(v[outside])
        flips = np.nonzero(signs[1:] != signs[:-1])[0]
        for f in flips:
            a, b = int(outside[f]), int(outside[f + 1])
            armed = signs[f]
            k = a + int(np.nonzero(v[a:b + 1] * armed <= 0)[0][0])
            v0, v1 = v[k - 1], v[k]
            frac = v0 / (v0 - v1) if v0 != v1 else 0.0
            points_t.append(float(t[k - 1] + frac * (t[k] - t[k - 1])))
            points_x.append(float(x[k - 1] + frac * (x[k] - x[k - 1])))
    names = frame_labels(len(points_t)) if labels == "frame" else head_labels(len(points_t))
    return [ReferencePoint(n, tp, xp, 0.0) for n, tp, xp in zip(names, points_t, points_x, strict=True)]


def pair_distances(points: list[ReferencePoint]) -> list[float]:
    """Phase-plane distances of the disjoint pairs A-B, C-D, E-F, ... (m; |dx| at zero velocity)."""
    return [float(np.hypot(points[i + 1].x_m - points[i].x_m, points[i + 1].v_mps - points[i].v_mps))
            for i in range(0, len(points) - 1, 2)]


def discrepancy(measured: list[float], reference: list[float]) -> list[float]:
    """|d_measured - d_reference| / d_reference x 100 for the pairs both have."""
    return [abs(m - r) / r * 100.0 for m, r in zip(measured, reference, strict=False) if r > 0]


@dataclass(frozen=True)
class DofResult:
    """The phase-plot features of one DOF against the healthy reference."""

    reference_points: list[ReferencePoint]
    pair_distances_m: list[float]
    reference_pair_distances_m: list[float]
    discrepancy_percent: list[float]

    def as_dict(self) -> dict[str, Any]:
        return {
            "reference_points": [p.as_dict() for p in self.reference_points],
            "pair_distances_m": self.pair_distances_m,
            "reference_pair_distances_m": self.reference_pair_distances_m,
            "discrepancy_percent": self.discrepancy_percent,
        }


def velocity_noise_mps(rec: Reconstruction) -> float:
    """The velocity's jitter from the acceleration noise (m/s): zero crossings closer than that to the previous
    one are noise."""
    return float(max(rec.noise_std_mps2) / rec.rate_hz * np.sqrt(rec.rate_hz * VELOCITY_NOISE_WINDOW_S))


def phase_indices(rec: Reconstruction, reference: tuple[DofTrajectory, DofTrajectory]) -> dict[str, DofResult]:
    """Reference points, pair distances and discrepancies of both DOFs of a reconstructed test against the
    healthy model's response to the same test (``reference``: frame, head)."""
    noise = velocity_noise_mps(rec)
    out: dict[str, DofResult] = {}
    for name, measured, model in (("frame", rec.frame, reference[0]), ("head", rec.head, reference[1])):
        points = reference_points(measured, name, noise_std_mps=noise)
        d = pair_distances(points)
        d_ref = pair_distances(reference_points(model, name))
        out[name] = DofResult(points, d, d_ref, discrepancy(d, d_ref))
    return out


def plain_index_verdict(dofs: dict[str, DofResult]) -> tuple[str, str]:
    """The paper's plain index test: FAULTY if a discrepancy of the first :data:`PAIR_COUNT` pairs of either DOF
    exceeds :data:`DISCREPANCY_THRESHOLD_PERCENT`, else HEALTHY; UNKNOWN with too few pairs. ``(verdict, why)``."""
    usable = {k: v.discrepancy_percent[:PAIR_COUNT] for k, v in dofs.items()}
    if any(len(v) < PAIR_COUNT for v in usable.values()):
        short = ", ".join(f"{k} {len(v)}" for k, v in usable.items() if len(v) < PAIR_COUNT)
        return "UNKNOWN", (f"too few reference-point pairs to judge ({short}; {PAIR_COUNT} per DOF needed): "
                           "the response is too small for the noise, or the test was not a release")
    worst_dof, worst = max(((k, max(v)) for k, v in usable.items()), key=lambda kv: kv[1])
    if worst > DISCREPANCY_THRESHOLD_PERCENT:
        return "FAULTY", (f"phase-plot discrepancy {worst:.1f} % on the {worst_dof} DOF exceeds "
                          f"{DISCREPANCY_THRESHOLD_PERCENT:g} % (first {PAIR_COUNT} pairs)")
    return "HEALTHY", (f"phase-plot discrepancies within {DISCREPANCY_THRESHOLD_PERCENT:g} % "
                       f"(largest {worst:.1f} % on the {worst_dof} DOF, first {PAIR_COUNT} pairs)")
