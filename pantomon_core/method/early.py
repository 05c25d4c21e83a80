"""The early decision: judging a release test while its response is still coming in.

A *look* judges the response from the release up to a window of ``w`` seconds: the accelerations, with the
gravity level and the noise measured during the hold before the release, are fitted by the same
identification as the full analysis (:func:`pantomon_core.method.identification.identify`, warm-started from
the previous look) and judged against the same baseline (:func:`pantomon_core.method.judgement.decide`).

Looks are taken on one grid of windows, ``w = FIRST_LOOK_S + k LOOK_STEP_S`` up to ``LAST_LOOK_S``; the look at
``w`` uses the samples up to ``w + FILTER_EDGE_S`` after the release (the zero-phase fit filter needs a little
future). The decision rule, :class:`FirmVerdict`, is the one rule by which a verdict counts as decided, live and
offline: a verdict is *firm* when ``CONFIRMING_LOOKS`` looks in a row agree (verdict and fault type) and, for
HEALTHY, once the response has died out into the noise (a fault is evidence as soon as it is significant; a
short response without one is not yet evidence of health). Its window is the verdict's ``decided_after_s``:

- live, the health judge publishes the firm verdict at once (the end-of-test verdict follows and is the record);
- offline, :func:`replay` takes every look of the grid on the recording, so ``pantomon analyse`` reports the
  same figure; a live judge that could not keep up skips grid windows (it looks at the newest one), and then
  decides at the same window or later.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import AnalysisError
from pantomon_core.method.baseline import Baseline
from pantomon_core.method.identification import FitData, fit_samples, free_response_accel, identify
from pantomon_core.method.judgement import decide
from pantomon_core.method.reconstruction import MIN_HOLD_S
from pantomon_core.method.verdict import FaultEstimate, Verdict, VerdictKey
from pantomon_core.model.params import PantographParams
from pantomon_core.signals import robust_noise_std, sample_rate

FloatArray = npt.NDArray[np.float64]

LOOK_STEP_S = 0.5
"""Windows of the look grid are this far apart, s."""
FIRST_LOOK_S = 1.0
"""The first look's window, s after the release."""
LAST_LOOK_S = 20.0
"""No look beyond this window: a test undecided by then is decided at its end, s."""
CONFIRMING_LOOKS = 3
"""Looks in a row that must agree for a verdict to be firm."""
HOLD_USED_S = 1.0
"""At most this much of the hold (just before the release) gives the gravity level and the noise, s."""
FILTER_EDGE_S = 0.1
"""A look at window ``w`` uses the samples up to ``w`` plus this (the zero-phase fit filter's future), s."""
DIED_OUT_WINDOW_S = 1.0
DIED_OUT_SIGMAS = 4.0
"""The response has died out when, over the last ``DIED_OUT_WINDOW_S`` of a look, both DOFs' fitted
accelerations stay within ``DIED_OUT_SIGMAS`` of their noise: later samples carry no more information."""


@dataclass(frozen=True)
class Look:
    """One look at a test under way.

    Attributes:
        after_release_s: the window looked at, s from the release (a point of the look grid).
        verdict, reason, fault: the judgement of that much response.
        died_out: the response had died out into the noise by then.
        solution: the fit's solution vector (warm start of the next look).
    """

    after_release_s: float
    verdict: Verdict
    reason: str
    fault: FaultEstimate | None
    died_out: bool
    solution: tuple[float, ...] = ()

    @property
    def key(self) -> VerdictKey:
        return self.verdict, self.fault.type if self.fault else None


@dataclass(frozen=True)
class NoLook:
    """A look that could not be taken (too little response yet, bad data), and why."""

    reason: str


def look_grid(last_s: float = LAST_LOOK_S) -> FloatArray:
    """The windows looked at, s after the release: ``FIRST_LOOK_S`` to ``last_s`` every ``LOOK_STEP_S``."""
    return np.round(np.arange(FIRST_LOOK_S, last_s + 1e-9, LOOK_STEP_S), 9)


@dataclass(frozen=True)
class RestLevels:
    """The vertical reading at rest of each DOF (gravity and bias) and its per-sample noise, m/s^2, known from
    elsewhere than a hold (a recording that starts at the release: its reconstruction's at-rest tail)."""

    level_mps2: tuple[float, float]
    noise_std_mps2: tuple[float, float]


def early_fit_data(t_s: FloatArray, frame_vertical: FloatArray, head_vertical: FloatArray,
                   release_time_s: float, window_s: float | None = None, rest: RestLevels | None = None) -> FitData:
    """The fit's samples of a test cut short: from the release to ``window_s`` after it (default: as far as the
    samples go, less :data:`FILTER_EDGE_S`).

    Args:
        t_s: stamps, s, shape (n,) (no gaps: validated and paired); frame_vertical, head_vertical: vertical
            specific force, m/s^2, shape (n,); release_time_s: the release instant (from the test event), s.
        rest: the levels at rest when there is no hold before the release to measure them.

    Raises:
        AnalysisError: no rest before the release (and no ``rest``), or too little response yet.
    """
    t = np.asarray(t_s, float)
    rate = sample_rate(t)
    if not (t[0] <= release_time_s <= t[-1]):
        raise AnalysisError("the release instant lies outside the samples received")
    idx = int(np.searchsorted(t, release_time_s - 0.5 / rate))
    margin = max(2, int(0.01 * rate))  # the anti-alias filter's smear of the release step starts early
    hold_end = idx - margin
    hold = slice(max(0, hold_end - int(HOLD_USED_S * rate)), max(0, hold_end))
    has_hold = hold_end - hold.start >= MIN_HOLD_S * rate
    if not has_hold and rest is None:
        raise AnalysisError(f"less than {MIN_HOLD_S:g} s of rest before the release to measure gravity and noise")
    stop = t.shape[0] if window_s is None else int(np.searchsorted(t, release_time_s + window_s + FILTER_EDGE_S,
                                                                   side="right"))
    if window_s is not None and stop >= t.shape[0] and t[-1] < release_time_s + window_s + FILTER_EDGE_S - 0.5 / rate:
        raise AnalysisError(f"the samples end before the look's window of {window_s:g} s")
    noise, acc = [], []
    for k, a in enumerate((np.asarray(frame_vertical, float), np.asarray(head_vertical, float))):
        if has_hold:
            level, sigma = float(np.mean(a[hold])), robust_noise_std(a[hold])
        else:
            assert rest is not None
            level, sigma = rest.level_mps2[k], rest.noise_std_mps2[k]
        noise.append(sigma)
        acc.append(a[idx:stop] - level)
    return fit_samples(t[idx:stop] - release_time_s, np.column_stack(acc), np.array(noise), rate,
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
         params: PantographParams, baseline: Baseline, start: Sequence[float] | None = None,
         window_s: float | None = None, rest: RestLevels | None = None) -> Look:
    """Judge the response up to ``window_s`` after the release (default: all received; shapes and units as
    :func:`early_fit_data`).

    ``start``: the previous look's ``solution`` (warm start). Raises AnalysisError when there is not enough
    to look at yet (or no rest before the release), BaselineError for a baseline of another rate.
    """
    data = early_fit_data(t_s, frame_vertical, head_vertical, release_time_s, window_s, rest)
    baseline.check_fits(rate_hz=sample_rate(np.asarray(t_s, float)))
    x0 = initial_displacement_guess(data, params)
    try:
        ident = identify(data, params, x0, start=start or None)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise AnalysisError(f"cannot identify the model from this response: {exc}") from exc
    decision = decide(ident, baseline)
    after = float(data.t_s[-1]) if window_s is None else float(window_s)
    return Look(after, decision.verdict, decision.reason, decision.fault, died_out(data), ident.solution)


class FirmVerdict:
    """The decision rule (see the module docstring): tracks the looks at one test and says when its verdict
    becomes firm."""

    def __init__(self, confirming: int = CONFIRMING_LOOKS, step_s: float = LOOK_STEP_S,
                 first_s: float = FIRST_LOOK_S, last_s: float = LAST_LOOK_S) -> None:
        self.confirming = confirming
        self.step_s = step_s
        self.first_s = first_s
        self.last_s = last_s
        self.looks: list[Look] = []
        self.firm: Look | None = None
        self._run = 0
        self._last_window: float | None = None

    def next_window(self, available_s: float, newest: bool = True) -> float | None:
        """The window to look at next with ``available_s`` of response received (s): the newest grid window whose
        samples have all arrived and that is later than the last look (``newest=False``: the first such window,
        every window in turn); None when none is due (or the verdict is firm, or the last window has been looked
        at)."""
        if self.firm is not None:
            return None
        k = np.floor((min(available_s - FILTER_EDGE_S, self.last_s) - self.first_s) / self.step_s + 1e-9)
        if k < 0:
            return None
        window = round(self.first_s + float(k) * self.step_s, 9)
        if self._last_window is not None and window <= self._last_window + 1e-9:
            return None
        if not newest and self._last_window is not None:
            window = round(self._last_window + self.step_s, 9)
        elif not newest:
            window = self.first_s
        return window

    def due(self, available_s: float) -> bool:
        """Whether a look is worth taking with ``available_s`` of response received (s)."""
        return self.next_window(available_s) is not None

    @property
    def start(self) -> tuple[float, ...] | None:
        """The warm start for the next look: the last successful fit's solution."""
        return next((lk.solution for lk in reversed(self.looks) if lk.solution), None)

    def add(self, new: Look | NoLook | None, window_s: float | None = None) -> Look | None:
        """Record a look (``NoLook`` or None: one that failed, at ``window_s``); returns it when it makes the
        verdict firm, else None."""
        if self.firm is not None:
            return None
        if isinstance(new, Look):
            self._last_window = new.after_release_s
        elif window_s is not None:
            self._last_window = window_s
        if not isinstance(new, Look) or new.verdict == Verdict.UNKNOWN:
            self._run = 0
            if isinstance(new, Look):
                self.looks.append(new)
            return None
        self._run = self._run + 1 if self.looks and self._run and self.looks[-1].key == new.key else 1
        self.looks.append(new)
        if self._run >= self.confirming and (new.verdict != Verdict.HEALTHY or new.died_out):
            self.firm = new
            return new
        return None


def replay(t_s: FloatArray, frame_vertical: FloatArray, head_vertical: FloatArray, release_time_s: float,
           params: PantographParams, baseline: Baseline, rest: RestLevels | None = None) -> FirmVerdict:
    """Every look of the grid on a recorded test, in order, until the verdict is firm: what a live judge that
    keeps up decides, offline (shapes, units and ``rest`` as :func:`early_fit_data`)."""
    rule = FirmVerdict()
    t = np.asarray(t_s, float)
    available = float(t[-1]) - release_time_s
    while (window := rule.next_window(available, newest=False)) is not None:
        try:
            seen: Look | NoLook = look(t, frame_vertical, head_vertical, release_time_s, params, baseline,
                                       rule.start, window, rest)
        except AnalysisError as exc:
            seen = NoLook(str(exc))
        rule.add(seen, window)
    return rule


__all__ = ["FirmVerdict", "Look", "NoLook", "RestLevels", "died_out", "early_fit_data", "initial_displacement_guess",
           "look", "look_grid", "replay"]
