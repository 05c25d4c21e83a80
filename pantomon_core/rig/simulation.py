"""A shaker test on the simulated rig: plant + shaker + two accelerometers, batch or streaming.

Both forms run the same objects (:class:`~pantomon_core.rig.plant.LinearPlant` and
:class:`~pantomon_core.rig.accelerometer.Accelerometer`): :func:`simulate_test` is one
:meth:`RigSimulator.advance` over the whole test.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import ParameterError, ShakerLimitError
from pantomon_core.model.faults import PlantModel
from pantomon_core.rig.accelerometer import Accelerometer, AccelerometerModel
from pantomon_core.rig.plan import TestPlan
from pantomon_core.rig.plant import LinearPlant
from pantomon_core.rig.shaker import (
    CommandSeries,
    Excitation,
    ShakerCoupling,
    ShakerLimits,
)

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SimulationConfig:
    """How a test is simulated and recorded.

    Attributes:
        rate_hz: accelerometer sample rate, Hz.
        duration_s: length of the recording from its first sample, s.
        oversample: plant steps per sample (the accelerometers' anti-alias filter runs at that rate).
        seed: seed of the sensor noise; the same seed gives the same recording.
    """

    rate_hz: float = 1000.0
    duration_s: float = 75.0
    oversample: int = 4
    seed: int = 0
    coupling: ShakerCoupling = field(default_factory=ShakerCoupling)
    limits: ShakerLimits = field(default_factory=ShakerLimits)
    frame_sensor: AccelerometerModel = field(default_factory=AccelerometerModel)
    head_sensor: AccelerometerModel = field(default_factory=AccelerometerModel)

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
        frame_specific_force, head_specific_force: Imu ``linear_acceleration`` (x, y, z), m/s^2, (n, 3).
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
    release_times_s: tuple[float, ...] = ()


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
        frame, head = self.measure(states, self.linear.state)
        return states, accels, frame, head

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
    t_internal = np.arange(n_internal, dtype=np.float64) * rig.dt_internal_s
    cmd = plan.commands(t_internal)
    if plant.is_linear:
        states, accels, frame, head = rig.advance(cmd.mode, cmd.inputs())
    else:
        from pantomon_core.rig.nonlinear import NonlinearSimulator  # (scipy.integrate: only for nonlinear plants)

        t_ext = np.append(t_internal, n_internal * rig.dt_internal_s)
        states_ext, accels_ext = NonlinearSimulator(plant, config.coupling).simulate(plan, t_ext)
        states, accels = states_ext[:-1], accels_ext[:-1]
        frame, head = rig.measure(states, states_ext[-1])
    pick = np.arange(n) * config.oversample
    t = np.arange(n) / config.rate_hz
    sampled = CommandSeries(cmd.mode[pick], cmd.position_m[pick], cmd.velocity_mps[pick], cmd.force_n[pick])
    return Recording(
        t_s=t,
        frame_specific_force=frame[:n],
        head_specific_force=head[:n],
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
        release_times_s=plan.release_times_s,
    )
