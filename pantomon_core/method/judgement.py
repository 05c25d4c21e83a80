"""The judgement: is the identified pantograph inside the healthy spread, and if not, what is faulty?

Everything is judged in the joint space of the four identified parameters (c_p, k_p, k_s, m_s), in the logarithms
of their ratios to the baseline's healthy mean: ``d = log(theta / mean)``. A free response fixes only ratios to
m_p, so a unit whose m_p is 2 % off moves all four together; the baseline's covariance holds that correlation,
and this test's identification covariance (from its fit's Jacobian) holds the correlations of its noise. A healthy
test's ``d`` has the covariance ``V = baseline variation + uncertainty of the baseline mean + this test's
identification covariance``; the baseline's part is known only to its degrees of freedom (few recordings), this
test's part is known (Welch-Satterthwaite degrees of freedom ``nu_a = (a' V a / a' Omega a)**2`` in direction
``a``; Student-t with ``nu_a - 3``, the multivariate-t predictive of a normal-inverse-Wishart posterior).

Checks, each at one common tail probability ``alpha*``, calibrated so that a healthy pantograph fails any of them
with the stated false-alarm rate ``alpha`` (against a version-1 baseline, independent spreads without correlations,
the joint check is left out and the five signatures share ``alpha``):

- five **fault signatures**, one-sided: ``c_p`` falls (dashpot leak), ``k_p`` falls (principal spring loss),
  ``k_s`` falls (head spring loss), ``m_s`` rises or falls (head mass change). Each is the generalised likelihood
  ratio for a change of that one parameter: ``z_k = (V^-1 d)_k / sqrt((V^-1)_kk)``, whose estimate of the change,
  ``(V^-1 d)_k / (V^-1)_kk``, takes out what the other three explain (such as a common m_p offset);
- the **joint** Hotelling statistic ``T^2 = d' V^-1 d`` (F distribution), for any other change.

The ``z`` reported are normal-equivalent (the normal quantile of each signature's t tail probability), so one
threshold ``c = Phi^-1(1 - alpha*)`` applies to all, and the joint check fails where its tail probability is below
``alpha*``. The checks are strongly correlated (the five signatures are the scaled components of ``V^-1 d``, whose
correlation under the null is that of ``V^-1``, and ``T^2`` is their Mahalanobis length), so splitting ``alpha``
equally (``alpha / 6``: 2.94 at 1 %) would make the family's rate well below the stated one. ``c`` is the
``1 - alpha`` quantile of the largest of the six normal-equivalent statistics under the null, from a fixed seeded
sample of standard normal vectors (:data:`NULL_DRAWS`, antithetic) mapped through that correlation (cached on it,
rounded to :data:`CORRELATION_STEP`): deterministic, a few milliseconds. It is calibrated in the normal limit; with a
baseline known to few degrees of freedom the statistics share one uncertain spread, which makes their failures more
alike and the family's rate, if anything, lower. ``c`` never exceeds the equal split's nor falls below the single
check's; for ``alpha`` below :data:`MIN_CALIBRATED_RATE` (too few null draws beyond it) it is the equal split's.

Verdicts:
- ``HEALTHY``: no check fails.
- ``DEGRADED``: a significant change (detected) whose severity is below ``FAULTY_SEVERITY`` (20 %):
  keep the pantograph in service, plan the repair of the named component.
- ``FAULTY``: a detected fault of severity >= 20 %, or a response the linear model cannot explain
  (fit residual over ``NONLINEAR_FIT_RATIO`` times the noise: friction, free play): pull the pantograph.
- ``UNKNOWN``: the data cannot support a judgement (never ``HEALTHY`` on bad data).

The fault named is the failed signature with the largest ``|z|`` (when only the joint check fails: the parameter
with the largest ``|z|``, a rise then being reported as a negative loss); its severity is the signature's estimate
of the change, with a 95 % half-width.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pantomon_core.method.baseline import Baseline
from pantomon_core.method.identification import Identification
from pantomon_core.method.verdict import COMPONENT, FaultEstimate, Verdict, VerdictKey
from pantomon_core.model.params import FITTED
from pantomon_core.stats import (
    NORMAL_DOF,
    chi2_ppf,
    chi2_sf,
    f_ppf,
    f_sf,
    normal_isf,
    normal_sf,
    student_t_ppf,
    student_t_sf,
)

FloatArray = npt.NDArray[np.float64]

FAULT_OF_PARAMETER = {"c_p": "dashpot_leak", "k_p": "principal_spring_loss", "k_s": "head_spring_loss",
                      "m_s": "head_mass_change"}
SIGNATURES = (("c_p", -1), ("k_p", -1), ("k_s", -1), ("m_s", -1), ("m_s", +1))
"""The fault library's changes, each tested one-sided: the parameter and the sign of its change."""
CHECKS = len(SIGNATURES) + 1
"""The five signatures and the joint statistic: an equal split of the false-alarm rate over them bounds the family's
rate for any correlation (the threshold where a test's covariance is not known)."""


def has_joint_check(baseline: Baseline) -> bool:
    """Whether the joint statistic is one of the checks: not against a baseline whose spread was estimated without
    its correlations (a version-1 file of recordings: independent spreads), whose ``T^2`` would read every common
    shift as a fault."""
    u = baseline.predictive_covariance
    return bool(np.any(u - np.diag(np.diag(u)))) or not np.any(baseline.uncertainty_matrix)


def checks(baseline: Baseline) -> int:
    """How many checks share the false-alarm rate against ``baseline``."""
    return CHECKS if has_joint_check(baseline) else len(SIGNATURES)

FAULTY_SEVERITY = 0.20
NONLINEAR_FIT_RATIO = 1.5
MAX_STATISTICAL_STD = 0.25
"""A test whose parameters are known worse than this (relative 1-sigma) cannot be judged."""
WEAK_BASELINE_DOF = 3.0
"""A signature known to fewer degrees of freedom than this sees only gross faults: the reason says so."""
_P = len(FITTED)


@dataclass(frozen=True)
class Decision:
    """The judgement of one identification: the verdict, why, the fault (None for HEALTHY and UNKNOWN), the
    normal-equivalent z of each parameter's signature, the threshold on them, and the joint statistic ``T^2``
    with its threshold (None when no statistic was computed)."""

    verdict: Verdict
    reason: str
    fault: FaultEstimate | None
    z: dict[str, float]
    threshold: float
    statistic: float | None = None
    statistic_threshold: float | None = None

    def __post_init__(self) -> None:
        if (self.fault is None) != (self.verdict in (Verdict.HEALTHY, Verdict.UNKNOWN)):
            raise ValueError(f"a {self.verdict} decision {'needs' if self.fault is None else 'has no'} fault")

    @property
    def key(self) -> VerdictKey:
        return self.verdict, self.fault.type if self.fault else None


NULL_DRAWS = 1 << 18
"""Standard normal vectors (4,) drawn once, seeded, half of them the other half negated: the null sample the checks'
common threshold is calibrated on."""
_NULL_SEED = 0x7A5E
CORRELATION_STEP = 0.01
"""The null correlations of the signatures are rounded to this before the calibration (its cache key)."""
MIN_CALIBRATED_RATE = 2e-3
"""Below this false-alarm rate the null sample has too few draws beyond the threshold: the equal split is used."""


@functools.lru_cache(maxsize=1)
def _null_sample() -> tuple[FloatArray, FloatArray]:
    """The first half of the null sample, ``u`` (4, NULL_DRAWS / 2) (the other half is ``-u``), and each draw's
    ``T^2 = |u|^2`` (the same for both halves)."""
    half = np.random.default_rng(_NULL_SEED).standard_normal((_P, NULL_DRAWS // 2))
    return half, np.sum(half * half, axis=0)


@functools.lru_cache(maxsize=1)
def _chi2_4_normal_grid() -> tuple[FloatArray, FloatArray]:
    """``-log`` of the normal tail on a grid of z (for the normal-equivalent of a ``T^2``), and the grid."""
    grid = np.linspace(-2.0, 12.0, 2801)
    return np.array([-math.log(normal_sf(float(g))) for g in grid]), grid


@functools.lru_cache(maxsize=16)
def _null_tail(alpha: float) -> tuple[FloatArray, FloatArray]:
    """The draws of the null sample that can exceed the single check's threshold ``Phi^-1(1 - alpha)`` (no statistic
    of a draw exceeds its length ``|u|``, and the family's threshold is never below the single check's), and the
    normal-equivalent of each one's ``T^2`` (chi-square with 4 degrees of freedom, whose tail is ``exp(-x/2) (1 +
    x/2)``): only these, as a new process pays for every draw it maps."""
    half, x = _null_sample()
    keep = x > float(normal_isf(alpha)) ** 2
    kept = half[:, keep]
    x_kept = x[keep]
    minus_log_grid, grid = _chi2_4_normal_grid()
    joint_z = np.interp(0.5 * x_kept - np.log1p(0.5 * x_kept), minus_log_grid, grid)
    return np.ascontiguousarray(np.hstack([kept, -kept])), np.concatenate([joint_z, joint_z])


@functools.lru_cache(maxsize=1 << 16)
def _calibrated_threshold(corr: tuple[float, ...], alpha: float, joint: bool) -> float:
    """The ``1 - alpha`` quantile of the largest normal-equivalent check statistic of healthy tests whose signatures
    have the null correlation ``corr`` (flattened 4 x 4)."""
    r = np.array(corr, float).reshape(_P, _P)
    evals, evecs = np.linalg.eigh(r)
    factor = evecs * np.sqrt(np.clip(evals, 0.0, None))  # factor @ factor.T = r, also where rounding left it singular
    u, joint_z = _null_tail(alpha)
    beyond = round(alpha * NULL_DRAWS)  # draws whose largest statistic exceeds the threshold
    if beyond + 1 >= u.shape[1]:
        return float(normal_isf(alpha))
    largest = joint_z.copy() if joint else np.full(u.shape[1], -np.inf)
    rows: dict[int, FloatArray] = {}
    for name, sign in SIGNATURES:
        k = FITTED.index(name)
        if k not in rows:  # a row of factor @ u, as sums of rows (a (4, n) matrix product is slower on few cores)
            rows[k] = sum((float(factor[k, j]) * u[j] for j in range(_P)), np.zeros(u.shape[1]))
        np.maximum(largest, sign * rows[k], out=largest)
    k = largest.shape[0] - beyond - 1  # ``beyond`` draws lie above it
    return float(np.partition(largest, k)[k])


def signature_correlation(covariance: FloatArray) -> FloatArray:
    """The correlation of a healthy test's five signatures (the scaled components of ``V^-1 d``, ``d ~ N(0, V)``):
    that of ``V^-1``."""
    w = np.linalg.inv(0.5 * (covariance + covariance.T))
    s = np.sqrt(np.diag(w))
    return np.asarray(w / np.outer(s, s), float)


def detection_threshold(baseline: Baseline, covariance: FloatArray | None = None) -> float:
    """The normal-equivalent |z| beyond which a fault signature fails (and, at its tail probability, the joint
    statistic): calibrated so that a healthy test whose deviation has the covariance ``covariance`` (``V``, (4, 4))
    fails any of the checks with the baseline's false-alarm rate (see the module docstring). Without ``V`` (nothing
    to judge, or not known), or for a rate below :data:`MIN_CALIBRATED_RATE`: the equal split's
    ``Phi^-1(1 - alpha / checks)``, which bounds the family's rate for any correlation."""
    alpha = baseline.false_alarm_rate
    split = float(normal_isf(alpha / checks(baseline)))
    if covariance is None or alpha < MIN_CALIBRATED_RATE:
        return split
    v = np.asarray(covariance, float)
    if v.shape != (_P, _P) or not np.all(np.isfinite(v)):
        return split
    try:
        corr = signature_correlation(v)
    except np.linalg.LinAlgError:
        return split
    if not np.all(np.isfinite(corr)):
        return split
    key = tuple(float(x) for x in (np.round(corr / CORRELATION_STEP) * CORRELATION_STEP).ravel())
    calibrated = _calibrated_threshold(key, float(alpha), has_joint_check(baseline))
    return min(split, max(float(normal_isf(alpha)), calibrated))


def _dof(v_aa: float, omega_aa: float, coupled: bool) -> float:
    """Welch-Satterthwaite degrees of freedom of a variance ``v_aa`` whose uncertain part has ``Omega`` ``omega_aa``,
    less the three other directions estimated with it when the baseline's correlations were estimated
    (``coupled``; a version-1 baseline has none)."""
    if omega_aa <= 0 or not math.isfinite(omega_aa):
        return math.inf
    nu = (v_aa / omega_aa) ** 2
    return math.inf if nu >= NORMAL_DOF else max(nu - (_P - 1 if coupled else 0), 1.0)


def _tail(stat: float, nu: float) -> float:
    """The probability that a healthy t-distributed signature exceeds ``stat`` (the statistic scaled to the
    multivariate-t predictive)."""
    return student_t_sf(stat, nu)


def _normal_equivalent(stat: float, nu: float) -> float:
    """The signed normal-equivalent z of a t statistic with ``nu`` degrees of freedom: the normal quantile of its
    tail probability (the statistic itself where that tail underflows, far beyond any threshold)."""
    tail = _tail(abs(stat), nu)
    return math.copysign(float(normal_isf(tail)) if tail > 0 else abs(stat), stat)


@dataclass(frozen=True)
class JointTest:
    """The joint statistics of one test against a baseline (log deviations, see the module docstring).

    Attributes:
        deviation: ``d``, (4,); covariance: ``V``, (4, 4).
        z: normal-equivalent signed z of each parameter's change, (4,).
        change: each parameter's estimated log change under its signature, (4,); change_std: its 1-sigma, (4,).
        dof: the degrees of freedom of each signature (``inf``: normal), (4,).
        t2: the joint ``T^2``; t2_dof: its degrees of freedom; t2_p: its tail probability.
    """

    deviation: FloatArray
    covariance: FloatArray
    z: FloatArray
    change: FloatArray
    change_std: FloatArray
    dof: FloatArray
    t2: float
    t2_dof: float
    t2_p: float


def joint_test(log_params: FloatArray, ident_cov: FloatArray, baseline: Baseline) -> JointTest:
    """The signatures and the joint statistic of identified log-parameters (with their identification
    covariance, (4, 4)) against a baseline."""
    d = np.asarray(log_params, float) - baseline.mean_log
    u = baseline.predictive_covariance
    omega = baseline.uncertainty_matrix
    v = u + np.asarray(ident_cov, float)
    v = 0.5 * (v + v.T)
    w = np.linalg.inv(v)
    wd = w @ d
    z = np.zeros(_P)
    change = np.zeros(_P)
    change_std = np.zeros(_P)
    dofs = np.zeros(_P)
    coupled = bool(np.any(u - np.diag(np.diag(u))))
    lost = _P - 1 if coupled else 0
    for k in range(_P):
        a = w[:, k]
        v_aa = float(w[k, k])
        # a baseline of independent spreads (a version-1 file) measured them with the recordings' own noise in:
        # this test's noise is no known extra part, and its degrees of freedom are the recordings'
        known = v_aa if coupled else float(a @ u @ a)
        nu = _dof(known, float(a @ omega @ a), coupled)
        raw = float(wd[k]) / math.sqrt(v_aa)
        scale = 1.0 if math.isinf(nu) else math.sqrt(nu / (nu + lost))
        stat = raw * scale
        z[k] = _normal_equivalent(stat, nu)
        change[k] = float(wd[k]) / v_aa
        change_std[k] = 1.0 / math.sqrt(v_aa) / scale
        dofs[k] = nu
    t2 = float(d @ wd)
    # the joint statistic's degrees of freedom: those of the least known direction
    evals, evecs = np.linalg.eigh(v)
    half = evecs / np.sqrt(np.clip(evals, 1e-300, None))
    top = float(np.max(np.linalg.eigvalsh(half.T @ omega @ half))) if np.any(omega) else 0.0
    nu_joint = math.inf if top <= 0 or 1.0 / top ** 2 >= NORMAL_DOF else 1.0 / top ** 2
    if math.isinf(nu_joint):
        t2_p = chi2_sf(t2, _P)
    else:
        nu_joint = max(nu_joint, float(_P))
        t2_p = f_sf(t2 * (nu_joint - _P + 1) / (_P * nu_joint), _P, nu_joint - _P + 1)
    return JointTest(d, v, z, change, change_std, dofs, t2, nu_joint, t2_p)


def t2_threshold(alpha: float, nu: float) -> float:
    """The joint ``T^2`` a healthy test exceeds with probability ``alpha`` (``nu`` degrees of freedom)."""
    if math.isinf(nu):
        return float(chi2_ppf(1.0 - alpha, _P))
    return float(f_ppf(1.0 - alpha, _P, nu - _P + 1) * _P * nu / (nu - _P + 1))


def decide(ident: Identification, baseline: Baseline) -> Decision:
    """The verdict for one identification against a baseline."""
    threshold = detection_threshold(baseline)  # until the test's covariance is known
    alpha = baseline.false_alarm_rate
    if ident.fit_ratio > NONLINEAR_FIT_RATIO:
        return Decision(
            Verdict.FAULTY,
            f"the linear model cannot explain the response (residual {ident.fit_ratio:.1f} x the noise): a "
            "nonlinear fault such as dry friction in the hinges or free play in the pan-head guide",
            FaultEstimate("nonlinear", None, None), {}, threshold)
    stat = ident.relative_std
    cov = np.asarray(ident.relative_cov, float)
    if (not np.all(np.isfinite(stat)) or float(np.max(stat)) > MAX_STATISTICAL_STD
            or not np.all(np.isfinite(cov))):
        worst = FITTED[int(np.nanargmax(np.where(np.isfinite(stat), stat, np.inf)))]
        known = np.where(np.isfinite(stat), stat, np.nan)
        shown = f"{100 * float(np.nanmax(known)):.0f} %" if np.any(np.isfinite(known)) else "not at all"
        return Decision(Verdict.UNKNOWN, f"too little information in the response to judge ({worst} known only to "
                        f"{shown})", None, {}, threshold)
    log_params = np.log(np.array([getattr(ident.params, k) for k in FITTED]))
    jt = joint_test(log_params, cov, baseline)
    z = {k: float(jt.z[i]) for i, k in enumerate(FITTED)}
    threshold = detection_threshold(baseline, jt.covariance)
    share = normal_sf(threshold)  # each check's tail probability
    joint = has_joint_check(baseline)
    t2_limit = t2_threshold(share, jt.t2_dof) if joint else None
    joint_text = (f"joint T2 {jt.t2:.1f}, threshold {t2_limit:.1f}" if t2_limit is not None else
                  "no joint statistic: the baseline has no correlations")
    fired = [(k, sign) for k, sign in SIGNATURES if sign * z[k] > threshold]
    joint_fired = joint and jt.t2_p < share
    rate = f"{100 * alpha:g} % false alarms"
    weakest = float(np.min(jt.dof))
    if weakest < WEAK_BASELINE_DOF:
        rate += (f"; note: the baseline knows its spread to only {weakest:.1f} degrees of freedom (few recordings, "
                 "no prior): only gross faults show")
    if not fired and not joint_fired:
        worst = max(FITTED, key=lambda k: abs(z[k]))
        return Decision(Verdict.HEALTHY, f"every identified parameter inside the healthy spread (largest |z| "
                        f"{abs(z[worst]):.2f} on {worst}, threshold {threshold:.2f}; {joint_text}; for {rate})", None,
                        z, threshold, jt.t2, t2_limit)
    candidates = [k for k, _ in fired] or list(FITTED)
    worst = max(candidates, key=lambda k: abs(z[k]))
    i = FITTED.index(worst)
    kind = FAULT_OF_PARAMETER[worst]
    relative = math.expm1(float(jt.change[i]))
    severity = relative if kind == "head_mass_change" else -relative
    nu = float(jt.dof[i])
    q = 1.959963984540054 if math.isinf(nu) else student_t_ppf(0.975, round(nu, 1))
    uncertainty = float(q * jt.change_std[i] * math.exp(float(jt.change[i])))
    fault = FaultEstimate(kind, float(severity), uncertainty)
    change = "loss" if kind != "head_mass_change" else "change"
    if severity < 0 and kind != "head_mass_change":
        change = "increase (negative loss)"
    evidence = (f"|z| {abs(z[worst]):.1f} > {threshold:.2f}" if fired else
                f"joint T2 {jt.t2:.1f} > {t2_limit:.1f}, largest |z| {abs(z[worst]):.1f} on {worst}")
    text = (f"{COMPONENT[kind]}: {worst} {change} of {100 * abs(severity):.1f} % +- {100 * uncertainty:.1f} % "
            f"({evidence} for {rate})")
    if abs(severity) >= FAULTY_SEVERITY:
        return Decision(Verdict.FAULTY, text, fault, z, threshold, jt.t2, t2_limit)
    return Decision(Verdict.DEGRADED, text + f"; below the {100 * FAULTY_SEVERITY:g} % repair limit", fault, z,
                    threshold, jt.t2, t2_limit)
