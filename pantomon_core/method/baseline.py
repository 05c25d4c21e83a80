"""Baselines: what a healthy pantograph looks like, with the spread healthy ones show.

A baseline describes the healthy identified parameters (c_p, k_p, k_s, m_s) in the logarithms of their ratios to
the reference parameter set: their healthy mean, the covariance of their healthy variation across units (and
tests), the covariance of the estimate of that mean, and how well the variation is known (its degrees of freedom,
direction by direction). A free response fixes only ratios to m_p, so a unit whose m_p is off moves all four
identified parameters together: the covariance is a full 4 x 4 matrix, not four independent spreads.

- From the model (:func:`model_baseline`): the parameter set as the mean, an assumed unit tolerance on each
  physical parameter (m_p included, which correlates the four), taken as known.
- From healthy recordings (:func:`baseline_from_identifications`, ``pantomon baseline``): the recordings'
  identified parameters combined with a prior (normally the model with its stated tolerance), whose strength is
  stated in pseudo-recordings (:func:`combine_with_prior`). Each recording's own identification covariance is
  known from its fit and is not counted as healthy variation.
- From a unit's own healthy tests: :func:`pantomon_core.method.history.unit_history_baseline`.

The file (JSON, schema ``msgs_json/baseline.schema.json``, version 2; version-1 files still load) records its
provenance and is refused, with the reason, when it does not fit the recording it is asked to judge.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pantomon_core import __version__
from pantomon_core.errors import BaselineError, MessageError, ParameterError
from pantomon_core.io import messages
from pantomon_core.model.params import FITTED, PantographParams
from pantomon_core.typing import FloatArray

if TYPE_CHECKING:
    from pantomon_core.method.identification import Identification

Matrix = tuple[tuple[float, ...], ...]
"""A 4 x 4 matrix over :data:`FITTED` (rows and columns in that order), as stored."""

SCHEMA_ID = "pantomon/baseline/2"
SCHEMA_V1 = "pantomon/baseline/1"
KINDS = ("model", "recordings", "unit_history")
DEFAULT_UNIT_SPREAD = 0.02
DEFAULT_FALSE_ALARM_RATE = 0.01
DEFAULT_PRIOR_STRENGTH = 10.0
"""Pseudo-recordings the prior's stated variation counts as, against the recordings' own scatter."""
DEFAULT_PRIOR_MEAN_STRENGTH = 1.0
"""Pseudo-recordings the prior's mean (the nominal parameters) counts as: the nominal set is as good a guess of the
healthy mean as one healthy unit."""
RATE_TOLERANCE = 0.01
_P = len(FITTED)


def software_version() -> str:
    """The software version a baseline or verdict records.

    Returns
    -------
    str
        pantomon's version.
    """
    return __version__


def params_digest(params: PantographParams) -> str:
    """A short hash of a parameter set, to tell whether a baseline was made for it.

    Parameters
    ----------
    params : PantographParams
        The parameter set.

    Returns
    -------
    str
        16 hex digits of the SHA-256 of its JSON.
    """
    text = json.dumps(params.as_dict(), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def as_matrix(a: FloatArray | Sequence[Sequence[float]]) -> Matrix:
    """A 4 x 4 array as the stored tuple of rows.

    Parameters
    ----------
    a : ndarray of float or nested sequence of float, shape (4, 4)
        The matrix.

    Returns
    -------
    tuple of tuple of float
        Its rows, symmetrised.
    """
    m = np.asarray(a, float)
    m = 0.5 * (m + m.T)
    return tuple(tuple(float(x) for x in row) for row in m)


def psd_part(a: FloatArray) -> FloatArray:
    """The positive semi-definite part of a symmetric matrix.

    Parameters
    ----------
    a : ndarray of float, shape (k, k)
        The matrix (symmetrised first).

    Returns
    -------
    ndarray of float, shape (k, k)
        ``a`` with its negative eigenvalues set to zero.
    """
    w, v = np.linalg.eigh(0.5 * (a + a.T))
    return np.asarray((v * np.clip(w, 0.0, None)) @ v.T, float)


def _check_matrix(name: str, m: Matrix) -> None:
    a = np.asarray(m, float)
    if a.shape != (_P, _P) or not np.all(np.isfinite(a)):
        raise BaselineError(f"baseline {name} must be a finite {_P} x {_P} matrix")
    scale = max(float(np.max(np.abs(a))), 1e-300)
    if float(np.min(np.linalg.eigvalsh(a))) < -1e-9 * scale:
        raise BaselineError(f"baseline {name} must be positive semi-definite")


@dataclass(frozen=True)
class Baseline:
    """A healthy reference with its spread.

    All covariances are over the logarithms of c_p, k_p, k_s, m_s (so relative: 0.02**2 is a 2 % 1-sigma), rows
    and columns in the order of :data:`FITTED`.

    Parameters
    ----------
    kind : str
        ``model``, ``recordings`` or ``unit_history``.
    params : PantographParams
        The healthy parameter set (reference responses, identification start).
    param_mean : dict of str to float
        The healthy mean of c_p (N s/m), k_p (N/m), k_s (N/m) and m_s (kg).
    param_spread : dict of str to float
        The relative 1-sigma healthy variation of each (the square roots of ``covariance``'s diagonal).
    n_recordings : int
        How many healthy recordings (or, for ``unit_history``, tests) it comes from (0: the model).
    false_alarm_rate : float
        The stated probability of calling a healthy pantograph faulty, in (0, 0.5).
    rate_hz : float or None
        The sample rate of the recordings it was made from, Hz; None: any.
    topics : tuple of (str, str) or None
        The (frame, head) topics of those recordings; None: any.
    features : dict of str to object
        The spread of other features (the paper's indices, frequency shifts), for the report.
    provenance : dict of str to object
        Where it comes from: source bags or parameters, software version, date.
    covariance : tuple of tuple of float, shape (4, 4), or None
        The healthy variation (unit to unit, test to test) of a test's identified parameters, without that test's
        own identification noise; None: ``diag(param_spread**2)``.
    mean_covariance : tuple of tuple of float, shape (4, 4), or None
        The covariance of the estimate of the healthy mean; None: zero for the model (its mean is the stated one),
        ``covariance / n`` for recordings.
    spread_uncertainty : tuple of tuple of float, shape (4, 4), or None
        How well ``covariance + mean_covariance`` is known: ``Omega`` with ``Var(a' (covariance + mean_covariance)
        a) = 2 (a' Omega a)**2`` for any direction ``a``, so the degrees of freedom in direction ``a`` are ``(a' C
        a / a' Omega a)**2``; zero: known (the model); None: as a version-1 file of its kind (``n - 1`` degrees of
        freedom for recordings).
    prior : dict of str to object or None
        What was known before the recordings and how strongly; None: nothing, or the model itself.

    Raises
    ------
    BaselineError
        An unknown kind, a false-alarm rate outside (0, 0.5), a mean or spread missing, not positive or not
        finite, or a matrix that is not a finite positive semi-definite 4 x 4 one.
    """

    kind: str
    params: PantographParams
    param_mean: dict[str, float]
    param_spread: dict[str, float]
    n_recordings: int = 0
    false_alarm_rate: float = DEFAULT_FALSE_ALARM_RATE
    rate_hz: float | None = None
    topics: tuple[str, str] | None = None
    features: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    covariance: Matrix | None = None
    mean_covariance: Matrix | None = None
    spread_uncertainty: Matrix | None = None
    prior: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        """Fill the matrices left out (see Parameters) and refuse an invalid baseline (see Raises)."""
        if self.kind not in KINDS:
            raise BaselineError(f"baseline kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if not 0.0 < self.false_alarm_rate < 0.5:
            raise BaselineError(f"false-alarm rate must be in (0, 0.5), got {self.false_alarm_rate!r}")
        for k in FITTED:
            if k not in self.param_mean or k not in self.param_spread:
                raise BaselineError(f"baseline lacks the healthy mean or spread of {k}")
            if not (math.isfinite(self.param_mean[k]) and self.param_mean[k] > 0):
                raise BaselineError(f"baseline mean of {k} must be positive, got {self.param_mean[k]!r}")
            if not (math.isfinite(self.param_spread[k]) and self.param_spread[k] >= 0):
                raise BaselineError(f"baseline spread of {k} must be >= 0, got {self.param_spread[k]!r}")
        n = self.n_recordings
        if self.covariance is None:
            object.__setattr__(self, "covariance", as_matrix(np.diag([self.param_spread[k] ** 2 for k in FITTED])))
        cov = np.asarray(self.covariance, float)
        if self.mean_covariance is None:
            legacy = self.kind == "recordings" and n >= 1
            object.__setattr__(self, "mean_covariance", as_matrix(cov / n if legacy else np.zeros((_P, _P))))
        if self.spread_uncertainty is None:
            total = cov + np.asarray(self.mean_covariance, float)
            known = self.kind == "model" or n < 2
            object.__setattr__(self, "spread_uncertainty",
                               as_matrix(np.zeros((_P, _P)) if known else total / math.sqrt(n - 1)))
        for name in ("covariance", "mean_covariance", "spread_uncertainty"):
            _check_matrix(name, getattr(self, name))

    # --- the healthy predictive ----------------------------------------------------------------------------
    @property
    def mean_log(self) -> FloatArray:
        """The healthy mean's logarithms, (4,) (``log(param_mean / 1 SI unit)``)."""
        return np.asarray(np.log(np.array([self.param_mean[k] for k in FITTED])), float)

    @property
    def covariance_matrix(self) -> FloatArray:
        """``covariance`` as an array, (4, 4)."""
        return np.asarray(self.covariance, float)

    @property
    def mean_covariance_matrix(self) -> FloatArray:
        """``mean_covariance`` as an array, (4, 4)."""
        return np.asarray(self.mean_covariance, float)

    @property
    def predictive_covariance(self) -> FloatArray:
        """How far a new healthy test's log-parameters fall from ``param_mean``, (4, 4).

        Before its own identification noise: ``covariance + mean_covariance``.
        """
        return self.covariance_matrix + self.mean_covariance_matrix

    @property
    def uncertainty_matrix(self) -> FloatArray:
        """``spread_uncertainty`` as an array, (4, 4)."""
        return np.asarray(self.spread_uncertainty, float)

    @property
    def dof(self) -> float:
        """The degrees of freedom of the predictive spread in its least known direction (``inf``: known)."""
        return spread_dof(self.predictive_covariance, self.uncertainty_matrix)

    # --- compatibility --------------------------------------------------------------------------------
    def check_fits(self, rate_hz: float | None = None, topics: tuple[str, str] | None = None,
                   params: PantographParams | None = None) -> None:
        """Refuse a recording this baseline was not made for.

        Parameters
        ----------
        rate_hz : float, optional
            The recording's sample rate, Hz; None: not checked.
        topics : tuple of (str, str), optional
            Its (frame, head) topics; None: not checked.
        params : PantographParams, optional
            The parameter set it is judged with; None: not checked.

        Raises
        ------
        BaselineError
            A rate more than :data:`RATE_TOLERANCE` off the baseline's, other topics, or another parameter set.
        """
        if rate_hz is not None and self.rate_hz is not None and abs(rate_hz / self.rate_hz - 1) > RATE_TOLERANCE:
            raise BaselineError(f"baseline made from {self.rate_hz:.4g} Hz recordings; this one is at {rate_hz:.4g} Hz")
        if topics is not None and self.topics is not None and tuple(topics) != tuple(self.topics):
            raise BaselineError(f"baseline made from topics {self.topics[0]}, {self.topics[1]}; this recording "
                                f"uses {topics[0]}, {topics[1]}")
        if params is not None and params_digest(params) != params_digest(self.params):
            raise BaselineError("baseline made for another parameter set (--params differs from the "
                                "baseline's parameters)")

    # --- file -----------------------------------------------------------------------------------------
    def as_dict(self) -> dict[str, Any]:
        """The baseline as its file holds it.

        Returns
        -------
        dict of str to object
            The JSON of a baseline file (schema ``msgs_json/baseline.schema.json``).
        """
        dof = self.dof
        return {
            "schema": SCHEMA_ID,
            "kind": self.kind,
            "params": self.params.as_dict(),
            "params_digest": params_digest(self.params),
            "param_mean": dict(self.param_mean),
            "param_spread": dict(self.param_spread),
            "n_recordings": self.n_recordings,
            "false_alarm_rate": self.false_alarm_rate,
            "rate_hz": self.rate_hz,
            "topics": list(self.topics) if self.topics else None,
            "covariance": [list(r) for r in self.covariance or ()],
            "mean_covariance": [list(r) for r in self.mean_covariance or ()],
            "spread_uncertainty": [list(r) for r in self.spread_uncertainty or ()],
            "dof": dof if math.isfinite(dof) else None,
            "prior": self.prior,
            "features": self.features,
            "provenance": self.provenance,
        }

    def summary(self) -> dict[str, Any]:
        """What a verdict quotes of its baseline.

        Returns
        -------
        dict of str to object
            Its kind, size, false-alarm rate, spread, degrees of freedom (None: known) and provenance.
        """
        dof = self.dof
        out = {"kind": self.kind, "n_recordings": self.n_recordings, "false_alarm_rate": self.false_alarm_rate,
               "param_spread": dict(self.param_spread), "dof": dof if math.isfinite(dof) else None,
               "provenance": self.provenance}
        if self.kind == "unit_history":
            out["n_tests"] = self.n_recordings
        return out

    def save(self, path: str | Path) -> None:
        """Write the baseline's file.

        Parameters
        ----------
        path : str or pathlib.Path
            The file.

        Raises
        ------
        pantomon_core.errors.MessageError
            The baseline breaks its schema (a programming error).
        OSError
            The file cannot be written.
        """
        data = self.as_dict()
        messages.validate("baseline", data)
        Path(path).write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")


def spread_dof(covariance: FloatArray, uncertainty: FloatArray) -> float:
    """The smallest degrees of freedom of a spread over the directions.

    Parameters
    ----------
    covariance : ndarray of float, shape (4, 4)
        ``C``, the spread.
    uncertainty : ndarray of float, shape (4, 4)
        ``Omega``, how well it is known.

    Returns
    -------
    float
        ``min_a (a' C a / a' Omega a)**2``, from the largest generalised eigenvalue of ``Omega`` against ``C``;
        ``inf`` when ``Omega`` is zero.
    """
    c = np.asarray(covariance, float)
    o = np.asarray(uncertainty, float)
    if not np.any(o):
        return math.inf
    w, v = np.linalg.eigh(c)
    if float(np.min(w)) <= 0:
        w = np.clip(w, 1e-30, None)
    half = v / np.sqrt(w)
    top = float(np.max(np.linalg.eigvalsh(half.T @ o @ half)))
    return math.inf if top <= 0 else 1.0 / top ** 2


def load_baseline(path: str | Path) -> Baseline:
    """Read a baseline file (version 1 or 2).

    Parameters
    ----------
    path : str or pathlib.Path
        The file.

    Returns
    -------
    Baseline
        The baseline it holds.

    Raises
    ------
    BaselineError
        A missing, corrupt or invalid file, with the reason.
    """
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        raise BaselineError(f"cannot read baseline {file}: {exc.strerror or exc}") from exc
    try:
        data = messages.decode("baseline", text)
    except MessageError as exc:
        raise BaselineError(f"baseline {file} is corrupt: {exc}") from exc
    try:
        params = PantographParams.from_mapping(data["params"], source=f"baseline {file}")
    except ParameterError as exc:
        raise BaselineError(str(exc)) from exc
    if data.get("params_digest") not in (None, params_digest(params)):
        raise BaselineError(f"baseline {file} is corrupt: its parameters do not match their digest")
    topics = data.get("topics")

    def matrix(name: str) -> Matrix | None:
        value = data.get(name)
        return as_matrix(value) if value else None

    try:
        return Baseline(
            kind=data["kind"], params=params, param_mean={k: float(v) for k, v in data["param_mean"].items()},
            param_spread={k: float(v) for k, v in data["param_spread"].items()},
            n_recordings=int(data["n_recordings"]), false_alarm_rate=float(data["false_alarm_rate"]),
            rate_hz=data.get("rate_hz"), topics=(str(topics[0]), str(topics[1])) if topics else None,
            features=data.get("features") or {}, provenance=data.get("provenance") or {},
            covariance=matrix("covariance"), mean_covariance=matrix("mean_covariance"),
            spread_uncertainty=matrix("spread_uncertainty"), prior=data.get("prior"),
        )
    except (BaselineError, ValueError) as exc:
        raise BaselineError(f"baseline {file} is corrupt: {exc}") from exc


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()


def tolerance_covariance(unit_spread: float, mass_spread: float | None = None) -> FloatArray:
    """The covariance of the identified log-parameters of units whose physical parameters vary.

    Parameters
    ----------
    unit_spread : float
        The relative 1-sigma variation of each of m_s, k_p, k_s and c_p, independently.
    mass_spread : float, optional
        That of m_p; None: ``unit_spread``.

    Returns
    -------
    ndarray of float, shape (4, 4)
        ``unit_spread**2 I + mass_spread**2 1 1'``: the identification divides all four by m_p.

    Raises
    ------
    BaselineError
        A spread that is negative, not finite, or too large to square.

    Examples
    --------
    A 2 % tolerance on each parameter and 1 % on m_p, which all four share:

    >>> tolerance_covariance(0.02, 0.01).round(6).tolist()[0]
    [0.0005, 0.0001, 0.0001, 0.0001]
    """
    mass = unit_spread if mass_spread is None else mass_spread
    if not (math.isfinite(unit_spread) and unit_spread >= 0 and math.isfinite(mass) and mass >= 0):
        raise BaselineError(f"unit and mass spreads must be >= 0, got {unit_spread!r}, {mass!r}")
    if not math.isfinite(unit_spread * unit_spread + mass * mass):
        raise BaselineError(f"unit and mass spreads too large to square, got {unit_spread!r}, {mass!r}")
    return np.asarray(unit_spread ** 2 * np.eye(_P) + mass ** 2 * np.ones((_P, _P)), float)


def model_baseline(params: PantographParams | None = None, unit_spread: float = DEFAULT_UNIT_SPREAD,
                   false_alarm_rate: float = DEFAULT_FALSE_ALARM_RATE, params_source: str = "default",
                   mass_spread: float | None = None) -> Baseline:
    """A baseline from the model.

    Parameters
    ----------
    params : PantographParams, optional
        The healthy mean; None: the default :class:`PantographParams`.
    unit_spread : float
        The assumed relative unit tolerance (1-sigma) on each physical parameter (:func:`tolerance_covariance`).
    false_alarm_rate : float
        The stated false-alarm rate, in (0, 0.5).
    params_source : str
        Where ``params`` come from, for the provenance.
    mass_spread : float, optional
        The tolerance on m_p; None: ``unit_spread``.

    Returns
    -------
    Baseline
        Of kind ``model``: the mean and the spread taken as known.

    Raises
    ------
    pantomon_core.errors.BaselineError
        A spread that is negative or not finite, or a false-alarm rate outside (0, 0.5).
    """
    p = params or PantographParams()
    cov = tolerance_covariance(unit_spread, mass_spread)
    mass = unit_spread if mass_spread is None else mass_spread
    return Baseline(
        kind="model", params=p, param_mean={k: getattr(p, k) for k in FITTED},
        param_spread={k: float(math.sqrt(cov[i, i])) for i, k in enumerate(FITTED)}, n_recordings=0,
        false_alarm_rate=false_alarm_rate, covariance=as_matrix(cov), mean_covariance=as_matrix(np.zeros((_P, _P))),
        spread_uncertainty=as_matrix(np.zeros((_P, _P))),
        provenance={"source": "model", "params": params_source, "assumed_unit_spread": unit_spread,
                    "assumed_mass_spread": mass, "software_version": software_version(), "created": _now()},
    )


@dataclass(frozen=True)
class Posterior:
    """The healthy model after the recordings, in log-parameters relative to the reference set.

    Parameters
    ----------
    mean : ndarray of float, shape (4,)
        The healthy mean.
    covariance : ndarray of float, shape (4, 4)
        The healthy variation without a test's own identification noise.
    mean_covariance : ndarray of float, shape (4, 4)
        The covariance of ``mean``.
    uncertainty : ndarray of float, shape (4, 4)
        ``Omega`` of ``covariance + mean_covariance`` (:attr:`Baseline.spread_uncertainty`).
    data_weight : ndarray of float, shape (4,)
        The share of the recordings in the variation, per direction of the prior's whitened basis (0: the prior
        alone, 1: the recordings alone).
    """

    mean: FloatArray
    covariance: FloatArray
    mean_covariance: FloatArray
    uncertainty: FloatArray
    data_weight: FloatArray


@dataclass(frozen=True)
class PooledScatter:
    """The variation of other units like this one, measured on their own repeated tests.

    Each unit's scatter about its own mean less what its tests' identification noise explains, pooled.

    Parameters
    ----------
    excess : ndarray of float, shape (4, 4)
        The pooled estimate of the variation of the log-parameters, ``sum_u (Q_u - (1 - 1/n_u) sum_i S_ui) /
        sum_u (n_u - 1)`` (unbiased when every unit varies alike; it may have negative directions, noise).
    dof : int
        Its degrees of freedom, ``sum_u (n_u - 1)``.
    units : int
        How many units it pools (each with at least 2 tests).
    tests : int
        How many tests.
    """

    excess: FloatArray
    dof: int
    units: int
    tests: int


def pooled_scatter(groups: Sequence[tuple[FloatArray, FloatArray]]) -> PooledScatter | None:
    """The pooled within-group variation of groups of repeated tests.

    Parameters
    ----------
    groups : sequence of (ndarray, ndarray)
        Each group's log-parameters, shape (n, 4), and their identification covariances, shape (n, 4, 4).

    Returns
    -------
    PooledScatter or None
        The pooled variation; None when no group has two tests.
    """
    total = np.zeros((_P, _P))
    dof = 0
    units = 0
    tests = 0
    for values, noise in groups:
        y = np.asarray(values, float).reshape(-1, _P)
        s = np.asarray(noise, float).reshape(-1, _P, _P)
        n = y.shape[0]
        if n < 2 or s.shape[0] != n:
            continue
        centred = y - y.mean(axis=0)
        total += centred.T @ centred - (1.0 - 1.0 / n) * s.sum(axis=0)
        dof += n - 1
        units += 1
        tests += n
    if dof == 0:
        return None
    excess = total / dof
    return PooledScatter(0.5 * (excess + excess.T), dof, units, tests)


def combine_with_prior(values: FloatArray, noise: FloatArray, prior_mean: FloatArray,
                       prior_mean_covariance: FloatArray | None, prior_covariance: FloatArray,
                       prior_strength: float, pooled: PooledScatter | None = None) -> Posterior:
    """The healthy mean and variation from ``n`` recordings and a prior.

    Parameters
    ----------
    values : ndarray of float, shape (n, 4)
        The recordings' log-parameters.
    noise : ndarray of float, shape (n, 4, 4)
        Their identification covariances.
    prior_mean : ndarray of float, shape (4,)
        The prior's mean.
    prior_mean_covariance : ndarray of float, shape (4, 4), or None
        Its covariance; None: no prior on the mean.
    prior_covariance : ndarray of float, shape (4, 4)
        ``Sigma_0``, the prior's variation.
    prior_strength : float
        Pseudo-recordings of ``Sigma_0`` (>= 0, ``inf`` allowed).
    pooled : PooledScatter, optional
        The same variation measured on other units' repeated tests (a unit's history judged with its fleet): their
        pooled excess counts with its degrees of freedom beside the recordings' own ``n - 1`` (the units assumed
        to vary alike; their tests' noise taken as about these recordings').

    Returns
    -------
    Posterior
        The healthy mean and variation after the recordings.

    Raises
    ------
    BaselineError
        A negative prior strength, fewer than 2 recordings with no prior on the spread, or no recordings and no
        prior on the mean.

    Notes
    -----
    The model: a recording's log-parameters are ``y_i = mu + u_i + e_i`` with the healthy variation
    ``u_i ~ N(0, Sigma)`` and its identification noise ``e_i ~ N(0, S_i)``, ``S_i`` known from its fit. The
    prior: ``Sigma`` about ``prior_covariance`` as if measured on ``prior_strength`` recordings (an
    inverse-Wishart's pseudo-observations; ``inf``: known), ``mu ~ N(prior_mean, prior_mean_covariance)`` (None:
    no prior on the mean).

    ``Sigma``: the recordings' scatter less what their identification noise explains, ``E = (Q - (1 - 1/n)
    sum S_i) / (n - 1)``, is an unbiased estimate whose own noise comes from ``Sigma + S``, while the prior's
    comes from ``Sigma`` alone. In the basis that makes the prior's total ``Sigma_0 + S`` the identity and
    ``Sigma_0`` diagonal (``rho_j``), the two are weighted by their precisions, ``m / rho_j**2`` for the prior and
    ``n - 1`` for the recordings: where a test's noise swamps the variation, a few recordings cannot tell the
    variation and the prior keeps it; where the variation dominates, this is the conjugate update ``(m Sigma_0 +
    (n - 1) E) / (m + n - 1)``. ``mu``: the generalised least-squares mean of the recordings (each weighted by
    ``(Sigma + S_i)^-1``) with the prior as one more measurement.
    """
    y = np.asarray(values, float).reshape(-1, _P)
    s = np.asarray(noise, float).reshape(-1, _P, _P)
    n = y.shape[0]
    sigma0 = np.asarray(prior_covariance, float)
    m = float(prior_strength)
    if not (m >= 0):
        raise BaselineError(f"prior strength must be >= 0 pseudo-recordings, got {prior_strength!r}")
    own_dof = max(n - 1, 0)
    extra_dof = pooled.dof if pooled is not None else 0
    dof = own_dof + extra_dof
    if dof == 0 and m == 0:
        raise BaselineError("with no prior on the spread, a baseline needs at least 2 healthy recordings")
    s_bar = s.mean(axis=0) if n else np.zeros((_P, _P))
    if dof > 0 and math.isfinite(m):
        excess = np.zeros((_P, _P))
        if own_dof:
            centred = y - y.mean(axis=0)
            excess += centred.T @ centred - (1.0 - 1.0 / n) * s.sum(axis=0)
        if pooled is not None:
            excess += pooled.dof * np.asarray(pooled.excess, float)
        excess /= dof
        total0 = sigma0 + s_bar
        total0 = total0 + 1e-12 * max(float(np.trace(total0)) / _P, 1e-30) * np.eye(_P)
        chol_inv = np.linalg.inv(np.linalg.cholesky(total0))
        rho, rot = np.linalg.eigh(chol_inv @ sigma0 @ chol_inv.T)
        rho = np.clip(rho, 1e-12, 1.0)
        to_white = rot.T @ chol_inv
        back = np.linalg.inv(to_white)
        w_prior = m / rho ** 2
        weight = dof / (w_prior + dof)
        e_white = to_white @ excess @ to_white.T
        root = np.sqrt(weight)
        sigma_white = psd_part(np.diag((1.0 - weight) * rho) + root[:, None] * e_white * root[None, :])
        est = np.diag(sigma_white)
        var = weight ** 2 * 2.0 * (est + 1.0 - rho) ** 2 / dof
        if m > 0:
            var = var + (1.0 - weight) ** 2 * 2.0 * est ** 2 / m
        sigma = back @ sigma_white @ back.T
        omega = back @ np.diag(np.sqrt(var / 2.0)) @ back.T
    else:
        weight = np.zeros(_P)
        sigma = sigma0.copy()
        omega = np.zeros((_P, _P)) if not math.isfinite(m) else sigma0 / math.sqrt(m)
    sigma = 0.5 * (sigma + sigma.T)
    # the mean: generalised least squares with the prior as one more measurement
    precision = np.zeros((_P, _P))
    weighted = np.zeros(_P)
    if prior_mean_covariance is not None:
        p0_inv = np.linalg.pinv(np.asarray(prior_mean_covariance, float), hermitian=True)
        precision += p0_inv
        weighted += p0_inv @ np.asarray(prior_mean, float)
    for yi, si in zip(y, s, strict=True):
        wi = np.linalg.inv(sigma + si + 1e-18 * np.eye(_P))
        precision += wi
        weighted += wi @ yi
    if n == 0 and prior_mean_covariance is None:
        raise BaselineError("no recordings and no prior on the mean: nothing to build a baseline from")
    mean_cov = np.linalg.inv(precision)
    mean_cov = 0.5 * (mean_cov + mean_cov.T)
    mean = mean_cov @ weighted
    # the estimate of the mean carries the uncertainty of the variation too (about its share of a test's total)
    total = sigma + s_bar
    share = float(np.trace(mean_cov @ np.linalg.pinv(total, hermitian=True))) / _P if np.any(total) else 0.0
    return Posterior(mean, sigma, mean_cov, omega * (1.0 + share), np.asarray(weight, float))


def identification_arrays(idents: Sequence[Identification], reference: PantographParams
                          ) -> tuple[FloatArray, FloatArray]:
    """The log-parameters of identifications and their identification covariances.

    Parameters
    ----------
    idents : sequence of Identification
        The identifications, n of them.
    reference : PantographParams
        The parameter set they are relative to.

    Returns
    -------
    values : ndarray of float, shape (n, 4)
        The logarithms of c_p, k_p, k_s and m_s relative to ``reference``'s.
    noise : ndarray of float, shape (n, 4, 4)
        Their identification covariances.
    """
    ref = np.array([getattr(reference, k) for k in FITTED])
    values = np.array([[getattr(i.params, k) for k in FITTED] for i in idents], float).reshape(-1, _P)
    noise = np.array([np.asarray(i.relative_cov, float) for i in idents]).reshape(-1, _P, _P)
    return np.log(values / ref), noise


def baseline_from_posterior(post: Posterior, kind: str, params: PantographParams, n: int,
                            false_alarm_rate: float, prior: dict[str, Any] | None, provenance: dict[str, Any],
                            rate_hz: float | None = None, topics: tuple[str, str] | None = None,
                            features: dict[str, Any] | None = None) -> Baseline:
    """A baseline holding a posterior.

    Parameters
    ----------
    post : Posterior
        The posterior, in log-parameters relative to ``params``.
    kind : str
        The baseline's kind.
    params : PantographParams
        The reference parameter set.
    n : int
        The recordings (or tests) it comes from.
    false_alarm_rate : float
        The stated false-alarm rate.
    prior : dict of str to object or None
        The prior's description; None: none.
    provenance : dict of str to object
        Where it comes from.
    rate_hz : float, optional
        The recordings' sample rate, Hz; None: any.
    topics : tuple of (str, str), optional
        Their (frame, head) topics; None: any.
    features : dict of str to object, optional
        The spread of other features.

    Returns
    -------
    Baseline
        The baseline.
    """
    ref = np.array([getattr(params, k) for k in FITTED])
    mean = ref * np.exp(post.mean)
    spread = np.sqrt(np.clip(np.diag(post.covariance), 0.0, None))
    return Baseline(
        kind=kind, params=params, param_mean={k: float(v) for k, v in zip(FITTED, mean, strict=True)},
        param_spread={k: float(v) for k, v in zip(FITTED, spread, strict=True)}, n_recordings=n,
        false_alarm_rate=false_alarm_rate, rate_hz=rate_hz, topics=topics, features=features or {},
        provenance=provenance, covariance=as_matrix(post.covariance), mean_covariance=as_matrix(post.mean_covariance),
        spread_uncertainty=as_matrix(post.uncertainty), prior=prior,
    )


def prior_of_model(prior: Baseline, strength: float, mean_strength: float) -> tuple[dict[str, Any], FloatArray,
                                                                                     FloatArray | None]:
    """A model baseline as a prior.

    Parameters
    ----------
    prior : Baseline
        The model baseline.
    strength : float
        Pseudo-recordings its variation counts as.
    mean_strength : float
        Pseudo-recordings its mean counts as.

    Returns
    -------
    description : dict of str to object
        The prior, as a baseline file records it.
    covariance : ndarray of float, shape (4, 4)
        Its variation.
    mean_covariance : ndarray of float, shape (4, 4), or None
        The covariance of its mean: the variation over ``mean_strength``; None when that is 0 (no prior on the
        mean).
    """
    cov = prior.covariance_matrix
    mean_cov = None if mean_strength <= 0 else (cov / mean_strength if math.isfinite(mean_strength)
                                                 else np.zeros((_P, _P)))
    desc = {"kind": prior.kind, "param_mean": dict(prior.param_mean), "param_spread": dict(prior.param_spread),
            "covariance": [list(r) for r in as_matrix(cov)], "strength": strength if math.isfinite(strength) else None,
            "mean_strength": mean_strength if math.isfinite(mean_strength) else None,
            "provenance": dict(prior.provenance)}
    return desc, cov, mean_cov


def baseline_from_identifications(idents: Sequence[Identification], params: PantographParams,
                                  sources: Sequence[str], rate_hz: float, topics: tuple[str, str],
                                  features: dict[str, Any] | None = None,
                                  false_alarm_rate: float = DEFAULT_FALSE_ALARM_RATE,
                                  min_spread: float = 0.0, prior: Baseline | None = None,
                                  prior_strength: float = DEFAULT_PRIOR_STRENGTH,
                                  prior_mean_strength: float = DEFAULT_PRIOR_MEAN_STRENGTH) -> Baseline:
    """A baseline from the identified parameters of healthy recordings combined with a prior.

    Parameters
    ----------
    idents : sequence of Identification
        The healthy recordings' identifications.
    params : PantographParams
        The reference parameter set.
    sources : sequence of str
        The recordings, for the provenance.
    rate_hz : float
        Their sample rate, Hz.
    topics : tuple of (str, str)
        Their (frame, head) topics.
    features : dict of str to object, optional
        The spread of other features.
    false_alarm_rate : float
        The stated false-alarm rate.
    min_spread : float
        A floor on each parameter's relative variation.
    prior : Baseline, optional
        What is known before (normally :func:`model_baseline` with the stated unit tolerance); None: the
        recordings alone (at least 3; their sample mean and covariance less their identification noise, ``n - 1``
        degrees of freedom).
    prior_strength : float
        Pseudo-recordings the prior's variation counts as (0: the recordings alone).
    prior_mean_strength : float
        Pseudo-recordings the prior's mean counts as (0: no prior on the mean).

    Returns
    -------
    Baseline
        Of kind ``recordings`` (:func:`combine_with_prior`).

    Raises
    ------
    BaselineError
        Too few recordings (3 without a prior, else 1), or a prior made for another parameter set.
    """
    n = len(idents)
    if prior is None or prior_strength == 0:
        if n < 3:
            raise BaselineError(f"a baseline without a prior needs at least 3 healthy recordings, got {n}")
    elif n < 1:
        raise BaselineError("a baseline from recordings needs at least 1 healthy recording")
    if prior is not None and params_digest(prior.params) != params_digest(params):
        raise BaselineError("the prior was made for another parameter set")
    values, noise = identification_arrays(idents, params)
    if prior is None:
        desc: dict[str, Any] | None = None
        sigma0 = np.diag(np.full(_P, max(min_spread, 1e-6) ** 2))
        mean0 = np.zeros(_P)
        mean_cov0: FloatArray | None = None
        strength = 0.0
    else:
        desc, sigma0, mean_cov0 = prior_of_model(prior, prior_strength, prior_mean_strength)
        mean0 = prior.mean_log - np.log(np.array([getattr(params, k) for k in FITTED]))
        strength = prior_strength
    post = combine_with_prior(values, noise, mean0, mean_cov0, sigma0, strength)
    if min_spread > 0:
        floor = np.diag(np.maximum(np.diag(post.covariance), min_spread ** 2) - np.diag(post.covariance))
        post = Posterior(post.mean, post.covariance + floor, post.mean_covariance, post.uncertainty, post.data_weight)
    return baseline_from_posterior(
        post, "recordings", params, n, false_alarm_rate, desc,
        {"source": "recordings", "bags": list(sources), "software_version": software_version(), "created": _now()},
        rate_hz, topics, features)
