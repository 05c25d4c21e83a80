"""Two accelerometers on clocks of their own, brought onto one time base.

Each stream's clock is fitted from its stamps, and one stream resampled onto the other's samples (the rules:
docs/method.md, "Sensors on their own clocks"; :func:`pantomon_core.io.validation.validate_recording` calls them).

A stream's stamps are the instants its samples describe on the test's time base (ROS time, less the sensor's
delay), give or take stamp jitter; its samples are taken at a constant rate by its own clock. So the instant of
sample ``k`` is ``start + period * k`` (:class:`StreamClock`: least squares over every stamp, which takes the
jitter out), ``k`` counting the samples dropped on the way. The stream of the lower rate keeps its samples; the
other is resampled at those instants by a band-limited interpolator (:func:`resample`: a Kaiser-windowed sinc,
pass band to 0.3 and stop band from 0.5 of the lower rate at 80 dB, so that it is also the anti-alias filter of a
higher-rate stream). Its noise is then no longer white at the new rate: :func:`resample` also returns the factor
that brings the noise measured on it (the first differences, :func:`pantomon_core.signals.robust_noise_std`) to the
white noise of the same density in the signal's band, which is what the analysis' noise model takes it for.

Refused (:class:`~pantomon_core.errors.AnalysisError`, with the reason and what to change), only where the streams
cannot be reconciled: stamps going backwards by more than the jitter tolerated, a sample rate that changes during
the test, an overlap of the two streams under :data:`MIN_OVERLAP` of the test.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import AnalysisError
from pantomon_core.signals import median
from pantomon_core.typing import FloatArray, IntArray

MAX_JITTER_S = 50e-6
"""The stamp jitter the pairing is stated for, s (the largest error of a stamp about its sample's instant)."""
BACKWARDS_TOLERANCE_S = 2.0 * MAX_JITTER_S
"""A stamp earlier than the one before it by more than this cannot be jitter (two stamps each off by the most
tolerated): a clock set back, a reset, messages reordered; refused."""
MAX_CLOCK_WANDER_S = MAX_JITTER_S
"""The stamps, averaged over a twentieth of the test, must stay this close to one constant rate, s."""
RATE_CHANGE = 0.01
"""A stream whose median sample period in one quarter of the test differs by more than this fraction from another
quarter's changed its rate during the test."""
MIN_OVERLAP = 0.9
"""The two streams must both cover at least this fraction of the test (the span of the two together)."""
STOPBAND_DB = 80.0
"""The resampler's stop-band attenuation (and pass-band ripple, 1e-4)."""
PASS_EDGE = 0.3
STOP_EDGE = 0.5
"""The resampler's pass band ends and its stop band starts at these fractions of the time base's rate (the lower
of the two): the signal's band (below 25 Hz) is in the pass band from 100 Hz on, and nothing above the new
Nyquist frequency aliases into it."""
_KAISER_BETA = 0.1102 * (STOPBAND_DB - 8.7)
_CHUNK = 1 << 20
"""Kernel weights computed at once (outputs times taps), bounding the resampler's memory."""


@dataclass(frozen=True)
class StreamClock:
    """One stream's clock fitted from its stamps.

    Parameters
    ----------
    index : ndarray of int64, shape (n,)
        Each sample's count on its own clock from the first, strictly increasing; a step of more than 1 is a
        dropped sample.
    start_s : float
        The fitted instant of sample 0, s.
    period_s : float
        The fitted sample period, s.
    jitter_s : float
        The largest stamp's distance from its fitted instant, s.
    consecutive : bool
        True when the stamps scatter too much to find dropped samples in them (the samples taken as consecutive).
    """

    index: IntArray
    start_s: float
    period_s: float
    jitter_s: float
    consecutive: bool = False

    @property
    def rate_hz(self) -> float:
        """The fitted sample rate, Hz."""
        return 1.0 / self.period_s

    @property
    def missing(self) -> int:
        """Samples dropped between the first and the last."""
        return int(self.index[-1] - self.index[0] + 1 - self.index.shape[0])

    def instants(self, index: npt.ArrayLike | None = None) -> FloatArray:
        """The fitted instants of samples.

        Parameters
        ----------
        index : array_like of int, shape (m,), optional
            The samples' counts; None: the stream's own.

        Returns
        -------
        ndarray of float, shape (m,)
            Their instants, s.
        """
        k = self.index if index is None else np.asarray(index)
        return np.asarray(self.start_s + self.period_s * k, dtype=np.float64)

    @property
    def first_s(self) -> float:
        """The fitted instant of the stream's first sample, s."""
        return float(self.start_s + self.period_s * float(self.index[0]))

    @property
    def last_s(self) -> float:
        """The fitted instant of the stream's last sample, s."""
        return float(self.start_s + self.period_s * float(self.index[-1]))


def _line(index: IntArray, stamps: FloatArray) -> tuple[float, float, FloatArray]:
    """Least squares ``stamps = start + period * index`` (centred, in float64): start, period and the residuals."""
    k = index.astype(np.float64)
    k_mean = float(np.mean(k))
    t_mean = float(np.mean(stamps))
    dk = k - k_mean
    period = float(np.dot(dk, stamps - t_mean) / np.dot(dk, dk))
    start = t_mean - period * k_mean
    return start, period, stamps - (start + period * k)


def _wander(residuals: FloatArray) -> float:
    """The largest mean of the residuals over a twentieth of the stream (the blocks of consecutive samples), s."""
    n = residuals.shape[0]
    blocks = min(20, max(1, n // 64))
    edges = np.linspace(0, n, blocks + 1).astype(np.int64)
    sums = np.add.reduceat(residuals, edges[:-1])
    return float(np.max(np.abs(sums / np.diff(edges))))


def fit_clock(stamps_s: FloatArray, name: str) -> StreamClock:
    """The clock of one stream from its stamps.

    Parameters
    ----------
    stamps_s : ndarray of float, shape (n,)
        The stamps in the order received, s.
    name : str
        The stream, in the refusals' words.

    Returns
    -------
    StreamClock
        The fitted clock.

    Raises
    ------
    AnalysisError
        Fewer than 16 samples, stamps that do not advance or go backwards beyond the jitter tolerated, or a rate
        that changes during the test.

    Notes
    -----
    The samples' counts come from the stamps' steps (a step of about ``m`` periods: ``m - 1`` samples dropped);
    where the stamps then scatter by a quarter of a period or more about their line (a driver stamping bursts on
    receipt, jitter as large as the period), they cannot show dropped samples, and the samples are taken as
    consecutive.
    """
    t = np.asarray(stamps_s, dtype=np.float64)
    n = t.shape[0]
    if n < 16:
        raise AnalysisError(f"{name}: only {n} samples")
    span = float(t[-1] - t[0])
    if not span > 0:
        raise AnalysisError(f"{name}: its stamps do not advance ({n} samples from {t[0]:.6f} to {t[-1]:.6f} s)")
    dt = np.diff(t)
    back = np.nonzero(dt < -BACKWARDS_TOLERANCE_S)[0]
    if back.size:
        k = int(back[np.argmin(dt[back])])
        raise AnalysisError(
            f"{name}: its stamps go backwards by {-1e3 * float(dt[k]):.3f} ms {float(t[k] - t[0]):.3f} s into the "
            f"test ({back.size} time(s) by more than {1e6 * BACKWARDS_TOLERANCE_S:.0f} us, beyond any stamp jitter): "
            "its clock was set back or reset, or its messages were reordered; stamp the samples with a clock that "
            "never steps back (the driver's sample clock, or a monotonic host clock) and record again")
    quarters = np.array_split(dt, 4)
    periods = [float(median(q[q > 0])) if np.any(q > 0) else 0.0 for q in quarters]
    if min(periods) > 0 and max(periods) / min(periods) - 1.0 > RATE_CHANGE:
        raise AnalysisError(
            f"{name}: its sample rate changes during the test ({1 / periods[0]:.6g} Hz over its first quarter, "
            f"{1 / periods[-1]:.6g} Hz over its last; quarters from {1 / max(periods):.6g} to {1 / min(periods):.6g}"
            " Hz): keep the sensor at one output data rate for the whole test and record again")
    typical = float(median(dt[dt > 0])) if np.any(dt > 0) else span / (n - 1)
    nominal = typical if typical > 0.5 * span / (n - 1) else span / (n - 1)
    steps = np.where(dt > 1.5 * nominal, np.maximum(1, np.rint(dt / nominal)), 1).astype(np.int64)
    index = np.concatenate([[0], np.cumsum(steps)]).astype(np.int64)
    start, period, res = _line(index, t)
    again = np.rint((t - start) / period).astype(np.int64)  # the counts again from the fitted line, if in order
    again -= again[0]
    if np.all(np.diff(again) >= 1) and not np.array_equal(again, index):
        index = again
        start, period, res = _line(index, t)
    consecutive = not float(np.max(np.abs(res))) < 0.25 * period
    if consecutive:  # the stamps scatter too much to show dropped samples: taken as consecutive
        index = np.arange(n, dtype=np.int64)
        start, period, res = _line(index, t)
    wander = _wander(res)
    if wander > MAX_CLOCK_WANDER_S:
        half = n // 2
        first = _line(index[:half], t[:half])[1]
        last = _line(index[half:], t[half:])[1]
        raise AnalysisError(
            f"{name}: its sample rate changes during the test: its stamps depart from one constant rate by up to "
            f"{1e3 * wander:.3f} ms (averaged over a twentieth of the test; at most {1e6 * MAX_CLOCK_WANDER_S:.0f} us"
            f" is taken as jitter): {1 / first:.7g} Hz over its first half, {1 / last:.7g} Hz over its second"
            + (", and its stamps scatter too much to find dropped samples in them" if consecutive else "")
            + "; keep the sensor's clock and output data rate fixed during the test (a driver that stamps each "
              "sample with its own sample clock) and record again")
    return StreamClock(index, start, period, float(np.max(np.abs(res))), consecutive)


def overlap(frame: StreamClock, head: StreamClock, frame_name: str, head_name: str) -> tuple[float, float]:
    """The span both streams cover.

    Parameters
    ----------
    frame : StreamClock
        The frame accelerometer's clock.
    head : StreamClock
        The head accelerometer's clock.
    frame_name : str
        The frame stream, in the refusal's words.
    head_name : str
        The head stream, likewise.

    Returns
    -------
    start_s : float
        The span's start, s.
    end_s : float
        Its end, s.

    Raises
    ------
    AnalysisError
        The span is less than :data:`MIN_OVERLAP` of the test (the span of the two together).
    """
    lo, hi = max(frame.first_s, head.first_s), min(frame.last_s, head.last_s)
    union = max(frame.last_s, head.last_s) - min(frame.first_s, head.first_s)
    if hi - lo < MIN_OVERLAP * union:
        raise AnalysisError(
            f"the two accelerometers cover different stretches of the test: the {frame_name} from "
            f"{frame.first_s:.3f} to {frame.last_s:.3f} s, the {head_name} from {head.first_s:.3f} to "
            f"{head.last_s:.3f} s, together for {max(0.0, hi - lo):.3f} s of {union:.3f} s (at least "
            f"{100 * MIN_OVERLAP:g} % is needed): record both for the whole test, with their stamps on the same "
            "time base (ROS time; the offset between them "
            f"{frame.first_s - head.first_s:+.3f} s at the start)")
    return lo, hi


def kernel_half_length_s(rate_hz: float) -> float:
    """Half the resampler's kernel length.

    Parameters
    ----------
    rate_hz : float
        The sample rate of the time base resampled onto, Hz.

    Returns
    -------
    float
        Half the kernel's length, s: Kaiser's estimate for :data:`STOPBAND_DB` over a transition from
        :data:`PASS_EDGE` to :data:`STOP_EDGE` of the rate.
    """
    transition_hz = (STOP_EDGE - PASS_EDGE) * rate_hz
    return 0.5 * (STOPBAND_DB - 7.95) / (2.285 * 2.0 * math.pi * transition_hz)


PHASE_STEPS = 1 << 20
MAX_PHASES = 16384
"""The kernel is tabulated for ``PHASE_STEPS / taps`` phases between two input samples (at most
:data:`MAX_PHASES`); an output takes the nearest phase's weights: its instant off by at most half a phase step, a
relative error of at most 5e-5 at 25 Hz for any input rate from 100 Hz (``2 pi f`` times the step), below the
kernel's ripple."""


@functools.lru_cache(maxsize=1)
def _kaiser_window() -> FloatArray:
    """The Kaiser window of :data:`_KAISER_BETA` on ``[-1, 1]`` at 65537 evenly spaced points.

    ``np.i0`` once; interpolated linearly by :func:`_window`: a relative error below 1e-7.
    """
    x = np.linspace(-1.0, 1.0, 65537)
    w = np.asarray(np.i0(_KAISER_BETA * np.sqrt(np.maximum(0.0, 1.0 - x * x))) / np.i0(_KAISER_BETA))
    w.setflags(write=False)
    return w


def _window(x: FloatArray) -> FloatArray:
    """The Kaiser window at ``x`` (in ``[-1, 1]``)."""
    table = _kaiser_window()
    pos = (np.clip(x, -1.0, 1.0) + 1.0) * (0.5 * (table.shape[0] - 1))
    i = np.minimum(pos.astype(np.int64), table.shape[0] - 2)
    frac = pos - i
    return np.asarray(table[i] * (1.0 - frac) + table[i + 1] * frac)


@functools.lru_cache(maxsize=8)
def _kernel_bank(cutoff_hz: float, half_s: float, period_s: float, taps: int) -> FloatArray:
    """The kernel's weights for each tabulated phase (read-only, (phases + 1, taps), each row summing to 1).

    For an output at ``g``, ``u = (g - half - start) / period`` places the kernel's left end among the input
    samples: its first tap is sample ``floor(u) + 1`` and its phase ``u - floor(u)``; tap ``l`` is then
    ``half - period (1 - phase + l)`` before the output (row ``q``: phase ``q / phases``).
    """
    phases = max(64, min(MAX_PHASES, PHASE_STEPS // taps))
    frac = np.arange(phases + 1) / phases
    offsets = half_s - period_s * (1.0 - frac[:, None] + np.arange(taps)[None, :])
    inside = np.abs(offsets) < half_s
    window = _window(offsets / half_s)
    w = np.where(inside, 2.0 * cutoff_hz * np.sinc(2.0 * cutoff_hz * offsets) * window, 0.0)
    bank = np.asarray(w / np.sum(w, axis=1, keepdims=True))
    bank.setflags(write=False)
    return bank


@dataclass(frozen=True)
class Resampled:
    """A stream resampled at other instants.

    Parameters
    ----------
    values : ndarray of float, shape (m, k)
        The readings at the instants (m/s^2 for accelerations).
    noise_scale : float
        The noise measured on ``values`` from their first differences, times this, is the white noise of the same
        density in the signal's band at the new rate (1 for no resampling).
    """

    values: FloatArray
    noise_scale: float


def support(clock: StreamClock, rate_hz: float) -> tuple[float, float]:
    """The instants at which :func:`resample` has the whole kernel inside a complete stream.

    Parameters
    ----------
    clock : StreamClock
        The stream's clock.
    rate_hz : float
        The sample rate of the time base resampled onto, Hz.

    Returns
    -------
    start_s : float
        The first such instant, s.
    end_s : float
        The last, s.
    """
    half = kernel_half_length_s(rate_hz)
    return clock.start_s + half, clock.start_s + clock.period_s * float(clock.index[-1]) - half


def resample(clock: StreamClock, values: FloatArray, at_s: FloatArray, rate_hz: float) -> Resampled:
    """A complete stream's readings at other instants, by the band-limited interpolator of the module docstring.

    Parameters
    ----------
    clock : StreamClock
        The stream's clock.
    values : ndarray of float, shape (N, k)
        Its readings, one per count ``0 ... clock.index[-1]`` (dropped samples filled).
    at_s : ndarray of float, shape (m,)
        The instants, s, inside :func:`support`.
    rate_hz : float
        The sample rate of the time base of ``at_s``, Hz.

    Returns
    -------
    Resampled
        The readings at ``at_s``, shape (m, k), and the noise factor.

    Raises
    ------
    ValueError
        An instant outside the stream's support (a caller's error: :func:`support` says where it is).
    """
    x = np.asarray(values, dtype=np.float64)
    t = np.asarray(at_s, dtype=np.float64)
    half = kernel_half_length_s(rate_hz)
    cutoff = 0.5 * (PASS_EDGE + STOP_EDGE) * rate_hz
    b, a = clock.period_s, clock.start_s
    if t.shape[0] == 0 or float(t[0]) < a + half - 1e-9 or float(t[-1]) > a + b * (x.shape[0] - 1) - half + 1e-9:
        raise ValueError("resample: instants outside the stream's support")
    taps = math.floor(2.0 * half / b) + 2
    bank = _kernel_bank(cutoff, half, b, taps)
    phases = bank.shape[0] - 1
    u = (t - half - a) / b
    floor = np.floor(u)
    first = floor.astype(np.int64) + 1
    q = np.rint((u - floor) * phases).astype(np.int64)
    padded = np.concatenate([x, np.zeros((taps, x.shape[1]))])  # taps past the end carry zero weight
    out = np.empty((t.shape[0], x.shape[1]))
    step = max(1, _CHUNK // taps)
    rows = np.lib.stride_tricks.sliding_window_view(padded, taps, axis=0)  # (N, k, taps): each tap window
    for lo in range(0, t.shape[0], step):
        hi = min(t.shape[0], lo + step)
        out[lo:hi] = np.einsum("mt,mkt->mk", bank[q[lo:hi]], rows[first[lo:hi]])
    return Resampled(out, _noise_scale(bank, first, q, b * rate_hz))


def _noise_scale(bank: FloatArray, first: IntArray, q: IntArray, white: float) -> float:
    """The factor of :class:`Resampled`.

    For white input of unit variance, the first differences' variance of the outputs (``|w_m|^2 + |w_m+1|^2 - 2
    <w_m, w_m+1>``, the weights aligned by input sample; averaged over up to 4096 pairs spread over the outputs),
    against ``white``, the variance per output of white noise of the input's density at the new rate.
    """
    m = first.shape[0]
    if m < 2:
        return 1.0
    taps = bank.shape[1]
    pick = np.unique(np.linspace(0, m - 2, min(4096, m - 1)).astype(np.int64))
    w0, w1 = bank[q[pick]], bank[q[pick + 1]]
    shift = first[pick + 1] - first[pick]
    cross = np.zeros(pick.shape[0])
    for s in np.unique(shift).tolist():
        sel = np.nonzero(shift == s)[0]
        if 0 <= s < taps:
            cross[sel] = np.sum(w0[sel, s:] * w1[sel, :taps - s], axis=1)
    diff_var = float(np.mean(np.sum(w0 * w0, axis=1) + np.sum(w1 * w1, axis=1) - 2.0 * cross))
    return math.sqrt(white / (0.5 * diff_var))


__all__ = ["BACKWARDS_TOLERANCE_S", "MAX_CLOCK_WANDER_S", "MAX_JITTER_S", "MIN_OVERLAP", "Resampled", "StreamClock",
           "fit_clock", "kernel_half_length_s", "overlap", "resample", "support"]
