"""The paper's phase-plot features: reference points, pair distances and discrepancy indices.

A DOF's phase plot is the curve (x(t), x'(t)). Its *reference points* are the instants after the release where
the velocity is zero (the peaks of the displacement), labelled A, B, C, ... for the frame and alpha, beta, ...
for the pan head, in time order; the release itself is not one. The feature is the phase-plane distance between
the points of the disjoint pairs A-B, C-D, E-F, ... (at zero velocity, |dx|), and the discrepancy index of a pair
is ``|d - d_healthy| / d_healthy x 100 %`` against the healthy model's response to the same test.

The index is defined only for the leading pairs whose healthy distance stands clear of the noise of the
reconstruction (:data:`PAIR_SNR` times it): a pair lost in the noise has no index. Each defined pair has a healthy
spread: how far a healthy pantograph's pair falls from the model's, from the baseline's healthy variation of the
parameters and this test's own identification uncertainty carried through the pair's sensitivity to them, and the
reconstruction's noise. The paper's detector, made usable (:func:`index_test`): FAULTY when a pair's discrepancy
exceeds what a healthy one shows at the stated false-alarm rate (``|z|`` over a threshold shared by the pairs
looked at), HEALTHY otherwise, UNKNOWN with too few defined pairs.

:func:`phase_indices` is the one place these are computed for a reconstructed test, offline (``pantomon
analyse``) and live (the phase-space node), with the same noise band on the velocity.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from pantomon_core.method.defaults import PAIR_COUNT as PAIR_COUNT  # re-exported: the index test's count

if TYPE_CHECKING:  # (importing this module must stay light: the command line names its constants in its help)
    from pantomon_core.method.reconstruction import DofTrajectory, Reconstruction

GREEK = ("alpha", "beta", "gamma", "delta", "epsilon", "zeta", "eta", "theta", "iota", "kappa", "lambda", "mu",
         "nu", "xi", "omicron", "pi", "rho", "sigma", "tau", "upsilon", "phi", "chi", "psi", "omega")
_GREEK_SYMBOLS = "αβγδεζηθικλμνξοπρστυφχψω"

DISCREPANCY_THRESHOLD_PERCENT = 10.0
"""The paper's own criterion, a pair whose distance differs from the healthy model's by more than this; it has no
false-alarm rate (a healthy unit's spread is not in it) and :func:`index_test` replaces it."""
MIN_PAIRS = 2
"""The index test needs at least this many defined pairs (both DOFs together)."""
PAIR_SNR = 20.0
"""A pair's index is defined when its healthy distance is at least this many times the noise of a reconstructed
pair distance."""
MIN_RELATIVE_STEP = 1e-3
"""A zero crossing of the velocity counts once |v| has left a band of this fraction of its peak (or of the noise,
whichever is larger) since the previous one."""
RELEASE_EXCLUSION_S = 0.02
"""The velocity's first excursion counts from this long after the release on (s): the release is no reference
point, and no swing of the pantograph turns within it (a quarter period of the pan head's mode is 60 ms)."""
VELOCITY_NOISE_WINDOW_S = 0.05
"""The velocity's jitter is that of the acceleration noise integrated over this long."""


def frame_labels(n: int) -> list[str]:
    """The labels of the frame DOF's reference points.

    Parameters
    ----------
    n : int
        How many labels.

    Returns
    -------
    list of str
        A, B, ..., Z, AA, AB, ...

    Examples
    --------
    >>> frame_labels(28)[:2], frame_labels(28)[-3:]
    (['A', 'B'], ['Z', 'AA', 'AB'])
    """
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
    """The labels of the pan-head DOF's reference points.

    Parameters
    ----------
    n : int
        How many labels.

    Returns
    -------
    list of str
        alpha, beta, ..., omega, alpha2, ...
    """
    return [GREEK[i % 24] + ("" if i < 24 else str(i // 24 + 1)) for i in range(n)]


def label_symbol(label: str) -> str:
    """A label as printed.

    Parameters
    ----------
    label : str
        The label (:func:`frame_labels`, :func:`head_labels`).

    Returns
    -------
    str
        ``beta`` as β, ``alpha2`` as α2, frame labels as they are.

    Examples
    --------
    >>> label_symbol("beta"), label_symbol("alpha2"), label_symbol("AB")
    ('β', 'α2', 'AB')
    """
    base = label.rstrip("0123456789")
    if base in GREEK:
        return _GREEK_SYMBOLS[GREEK.index(base)] + label[len(base):]
    return label


@dataclass(frozen=True)
class ReferencePoint:
    """A zero-velocity instant of a DOF after the release.

    Parameters
    ----------
    label : str
        A, B, ... (frame) or alpha, beta, ... (pan head).
    t_s : float
        The time from the release, s (sub-sample interpolated).
    x_m : float
        The displacement there, m.
    v_mps : float
        The velocity there, m/s (zero up to interpolation).
    """

    label: str
    t_s: float
    x_m: float
    v_mps: float

    def as_dict(self) -> dict[str, Any]:
        """The point as the JSON results carry it.

        Returns
        -------
        dict of str to object
            Every field, by name.
        """
        return {"label": self.label, "t_s": self.t_s, "x_m": self.x_m, "v_mps": self.v_mps}


def reference_points(traj: DofTrajectory, labels: str = "frame", min_relative_step: float = MIN_RELATIVE_STEP,
                     noise_std_mps: float = 0.0) -> list[ReferencePoint]:
    """Zero-velocity instants after the release, sub-sample interpolated, labelled in time order.

    Parameters
    ----------
    traj : DofTrajectory
        The DOF's trajectory from the release.
    labels : str
        ``frame`` (A, B, ...), else the pan head's (alpha, beta, ...).
    min_relative_step : float
        The band the velocity must leave between two points, relative to its largest value.
    noise_std_mps : float
        The velocity's noise, m/s (:func:`velocity_noise_mps`).

    Returns
    -------
    list of ReferencePoint
        The points, in time order.

    Notes
    -----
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
    # hysteresis: a crossing counts once |v| has left the band with the other sign since the last one; the first
    # milliseconds are the release itself, at rest (a reconstruction's velocity there is its error, not a swing)
    outside = np.nonzero((np.abs(v) > band) & (t > RELEASE_EXCLUSION_S))[0]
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
    """The phase-plane distances of the disjoint pairs A-B, C-D, E-F, ...

    Parameters
    ----------
    points : list of ReferencePoint
        The reference points, in time order.

    Returns
    -------
    list of float
        Each pair's ``|dx|`` at zero velocity, m.
    """
    return [float(np.hypot(points[i + 1].x_m - points[i].x_m, points[i + 1].v_mps - points[i].v_mps))
            for i in range(0, len(points) - 1, 2)]


def discrepancy(measured: list[float], reference: list[float]) -> list[float]:
    """The paper's discrepancy index of each pair.

    Parameters
    ----------
    measured : list of float
        The test's pair distances, m.
    reference : list of float
        The healthy model's, m.

    Returns
    -------
    list of float
        ``|d_measured - d_reference| / d_reference x 100``, %, for the pairs both have.

    Examples
    --------
    A first pair 10 % longer than the healthy one, a second as long; the third only the reference has:

    >>> [round(d, 6) for d in discrepancy([0.011, 0.02], [0.01, 0.02, 0.03])]
    [10.0, 0.0]
    """
    return [abs(m - r) / r * 100.0 for m, r in zip(measured, reference, strict=False) if r > 0]


@dataclass(frozen=True)
class DofResult:
    """The phase-plot features of one DOF against the healthy reference.

    Parameters
    ----------
    reference_points : list of ReferencePoint
        The zero-velocity points of the test's phase plot.
    pair_distances_m : list of float
        Its pair distances, m.
    reference_pair_distances_m : list of float
        The healthy model's, m.
    discrepancy_percent : list of float
        The index of each defined pair (the leading pairs clear of the noise), %.
    healthy_spread_percent : list of float
        The 1-sigma of a healthy pantograph's discrepancy of each defined pair (signed index ``100 (d / d_healthy
        - 1)``), %.
    z : list of float
        Each defined pair's signed discrepancy over its healthy spread.
    pair_noise_m : float
        The noise of a reconstructed pair distance, m.
    """

    reference_points: list[ReferencePoint]
    pair_distances_m: list[float]
    reference_pair_distances_m: list[float]
    discrepancy_percent: list[float]
    healthy_spread_percent: list[float] = field(default_factory=list)
    z: list[float] = field(default_factory=list)
    pair_noise_m: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        """The DOF's features as the JSON results carry them.

        Returns
        -------
        dict of str to object
            The points, the distances, the indices and their spread, and the pair noise.
        """
        return {
            "reference_points": [p.as_dict() for p in self.reference_points],
            "pair_distances_m": self.pair_distances_m,
            "reference_pair_distances_m": self.reference_pair_distances_m,
            "discrepancy_percent": self.discrepancy_percent,
            "healthy_spread_percent": self.healthy_spread_percent,
            "z": self.z,
            "pair_noise_m": self.pair_noise_m,
        }


@dataclass(frozen=True)
class HealthySpread:
    """What a healthy pantograph's pair distances do, for :func:`phase_indices`.

    Parameters
    ----------
    sensitivity : dict of str to ndarray of float, shape (pairs, 4)
        Per DOF (``frame``, ``head``), the derivative of each healthy pair distance's logarithm in the logarithms of
        c_p, k_p, k_s and m_s (fewer rows than pairs: the later ones unknown).
    covariance : ndarray of float, shape (4, 4)
        The covariance of a healthy test's log-parameters about the model's (the baseline's healthy variation, plus
        this test's identification uncertainty).
    uncertainty : ndarray of float, shape (4, 4)
        How well ``covariance`` is known (the baseline's ``Omega``: degrees of freedom ``(a' V a / a' Omega a)^2``;
        zero: known).
    """

    sensitivity: dict[str, npt.NDArray[np.float64]]
    covariance: npt.NDArray[np.float64]
    uncertainty: npt.NDArray[np.float64]


def velocity_noise_mps(rec: Reconstruction) -> float:
    """The velocity's jitter: zero crossings closer than that to the previous one are noise.

    Parameters
    ----------
    rec : Reconstruction
        The test's reconstruction.

    Returns
    -------
    float
        The jitter, m/s: the smoother's own standard deviation; for an integration, the acceleration noise
        integrated over :data:`VELOCITY_NOISE_WINDOW_S`.
    """
    if rec.method == "smoother":
        return float(max(rec.velocity_std_mps))
    return float(max(rec.noise_std_mps2) / rec.rate_hz * np.sqrt(rec.rate_hz * VELOCITY_NOISE_WINDOW_S))


def pair_noise_m(rec: Reconstruction, dof: int) -> float:
    """The noise of a reconstructed pair distance of one DOF.

    Parameters
    ----------
    rec : Reconstruction
        The test's reconstruction.
    dof : int
        0 frame, 1 head.

    Returns
    -------
    float
        The noise, m: two displacements' worth of the smoother's standard deviation; for an integration, the
        random walk of the noise over the response's first 10 s (``sigma_a / rate sqrt(n^3 / 3)``).
    """
    if rec.method == "smoother":
        return float(np.sqrt(2.0) * rec.displacement_std_m[dof])
    n = 10.0 * rec.rate_hz
    return float(np.sqrt(2.0) * rec.noise_std_mps2[dof] / rec.rate_hz ** 2 * np.sqrt(n ** 3 / 3.0))


def _tail_z(z: float, nu: float) -> float:
    """The normal-equivalent of a t statistic with ``nu`` degrees of freedom (itself for ``nu`` infinite)."""
    if not np.isfinite(nu):
        return z
    from pantomon_core.stats import normal_isf, student_t_sf

    tail = student_t_sf(abs(z), nu)
    return float(np.copysign(float(normal_isf(tail)) if tail > 0 else abs(z), z))


def phase_indices(rec: Reconstruction, reference: tuple[DofTrajectory, DofTrajectory],
                  spread: HealthySpread | None = None) -> dict[str, DofResult]:
    """The paper's features of both DOFs of a reconstructed test against the healthy model's response to it.

    Parameters
    ----------
    rec : Reconstruction
        The test's reconstruction.
    reference : tuple of (DofTrajectory, DofTrajectory)
        The healthy model's response to the same test (frame, head).
    spread : HealthySpread, optional
        What a healthy pantograph's pair distances do; None: no spread or ``z``.

    Returns
    -------
    dict of str to DofResult
        Per DOF (``frame``, ``head``): reference points, pair distances and discrepancies, with each defined
        pair's healthy spread and ``z`` when ``spread`` is given.
    """
    noise = velocity_noise_mps(rec)
    out: dict[str, DofResult] = {}
    for k, (name, measured, model) in enumerate((("frame", rec.frame, reference[0]), ("head", rec.head, reference[1]))):
        points = reference_points(measured, name, noise_std_mps=noise)
        d = pair_distances(points)
        d_ref = pair_distances(reference_points(model, name))
        sigma = pair_noise_m(rec, k)
        defined = 0
        for j in range(min(len(d), len(d_ref))):
            if d_ref[j] < PAIR_SNR * sigma:
                break
            defined = j + 1
        disc = discrepancy(d[:defined], d_ref[:defined])
        spread_pct: list[float] = []
        zs: list[float] = []
        if spread is not None:
            sens = spread.sensitivity.get(name, np.zeros((0, 4)))
            for j in range(min(defined, sens.shape[0])):
                a = sens[j]
                var_params = float(a @ spread.covariance @ a)
                var = var_params + (sigma / d_ref[j]) ** 2
                omega = float(a @ spread.uncertainty @ a)
                nu = np.inf if omega <= 0 else max(1.0, (var_params / omega) ** 2)
                s_j = float(np.sqrt(var))
                spread_pct.append(100.0 * s_j)
                zs.append(_tail_z((d[j] / d_ref[j] - 1.0) / s_j, nu))
        out[name] = DofResult(points, d, d_ref, disc, spread_pct, zs, sigma)
    return out


@dataclass(frozen=True)
class IndexTest:
    """The paper's detector on one test.

    Parameters
    ----------
    verdict : str
        ``HEALTHY``, ``FAULTY`` or ``UNKNOWN``.
    reason : str
        Why.
    statistic : float or None
        The largest ``|z|`` of the pairs looked at; None when not judged.
    threshold : float or None
        The threshold it was held against; None when not judged.
    pairs : int
        How many pairs were looked at.
    """

    verdict: str
    reason: str
    statistic: float | None = None
    threshold: float | None = None
    pairs: int = 0

    def as_dict(self) -> dict[str, Any]:
        """The detector's result as the JSON results carry it.

        Returns
        -------
        dict of str to object
            Every field, ``statistic`` as ``max_abs_z``.
        """
        return {"verdict": self.verdict, "reason": self.reason, "max_abs_z": self.statistic,
                "threshold": self.threshold, "pairs": self.pairs}


def index_threshold(false_alarm_rate: float, pairs: int) -> float:
    """The threshold of the paper's detector.

    Parameters
    ----------
    false_alarm_rate : float
        The stated false-alarm rate.
    pairs : int
        How many pairs are looked at.

    Returns
    -------
    float
        The ``|z|`` a healthy pantograph's pair exceeds with probability ``false_alarm_rate / pairs``: so that it
        exceeds it on any of ``pairs`` pairs with at most ``false_alarm_rate`` (two-sided, Bonferroni).
    """
    from pantomon_core.stats import normal_isf

    return float(normal_isf(false_alarm_rate / (2.0 * max(1, pairs))))


def index_test(dofs: dict[str, DofResult], false_alarm_rate: float) -> IndexTest:
    """The paper's detector with a stated false-alarm rate.

    Parameters
    ----------
    dofs : dict of str to DofResult
        Both DOFs' features (:func:`phase_indices`, with a spread).
    false_alarm_rate : float
        The stated false-alarm rate.

    Returns
    -------
    IndexTest
        On the first :data:`PAIR_COUNT` defined pairs of each DOF: FAULTY when one's ``|z|`` exceeds
        :func:`index_threshold`, HEALTHY otherwise; UNKNOWN with fewer than :data:`MIN_PAIRS` defined pairs (the
        response too small for the noise, or not a release).
    """
    used = [(name, j + 1, z) for name, r in dofs.items() for j, z in enumerate(r.z[:PAIR_COUNT])]
    if len(used) < MIN_PAIRS:
        counts = ", ".join(f"{name} {len(r.z[:PAIR_COUNT])}" for name, r in dofs.items())
        return IndexTest("UNKNOWN", f"too few reference-point pairs clear of the noise to judge ({counts}; "
                                    f"{MIN_PAIRS} needed): the response is too small for the noise, or the test was "
                                    "not a release")
    threshold = index_threshold(false_alarm_rate, len(used))
    name, pair, z = max(used, key=lambda u: abs(u[2]))
    disc = dofs[name].discrepancy_percent[pair - 1]
    rate = f"{100 * false_alarm_rate:g} % false alarms"
    where = f"pair {pair} of the {name} ({disc:.1f} %, |z| {abs(z):.1f}"
    if abs(z) > threshold:
        return IndexTest("FAULTY", f"phase-plot discrepancy beyond the healthy spread: {where} > {threshold:.2f} for "
                                   f"{rate}; {len(used)} pairs)", abs(z), threshold, len(used))
    return IndexTest("HEALTHY", f"phase-plot discrepancies inside the healthy spread (largest: {where} <= "
                                f"{threshold:.2f} for {rate}; {len(used)} pairs)", abs(z), threshold, len(used))
