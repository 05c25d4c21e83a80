"""A tri-axial accelerometer as a real one reads, for ``sensor_msgs/Imu.linear_acceleration``.

It measures specific force (acceleration minus gravity): at rest, +g along the pantograph's up, which is the
sensor's +z when it is mounted upright (REP 103) and any other direction of its axes as its :class:`Mount` says.
Chain per axis: true specific force averaged over each step of the plant's internal rate (exact: the
change of velocity over the step) -> linear-phase FIR anti-alias filter
-> decimation to the sample rate -> bias -> white noise -> saturation at the range -> quantisation at the
resolution. The FIR's group delay is compensated in the stamps (as a driver using the datasheet delay
does), so a sample stamped ``t`` describes the motion at ``t``; in streaming the sample comes out
``group_delay_s`` later. Randomness comes from a seeded generator: the same seed gives the same noise,
whether the samples are produced in one block or many.

A sensor on a clock of its own (:class:`SensorClock`: its own rate, a rate error, an offset, stamp jitter, a delay
its driver does not take out) is simulated by :mod:`pantomon_core.rig.simulation`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import SensorConfigError
from pantomon_core.model.constants import STANDARD_GRAVITY_MPS2
from pantomon_core.signals import fir_lowpass
from pantomon_core.typing import FloatArray

AXIS_MOUNTS = {f"{s}{a}": (i, 1.0 if s == "+" else -1.0) for i, a in enumerate("xyz") for s in "+-"}
"""The mounts named by an axis and sign (``+z`` is REP 103's upright sensor) to (axis index, sign)."""


def _rotation_from_rpy(roll: float, pitch: float, yaw: float) -> FloatArray:
    """``R = Rz(yaw) Ry(pitch) Rx(roll)``: fixed axes x, y, z in that order (tf2's ``setRPY``, the
    ``static_transform_publisher``'s ``--roll --pitch --yaw``)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw),
                              math.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _rotation_from_quaternion(x: float, y: float, z: float, w: float) -> FloatArray:
    """The rotation of the unit quaternion ``(x, y, z, w)`` (ROS order, normalised here)."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@dataclass(frozen=True)
class Mount:
    """How an accelerometer sits on the pantograph: the rotation from the sensor's frame to the pantograph's
    (REP 103: z up), as a static transform between the two frames gives it. The analysis needs only the
    pantograph's up expressed in the sensor's axes (:attr:`up`: the third row of that rotation).

    Written (:meth:`parse`) as an axis and sign (``+z``: upright, ``+x``: the sensor's x axis up, ``-z``: upside
    down), as ``rpy:ROLL,PITCH,YAW`` (radians, fixed axes x, y, z: tf2's ``setRPY`` and
    ``static_transform_publisher --roll --pitch --yaw``) or as ``quat:QX,QY,QZ,QW`` (the transform's rotation).

    Attributes:
        up: the pantograph's up in the sensor's axes, a unit vector (3,).
        text: the mount as written (canonical for an axis: ``+x``).
    """

    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    text: str = "+z"

    def __post_init__(self) -> None:
        u = np.asarray(self.up, float)
        if u.shape != (3,) or not np.all(np.isfinite(u)) or abs(float(np.linalg.norm(u)) - 1.0) > 1e-9:
            raise SensorConfigError(f"a mount's up direction must be a unit vector of 3, got {self.up!r}")

    @property
    def axis(self) -> tuple[int, float] | None:
        """(axis index, sign) when the pantograph's up is one of the sensor's axes exactly, else None."""
        return AXIS_MOUNTS.get(self.text)

    @classmethod
    def parse(cls, text: str | Mount) -> Mount:
        """A mount from its text (see the class docstring); raises SensorConfigError naming the forms."""
        if isinstance(text, Mount):
            return text
        spec = str(text).strip()
        if spec in AXIS_MOUNTS:
            i, sign = AXIS_MOUNTS[spec]
            up = [0.0, 0.0, 0.0]
            up[i] = sign
            return cls((up[0], up[1], up[2]), spec)
        kind, _, values = spec.partition(":")
        forms = ("one of +x, -x, +y, -y, +z, -z (the sensor's axis that points up), rpy:ROLL,PITCH,YAW (radians) "
                 "or quat:QX,QY,QZ,QW: the rotation from the sensor's frame to the pantograph's (z up)")
        try:
            numbers = [float(v) for v in values.split(",")] if values else []
        except ValueError as exc:
            raise SensorConfigError(f"unknown mount {spec!r}: expected {forms}") from exc
        if kind.lower() == "rpy" and len(numbers) == 3 and all(math.isfinite(v) for v in numbers):
            rotation = _rotation_from_rpy(*numbers)
        elif kind.lower() == "quat" and len(numbers) == 4 and all(math.isfinite(v) for v in numbers) and \
                math.sqrt(sum(v * v for v in numbers)) > 1e-9:
            rotation = _rotation_from_quaternion(*numbers)
        else:
            raise SensorConfigError(f"unknown mount {spec!r}: expected {forms}")
        return cls.from_rotation(rotation, spec)

    @classmethod
    def from_rotation(cls, rotation: npt.ArrayLike, text: str = "") -> Mount:
        """The mount of the rotation matrix ``rotation`` (sensor's frame to the pantograph's, (3, 3))."""
        r = np.asarray(rotation, float)
        up = r[2] / np.linalg.norm(r[2])
        words = text or "rotation:" + ",".join(f"{v:.6g}" for v in r.ravel())
        return cls((float(up[0]), float(up[1]), float(up[2])), words)


@dataclass(frozen=True)
class SensorClock:
    """A sensor sampling on a clock of its own, stamped as a driver stamps it (SI units).

    The sensor takes sample ``n`` at the true instant ``offset_s + n / (rate_hz (1 + clock_ppm 1e-6))`` from the
    recording's start, and stamps it ``delay_s`` later, give or take ``jitter_s`` (uniformly distributed, a fresh
    draw per sample: a host stamping on receipt, a driver's read latency).

    Attributes:
        rate_hz: its nominal sample rate, Hz; None: the simulation's ``rate_hz``.
        clock_ppm: its sample clock runs this many parts per million fast (negative: slow).
        offset_s: its first sample this long after the recording's start, s (>= 0).
        jitter_s: the largest stamp error, s (>= 0).
        delay_s: its stamps are late by this much, s (a latency the driver does not take out; >= 0).
    """

    rate_hz: float | None = None
    clock_ppm: float = 0.0
    offset_s: float = 0.0
    jitter_s: float = 0.0
    delay_s: float = 0.0

    def __post_init__(self) -> None:
        if self.rate_hz is not None and not (math.isfinite(self.rate_hz) and 10.0 <= self.rate_hz <= 100_000.0):
            raise SensorConfigError(f"a sensor's rate must be between 10 Hz and 100 kHz, got {self.rate_hz!r}")
        if not (math.isfinite(self.clock_ppm) and abs(self.clock_ppm) <= 10_000.0):
            raise SensorConfigError(f"a sensor's clock error must be within +-10000 ppm, got {self.clock_ppm!r}")
        for name, most in (("offset_s", 10.0), ("jitter_s", 0.01), ("delay_s", 1.0)):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= most):
                raise SensorConfigError(f"a sensor's {name} must be from 0 to {most:g} s, got {value!r}")

    def true_rate_hz(self, nominal_hz: float) -> float:
        """The rate it samples at in true time, Hz (``nominal_hz`` when :attr:`rate_hz` is None)."""
        return (self.rate_hz or nominal_hz) * (1.0 + 1e-6 * self.clock_ppm)

    @classmethod
    def options(cls, pairs: Sequence[str]) -> tuple[SensorClock, Mount | None]:
        """A clock and a mount from ``KEY=VALUE`` texts (``pantomon simulate --frame-sensor``): ``rate_hz``,
        ``clock_ppm``, ``offset_s``, ``jitter_s``, ``delay_s`` (numbers) and ``mount`` (:meth:`Mount.parse`)."""
        known = ("rate_hz", "clock_ppm", "offset_s", "jitter_s", "delay_s")
        values: dict[str, float] = {}
        mount: Mount | None = None
        for pair in pairs:
            key, eq, value = pair.partition("=")
            key = key.strip()
            if not eq:
                raise SensorConfigError(f"sensor option {pair!r}: expected KEY=VALUE (keys: {', '.join(known)}, "
                                        "mount)")
            if key == "mount":
                mount = Mount.parse(value)
                continue
            if key not in known:
                raise SensorConfigError(f"unknown sensor option {key!r}; known: {', '.join(known)}, mount")
            try:
                values[key] = float(value)
            except ValueError as exc:
                raise SensorConfigError(f"sensor option {key}: expected a number, got {value!r}") from exc
        return cls(**values), mount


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
        mount: how it is mounted (any rotation: :class:`Mount`); None: ``gravity_axis`` up.
    """

    noise_density: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bias_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    range_mps2: float = 16 * STANDARD_GRAVITY_MPS2
    resolution_mps2: float = 0.0
    gravity_axis: int = 2
    gravity_mps2: float = STANDARD_GRAVITY_MPS2
    mount: Mount | None = None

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
        filtered = self.filter(vertical_accel_mps2)
        return self.read(filtered, self._rng.standard_normal((filtered.shape[0], 3)))

    def filter(self, vertical_accel_mps2: FloatArray) -> FloatArray:
        """The anti-alias filter and the decimation of :meth:`process` alone: the vertical acceleration of each
        sample completed (m/s^2, (m,)), before gravity, bias, noise, range and resolution (:meth:`read`)."""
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
        return np.asarray(filtered[keep])

    def read(self, vertical: FloatArray, unit_noise: FloatArray) -> FloatArray:
        """The readings of true vertical accelerations (after the anti-alias filter, m/s^2, (n,)), with the noise
        ``unit_noise`` (unit variance per sample and axis, (n, 3)) scaled to the model's: gravity along the
        mount's up, bias, noise, saturation, quantisation."""
        m = self.model
        n = vertical.shape[0]
        if m.mount is None:
            out = np.zeros((n, 3))
            out[:, m.gravity_axis] = vertical + m.gravity_mps2
        else:
            out = np.outer(vertical + m.gravity_mps2, np.asarray(m.mount.up, float))
        out += np.asarray(m.bias_mps2)
        std = m.noise_std(self.rate_hz)
        out += unit_noise * std
        np.clip(out, -m.range_mps2, m.range_mps2, out=out)
        if m.resolution_mps2 > 0:
            out = np.round(out / m.resolution_mps2) * m.resolution_mps2
        return out
