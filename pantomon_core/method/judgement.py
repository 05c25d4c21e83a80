"""The judgement: whether the identified pantograph is inside the healthy spread, and if not, what is faulty.

Everything is judged in the joint space of the four identified parameters (c_p, k_p, k_s, m_s), in the logarithms
of their ratios to the baseline's healthy mean: ``d = log(theta / mean)``. A free response fixes only ratios to
m_p, so a unit whose m_p is 2 % off moves all four together; the baseline's covariance holds that correlation,
and this test's identification covariance (from its fit's Jacobian) holds the correlations of its noise. A healthy
test's ``d`` has the covariance ``V = baseline variation + uncertainty of the baseline mean + this test's
identification covariance``; the baseline's part is known only to its degrees of freedom (few recordings), this
test's part is known (Welch-Satterthwaite degrees of freedom ``nu_a = (a' V a / a' Omega a)**2`` in direction
``a``; Student-t with ``nu_a - 3``, the multivariate-t predictive of a normal-inverse-Wishart posterior).

Checks, each with its own threshold, chosen together so that a healthy pantograph fails any of them with the stated
false-alarm rate ``alpha`` (against a version-1 baseline, independent spreads without correlations, the joint check
is left out and the five signatures share ``alpha``):

- five **fault signatures**, one-sided: ``c_p`` falls (dashpot leak), ``k_p`` falls (principal spring loss),
  ``k_s`` falls (head spring loss), ``m_s`` rises or falls (head mass change). Each is the generalised likelihood
  ratio for a change of that one parameter: ``z_k = (V^-1 d)_k / sqrt((V^-1)_kk)``, whose estimate of the change,
  ``(V^-1 d)_k / (V^-1)_kk``, takes out what the other three explain (such as a common m_p offset);
- the **joint** Hotelling statistic ``T^2 = d' V^-1 d`` (F distribution), for any other change.

The ``z`` reported are normal-equivalent (the normal quantile of each signature's t tail probability). **The
thresholds** (:func:`signature_thresholds`; the rule's one home): the joint check keeps the equal split's share of the
rate, its tail probability ``alpha / 6``; the signatures share the rest so that every fault kind's 95 % detectable
change is the same, and as small as the family's rate allows. A change ``L`` (in the log of the parameter) of the
fault its signature looks for moves that signature's ``z`` by ``L / sigma_k``, ``sigma_k = 1 / sqrt((V^-1)_kk)`` the
signature's standard deviation of the change (this test's noise, the baseline's variation and the uncertainty of its
mean, all in ``V``), so the signature finds it in 95 % of tests when ``L = sigma_k (c_k + z_95)`` (against a spread
known to ``nu_k`` degrees of freedom: ``L / s_k = tau_k + t_95``, with ``s_k`` the t statistic's unit, ``tau_k`` the
raw t whose tail is ``Phi(-c_k)`` and ``t_95`` the t's 95 % quantile, :func:`_threshold_of`). With every ``c_k`` the
threshold that finds ``L`` so (at least the single check's ``Phi^-1(1 - alpha)``), the family's rate falls as ``L``
grows: ``L`` is the smallest at which the signatures (correlated as ``V^-1``, and with the joint check beside them)
fail a healthy test with probability ``alpha`` in the normal limit, found on a fixed seeded sample of standard normal
vectors (:data:`NULL_DRAWS`, antithetic) mapped through that correlation (cached on the correlation, the ratios of the
``sigma_k`` and the degrees of freedom, rounded): deterministic, a few milliseconds. A well identified signature
(``k_s``, known about twice as well as ``c_p``) gets a high threshold: the rate is spent where a fault is hardest to
see. With a baseline known to few degrees of freedom the statistics share one uncertain spread, which makes their
failures more alike and the family's rate, if anything, lower. For ``alpha`` below :data:`MIN_CALIBRATED_RATE` (too
few null draws beyond it), or where the test's covariance is not known, every check gets the equal split's
``Phi^-1(1 - alpha / 6)``, which bounds the family's rate for any correlation.

Verdicts:
- ``HEALTHY``: no check fails.
- ``DEGRADED``: a significant change (detected) whose severity is below ``FAULTY_SEVERITY`` (20 %):
  keep the pantograph in service, plan the repair of the named component.
- ``FAULTY``: a detected fault of severity >= 20 %, or a response the linear model cannot explain
  (fit residual over ``NONLINEAR_FIT_RATIO`` times the noise: friction, free play): pull the pantograph.
- ``UNKNOWN``: the data cannot support a judgement (never ``HEALTHY`` on bad data).

When a signature fails, the fault named is the signature with the largest statistic in its fault's direction (the
likeliest single change: with a threshold each, it may be another than the one that failed); when only the joint
check fails, the parameter with the largest ``|z|``, a rise then being reported as a negative loss. Its severity is
the signature's estimate of the change, with a 95 % half-width. The threshold that decided (``Decision.threshold``,
``threshold_of``) is the failed signature's (the named one's when it failed; the joint check's when it decided
alone); for HEALTHY, that of the signature nearest its threshold.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import AnalysisError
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
from pantomon_core.typing import FloatArray

FAULT_OF_PARAMETER = {"c_p": "dashpot_leak", "k_p": "principal_spring_loss", "k_s": "head_spring_loss",
                      "m_s": "head_mass_change"}
SIGNATURES = (("c_p", -1), ("k_p", -1), ("k_s", -1), ("m_s", -1), ("m_s", +1))
"""The fault library's changes, each tested one-sided: the parameter and the sign of its change."""
CHECKS = len(SIGNATURES) + 1
"""The five signatures and the joint statistic.

An equal split of the false-alarm rate over them bounds the family's rate for any correlation (the threshold where
a test's covariance is not known).
"""


def has_joint_check(baseline: Baseline) -> bool:
    """Whether the joint statistic is one of the checks against a baseline.

    Parameters
    ----------
    baseline : Baseline
        What healthy looks like.

    Returns
    -------
    bool
        False against a baseline whose spread was estimated without its correlations (a version-1 file of
        recordings: independent spreads), whose ``T^2`` would read every common shift as a fault.
    """
    u = baseline.predictive_covariance
    return bool(np.any(u - np.diag(np.diag(u)))) or not np.any(baseline.uncertainty_matrix)


def checks(baseline: Baseline) -> int:
    """How many checks share the false-alarm rate against a baseline.

    Parameters
    ----------
    baseline : Baseline
        What healthy looks like.

    Returns
    -------
    int
        The five signatures, and the joint statistic where :func:`has_joint_check`.
    """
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
    """The judgement of one identification.

    Parameters
    ----------
    verdict : Verdict
        The verdict.
    reason : str
        Why, in words.
    fault : FaultEstimate or None
        The fault; None for HEALTHY and UNKNOWN.
    z : dict of str to float
        The normal-equivalent z of each parameter's signature.
    threshold : float
        The threshold that decided, as a normal-equivalent z.
    statistic : float or None
        The joint statistic ``T^2``; None when none was computed.
    statistic_threshold : float or None
        Its threshold; None with it, or against a baseline without the joint check.
    thresholds : dict of str to float
        Every signature's threshold by parameter, with the joint check's (``joint``).
    threshold_of : str
        The check ``threshold`` is of: a parameter's signature, or ``joint``.

    Raises
    ------
    ValueError
        A fault on a HEALTHY or UNKNOWN decision, or none on a DEGRADED or FAULTY one: a programming error.
    """

    verdict: Verdict
    reason: str
    fault: FaultEstimate | None
    z: dict[str, float]
    threshold: float
    statistic: float | None = None
    statistic_threshold: float | None = None
    thresholds: dict[str, float] = field(default_factory=dict)
    threshold_of: str = ""

    def __post_init__(self) -> None:
        """Refuse a decision that contradicts itself (see Raises)."""
        if (self.fault is None) != (self.verdict in (Verdict.HEALTHY, Verdict.UNKNOWN)):
            raise ValueError(f"a {self.verdict} decision {'needs' if self.fault is None else 'has no'} fault")

    @property
    def key(self) -> VerdictKey:
        """The verdict and the fault type (None without a fault): what two decisions agree on."""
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
    """The first half of the null sample, ``u`` (4, NULL_DRAWS / 2), and each draw's ``T^2 = |u|^2``.

    The other half is ``-u``, whose ``T^2`` is the same.
    """
    half = np.random.default_rng(_NULL_SEED).standard_normal((_P, NULL_DRAWS // 2))
    return half, np.sum(half * half, axis=0)


@functools.lru_cache(maxsize=1)
def _chi2_4_normal_grid() -> tuple[FloatArray, FloatArray]:
    """``-log`` of the normal tail on a grid of z (for the normal-equivalent of a ``T^2``), and the grid."""
    grid = np.linspace(-2.0, 12.0, 2801)
    return np.array([-math.log(normal_sf(float(g))) for g in grid]), grid


@functools.lru_cache(maxsize=16)
def _null_tail(alpha: float) -> tuple[FloatArray, FloatArray]:
    """The draws of the null sample that can exceed the single check's threshold ``Phi^-1(1 - alpha)``.

    No statistic of a draw exceeds its length ``|u|``, and the family's threshold is never below the single check's;
    with the normal-equivalent of each one's ``T^2`` (chi-square with 4 degrees of freedom, whose tail is
    ``exp(-x/2) (1 + x/2)``): only these, as a new process pays for every draw it maps.
    """
    half, x = _null_sample()
    keep = x > float(normal_isf(alpha)) ** 2
    kept = half[:, keep]
    x_kept = x[keep]
    minus_log_grid, grid = _chi2_4_normal_grid()
    joint_z = np.interp(0.5 * x_kept - np.log1p(0.5 * x_kept), minus_log_grid, grid)
    return np.ascontiguousarray(np.hstack([kept, -kept])), np.concatenate([joint_z, joint_z])


DETECTION_PROBABILITY = 0.95
"""The thresholds make every fault kind's change found in this fraction of tests the same
(:func:`signature_thresholds`)."""
_Z_DETECT = 1.6448536269514722  # Phi^-1(DETECTION_PROBABILITY)
JOINT = "joint"
"""The joint check's name among the thresholds."""


@dataclass(frozen=True)
class Thresholds:
    """The checks' thresholds against one test's ``V`` (:func:`signature_thresholds`).

    Parameters
    ----------
    signature : dict of str to float
        Each parameter's signature threshold on its normal-equivalent ``|z|`` (both of ``m_s``'s directions share
        one), by name.
    joint_tail : float or None
        The joint check fails where its tail probability is below this; None: no joint check.
    detectable_log_change : float or None
        The change (log of the parameter) every signature finds in :data:`DETECTION_PROBABILITY` of
        healthy-but-changed tests, in the normal limit; None: not calibrated, the equal split.
    """

    signature: dict[str, float]
    joint_tail: float | None
    detectable_log_change: float | None = None

    @property
    def joint(self) -> float | None:
        """The joint check's threshold as a normal-equivalent z (None: no joint check)."""
        return None if self.joint_tail is None else float(normal_isf(self.joint_tail))

    def as_dict(self) -> dict[str, float]:
        """The thresholds as the JSON results carry them.

        Returns
        -------
        dict of str to float
            Each signature's, and the joint check's (``joint``, a normal-equivalent z) when there is one.
        """
        out = dict(self.signature)
        if self.joint_tail is not None:
            out[JOINT] = float(normal_isf(self.joint_tail))
        return out


def _uniform(c: float, alpha: float, joint: bool) -> Thresholds:
    return Thresholds({k: c for k in FITTED}, alpha / CHECKS if joint else None)


_T_GRID = np.geomspace(0.25, 1e7, 240)
"""Raw t values on which a signature's normal-equivalent z is tabulated (:func:`_t_table`), log-spaced."""
_LOG_T_GRID = np.log(_T_GRID)
T_AS_NORMAL_DOF = 5000.0
"""Beyond this many degrees of freedom a signature's t is taken as normal for its threshold (its 95 % quantile then
differs by 0.03 % from the normal's)."""


def _dof_key(nu: float) -> float:
    """Degrees of freedom as the thresholds' cache keys them: 2 % steps (``inf``: the normal)."""
    if not math.isfinite(nu) or nu >= T_AS_NORMAL_DOF:
        return math.inf
    return float(round(math.exp(round(math.log(max(nu, 1.0)) / 0.02) * 0.02), 6))


@functools.lru_cache(maxsize=512)
def _t_table(nu: float) -> tuple[FloatArray, float]:
    """The normal-equivalent z of each raw t value of :data:`_T_GRID` with ``nu`` degrees of freedom (increasing).

    With the t's :data:`DETECTION_PROBABILITY` quantile: a signature whose noise is ``t_nu`` and whose fault shifts
    it by ``delta`` is found beyond the t value ``tau`` in 95 % of tests when ``delta = tau + quantile``.
    """
    if math.isinf(nu):
        return _T_GRID, _Z_DETECT
    z = np.array([normal_isf(tail) if (tail := student_t_sf(float(t), nu)) > 0 else float(t) for t in _T_GRID])
    return np.maximum.accumulate(z), float(student_t_ppf(DETECTION_PROBABILITY, nu))


def _raw_of(z: FloatArray, nu: float) -> FloatArray:
    """The raw t values whose normal-equivalent is ``z`` (``nu`` degrees of freedom).

    Log-linear between the table's points.
    """
    if math.isinf(nu):
        return z
    table, _ = _t_table(nu)
    return np.exp(np.interp(z, table, _LOG_T_GRID))


def _threshold_of(change: float, scale: float, nu: float, c_min: float) -> float:
    """The normal-equivalent threshold at which a signature finds the change ``change`` in 95 % of tests.

    The signature's standard deviation is ``scale`` (of the log change) and its degrees of freedom ``nu``; the
    threshold is at least ``c_min``.
    """
    _, quantile = _t_table(nu)
    raw = change / scale - quantile
    if math.isinf(nu):
        return max(c_min, raw)
    return max(c_min, _normal_equivalent(raw, nu))


@functools.lru_cache(maxsize=32)
def _null_signatures(corr: tuple[float, ...], alpha: float, joint: bool
                     ) -> tuple[tuple[tuple[npt.NDArray[np.int64], FloatArray], ...], npt.NDArray[np.bool_], int]:
    """The draws of the null sample (:func:`_null_tail`) a healthy test's signatures take beyond the floor.

    The signatures have the null correlation ``corr`` (flattened 4 x 4); the floor is ``Phi^-1(1 - alpha)`` (no
    threshold is below it). For each of :data:`SIGNATURES` the draws' indices and its statistic there; which of the
    draws fail the joint check at ``alpha / 6`` (``joint``; else none); and how many draws there are. Few: about
    ``alpha`` of the sample each.
    """
    r = np.array(corr, float).reshape(_P, _P)
    evals, evecs = np.linalg.eigh(r)
    factor = evecs * np.sqrt(np.clip(evals, 0.0, None))  # factor @ factor.T = r, also where rounding left it singular
    u, joint_z = _null_tail(alpha)
    c_min = float(normal_isf(alpha))
    rows: dict[int, FloatArray] = {}
    out = []
    for name, sign in SIGNATURES:
        k = FITTED.index(name)
        if k not in rows:  # a row of factor @ u, as sums of rows (a (4, n) matrix product is slower on few cores)
            rows[k] = sum((float(factor[k, j]) * u[j] for j in range(_P)), np.zeros(u.shape[1]))
        over = np.flatnonzero(sign * rows[k] > c_min)
        out.append((over, sign * rows[k][over]))
    joint_fails = joint_z > float(normal_isf(alpha / CHECKS)) if joint else np.zeros(u.shape[1], bool)
    return tuple(out), joint_fails, int(u.shape[1])


@functools.lru_cache(maxsize=1 << 16)
def _calibrated_change(corr: tuple[float, ...], log_scale: tuple[float, ...], dofs: tuple[float, ...],
                       alpha: float, joint: bool) -> float | None:
    """The smallest change ``L`` (in units of the first signature's scale) the checks find as the rule asks.

    The signatures have the null correlation ``corr`` (flattened 4 x 4), the scales ``exp(log_scale)`` (relative
    to the first's) and degrees of freedom ``dofs``; each at the threshold that finds ``L`` in 95 % of tests
    (:func:`_threshold_of`), with the joint check at ``alpha / 6`` beside them (``joint``), they fail a healthy
    test with probability ``alpha``. None when the null sample cannot tell.
    """
    scale = np.exp(np.array(log_scale, float))
    beyond = round(alpha * NULL_DRAWS)  # draws some check must fail
    signatures, joint_fails, n = _null_signatures(corr, alpha, joint)
    # each draw's largest L at which a signature still fails it: scale_k (raw(s) + quantile_k) over its signatures
    # beyond the floor (a draw whose signatures are all below it fails at no L)
    index = np.concatenate([over for over, _ in signatures])
    value = np.concatenate([scale[FITTED.index(name)] * (_raw_of(s, dofs[FITTED.index(name)])
                                                         + _t_table(dofs[FITTED.index(name)])[1])
                            for (name, _), (_, s) in zip(SIGNATURES, signatures, strict=True)])
    largest = np.full(n, -np.inf)
    np.maximum.at(largest, index, value)
    left = beyond - int(np.count_nonzero(joint_fails))
    counted = np.zeros(n, bool)
    counted[index] = True  # (not np.unique: it imports numpy.ma, a seventieth of a second of a new process)
    largest = largest[counted & ~joint_fails]
    if left < 1 or left > largest.shape[0]:
        return None
    k = largest.shape[0] - left  # ``left`` draws lie above the value just below them
    if k == 0:
        return None
    kth = float(np.partition(largest, k - 1)[k - 1])
    return kth if math.isfinite(kth) else None


def signature_correlation(covariance: FloatArray) -> FloatArray:
    """The correlation of a healthy test's signatures.

    Parameters
    ----------
    covariance : ndarray of float, shape (4, 4)
        ``V``, the covariance of the test's log deviation ``d ~ N(0, V)``.

    Returns
    -------
    ndarray of float, shape (4, 4)
        The correlation of the scaled components of ``V^-1 d``: that of ``V^-1``.
    """
    w = np.linalg.inv(0.5 * (covariance + covariance.T))
    s = np.sqrt(np.diag(w))
    return np.asarray(w / np.outer(s, s), float)


def signature_thresholds(baseline: Baseline, covariance: FloatArray | None = None,
                         change_std: FloatArray | None = None, dof: FloatArray | None = None) -> Thresholds:
    """The checks' thresholds against a healthy test.

    Parameters
    ----------
    baseline : Baseline
        What healthy looks like.
    covariance : ndarray of float, shape (4, 4), optional
        ``V``, the covariance of the test's log deviation; None: not known (nothing to judge yet).
    change_std : ndarray of float, shape (4,), optional
        Each signature's standard deviation of its change (of the t statistic's unit), :class:`JointTest`'s;
        None: ``1 / sqrt((V^-1)_kk)``.
    dof : ndarray of float, shape (4,), optional
        Each signature's degrees of freedom; None: normal.

    Returns
    -------
    Thresholds
        The one rule of the module docstring: each fault kind's 95 % detectable change made the same and as small
        as the baseline's false-alarm rate allows. Without ``V``, or for a rate below
        :data:`MIN_CALIBRATED_RATE`: the equal split's ``Phi^-1(1 - alpha / checks)`` for every check, which
        bounds the family's rate for any correlation.
    """
    alpha = baseline.false_alarm_rate
    joint = has_joint_check(baseline)
    split = float(normal_isf(alpha / checks(baseline)))
    if covariance is None or alpha < MIN_CALIBRATED_RATE:
        return _uniform(split, alpha, joint)
    v = np.asarray(covariance, float)
    if v.shape != (_P, _P) or not np.all(np.isfinite(v)):
        return _uniform(split, alpha, joint)
    try:
        corr = signature_correlation(v)
        w = np.linalg.inv(0.5 * (v + v.T))
    except np.linalg.LinAlgError:
        return _uniform(split, alpha, joint)
    scale = 1.0 / np.sqrt(np.diag(w)) if change_std is None else np.asarray(change_std, float)
    nus = np.full(_P, math.inf) if dof is None else np.asarray(dof, float)
    if not (np.all(np.isfinite(corr)) and np.all(np.isfinite(scale)) and np.all(scale > 0)):
        return _uniform(split, alpha, joint)
    step = CORRELATION_STEP
    key = tuple(float(x) for x in (np.round(corr / step) * step).ravel())
    log_ratio = tuple(float(x) for x in np.round(np.log(scale / scale[0]) / step) * step)
    dof_keys = tuple(_dof_key(float(x)) for x in nus)
    change = _calibrated_change(key, log_ratio, dof_keys, float(alpha), joint)
    if change is None:
        return _uniform(split, alpha, joint)
    ratio = np.exp(np.array(log_ratio))
    c_min = float(normal_isf(alpha))
    signature = {k: _threshold_of(change, float(ratio[i]), dof_keys[i], c_min) for i, k in enumerate(FITTED)}
    return Thresholds(signature, alpha / CHECKS if joint else None, change * float(scale[0]))


def _dof(v_aa: float, omega_aa: float, coupled: bool) -> float:
    """Welch-Satterthwaite degrees of freedom of a variance ``v_aa`` whose uncertain part has ``Omega`` ``omega_aa``.

    Less the three other directions estimated with it when the baseline's correlations were estimated
    (``coupled``; a version-1 baseline has none).
    """
    if omega_aa <= 0 or not math.isfinite(omega_aa):
        return math.inf
    nu = (v_aa / omega_aa) ** 2
    return math.inf if nu >= NORMAL_DOF else max(nu - (_P - 1 if coupled else 0), 1.0)


def _tail(stat: float, nu: float) -> float:
    """The probability that a healthy t-distributed signature exceeds ``stat``.

    The statistic is scaled to the multivariate-t predictive.
    """
    return student_t_sf(stat, nu)


def _normal_equivalent(stat: float, nu: float) -> float:
    """The signed normal-equivalent z of a t statistic with ``nu`` degrees of freedom.

    The normal quantile of its tail probability (the statistic itself where that tail underflows, far beyond any
    threshold).
    """
    tail = _tail(abs(stat), nu)
    return math.copysign(float(normal_isf(tail)) if tail > 0 else abs(stat), stat)


@dataclass(frozen=True)
class JointTest:
    """The joint statistics of one test against a baseline (log deviations, see the module docstring).

    Parameters
    ----------
    deviation : ndarray of float, shape (4,)
        ``d``, the log deviation from the baseline's healthy mean.
    covariance : ndarray of float, shape (4, 4)
        ``V``, its covariance.
    z : ndarray of float, shape (4,)
        The normal-equivalent signed z of each parameter's change.
    change : ndarray of float, shape (4,)
        Each parameter's estimated log change under its signature.
    change_std : ndarray of float, shape (4,)
        Its 1-sigma.
    dof : ndarray of float, shape (4,)
        The degrees of freedom of each signature (``inf``: normal).
    t2 : float
        The joint ``T^2``.
    t2_dof : float
        Its degrees of freedom.
    t2_p : float
        Its tail probability.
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
    """The signatures and the joint statistic of identified log-parameters against a baseline.

    Parameters
    ----------
    log_params : ndarray of float, shape (4,)
        The logarithms of the identified c_p (N s/m), k_p (N/m), k_s (N/m) and m_s (kg).
    ident_cov : ndarray of float, shape (4, 4)
        Their identification covariance.
    baseline : Baseline
        What healthy looks like.

    Returns
    -------
    JointTest
        The test's statistics.
    """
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
    """The joint ``T^2`` a healthy test exceeds with a probability.

    Parameters
    ----------
    alpha : float
        The probability.
    nu : float
        The statistic's degrees of freedom (``inf``: chi-square).

    Returns
    -------
    float
        The threshold.
    """
    if math.isinf(nu):
        return float(chi2_ppf(1.0 - alpha, _P))
    return float(f_ppf(1.0 - alpha, _P, nu - _P + 1) * _P * nu / (nu - _P + 1))


def _side(name: str, z: float) -> float:
    """A parameter's signature statistic in the direction its fault moves it (``m_s``: either)."""
    return abs(z) if name == "m_s" else -z


def decide(ident: Identification, baseline: Baseline) -> Decision:
    """The verdict for one identification against a baseline.

    Parameters
    ----------
    ident : Identification
        The identified model.
    baseline : Baseline
        What healthy looks like.

    Returns
    -------
    Decision
        HEALTHY, DEGRADED or FAULTY with the fault and the evidence; UNKNOWN when the parameters are known too
        poorly; FAULTY (nonlinear) when the linear model cannot explain the response.

    Raises
    ------
    AnalysisError
        A fault found by neither a parameter's test nor the joint one: a programming error, never a user's.
    """
    uniform = signature_thresholds(baseline)  # until the test's covariance is known: the equal split
    threshold = min(uniform.signature.values())
    alpha = baseline.false_alarm_rate
    if ident.fit_ratio > NONLINEAR_FIT_RATIO:
        return Decision(
            Verdict.FAULTY,
            f"the linear model cannot explain the response (residual {ident.fit_ratio:.1f} x the noise): a "
            "nonlinear fault such as dry friction in the hinges or free play in the pan-head guide",
            FaultEstimate("nonlinear", None, None), {}, threshold, thresholds=uniform.as_dict())
    stat = ident.relative_std
    cov = np.asarray(ident.relative_cov, float)
    if (not np.all(np.isfinite(stat)) or float(np.max(stat)) > MAX_STATISTICAL_STD
            or not np.all(np.isfinite(cov))):
        worst = FITTED[int(np.nanargmax(np.where(np.isfinite(stat), stat, np.inf)))]
        known = np.where(np.isfinite(stat), stat, np.nan)
        shown = f"{100 * float(np.nanmax(known)):.0f} %" if np.any(np.isfinite(known)) else "not at all"
        return Decision(Verdict.UNKNOWN, f"too little information in the response to judge ({worst} known only to "
                        f"{shown})", None, {}, threshold, thresholds=uniform.as_dict())
    log_params = np.log(np.array([getattr(ident.params, k) for k in FITTED]))
    jt = joint_test(log_params, cov, baseline)
    z = {k: float(jt.z[i]) for i, k in enumerate(FITTED)}
    limits = signature_thresholds(baseline, jt.covariance, jt.change_std, jt.dof)
    c = limits.signature
    every = limits.as_dict()
    t2_limit = t2_threshold(limits.joint_tail, jt.t2_dof) if limits.joint_tail is not None else None
    joint_text = (f"joint T2 {jt.t2:.1f}, threshold {t2_limit:.1f}" if t2_limit is not None else
                  "no joint statistic: the baseline has no correlations")
    fired = [(k, sign) for k, sign in SIGNATURES if sign * z[k] > c[k]]
    joint_fired = limits.joint_tail is not None and jt.t2_p < limits.joint_tail
    rate = f"{100 * alpha:g} % false alarms"
    weakest = float(np.min(jt.dof))
    if weakest < WEAK_BASELINE_DOF:
        rate += (f"; note: the baseline knows its spread to only {weakest:.1f} degrees of freedom (few recordings, "
                 "no prior): only gross faults show")
    if not fired and not joint_fired:
        nearest = min(FITTED, key=lambda k: c[k] - _side(k, z[k]))
        return Decision(Verdict.HEALTHY, f"every identified parameter inside the healthy spread (nearest its "
                        f"threshold: |z| {abs(z[nearest]):.2f} on {nearest}, threshold {c[nearest]:.2f}; {joint_text}; "
                        f"for {rate})", None, z, c[nearest], jt.t2, t2_limit, every, nearest)
    # the likeliest single change names the fault (the largest statistic in its fault's direction, fired or not:
    # each signature has its own threshold); only the joint check failed: the parameter with the largest |z|
    worst = max(FITTED, key=lambda k: _side(k, z[k])) if fired else max(FITTED, key=lambda k: abs(z[k]))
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
    if fired:
        by = worst if any(k == worst for k, _ in fired) else max((k for k, _ in fired), key=lambda k: abs(z[k]))
        evidence = f"|z| {abs(z[by]):.1f} > {c[by]:.2f}" + ("" if by == worst else f" on {by}")
        decided_by, decided = by, c[by]
    elif t2_limit is not None and limits.joint is not None:
        evidence = f"joint T2 {jt.t2:.1f} > {t2_limit:.1f}, largest |z| {abs(z[worst]):.1f} on {worst}"
        decided_by, decided = JOINT, limits.joint
    else:  # a fault reported here fired one test or the joint one
        raise AnalysisError("a fault was found by neither a parameter's test nor the joint test")
    text = (f"{COMPONENT[kind]}: {worst} {change} of {100 * abs(severity):.1f} % +- {100 * uncertainty:.1f} % "
            f"({evidence} for {rate})")
    if abs(severity) >= FAULTY_SEVERITY:
        return Decision(Verdict.FAULTY, text, fault, z, decided, jt.t2, t2_limit, every, decided_by)
    return Decision(Verdict.DEGRADED, text + f"; below the {100 * FAULTY_SEVERITY:g} % repair limit", fault, z,
                    decided, jt.t2, t2_limit, every, decided_by)
