"""Two accelerometers on clocks of their own (pantomon_core.io.clocks): each stream's clock fitted from its stamps,
the refusals where streams cannot be reconciled, and the resampler against independent references (the model's
free response evaluated exactly at any instant, scipy's polyphase resampler, white noise's known spectrum)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from pantomon_core.errors import AnalysisError
from pantomon_core.io import clocks
from pantomon_core.io.clocks import fit_clock, overlap, resample, support
from pantomon_core.model.lumped import state_matrix
from pantomon_core.model.params import PantographParams
from pantomon_core.signals import robust_noise_std

RNG = np.random.default_rng(20)
BOUND = 2e-4
"""docs/method.md's bound on the resampler's error in the signal's band, relative to a component's amplitude: the
kernel's ripple (1e-4) and the rounding of its phase (at most 5e-5 at 25 Hz)."""


def _stamps(rate_hz: float, seconds: float, offset_s: float = 0.0, jitter_s: float = 0.0, ppm: float = 0.0
            ) -> tuple[np.ndarray, float]:
    """A sensor's stamps: its true instants (a clock ``ppm`` fast) with uniform jitter; and its true period."""
    period = 1.0 / (rate_hz * (1 + 1e-6 * ppm))
    n = round(seconds / period)
    t = offset_s + period * np.arange(n)
    return t + RNG.uniform(-jitter_s, jitter_s, n), period


def _free_response(t: np.ndarray) -> np.ndarray:
    """Both DOFs' accelerations of the model's free response from (20 mm, 20 mm), exactly at the instants ``t``
    (``A exp(A t) z0`` by scipy's eigendecomposition, checked against its matrix exponential: independent of the
    resampler), (n, 2)."""
    a = state_matrix(PantographParams())
    z0 = np.array([0.02, 0.02, 0.0, 0.0])
    lam, vec = scipy.linalg.eig(a)
    coef = np.linalg.solve(vec, z0)
    out = np.real((a @ vec)[2:] @ (coef[:, None] * np.exp(np.outer(lam, t)))).T
    np.testing.assert_allclose(out[-1], (a @ scipy.linalg.expm(a * t[-1]) @ z0)[2:], rtol=1e-9, atol=1e-12)
    return np.asarray(out)


@pytest.mark.parametrize(("rate", "jitter", "ppm"), [(1000.0, 50e-6, 200.0), (800.0, 0.0, -500.0),
                                                    (100.0, 50e-6, 0.0), (10_000.0, 20e-6, 300.0)])
def test_clock_fitted_through_jitter(rate: float, jitter: float, ppm: float) -> None:
    t, period = _stamps(rate, 30.0, 0.37, jitter, ppm)
    c = fit_clock(t, "frame")
    n = t.shape[0]
    # the least-squares line through n stamps of uniform jitter: its period to sqrt(12 / n^3) J / sqrt(3) (1-sigma)
    assert abs(c.period_s - period) < 6 * jitter / math.sqrt(3) * math.sqrt(12 / n**3) + 1e-15
    assert abs(c.start_s - 0.37) < 6 * jitter / math.sqrt(3) * 2 / math.sqrt(n) + 1e-12
    # the largest residual: the jitter, and the fitted line's own error
    assert c.missing == 0 and c.jitter_s <= jitter + 2e-6 and np.array_equal(c.index, np.arange(n))


def test_dropped_samples_counted_and_placed() -> None:
    t, period = _stamps(1000.0, 20.0, 0.0, 30e-6, 150.0)
    drop = np.array([100, 101, 5000, 9000, 9001, 9002])
    c = fit_clock(np.delete(t, drop), "head")
    assert c.missing == 6
    np.testing.assert_array_equal(c.index, np.delete(np.arange(t.shape[0]), drop))
    assert abs(c.period_s - period) < 1e-9


def test_bursty_stamps_taken_as_consecutive() -> None:
    """A driver that stamps each burst of 8 samples on receipt: stamps 8 ms apart in clusters; no sample lost."""
    true, period = _stamps(1000.0, 20.0, 0.0, 0.0, 100.0)
    bursts = true.shape[0] // 8
    t = (np.repeat(true[7:8 * bursts:8], 8) + np.tile(np.arange(8) * 2e-6, bursts)) + 0.3e-3
    c = fit_clock(t, "frame")
    assert c.consecutive and c.missing == 0
    assert abs(c.period_s - period) < 1e-9  # the rate is right; the offset is the burst's delay (a sensor delay)


def test_stamps_going_backwards_beyond_the_jitter_refused() -> None:
    t, _ = _stamps(1000.0, 10.0, 0.0, 50e-6)
    assert fit_clock(np.where(np.arange(t.shape[0]) == 300, t - 0.9e-3, t), "frame")  # within a sample: jitter
    jumped = t.copy()
    jumped[4000:] -= 0.25  # the clock set back
    with pytest.raises(AnalysisError, match=r"frame: its stamps go backwards by 24\d.\d+ ms 3.999 s into the test"):
        fit_clock(jumped, "frame")


def test_rate_changing_during_the_test_refused() -> None:
    t1, _ = _stamps(1000.0, 10.0)
    t2, _ = _stamps(500.0, 10.0, t1[-1] + 2e-3)
    with pytest.raises(AnalysisError, match=r"head: its sample rate changes during the test \(1000 Hz over its first"
                                            r" quarter, 500 Hz over its last"):
        fit_clock(np.concatenate([t1, t2]), "head")
    # a clock slewed by 200 ppm halfway through: 2 ms off one rate at the end of 20 s
    t, _ = _stamps(1000.0, 20.0)
    slewed = t + np.where(t > 10.0, 200e-6 * (t - 10.0), 0.0)
    with pytest.raises(AnalysisError, match="stamps depart from one constant rate by up to"):
        fit_clock(slewed, "head")


def test_overlap_under_ninety_percent_refused() -> None:
    f = fit_clock(_stamps(1000.0, 30.0)[0], "frame")
    assert overlap(f, fit_clock(_stamps(800.0, 29.0, 0.5)[0], "head"), "frame", "head") == pytest.approx(
        (0.5, 29.5 - 1 / 800), abs=2e-3)
    with pytest.raises(AnalysisError, match=r"together for 24.99\d s of 29.99\d s \(at least 90 % is needed\)"):
        overlap(f, fit_clock(_stamps(1000.0, 25.0, 5.0)[0], "head"), "frame", "head")


@pytest.mark.parametrize(("source", "base", "ppm", "jitter"),
                         [(1000.0, 1000.0, 400.0, 50e-6), (1000.0, 800.0, 0.0, 20e-6), (2000.0, 500.0, -300.0, 50e-6),
                          (10_000.0, 100.0, 0.0, 20e-6), (100.0, 100.0, 500.0, 50e-6)])
def test_resampled_within_the_bound_of_the_exact_response(source: float, base: float, ppm: float, jitter: float
                                                          ) -> None:
    """The model's free response sampled on one clock, resampled at another's instants, against the response
    computed exactly at those instants."""
    t, _ = _stamps(source, 6.0, -1.0, jitter, ppm)
    c = fit_clock(t, "head")
    x = _free_response(c.instants())
    rate = base * (1 - 1e-6 * ppm)
    lo, hi = support(c, rate)
    at = 0.0003 + np.arange(math.ceil(lo * rate), math.floor(hi * rate)) / rate
    at = at[(at >= lo) & (at <= hi)][:: max(1, round(rate / 100))]
    r = resample(c, x, at, rate)
    exact = _free_response(at)
    # the clock fit's own error (the line through jittered stamps) moves the instants by far less than 1 us
    err = np.max(np.abs(r.values - exact), axis=0) / np.max(np.abs(exact), axis=0)
    assert np.all(err < BOUND), err


def test_resampler_agrees_with_scipy_polyphase_in_the_band() -> None:
    """An integer ratio on one clock: scipy.signal.resample_poly (another filter, the same band) agrees to both
    filters' ripple below 25 Hz."""
    fs = 2000.0
    t = np.arange(40_000) / fs
    band = sum(np.sin(2 * np.pi * f * t + p) for f, p in ((0.5, 0.1), (4.0, 1.0), (11.0, 2.0), (23.0, 0.3)))
    c = fit_clock(t, "head")
    lo, hi = support(c, 500.0)
    k = np.arange(math.ceil(lo * 500.0), math.floor(hi * 500.0) + 1)
    ours = resample(c, band[:, None], k / 500.0, 500.0).values[:, 0]
    ref = scipy.signal.resample_poly(band, 1, 4, window=("kaiser", 10.0))[k]
    assert float(np.max(np.abs(ours - ref))) < 4 * BOUND * float(np.max(np.abs(band)))


def test_content_above_the_new_nyquist_does_not_alias() -> None:
    """A 2 kHz stream's 310 Hz vibration, resampled at 500 Hz, would alias to 190 Hz: suppressed by the
    stop band (at least 75 dB)."""
    fs = 2000.0
    t = np.arange(20_000) / fs
    c = fit_clock(t, "head")
    lo, hi = support(c, 500.0)
    k = np.arange(math.ceil(lo * 500.0), math.floor(hi * 500.0) + 1)
    out = resample(c, np.sin(2 * np.pi * 310.0 * t)[:, None], k / 500.0, 500.0).values[:, 0]
    assert float(np.max(np.abs(out))) < 10 ** (-75 / 20)


@pytest.mark.parametrize(("source", "base"), [(1000.0, 999.8), (1000.0, 800.0), (2000.0, 500.0), (1000.0, 250.0)])
def test_noise_scale_gives_the_white_noise_of_the_same_density(source: float, base: float) -> None:
    """White noise resampled: its first-difference noise times the factor is the white noise of the input's
    density at the new rate, and its spectrum in the signal's band is that density."""
    sigma = 0.02
    n = 200_000
    t = np.arange(n) / source
    noise = sigma * RNG.standard_normal((n, 1))
    c = fit_clock(t, "frame")
    lo, hi = support(c, base)
    at = np.arange(math.ceil(lo * base), math.floor(hi * base)) / base
    r = resample(c, noise, at, base)
    white = sigma * math.sqrt(base / source)
    assert robust_noise_std(r.values[:, 0]) * r.noise_scale == pytest.approx(white, rel=0.02)
    assert r.noise_scale == pytest.approx(1.352, abs=0.01)  # the kernel's shape, whatever the ratio
    # the in-band spectrum (below 25 Hz, averaged over segments) is the input's density: sigma^2 / source
    seg = r.values[: (r.values.shape[0] // 4096) * 4096, 0].reshape(-1, 4096)
    window = np.hanning(4096)
    psd = np.mean(np.abs(np.fft.rfft(seg * window, axis=1)) ** 2, axis=0) / (base * np.sum(window**2))
    f = np.fft.rfftfreq(4096, 1 / base)
    assert float(np.mean(psd[(f > 1) & (f < 25)])) == pytest.approx(sigma**2 / source, rel=0.05)


def test_kernel_length_follows_the_time_base() -> None:
    assert clocks.kernel_half_length_s(1000.0) == pytest.approx(12.55e-3, rel=1e-3)
    assert clocks.kernel_half_length_s(100.0) == pytest.approx(0.1255, rel=1e-3)
    with pytest.raises(ValueError, match="outside the stream's support"):
        c = fit_clock(np.arange(1000) / 1000.0, "frame")
        resample(c, np.zeros((1000, 1)), np.array([0.001]), 1000.0)
