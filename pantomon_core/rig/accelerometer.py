"""A tri-axial accelerometer as a real one reads, for ``sensor_msgs/Imu.linear_acceleration``.

It measures specific force (acceleration minus gravity): at rest, +g on the vertical axis (z up).
Chain per axis: true specific force averaged over each step of the plant's internal rate (exact: the
change of velocity over the step) -> linear-phase FIR anti-alias filter
-> decimation to the sample rate -> bias -> white noise -> saturation at the range -> quantisation at the
resolution. The FIR's group delay is compensated in the stamps (as a driver using the datasheet delay
does), so a sample stamped ``t`` describes the motion at ``t``; in streaming the sample comes out
``group_delay_s`` later. Randomness comes from a seeded generator: the same seed gives the same noise,
whether the samples are produced in one block or many.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import SensorConfigError
from pantomon_core.model.constants import STANDARD_GRAVITY_MPS2
from pantomon_core.signals import fir_lowpass

FloatArray = npt.NDArray[np.float64]



@dataclass(frozen=True)
class AccelerometerModel:
    """Accelerometer configuration (SI units).

    Attributes:
        noise_density: white-noise density per axis (x, y, z), m/s^2/sqrt(Hz). The per-sample standard
            deviation is ``density * sqrt(rate_hz / 2)``.
        bias_mps2: constant bias per axis, m/s^2.
        range_mps2: full scale: readings saturate at +-range, m/s^2.
        resolution_mps2: quantisation step (one LSB), m/s^2; 0 for none.
        gravity_axis: index of the axis that points up (2 = z, REP 103 sensor mounted upright).
    """

    noise_density: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bias_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    range_mps2: float = 16 * STANDARD_GRAVITY_MPS2
    resolution_mps2: float = 0.0
    gravity_axis: int = 2
    gravity_mps2: float = STANDARD_GRAVITY_MPS2

    def __post_init__(self) -> None:
        for name in ("noise_density", "bias_mps2"):
            v = getattr(self, name)
            if len(v) != 3 or not all(math.isfinite(x) for x in v):
                raise SensorConfigError(f"accelerometer {name} must be three finite numbers, got {v!r}")
        if any(x < 0 for x in self.noise_density):
            raise SensorConfigError(
                f"accelerometer noise density must not be negative, got {self.noise_density}")
        if not (math.isfinite(self.range_mps2) and self.range_mps2 > 0):
            raise SensorConfigError(f"accelerometer range must be positive, got {self.range_mps2!r} m/s^2")
        if not (math.isfinite(self.resolution_mps2) and self.resolution_mps2 >= 0):
            raise SensorConfigError(f"accelerometer resolution must be >= 0, got {self.resolution_mps2!r}")
        if self.gravity_axis not in (0, 1, 2):
            raise SensorConfigError(f"gravity_axis must be 0, 1 or 2, got {self.gravity_axis!r}")

    @classmethod
    def with_noise_std(cls, noise_std_mps2: float, rate_hz: float, **kw: object) -> AccelerometerModel:
        """A model whose white noise has ``noise_std_mps2`` per sample at ``rate_hz`` on every axis."""
        if not (math.isfinite(noise_std_mps2) and noise_std_mps2 >= 0):
            raise SensorConfigError(f"noise must be a non-negative number, got {noise_std_mps2!r} m/s^2")
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise SensorConfigError(f"sample rate must be positive, got {rate_hz!r} Hz")
        d = noise_std_mps2 / math.sqrt(rate_hz / 2.0)
        return cls(noise_density=(d, d, d), **kw)  # type: ignore[arg-type]

    def noise_std(self, rate_hz: float) -> FloatArray:
        """Per-sample noise standard deviation per axis at ``rate_hz``, m/s^2."""
        return np.asarray(self.noise_density, dtype=np.float64) * math.sqrt(rate_hz / 2.0)


@dataclass
class Accelerometer:
    """A streaming accelerometer channel: feed true vertical accelerations at the internal rate, get
    samples at ``rate_hz``.

    Args:
        model: the sensor configuration.
        rate_hz: output sample rate, Hz.
        oversample: internal rate / output rate (the plant runs at the internal rate).
        seed: noise seed (None: unpredictable).
    """

    model: AccelerometerModel
    rate_hz: float
    oversample: int = 4
    seed: int | np.random.SeedSequence | None = 0
    taps: FloatArray = field(init=False)
    _zi: FloatArray = field(init=False)
    _phase: int = field(init=False, default=0)
    _rng: np.random.Generator = field(init=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise SensorConfigError(f"sample rate must be positive, got {self.rate_hz!r} Hz")
        if self.oversample < 1:
            raise SensorConfigError("oversample must be >= 1")
        if self.oversample == 1:
            self.taps = np.array([0.5, 0.5])
        else:
            # cut-off at 0.4 of the output rate; linear phase with an even number of taps, so that with
            # the step-averaged input the total delay is a whole number of internal steps
            self.taps = fir_lowpass(8 * self.oversample, 0.8 / self.oversample)
        self._zi = np.zeros(self.taps.shape[0] - 1)
        self._rng = np.random.default_rng(self.seed)

    @property
    def delay_internal_samples(self) -> int:
        """Delay of a sample behind the motion it describes, in internal steps (an integer)."""
        # FIR (even length N) delays by (N - 1) / 2; the step mean leads its step's start by 1/2
        return int(self.taps.shape[0]) // 2 - 1

    @property
    def group_delay_s(self) -> float:
        return self.delay_internal_samples / (self.rate_hz * self.oversample)

    def process(self, vertical_accel_mps2: FloatArray) -> FloatArray:
        """Feed true vertical accelerations (kinematic, m/s^2), each the mean over one internal step
        (``(v[i+1] - v[i]) / dt``: what a continuous-time anti-alias filter integrates), shape (n,).

        Returns the samples completed, shape (m, 3): specific force per axis as the sensor reports it.
        The first ``delay_internal_samples`` inputs of a stream complete no sample of their own: output
        sample ``k`` describes internal sample ``k * oversample``.
        """
        a = np.asarray(vertical_accel_mps2, float)
        # the FIR as scipy.signal.lfilter(taps, [1.0], a, zi) computes it (the convolution, the state added to its
        # first outputs; the same numbers), without that call's overhead, most of the cost of a short live block
        full = np.convolve(self.taps, a)
        full[:self._zi.shape[0]] += self._zi
        filtered, self._zi = full[:a.shape[0]], full[a.shape[0]:].copy()
        # filtered value i describes internal instant i - delay (step mean + linear-phase FIR)
        idx = np.arange(a.shape[0]) + self._phase - self.delay_internal_samples
        keep = (idx >= 0) & (idx % self.oversample == 0)
        self._phase += a.shape[0]
        return self._measure(filtered[keep])

    def _measure(self, vertical: FloatArray) -> FloatArray:
        m = self.model
        n = vertical.shape[0]
        out = np.zeros((n, 3))
        out[:, m.gravity_axis] = vertical + m.gravity_mps2
        out += np.asarray(m.bias_mps2)
        std = m.noise_std(self.rate_hz)
        noise = self._rng.standard_normal((n, 3))
        out += noise * std
        np.clip(out, -m.range_mps2, m.range_mps2, out=out)
        if m.resolution_mps2 > 0:
            out = np.round(out / m.resolution_mps2) * m.resolution_mps2
        return out
