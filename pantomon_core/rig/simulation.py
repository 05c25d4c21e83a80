"""A shaker test on the simulated rig: plant + shaker + two accelerometers, batch or streaming.

Both forms run the same objects (:class:`~pantomon_core.rig.plant.LinearPlant` and
:class:`~pantomon_core.rig.accelerometer.Accelerometer`): :func:`simulate_test` is one
:meth:`RigSimulator.advance` over the whole test.

By default both accelerometers sample together at ``rate_hz`` (one clock, the same stamps). With a
:class:`~pantomon_core.rig.accelerometer.SensorClock` for either (``frame_clock``, ``head_clock``) each samples on
its own clock (:class:`ClockedSensor`): its own rate and rate error, its own offset, its stamps late by its delay
and off by its jitter, as two IMU drivers on one graph give them. Its anti-alias filter then runs on its own
internal steps, the plant's velocity carried to them by cubic Hermite interpolation (the plant's velocity and
acceleration at its steps: an error of order ``dt^4`` of the motion, below 1e-9 m/s^2), and its noise is the mean
over each sample's period of one white-noise process in true time (:class:`BoxNoise`): white at the sensor's rate,
of the density its per-sample noise gives, and in the signal's band the same realisation whatever the sensor's rate
or clock, so that the same seed records the same test with shared stamps and with clocks of their own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import ParameterError, ShakerLimitError
from pantomon_core.model.faults import PlantModel
from pantomon_core.rig.accelerometer import Accelerometer, AccelerometerModel, SensorClock
from pantomon_core.rig.plan import TestPlan
from pantomon_core.rig.plant import LinearPlant
from pantomon_core.rig.shaker import (
    CommandSeries,
    Excitation,
    ShakerCoupling,
    ShakerLimits,
)
from pantomon_core.typing import FloatArray


@dataclass(frozen=True)
class SimulationConfig:
    """How a test is simulated and recorded.

    Attributes:
        rate_hz: accelerometer sample rate, Hz.
        duration_s: length of the recording from its first sample, s.
        oversample: plant steps per sample (the accelerometers' anti-alias filter runs at that rate).
        seed: seed of the sensor noise; the same seed gives the same recording.
        frame_clock, head_clock: each accelerometer's own clock; both None: the two sample together at
            ``rate_hz`` (the same stamps); either given: each on its own (None: the nominal rate, no error).
    """

    rate_hz: float = 1000.0
    duration_s: float = 75.0
    oversample: int = 4
    seed: int = 0
    coupling: ShakerCoupling = field(default_factory=ShakerCoupling)
    limits: ShakerLimits = field(default_factory=ShakerLimits)
    frame_sensor: AccelerometerModel = field(default_factory=AccelerometerModel)
    head_sensor: AccelerometerModel = field(default_factory=AccelerometerModel)
    frame_clock: SensorClock | None = None
    head_clock: SensorClock | None = None

    @property
    def own_clocks(self) -> bool:
        """Each accelerometer samples on a clock of its own."""
        return self.frame_clock is not None or self.head_clock is not None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.rate_hz) and 10.0 <= self.rate_hz <= 100_000.0):
            raise ParameterError(f"sample rate must be between 10 Hz and 100 kHz, got {self.rate_hz!r}")
        if not (np.isfinite(self.duration_s) and 0 < self.duration_s <= 3600):
            raise ParameterError(f"duration must be between 0 and 3600 s, got {self.duration_s!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError(f"seed must be a non-negative integer, got {self.seed!r}")
        if not (isinstance(self.oversample, int) and 1 <= self.oversample <= 64):
            raise ParameterError(f"oversample must be an integer from 1 to 64, got {self.oversample!r}")


@dataclass(frozen=True)
class Recording:
    """A simulated test: what the accelerometers read, and the truth behind it.

    All arrays have one row per sample, ``n = len(t_s)``.

    Attributes:
        t_s: sample times from the recording's first sample, s, shape (n,).
        frame_specific_force, head_specific_force: Imu ``linear_acceleration`` (x, y, z), m/s^2, (n, 3); with
            clocks of their own each of its own length.
        frame_stamps_s, head_stamps_s: with clocks of their own, each accelerometer's stamps (s from the recording's
            start, as its driver stamps them: its delay and jitter in them), else None (both on ``t_s``).
        true_states: ``(x_p, x_s, v_p, v_s)`` at the sample times, m and m/s, (n, 4).
        true_accelerations: kinematic ``(a_p, a_s)`` at the sample times, m/s^2, (n, 2).
        commands: the shaker commands at the sample times.
        release_s: the (first) release instant (release test) or None.
        active_end_s: when the shaker disengaged for good.
        release_times_s: every release instant of the test, in order (empty: none).
    """

    t_s: FloatArray
    frame_specific_force: FloatArray
    head_specific_force: FloatArray
    true_states: FloatArray
    true_accelerations: FloatArray
    commands: CommandSeries
    rate_hz: float
    excitation: Excitation
    plant: PlantModel
    config: SimulationConfig
    release_s: float | None
    active_end_s: float
    plan: TestPlan | None = None
    frame_stamps_s: FloatArray | None = None
    head_stamps_s: FloatArray | None = None
    release_times_s: tuple[float, ...] = ()

    def stamps(self, role: str) -> FloatArray:
        """An accelerometer's stamps (``frame`` or ``head``), s from the recording's start."""
        own = self.frame_stamps_s if role == "frame" else self.head_stamps_s
        return self.t_s if own is None else own


NOISE_CELL_S = 25e-6
"""The white-noise process of :class:`BoxNoise` is constant over cells of this length, s (40 kHz)."""
NOISE_ORIGIN_S = -1.0
"""Where :class:`BoxNoise`'s process starts, s (a first sample's period starts before the recording's start)."""


class BoxNoise:
    """Unit-variance noise per sample and axis: the mean over each sample's period of one white-noise process in
    true time (constant over cells of :data:`NOISE_CELL_S`), drawn in order from a seeded generator: the same
    seed gives the same process however it is asked for (samples in one block or many, at any rate)."""

    def __init__(self, seed: np.random.SeedSequence | int) -> None:
        self._rng = np.random.default_rng(seed)
        self._first = 0                    # the first cell kept
        self._cum = np.zeros((1, 3))       # sum of the cells before cell first + i, i = 0 ... len - 1

    def _cumulative(self, cell: npt.NDArray[np.int64]) -> FloatArray:
        last = int(np.max(cell)) + 1
        have = self._first + self._cum.shape[0] - 1
        if last > have:
            draws = self._rng.standard_normal((last - have, 3))
            self._cum = np.vstack([self._cum, self._cum[-1] + np.cumsum(draws, axis=0)])
        return np.asarray(self._cum[cell - self._first])

    def integral(self, t_s: FloatArray) -> FloatArray:
        """The process' integral from its origin to each ``t_s`` (s, after :data:`NOISE_ORIGIN_S`, non-decreasing,
        not before the cells forgotten), in cell units, (n, 3)."""
        pos = (np.asarray(t_s, float) - NOISE_ORIGIN_S) / NOISE_CELL_S
        cell = np.floor(pos).astype(np.int64)
        lo = self._cumulative(cell)
        hi = self._cumulative(cell + 1)
        frac = (pos - cell)[:, None]
        return np.asarray(lo + frac * (hi - lo))

    def boxes(self, first_s: float, period_s: float, count: int) -> FloatArray:
        """The unit-variance noise of ``count`` consecutive samples whose periods (each ``period_s`` long) start at
        ``first_s``, (count, 3)."""
        edges = first_s + period_s * np.arange(count + 1)
        w = self.integral(edges)
        self.forget_before(float(edges[-1]) - period_s)
        return np.asarray((w[1:] - w[:-1]) / math.sqrt(period_s / NOISE_CELL_S))

    def forget_before(self, t_s: float) -> None:
        """Drop the cells before ``t_s`` (no sample will ask for them again)."""
        cell = math.floor((t_s - NOISE_ORIGIN_S) / NOISE_CELL_S) - 1
        if cell > self._first + 4096:
            cut = cell - self._first
            self._cum = self._cum[cut:].copy()
            self._first = cell


class ClockedSensor:
    """One accelerometer on a clock of its own, fed the plant's motion as it comes (see the module docstring).

    Args:
        model: the sensor; clock: its clock (rate, error, offset, jitter, delay); nominal_hz: the rate its clock
            leaves unsaid; oversample: its internal steps per sample; seed: its noise and stamp jitter.
    """

    def __init__(self, model: AccelerometerModel, clock: SensorClock, nominal_hz: float, oversample: int,
                 seed: np.random.SeedSequence) -> None:
        noise_seed, jitter_seed, filter_seed = seed.spawn(3)
        self.clock = clock
        self.rate_hz = clock.rate_hz or nominal_hz
        self.period_s = 1.0 / clock.true_rate_hz(nominal_hz)
        self.oversample = oversample
        self.sensor = Accelerometer(model, self.rate_hz, oversample, filter_seed)
        self.step_s = self.period_s / oversample
        self.noise = BoxNoise(noise_seed)
        self._jitter = np.random.default_rng(jitter_seed)
        self._next = 0                                   # its next internal instant to reach
        self._v_last: float | None = None                # the velocity at its internal instant ``_next - 1``
        self._point: tuple[float, float, float] | None = None  # the plant's last (t, v, a) fed
        self.samples = 0

    def feed(self, t_s: FloatArray, v_mps: FloatArray, a_mps2: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The plant's instants (s, increasing), velocities and accelerations of this DOF, shape (n,); returns
        the samples completed: their stamps (s, as the driver stamps them) and readings (k, 3)."""
        if self._point is not None:
            t_s = np.concatenate([[self._point[0]], t_s])
            v_mps = np.concatenate([[self._point[1]], v_mps])
            a_mps2 = np.concatenate([[self._point[2]], a_mps2])
        self._point = (float(t_s[-1]), float(v_mps[-1]), float(a_mps2[-1]))
        if t_s.shape[0] < 2:  # one instant only: the interval after it comes with the next block
            return np.zeros(0), np.zeros((0, 3))
        start = self.clock.offset_s
        last = math.floor((float(t_s[-1]) - start) / self.step_s + 1e-9)
        first = max(self._next, math.ceil((float(t_s[0]) - start) / self.step_s - 1e-9))
        if last < first:
            return np.zeros(0), np.zeros((0, 3))
        tau = start + self.step_s * np.arange(first, last + 1)
        j = np.clip(np.searchsorted(t_s, tau, side="right") - 1, 0, t_s.shape[0] - 2)
        h = t_s[j + 1] - t_s[j]
        u = (tau - t_s[j]) / h
        u2, u3 = u * u, u * u * u
        v = ((2 * u3 - 3 * u2 + 1) * v_mps[j] + (u3 - 2 * u2 + u) * h * a_mps2[j]
             + (-2 * u3 + 3 * u2) * v_mps[j + 1] + (u3 - u2) * h * a_mps2[j + 1])
        if self._v_last is not None and first == self._next:
            v = np.concatenate([[self._v_last], v])
        self._v_last = float(v[-1])
        self._next = last + 1
        if v.shape[0] < 2:
            return np.zeros(0), np.zeros((0, 3))
        filtered = self.sensor.filter(np.diff(v) / self.step_s)
        k = filtered.shape[0]
        if k == 0:
            return np.zeros(0), np.zeros((0, 3))
        n = self.samples + np.arange(k)
        instants = start + n * self.period_s
        readings = self.sensor.read(filtered, self.noise.boxes(float(instants[0]) - 0.5 * self.period_s,
                                                               self.period_s, k))
        self.samples += k
        stamps = instants + self.clock.delay_s
        if self.clock.jitter_s > 0:
            stamps = stamps + self._jitter.uniform(-self.clock.jitter_s, self.clock.jitter_s, k)
        return stamps, readings


@dataclass(frozen=True)
class ClockedSamples:
    """The samples each accelerometer on its own clock completed in a block: stamps (s) and readings (k, 3)."""

    frame_t_s: FloatArray
    frame: FloatArray
    head_t_s: FloatArray
    head: FloatArray


class RigSimulator:
    """The simulated rig, advanced block by block (any block size, down to one sample).

    Linear plants run by exact discretisation; plants with nonlinear faults by the ODE integrator,
    which needs the whole excitation up front (:func:`simulate_test`).
    """

    def __init__(self, plant: PlantModel, config: SimulationConfig, initial_state: FloatArray | None = None,
                 head_gain: float | None = None) -> None:
        self.plant = plant
        self.config = config
        self.dt_internal_s = 1.0 / (config.rate_hz * config.oversample)
        seeds = np.random.SeedSequence(config.seed).spawn(2)
        self.frame_sensor = Accelerometer(config.frame_sensor, config.rate_hz, config.oversample, seeds[0])
        self.head_sensor = Accelerometer(config.head_sensor, config.rate_hz, config.oversample, seeds[1])
        self.clocked: tuple[ClockedSensor, ClockedSensor] | None = None
        if config.own_clocks:
            own = np.random.SeedSequence([config.seed, 1]).spawn(2)
            self.clocked = (
                ClockedSensor(config.frame_sensor, config.frame_clock or SensorClock(), config.rate_hz,
                              config.oversample, own[0]),
                ClockedSensor(config.head_sensor, config.head_clock or SensorClock(), config.rate_hz,
                              config.oversample, own[1]))
        self._steps_done = 0
        self.head_gain = head_gain
        self.linear = LinearPlant(plant.params, self.dt_internal_s, config.coupling, initial_state, head_gain) \
            if plant.is_linear else None

    @property
    def delay_internal_samples(self) -> int:
        return self.frame_sensor.delay_internal_samples

    def advance(self, modes: npt.NDArray[np.integer], inputs: FloatArray
                ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Advance the plant by internal samples with the given commands.

        Returns ``(states, accelerations, frame_samples, head_samples)``: the plant's states and
        accelerations per internal sample, and the accelerometer samples completed in this block.
        """
        if self.linear is None:
            raise ParameterError("plants with nonlinear faults (friction, free play) are simulated by the "
                                 "ODE integrator over the whole test (simulate_test), not block by block")
        states, accels = self.linear.advance(modes, inputs)
        if self.clocked is not None:
            self.last_clocked = self.measure_clocked(states, accels)
            return states, accels, self.last_clocked.frame, self.last_clocked.head
        frame, head = self.measure(states, self.linear.state)
        return states, accels, frame, head

    last_clocked: ClockedSamples | None = None
    """With clocks of their own, the samples (and stamps) of the last :meth:`advance`."""

    def measure_clocked(self, states: FloatArray, accels: FloatArray) -> ClockedSamples:
        """Each accelerometer's samples on its own clock from the plant's states and accelerations of a block (at
        the plant's next internal steps)."""
        if self.clocked is None:
            raise ParameterError("the accelerometers share the plant's clock: their samples are measure()'s")
        n = states.shape[0]
        t = np.asarray((self._steps_done + np.arange(n)) * self.dt_internal_s, dtype=np.float64)
        self._steps_done += n
        out = [c.feed(t, states[:, 2 + k], accels[:, k]) for k, c in enumerate(self.clocked)]
        return ClockedSamples(out[0][0], out[0][1], out[1][0], out[1][1])

    def measure(self, states: FloatArray, next_state: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Accelerometer samples from the plant states of a block and the state after it."""
        n = states.shape[0]
        # the velocity steps (the differences of np.diff, without stacking the next state under the block's)
        dv = np.empty((2, n))
        if n:
            np.subtract(states[1:, 2:].T, states[:-1, 2:].T, out=dv[:, :-1])
            np.subtract(next_state[2:], states[-1, 2:], out=dv[:, -1])
        mean_accel = dv / self.dt_internal_s
        return self.frame_sensor.process(mean_accel[0]), self.head_sensor.process(mean_accel[1])


def plan_of(test: Excitation | TestPlan, plant: PlantModel, config: SimulationConfig) -> TestPlan:
    """The test's plan: a plan as given; an excitation as a plan without approach (the recording starts at the
    profile's own start: a release test during its hold) lasting the recording, its motion predicted with the
    plant's parameters."""
    if isinstance(test, TestPlan):
        return test
    return TestPlan(test, 0.0, max(0.0, config.duration_s - (test.release_s or 0.0)), plant.params, config.coupling,
                    config.limits)


def simulate_test(plant: PlantModel, test: Excitation | TestPlan, config: SimulationConfig | None = None
                  ) -> Recording:
    """Simulate one shaker test (a plan, or an excitation: :func:`plan_of`) and what the accelerometers record
    over ``config.duration_s`` from the test's start.

    Raises:
        ShakerLimitError: the test is beyond the shaker's limits (nothing is simulated).
    """
    config = config or SimulationConfig()
    plan = plan_of(test, plant, config)
    plan.check()
    if plan.engaged_until_s > config.duration_s:
        raise ShakerLimitError(
            f"{plan.excitation.kind}: the shaker stays engaged until {plan.engaged_until_s:g} s, beyond the "
            f"{config.duration_s:g} s recording")
    n = round(config.duration_s * config.rate_hz)
    rig = RigSimulator(plant, config, plan.initial_state(), plan.head_gain)
    n_internal = n * config.oversample + rig.delay_internal_samples
    if rig.clocked is not None:  # each sensor's last sample and its filter's look ahead
        ahead = max(c.clock.offset_s + (c.sensor.delay_internal_samples + 2) * c.step_s for c in rig.clocked)
        n_internal += math.ceil(ahead / rig.dt_internal_s) + 1
    t_internal = np.arange(n_internal, dtype=np.float64) * rig.dt_internal_s
    cmd = plan.commands(t_internal)
    clocked: ClockedSamples | None = None
    if plant.is_linear:
        states, accels, frame, head = rig.advance(cmd.mode, cmd.inputs())
        clocked = rig.last_clocked
    else:
        from pantomon_core.rig.nonlinear import NonlinearSimulator  # (scipy.integrate: only for nonlinear plants)

        t_ext = np.append(t_internal, n_internal * rig.dt_internal_s)
        states_ext, accels_ext = NonlinearSimulator(plant, config.coupling).simulate(plan, t_ext)
        states, accels = states_ext[:-1], accels_ext[:-1]
        if rig.clocked is not None:
            clocked = rig.measure_clocked(states, accels)
        else:
            frame, head = rig.measure(states, states_ext[-1])
    own: dict[str, FloatArray] = {}
    if clocked is not None:  # each sensor's samples within the recording's span (its own instants, delay aside)
        for role, stamps, values in (("frame", clocked.frame_t_s, clocked.frame), ("head", clocked.head_t_s,
                                                                                     clocked.head)):
            c = rig.clocked[0 if role == "frame" else 1]  # type: ignore[index]
            count = int(np.count_nonzero(c.clock.offset_s + np.arange(stamps.shape[0]) * c.period_s
                                         < config.duration_s - 1e-12))
            own[f"{role}_stamps_s"], own[role] = stamps[:count], values[:count]
        frame, head = own.pop("frame"), own.pop("head")
    pick = np.arange(n) * config.oversample
    t = np.arange(n) / config.rate_hz
    sampled = CommandSeries(cmd.mode[pick], cmd.position_m[pick], cmd.velocity_mps[pick], cmd.force_n[pick])
    if clocked is None:
        frame, head = frame[:n], head[:n]
    return Recording(
        t_s=t,
        frame_specific_force=frame,
        head_specific_force=head,
        true_states=states[pick],
        true_accelerations=accels[pick],
        commands=sampled,
        rate_hz=config.rate_hz,
        excitation=plan.excitation,
        plant=plant,
        config=config,
        release_s=plan.release_s,
        active_end_s=plan.engaged_until_s,
        plan=plan,
        **own,
        release_times_s=plan.release_times_s,
    )
