"""The accelerometer model: specific force with gravity, noise, bias, range, resolution, anti-alias,
seeded and chunk-independent."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from pantomon_core.errors import SensorConfigError
from pantomon_core.rig.accelerometer import STANDARD_GRAVITY_MPS2, Accelerometer, AccelerometerModel

G = 9.80665


def _step_means_of_sine(freq_hz: float, amplitude: float, rate_hz: float, oversample: int, n_out: int
                        ) -> tuple[np.ndarray, int]:
    """Accelerations ``amplitude * sin(2 pi f t)`` averaged over each internal step (as the plant feeds
    the sensor: the change of velocity over the step), enough of them for ``n_out`` samples."""
    acc = Accelerometer(AccelerometerModel(), rate_hz, oversample)
    dt = 1.0 / (rate_hz * oversample)
    n = n_out * oversample + acc.delay_internal_samples
    w = 2 * np.pi * freq_hz
    t = np.arange(n + 1) * dt
    v = -amplitude * np.cos(w * t) / w
    return np.diff(v) / dt, n


def test_reads_plus_g_on_z_at_rest() -> None:
    assert STANDARD_GRAVITY_MPS2 == G
    acc = Accelerometer(AccelerometerModel(), 1000.0, 4)
    out = acc.process(np.zeros(4000 + acc.delay_internal_samples))
    assert out.shape == (1000, 3)
    np.testing.assert_allclose(out, np.tile([0.0, 0.0, G], (1000, 1)), rtol=1e-12, atol=1e-12)
    up_x = Accelerometer(AccelerometerModel(gravity_axis=0), 1000.0, 1).process(np.zeros(10))
    np.testing.assert_allclose(up_x[:, 0], G) and np.testing.assert_allclose(up_x[:, 1:], 0.0)


def test_specific_force_of_a_motion_is_acceleration_plus_g() -> None:
    acc = Accelerometer(AccelerometerModel(), 1000.0, 4)
    # constant upward acceleration from t = 0 (at rest before): the sensor reads g + a once the
    # anti-alias filter has seen the step (half its length)
    out = acc.process(np.full(400 + acc.delay_internal_samples, 1.5))
    assert out[0, 2] == pytest.approx(G + 0.75, abs=0.05)  # the step itself: half-way
    np.testing.assert_allclose(out[5:, 2], G + 1.5, rtol=1e-12)
    # free fall reads zero
    falling = Accelerometer(AccelerometerModel(), 1000.0, 4).process(np.full(400, -G))
    np.testing.assert_allclose(falling[5:], 0.0, atol=1e-12)


@pytest.mark.parametrize("oversample", [1, 4, 8])
def test_samples_describe_the_motion_at_their_instant(oversample: int) -> None:
    # the FIR delay is compensated: sample k is the acceleration at k / rate (no lag, unit gain in band)
    rate = 1000.0
    a, _ = _step_means_of_sine(5.0, 2.0, rate, oversample, 2000)
    out = Accelerometer(AccelerometerModel(), rate, oversample).process(a)
    assert out.shape == (2000, 3)
    k = np.arange(2000)
    expected = 2.0 * np.sin(2 * np.pi * 5.0 * k / rate)
    settle = 20
    np.testing.assert_allclose(out[settle:, 2] - G, expected[settle:], atol=2e-3 * 2.0)


def test_anti_alias_filter_rejects_content_above_nyquist() -> None:
    rate = 1000.0
    a, _ = _step_means_of_sine(900.0, 1.0, rate, 4, 2000)  # would alias to 100 Hz without the filter
    out = Accelerometer(AccelerometerModel(), rate, 4).process(a)
    assert np.max(np.abs(out[50:, 2] - G)) < 0.01


def test_noise_std_as_configured_and_independent_axes() -> None:
    rate = 1000.0
    model = AccelerometerModel.with_noise_std(0.05, rate)
    np.testing.assert_allclose(model.noise_std(rate), 0.05, rtol=1e-12)
    np.testing.assert_allclose(model.noise_density, 0.05 / math.sqrt(rate / 2), rtol=1e-12)
    out = Accelerometer(model, rate, 1, seed=3).process(np.zeros(40_000))
    noise = out - [0.0, 0.0, G]
    np.testing.assert_allclose(noise.std(axis=0), 0.05, rtol=0.03)
    np.testing.assert_allclose(noise.mean(axis=0), 0.0, atol=4 * 0.05 / math.sqrt(40_000))
    corr = np.corrcoef(noise.T)
    assert np.max(np.abs(corr - np.eye(3))) < 0.03
    # per-axis density: a quiet axis stays quiet
    quiet_x = AccelerometerModel(noise_density=(0.0, 1e-3, 1e-3))
    assert np.all(Accelerometer(quiet_x, rate, 1).process(np.zeros(100))[:, 0] == 0.0)


def test_same_seed_same_recording_other_seed_other_noise() -> None:
    model = AccelerometerModel.with_noise_std(0.02, 500.0)
    a = np.sin(np.arange(5000) * 0.01)
    first = Accelerometer(model, 500.0, 4, seed=42).process(a)
    again = Accelerometer(model, 500.0, 4, seed=42).process(a)
    other = Accelerometer(model, 500.0, 4, seed=43).process(a)
    np.testing.assert_array_equal(first, again)
    assert np.max(np.abs(first - other)) > 0.01


def test_chunked_processing_equals_one_block() -> None:
    model = AccelerometerModel.with_noise_std(0.02, 1000.0, bias_mps2=(0.1, -0.2, 0.3), resolution_mps2=1e-4)
    rng = np.random.default_rng(0)
    a = rng.normal(0.0, 1.0, 20_003)
    whole = Accelerometer(model, 1000.0, 4, seed=5).process(a)
    chunked_acc = Accelerometer(model, 1000.0, 4, seed=5)
    cuts = [0, 1, 2, 17, 18, 400, 401, 4003, 9999, 15000, 20_003]
    parts = [chunked_acc.process(a[i:j]) for i, j in itertools.pairwise(cuts)]
    assert sum(p.shape[0] for p in parts) == whole.shape[0]
    chunked = np.vstack(parts)
    np.testing.assert_allclose(chunked, whole, rtol=0, atol=1e-12)
    single = Accelerometer(model, 1000.0, 4, seed=5)
    one_by_one = np.vstack([single.process(a[i:i + 1]) for i in range(2000)])
    np.testing.assert_allclose(one_by_one, whole[: one_by_one.shape[0]], rtol=0, atol=1e-12)


def test_bias_is_added_per_axis() -> None:
    out = Accelerometer(AccelerometerModel(bias_mps2=(0.1, -0.2, 0.05)), 100.0, 1).process(np.zeros(50))
    np.testing.assert_allclose(out, np.tile([0.1, -0.2, G + 0.05], (out.shape[0], 1)), rtol=1e-12)


def test_saturation_at_the_range() -> None:
    model = AccelerometerModel(range_mps2=2 * G)
    out = Accelerometer(model, 100.0, 1).process(np.array([0.0, 30.0, 30.0, -50.0, -50.0, 0.0, 0.0]))
    assert np.max(out[:, 2]) == 2 * G and np.min(out[:, 2]) == -2 * G
    assert np.all(np.abs(out) <= 2 * G)


def test_resolution_quantises_to_whole_steps() -> None:
    lsb = 0.0048  # 16 g over 16 bits, about
    model = AccelerometerModel(resolution_mps2=lsb, bias_mps2=(0.0013, 0.0, 0.0))
    a = np.linspace(-3.0, 3.0, 1001)
    out = Accelerometer(model, 100.0, 1).process(a)
    steps = out / lsb
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    np.testing.assert_allclose(out[:, 0], round(0.0013 / lsb) * lsb)
    exact = Accelerometer(AccelerometerModel(), 100.0, 1).process(a)
    assert np.max(np.abs(out - exact)) <= lsb / 2 + 1e-12


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"noise_density": (0.1, 0.1)}, "noise_density must be three finite numbers"),
        ({"noise_density": (0.1, math.nan, 0.1)}, "noise_density must be three finite numbers"),
        ({"noise_density": (0.1, -0.1, 0.1)}, "noise density must not be negative"),
        ({"bias_mps2": (0.0, 0.0, math.inf)}, "bias_mps2 must be three finite numbers"),
        ({"range_mps2": 0.0}, "range must be positive"),
        ({"range_mps2": math.nan}, "range must be positive"),
        ({"resolution_mps2": -1e-3}, "resolution must be >= 0"),
        ({"gravity_axis": 3}, "gravity_axis must be 0, 1 or 2"),
    ],
)
def test_bad_sensor_configuration_refused(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(SensorConfigError, match=message):
        AccelerometerModel(**kwargs)  # type: ignore[arg-type]


def test_bad_rates_and_noise_refused() -> None:
    for rate in (0.0, -100.0, math.nan):
        with pytest.raises(SensorConfigError, match="sample rate must be positive"):
            Accelerometer(AccelerometerModel(), rate)
        with pytest.raises(SensorConfigError, match="sample rate must be positive"):
            AccelerometerModel.with_noise_std(0.01, rate)
    with pytest.raises(SensorConfigError, match="oversample must be >= 1"):
        Accelerometer(AccelerometerModel(), 100.0, 0)
    for noise in (-0.1, math.nan):
        with pytest.raises(SensorConfigError, match="noise must be a non-negative number"):
            AccelerometerModel.with_noise_std(noise, 1000.0)


def test_streaming_fir_gives_the_numbers_of_scipy_lfilter() -> None:
    """The anti-alias FIR, block by block with its state, is scipy's ``lfilter(taps, [1], x, zi)`` to the bit
    (noise-free, unquantised: the samples are the filter's output plus g and the bias)."""
    from scipy.signal import lfilter

    model = AccelerometerModel(bias_mps2=(0.0, 0.0, 0.0125))
    for oversample in (1, 4):
        acc = Accelerometer(model, 1000.0, oversample, seed=0)
        rng = np.random.default_rng(oversample)
        zi = np.zeros(acc.taps.shape[0] - 1)
        phase = 0
        for n in (1, 2, 40, 40, 7, 40, 400, 3):
            a = rng.normal(0.0, 3.0, n)
            got = acc.process(a)
            filtered, zi = lfilter(acc.taps, [1.0], a, zi=zi)
            idx = np.arange(n) + phase - acc.delay_internal_samples
            phase += n
            want = filtered[(idx >= 0) & (idx % oversample == 0)] + model.gravity_mps2 + 0.0125
            np.testing.assert_array_equal(got[:, 2], want)
