"""The judgement: is the identified pantograph inside the healthy spread, and if not, what is faulty?

For each identified parameter ``k`` in (c_p, k_p, k_s, m_s) the relative deviation from the baseline's
healthy mean, ``delta_k = theta_k / mean_k - 1``, is compared with its expected spread for a healthy
unit, ``s_k^2 = spread_k^2 + stat_k^2`` (unit-to-unit and test-to-test spread from the baseline, plus this
test's statistical uncertainty from the fit). ``z_k = delta_k / s_k``. A fault is detected when
``max |z_k|`` exceeds the threshold that a healthy pantograph passes with the stated false-alarm rate
``alpha`` over the four parameters (Sidak: ``Phi^-1(1 - alpha / 8)`` two-sided; from ``n`` recordings
the Student-t quantile with ``n - 1`` degrees of freedom, widened by ``sqrt(1 + 1/n)``).

Verdicts:
- ``HEALTHY``: every parameter inside the healthy spread.
- ``DEGRADED``: a significant change (detected) whose severity is below ``FAULTY_SEVERITY`` (20 %):
  keep the pantograph in service, plan the repair of the named component.
- ``FAULTY``: a detected fault of severity >= 20 %, or a response the linear model cannot explain
  (fit residual over ``NONLINEAR_FIT_RATIO`` times the noise: friction, free play): pull the pantograph.
- ``UNKNOWN``: the data cannot support a judgement (never ``HEALTHY`` on bad data).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pantomon_core.method.baseline import Baseline
from pantomon_core.method.identification import Identification
from pantomon_core.method.verdict import COMPONENT, FaultEstimate, Verdict, VerdictKey
from pantomon_core.model.params import FITTED
from pantomon_core.stats import normal_ppf, student_t_ppf

FAULT_OF_PARAMETER = {"c_p": "dashpot_leak", "k_p": "principal_spring_loss", "k_s": "head_spring_loss",
                      "m_s": "head_mass_change"}

FAULTY_SEVERITY = 0.20
NONLINEAR_FIT_RATIO = 1.5
MAX_STATISTICAL_STD = 0.25
"""A test whose parameters are known worse than this (relative 1-sigma) cannot be judged."""

@dataclass(frozen=True)
class Decision:
    """The judgement of one identification: the verdict, why, the fault (None for HEALTHY and UNKNOWN), the
    z of each parameter and the threshold on max |z|."""

    verdict: Verdict
    reason: str
    fault: FaultEstimate | None
    z: dict[str, float]
    threshold: float

    def __post_init__(self) -> None:
        if (self.fault is None) != (self.verdict in (Verdict.HEALTHY, Verdict.UNKNOWN)):
            raise ValueError(f"a {self.verdict} decision {'needs' if self.fault is None else 'has no'} fault")

    @property
    def key(self) -> VerdictKey:
        return self.verdict, self.fault.type if self.fault else None


def detection_threshold(baseline: Baseline) -> float:
    """|z| a healthy pantograph exceeds on any of the four parameters with the false-alarm rate."""
    level = 1.0 - baseline.false_alarm_rate / (2 * len(FITTED))
    if baseline.kind == "recordings" and baseline.n_recordings >= 2:
        n = baseline.n_recordings
        return float(student_t_ppf(level, n - 1) * np.sqrt(1.0 + 1.0 / n))
    return float(normal_ppf(level))


def decide(ident: Identification, baseline: Baseline) -> Decision:
    """The verdict for one identification against a baseline."""
    threshold = detection_threshold(baseline)
    if ident.fit_ratio > NONLINEAR_FIT_RATIO:
        return Decision(
            Verdict.FAULTY,
            f"the linear model cannot explain the response (residual {ident.fit_ratio:.1f} x the noise): a "
            "nonlinear fault such as dry friction in the hinges or free play in the pan-head guide",
            FaultEstimate("nonlinear", None, None), {}, threshold)
    stat = ident.relative_std
    if not np.all(np.isfinite(stat)) or float(np.max(stat)) > MAX_STATISTICAL_STD:
        worst = FITTED[int(np.nanargmax(np.where(np.isfinite(stat), stat, np.inf)))]
        return Decision(Verdict.UNKNOWN, f"too little information in the response to judge ({worst} known only to "
                        f"{100 * float(np.nanmax(np.where(np.isfinite(stat), stat, np.nan))):.0f} %)", None, {},
                        threshold)
    z: dict[str, float] = {}
    sigma: dict[str, float] = {}
    delta: dict[str, float] = {}
    for i, k in enumerate(FITTED):
        delta[k] = getattr(ident.params, k) / baseline.param_mean[k] - 1.0
        sigma[k] = float(np.hypot(baseline.param_spread[k], stat[i]))
        z[k] = delta[k] / sigma[k]
    worst = max(FITTED, key=lambda k: abs(z[k]))
    if abs(z[worst]) <= threshold:
        return Decision(Verdict.HEALTHY, f"every identified parameter inside the healthy spread (largest |z| "
                        f"{abs(z[worst]):.2f} on {worst}, threshold {threshold:.2f} for "
                        f"{100 * baseline.false_alarm_rate:g} % false alarms)", None, z, threshold)
    kind = FAULT_OF_PARAMETER[worst]
    severity = delta[worst] if kind == "head_mass_change" else -delta[worst]
    uncertainty = float(1.96 * sigma[worst])
    fault = FaultEstimate(kind, float(severity), uncertainty)
    change = "loss" if kind != "head_mass_change" else "change"
    if severity < 0 and kind != "head_mass_change":
        change = "increase (negative loss)"
    text = (f"{COMPONENT[kind]}: {worst} {change} of {100 * abs(severity):.1f} % +- {100 * uncertainty:.1f} % "
            f"(|z| {abs(z[worst]):.1f} > {threshold:.2f} for {100 * baseline.false_alarm_rate:g} % false alarms)")
    if abs(severity) >= FAULTY_SEVERITY:
        return Decision(Verdict.FAULTY, text, fault, z, threshold)
    return Decision(Verdict.DEGRADED, text + f"; below the {100 * FAULTY_SEVERITY:g} % repair limit", fault, z,
                    threshold)
