"""Early verdicts: judging a release test while its response is still coming in.

The live judge cannot wait for the reconstruction (it needs the response to have died out and a second of
rest after it), so it *looks* at the test as it runs: the accelerations from the release up to now, with the
gravity level and the noise measured during the hold before the release, are fitted by the same
identification (:func:`pantomon_core.method.identification.identify`, warm-started from the previous look) and
judged against the same baseline (:func:`pantomon_core.method.judgement.decide`).

A verdict becomes *firm* (:class:`FirmVerdict`) when ``CONFIRMING_LOOKS`` consecutive looks, each at least
``LOOK_STEP_S`` apart, agree (verdict and fault type) — the rule by which ``pantomon analyse`` reports
``decided_after_s`` — and, for HEALTHY, once the response has died out into the noise: a fault is evidence
as soon as it is significant, but a short response without one is not yet evidence of health. The end-of-test
verdict (the full analysis, as ``pantomon analyse``) is the record; the firm verdict is what a depot can act on
before it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import AnalysisError
from pantomon_core.method.analysis import CONFIRMING_LOOKS, FIRST_LOOK_S, LAST_LOOK_S, LOOK_STEP_S
from pantomon_core.method.baseline import Baseline
from pantomon_core.method.identification import FitData, fit_samples, free_response_accel, identify
from pantomon_core.method.judgement import FaultEstimate, decide
from pantomon_core.method.reconstruction import MIN_HOLD_S, robust_noise_std, sample_rate
from pantomon_core.model.params import PantographParams

FloatArray = npt.NDArray[np.float64]

HOLD_USED_S = 1.0
"""At most this much of the hold (just before the release) gives the gravity level and the noise, s."""
FILTER_EDGE_S = 0.1
"""The last samples of a look, where the zero-phase fit filter lacks future samples, are left out, s."""
DIED_OUT_WINDOW_S = 1.0
DIED_OUT_SIGMAS = 4.0
"""The response has died out when, over the last ``DIED_OUT_WINDOW_S`` of a look, both DOFs' fitted
accelerations stay within ``DIED_OUT_SIGMAS`` of their noise: later samples carry no more information."""


@dataclass(frozen=True)
class Look:
    """One look at a test under way.

    Attributes:
        after_release_s: the response looked at, s from the release.
        verdict, reason, fault: the judgement of that much response.
        died_out: the response had died out into the noise by then.
        solution: the fit's solution vector (warm start of the next look).
    """

    after_release_s: float
    verdict: str
    reason: str
    fault: FaultEstimate | None
    died_out: bool
    solution: tuple[float, ...] | None = None

    @property
    def key(self) -> tuple[str, str | None]:
        return self.verdict, self.fault.type if self.fault else None


def early_fit_data(t_s: FloatArray, frame_vertical: FloatArray, head_vertical: FloatArray,
                   release_time_s: float) -> FitData:
    """The fit's samples of a test cut short: from the release up to the last sample.

    Args:
        t_s: stamps, s, shape (n,) (no gaps: validated and paired); frame_vertical, head_vertical: vertical
            specific force, m/s^2, shape (n,); release_time_s: the release instant (from the test event), s.

    Raises:
        AnalysisError: no rest before the release, or too little response yet.
    """
    t = np.asarray(t_s, float)
    rate = sample_rate(t)
    if not (t[0] <= release_time_s <= t[-1]):
        raise AnalysisError("the release instant lies outside the samples received")
    idx = int(np.searchsorted(t, release_time_s - 0.5 / rate))
    margin = max(2, int(0.01 * rate))  # the anti-alias filter's smear of the release step starts early
    hold_end = idx - margin
    hold = slice(max(0, hold_end - int(HOLD_USED_S * rate)), max(0, hold_end))
    if hold_end - hold.start < MIN_HOLD_S * rate:
        raise AnalysisError(f"less than {MIN_HOLD_S:g} s of rest before the release to measure gravity and noise")
    levels, noise, acc = [], [], []
    for a in (np.asarray(frame_vertical, float), np.asarray(head_vertical, float)):
        levels.append(float(np.mean(a[hold])))
        noise.append(robust_noise_std(a[hold]))
        acc.append(a[idx:] - levels[-1])
    return fit_samples(t[idx:] - release_time_s, np.column_stack(acc), np.array(noise), rate,
                       drop_end_s=FILTER_EDGE_S)


def initial_displacement_guess(data: FitData, params: PantographParams) -> tuple[float, float]:
    """The initial displacements (m) that best explain the accelerations with the healthy model: the free
    response is linear in them, so this is a weighted linear least-squares fit (with a bias per DOF)."""
    n = data.t_s.shape[0]
    columns = [free_response_accel(params, unit, data.t_s) for unit in ((1.0, 0.0), (0.0, 1.0))]
    bias = [np.zeros((n, 2)) for _ in range(2)]
    bias[0][:, 0] = 1.0
    bias[1][:, 1] = 1.0
    w = 1.0 / data.noise_std_mps2
    design = np.column_stack([(c * w).ravel() for c in (*columns, *bias)])
    coef, *_ = np.linalg.lstsq(design, (data.accel_mps2 * w).ravel(), rcond=None)
    return float(coef[0]), float(coef[1])


def died_out(data: FitData) -> bool:
    """Whether the last ``DIED_OUT_WINDOW_S`` of the samples are noise only (see the module constants)."""
    if data.t_s[-1] - data.t_s[0] < 2 * DIED_OUT_WINDOW_S:
        return False
    last = data.t_s >= data.t_s[-1] - DIED_OUT_WINDOW_S
    y = data.accel_mps2[last]
    spread = np.max(np.abs(y - np.median(y, axis=0)), axis=0)
    return bool(np.all(spread <= DIED_OUT_SIGMAS * data.noise_std_mps2))


def look(t_s: FloatArray, frame_vertical: FloatArray, head_vertical: FloatArray, release_time_s: float,
         params: PantographParams, baseline: Baseline, start: tuple[float, ...] | None = None) -> Look:
    """Judge the response received so far (shapes and units as :func:`early_fit_data`).

    ``start``: the previous look's ``solution`` (warm start). Raises AnalysisError when there is not enough
    to look at yet (or no rest before the release), BaselineError for a baseline of another rate.
    """
    data = early_fit_data(t_s, frame_vertical, head_vertical, release_time_s)
    baseline.check_fits(rate_hz=sample_rate(np.asarray(t_s, float)))
    window = float(data.t_s[-1])
    x0 = initial_displacement_guess(data, params)
    try:
        ident = identify(data, params, x0, start=None if start is None else np.array(start))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise AnalysisError(f"cannot identify the model from this response: {exc}") from exc
    decision = decide(ident, baseline)
    theta = getattr(ident, "_theta", None)
    return Look(window, decision.verdict, decision.reason, decision.fault, died_out(data),
                None if theta is None else tuple(float(v) for v in theta))


class FirmVerdict:
    """Tracks the looks at one test and says when its verdict becomes firm (see the module docstring)."""

    def __init__(self, confirming: int = CONFIRMING_LOOKS, step_s: float = LOOK_STEP_S,
                 first_s: float = FIRST_LOOK_S, last_s: float = LAST_LOOK_S) -> None:
        self.confirming = confirming
        self.step_s = step_s
        self.first_s = first_s
        self.last_s = last_s
        self.looks: list[Look] = []
        self.firm: Look | None = None
        self._run = 0

    def due(self, after_release_s: float) -> bool:
        """Whether a look at ``after_release_s`` of response (s) is worth taking now."""
        if self.firm is not None or after_release_s < self.first_s + FILTER_EDGE_S:
            return False
        if self.looks and self.looks[-1].after_release_s >= self.last_s:
            return False  # looked long enough: the end-of-test verdict decides
        return not self.looks or after_release_s - FILTER_EDGE_S >= self.looks[-1].after_release_s + self.step_s

    @property
    def start(self) -> tuple[float, ...] | None:
        """The warm start for the next look: the last successful fit's solution."""
        return next((lk.solution for lk in reversed(self.looks) if lk.solution is not None), None)

    def add(self, new: Look | None) -> Look | None:
        """Record a look (None: one that failed); returns it when it makes the verdict firm, else None."""
        if self.firm is not None:
            return None
        if new is None or new.verdict == "UNKNOWN":
            self._run = 0
            if new is not None:
                self.looks.append(new)
            return None
        self._run = self._run + 1 if self.looks and self._run and self.looks[-1].key == new.key else 1
        self.looks.append(new)
        if self._run >= self.confirming and (new.verdict != "HEALTHY" or new.died_out):
            self.firm = new
            return new
        return None


__all__ = ["FirmVerdict", "Look", "died_out", "early_fit_data", "initial_displacement_guess", "look"]
