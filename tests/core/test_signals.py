"""The numpy signal tools against scipy (the independent reference) and against their specifications."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid as scipy_cumulative_trapezoid
from scipy.signal import firwin, freqz

from pantomon_core.signals import (
    STOPBAND_DB,
    _fast_length,
    cumulative_trapezoid,
    fir_lowpass,
    lowpass_noise_gain,
    lowpass_taps,
    median,
    zero_phase_lowpass,
)


@pytest.mark.parametrize(("numtaps", "cutoff"), [(32, 0.2), (8, 0.8), (101, 0.05), (2, 0.5)])
def test_hamming_fir_is_firwin(numtaps: int, cutoff: float) -> None:
    np.testing.assert_allclose(fir_lowpass(numtaps, cutoff), firwin(numtaps, cutoff), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("beta", [0.0, 5.65, 7.86])
def test_kaiser_fir_is_firwin(beta: float) -> None:
    np.testing.assert_allclose(fir_lowpass(201, 0.05, beta), firwin(201, 0.05, window=("kaiser", beta)),
                               rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("rate_hz", [50.0, 100.0, 500.0, 1000.0, 5000.0])
def test_lowpass_meets_its_band_edges(rate_hz: float) -> None:
    cutoff = min(25.0, 0.4 * rate_hz)
    taps = lowpass_taps(rate_hz, cutoff)
    assert taps.shape[0] % 2 == 1
    f, response = freqz(taps, worN=16384, fs=rate_hz)
    gain = np.abs(response)
    tolerance = 2.5 * 10 ** (-STOPBAND_DB / 20)  # Kaiser's formulas meet the design to within 8 dB
    assert np.max(np.abs(gain[f <= 0.8 * cutoff] - 1.0)) < tolerance
    assert np.max(gain[f >= 1.2 * cutoff]) < tolerance
    assert np.interp(cutoff, f, gain) == pytest.approx(0.5, abs=1e-3)


@pytest.mark.parametrize("n", [3000, 1700, 3000])  # lengths again and anew: the filter's spectrum is kept per length
def test_zero_phase_lowpass_is_the_centred_convolution_with_mirrored_ends(n: int) -> None:
    rng = np.random.default_rng(n)
    x = rng.normal(size=(n, 2))
    taps = lowpass_taps(1000.0, 25.0)
    half = taps.shape[0] // 2
    out = zero_phase_lowpass(x, 1000.0, 25.0)
    for k in range(2):
        expected = np.convolve(np.pad(x[:, k], half, mode="reflect"), taps, mode="valid")
        np.testing.assert_allclose(out[:, k], expected, atol=1e-12)
    np.testing.assert_allclose(zero_phase_lowpass(x.T, 1000.0, 25.0, axis=1), out.T, atol=1e-12)


def test_zero_phase_lowpass_keeps_a_slow_sine_and_the_instant_of_a_step() -> None:
    t = np.arange(0, 10, 1e-3)
    slow = np.sin(2 * np.pi * 2.0 * t)
    np.testing.assert_allclose(zero_phase_lowpass(slow, 1000.0, 25.0)[500:-500], slow[500:-500], atol=3e-4)
    step = (t >= 5.0).astype(float)
    smooth = zero_phase_lowpass(step, 1000.0, 25.0)
    crossing = np.interp(0.5, smooth[4900:5100], t[4900:5100])
    assert crossing == pytest.approx(4.9995, abs=1e-6)  # half-way between the last 0 and the first 1


def test_noise_gain_is_the_filtered_white_noise_std() -> None:
    noise = np.random.default_rng(2).normal(size=400_000)
    measured = float(np.std(zero_phase_lowpass(noise, 1000.0, 20.0)))
    assert measured == pytest.approx(lowpass_noise_gain(1000.0, 20.0), rel=0.01)
    assert lowpass_noise_gain(1000.0, 20.0) == pytest.approx(np.sqrt(2 * 20.0 / 1000.0), rel=0.05)


def test_cumulative_trapezoid_is_scipys() -> None:
    x = np.cumsum(np.random.default_rng(3).uniform(0.5, 1.5, 200))
    y = np.sin(x)
    np.testing.assert_allclose(cumulative_trapezoid(y, x), scipy_cumulative_trapezoid(y, x, initial=0.0),
                               rtol=1e-13, atol=1e-14)
    assert cumulative_trapezoid(np.array([2.0]), np.array([0.0])).tolist() == [0.0]


@pytest.mark.parametrize(("n", "expected"), [(1, 1), (7, 8), (1000, 1000), (1001, 1024), (76006, 76800)])
def test_fast_length_is_the_next_5_smooth_number(n: int, expected: int) -> None:
    assert _fast_length(n) == expected


def test_median_is_numpys_to_the_last_bit() -> None:
    """``median`` stands in for ``numpy.median`` (whose first call imports numpy.ma): the same numbers, the middle
    value or the mean of the middle two, NaN where a NaN is among them, along any axis."""
    rng = np.random.default_rng(7)
    compared = 0
    for _ in range(400):
        shape = tuple(int(n) for n in rng.integers(1, 8, size=int(rng.integers(1, 4))))
        a = rng.standard_normal(shape) * 10.0 ** float(rng.integers(-6, 6))
        if rng.random() < 0.3:
            a = np.round(a, 1)  # ties
        if rng.random() < 0.15:
            a.flat[int(rng.integers(a.size))] = np.nan
        for axis in (None, *range(a.ndim)):
            expected, got = np.median(a, axis=axis), median(a, axis=axis)
            assert np.array_equal(np.asarray(expected), np.asarray(got), equal_nan=True), (shape, axis)
            assert np.ndim(got) == np.ndim(expected)
            compared += 1
    assert compared > 1000
    assert median([3.0, 1.0, 2.0, 10.0]) == 2.5 and median([5.0]) == 5.0
    with pytest.warns(RuntimeWarning):
        assert np.isnan(median(np.zeros(0)))  # as numpy: NaN, with its warning
