"""Properties of sampled signals that every layer needs: the sample rate of a series of stamps and the noise
of a reading."""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import AnalysisError
from pantomon_core.typing import FloatArray


def median(a: npt.ArrayLike, axis: int | None = None) -> Any:
    """``numpy.median(a, axis)``, the same numbers (the middle value, or the mean of the middle two; NaN where a
    NaN is among the values), without the masked-array module ``numpy.median`` imports on its first call (a
    seventieth of a second, paid by every new ``pantomon analyse``): a float for ``axis=None``, else an array."""
    values = np.asarray(a, float)
    if axis is None:
        values, axis = values.reshape(-1), 0
    n = values.shape[axis]
    if n == 0:  # (NaN, as numpy gives it, with its warning)
        return np.median(values, axis=axis)
    half = n // 2
    kth = [half - 1, half, n - 1] if n % 2 == 0 else [half, n - 1]
    part = np.partition(values, sorted(set(kth)), axis=axis)
    middle = np.take(part, half, axis=axis)
    if n % 2 == 0:
        middle = (np.take(part, half - 1, axis=axis) + middle) / 2.0
    middle = np.where(np.isnan(np.take(part, n - 1, axis=axis)), np.nan, middle)
    return float(middle) if middle.ndim == 0 else middle


def sample_rate(t_s: FloatArray) -> float:
    """The nominal sample rate of stamps ``t_s`` (s); refuses gaps, repeats and disorder."""
    if t_s.shape[0] < 3:
        raise AnalysisError("recording too short: fewer than 3 samples")
    dt = np.diff(t_s)
    if np.any(dt <= 0):
        bad = int(np.count_nonzero(dt <= 0))
        raise AnalysisError(f"stamps not strictly increasing ({bad} repeated or out-of-order samples)")
    nominal = float(median(dt))
    gaps = np.count_nonzero(dt > 1.5 * nominal)
    if gaps:
        raise AnalysisError(f"{gaps} gap(s) in the samples (dropped messages); the largest is "
                            f"{float(np.max(dt)) / nominal:.1f} sample periods")
    # 9 significant digits: float stamps make 1/dt come out as 499.99999999999955 or 500.0000000000551,
    # and sample counts derived from the rate must not flip with that
    return float(f"{1.0 / nominal:.9g}")


def robust_noise_std(a: FloatArray) -> float:
    """Per-sample white-noise standard deviation from the median absolute first difference."""
    if a.shape[0] < 4:
        return 0.0
    return float(median(np.abs(np.diff(a))) / (0.6744897501960817 * np.sqrt(2.0)))


def fir_lowpass(numtaps: int, cutoff: float, kaiser_beta: float | None = None) -> FloatArray:
    """A linear-phase low-pass FIR by the window method, unit gain at DC; ``cutoff`` relative to the Nyquist
    frequency; a Hamming window, or a Kaiser window of ``kaiser_beta``. What ``scipy.signal.firwin(numtaps,
    cutoff[, window=("kaiser", beta)])`` designs (the tests compare them), written with numpy so that neither the
    live nodes nor ``pantomon analyse`` pay for importing scipy.signal (seconds and tens of MB per process)."""
    m = np.arange(numtaps) - 0.5 * (numtaps - 1)
    if kaiser_beta is None:
        window = 0.54 - 0.46 * np.cos(2.0 * np.pi * np.arange(numtaps) / (numtaps - 1))
    else:
        window = np.kaiser(numtaps, kaiser_beta)
    taps = cutoff * np.sinc(cutoff * m) * window
    return np.asarray(taps / np.sum(taps))


STOPBAND_DB = 80.0
"""Stop-band attenuation of :func:`zero_phase_lowpass` (and its pass-band ripple, 1e-4 of the signal)."""


def lowpass_taps(rate_hz: float, cutoff_hz: float, transition_hz: float | None = None) -> FloatArray:
    """The odd-length Kaiser-window FIR of :func:`zero_phase_lowpass`: half gain at ``cutoff_hz``, pass band to
    ``cutoff_hz - transition_hz / 2`` and stop band from ``cutoff_hz + transition_hz / 2`` (default transition:
    ``0.4 cutoff_hz``) with :data:`STOPBAND_DB` attenuation (Kaiser's design formulas). Designed once per set of
    arguments (the Kaiser window's Bessel function costs more than the filtering of a test) and read-only."""
    return _lowpass_taps(*_filter_key(rate_hz, cutoff_hz, transition_hz))


def _filter_key(rate_hz: float, cutoff_hz: float, transition_hz: float | None) -> tuple[float, float, float | None]:
    """The filter's arguments as the caches key them."""
    return float(rate_hz), float(cutoff_hz), None if transition_hz is None else float(transition_hz)


@functools.lru_cache(maxsize=32)
def _lowpass_taps(rate_hz: float, cutoff_hz: float, transition_hz: float | None) -> FloatArray:
    nyquist = 0.5 * rate_hz
    cutoff = min(cutoff_hz, 0.99 * nyquist)
    width = min(0.4 * cutoff if transition_hz is None else transition_hz, 2.0 * (nyquist - cutoff) + 1e-9)
    beta = 0.1102 * (STOPBAND_DB - 8.7)
    numtaps = int(np.ceil((STOPBAND_DB - 7.95) / (2.285 * 2.0 * np.pi * width / rate_hz))) + 1
    numtaps += 1 - numtaps % 2  # odd: a whole-sample delay, removed exactly
    taps = fir_lowpass(numtaps, cutoff / nyquist, beta)
    taps.setflags(write=False)
    return taps


def zero_phase_lowpass(a: FloatArray, rate_hz: float, cutoff_hz: float, transition_hz: float | None = None,
                       axis: int = 0) -> FloatArray:
    """``a`` low-passed without phase shift along ``axis`` by the linear-phase FIR of :func:`lowpass_taps`,
    applied centred (so a step still crosses half-way at its instant) by FFT convolution, each end extended by
    its mirror image (no step at the ends)."""
    x = np.moveaxis(np.asarray(a, float), axis, 0)
    key = _filter_key(rate_hz, cutoff_hz, transition_hz)
    taps = _lowpass_taps(*key)
    half = taps.shape[0] // 2
    n = x.shape[0]
    if n < 2:
        return np.asarray(a, float).copy()
    pad = [(half, half)] + [(0, 0)] * (x.ndim - 1)
    padded = np.pad(x, pad, mode="reflect")
    size = padded.shape[0] + taps.shape[0] - 1
    nfft = _fast_length(size)
    response = _taps_spectrum(*key, nfft)
    spectrum = np.fft.rfft(padded, nfft, axis=0) * response.reshape((-1,) + (1,) * (x.ndim - 1))
    full = np.fft.irfft(spectrum, nfft, axis=0)
    out = full[2 * half: 2 * half + n]
    return np.asarray(np.moveaxis(out, 0, axis))


def lowpass_noise_gain(rate_hz: float, cutoff_hz: float, transition_hz: float | None = None) -> float:
    """The std of white noise after :func:`zero_phase_lowpass`, relative to before (``sqrt(sum(taps^2))``)."""
    return float(np.sqrt(np.sum(lowpass_taps(rate_hz, cutoff_hz, transition_hz) ** 2)))


@functools.lru_cache(maxsize=8)
def _taps_spectrum(rate_hz: float, cutoff_hz: float, transition_hz: float | None, nfft: int
                   ) -> npt.NDArray[np.complex128]:
    """``rfft`` of :func:`lowpass_taps` at length ``nfft`` (read-only): the same for every signal of a length."""
    spectrum = np.fft.rfft(_lowpass_taps(rate_hz, cutoff_hz, transition_hz), nfft)
    spectrum.setflags(write=False)
    return spectrum


@functools.lru_cache(maxsize=64)
def _fast_length(n: int) -> int:
    """The smallest ``2^a 3^b 5^c >= n``: an FFT length numpy's pocketfft transforms fast."""
    best = 1 << max(0, (n - 1).bit_length())
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            m = p35
            while m < n:
                m *= 2
            best = min(best, m)
            p35 *= 3
        p5 *= 5
    return best


def cumulative_trapezoid(y: FloatArray, x: FloatArray) -> FloatArray:
    """The running trapezoidal integral of ``y`` over ``x``, starting at 0 (shape of ``y``): what
    ``scipy.integrate.cumulative_trapezoid(y, x, initial=0)`` computes (the tests compare them)."""
    values = np.asarray(y, float)
    out = np.zeros(values.shape)
    if values.shape[0] > 1:
        np.cumsum(0.5 * (values[1:] + values[:-1]) * np.diff(x), out=out[1:])
    return out
