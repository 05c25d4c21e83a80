"""A shaker test on the simulated rig: the recording against independent physics, determinism, and the
block-by-block (live) path equal to the batch one."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pantomon_core.errors import ParameterError
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel, SensorClock
from pantomon_core.rig.shaker import Release, ShakerMode, SineDwell, Step
from pantomon_core.rig.simulation import RigSimulator, SimulationConfig, simulate_test

G = 9.80665
HEALTHY = apply_faults(PantographParams())


@pytest.fixture(scope="module")
def release_recording():
    config = SimulationConfig(rate_hz=500.0, duration_s=20.0)
    return simulate_test(HEALTHY, Release(0.02, 2.0), config)


def test_release_recording_shapes_and_commands(release_recording) -> None:
    rec = release_recording
    n = 500 * 20
    assert rec.t_s.shape == (n,) and rec.frame_specific_force.shape == (n, 3)
    assert rec.head_specific_force.shape == (n, 3) and rec.true_states.shape == (n, 4)
    np.testing.assert_allclose(np.diff(rec.t_s), 1 / 500.0, rtol=1e-9)
    assert rec.t_s[0] == 0.0 and rec.release_s == 2.0 and rec.active_end_s == 2.0
    held = rec.t_s < 2.0
    assert np.all(rec.commands.mode[held] == ShakerMode.POSITION)
    assert np.all(rec.commands.mode[~held] == ShakerMode.RELEASED)


def test_release_recording_follows_the_physics(release_recording, spec_model) -> None:
    rec = release_recording
    held = rec.t_s < 2.0
    # the hold keeps both DOFs at the preload, at rest; the sensors read +g on z, nothing on x, y
    np.testing.assert_allclose(rec.true_states[held, :2], 0.02, rtol=1e-9)
    np.testing.assert_allclose(rec.true_states[held, 2:], 0.0, atol=1e-9)
    quiet = rec.t_s < 2.0 - 0.02  # the delay-compensated anti-alias filter sees the release coming
    for sf in (rec.frame_specific_force, rec.head_specific_force):
        np.testing.assert_allclose(sf[quiet, 2], G, rtol=1e-9)
        np.testing.assert_array_equal(sf[:, :2], 0.0)
    # released: the free response from (0.02, 0.02, 0, 0) (independent reference)
    a, _ = spec_model().state_space()
    free = ~held
    t = rec.t_s[free] - 2.0
    sol = solve_ivp(lambda _t, z: a @ z, (0.0, t[-1]), [0.02, 0.02, 0.0, 0.0], method="DOP853", t_eval=t,
                    rtol=1e-12, atol=1e-15)
    ref = sol.y.T
    err = np.max(np.abs(rec.true_states[free] - ref) / np.max(np.abs(ref), axis=0))
    assert err < 1e-6
    # the sensors read specific force = kinematic acceleration + g (away from the release jump, which
    # the anti-alias filter smears over a few samples)
    ref_acc = ref @ a[2:].T
    smooth = np.abs(rec.t_s[free] - 2.0) > 0.02
    scale = np.max(np.abs(ref_acc), axis=0)
    for col, sf in enumerate((rec.frame_specific_force, rec.head_specific_force)):
        dev = np.abs(sf[free][smooth, 2] - G - ref_acc[smooth, col])
        assert np.max(dev) < 1e-3 * scale[col]
    # the end of the recording is at rest: 18 s after the release the motion has died out
    assert np.max(np.abs(rec.true_states[-500:, :2])) < 1e-9
    np.testing.assert_allclose(rec.frame_specific_force[-500:, 2], G, atol=1e-8)


def test_same_seed_same_recording() -> None:
    sensor = AccelerometerModel.with_noise_std(0.03, 200.0, bias_mps2=(0.0, 0.0, 0.02))
    config = SimulationConfig(rate_hz=200.0, duration_s=10.0, seed=9, frame_sensor=sensor, head_sensor=sensor)
    first = simulate_test(HEALTHY, Release(0.02, 1.0), config)
    again = simulate_test(HEALTHY, Release(0.02, 1.0), config)
    np.testing.assert_array_equal(first.frame_specific_force, again.frame_specific_force)
    np.testing.assert_array_equal(first.head_specific_force, again.head_specific_force)
    other = simulate_test(HEALTHY, Release(0.02, 1.0), SimulationConfig(
        rate_hz=200.0, duration_s=10.0, seed=10, frame_sensor=sensor, head_sensor=sensor))
    assert np.max(np.abs(first.frame_specific_force - other.frame_specific_force)) > 0.01
    np.testing.assert_array_equal(first.true_states, other.true_states)
    # the two sensors draw independent noise
    held = first.t_s < 1.0
    assert np.max(np.abs(first.frame_specific_force[held] - first.head_specific_force[held])) > 0.01
    # noise as configured (at rest during the hold and at the end), bias on z
    rest = np.concatenate([first.frame_specific_force[held], first.frame_specific_force[-400:]])
    np.testing.assert_allclose(rest.std(axis=0), 0.03, rtol=0.15)
    assert rest[:, 2].mean() == pytest.approx(G + 0.02, abs=0.01)


def test_block_by_block_equals_one_block_and_simulate_test() -> None:
    config = SimulationConfig(rate_hz=250.0, duration_s=8.0, seed=4,
                              frame_sensor=AccelerometerModel.with_noise_std(0.01, 250.0),
                              head_sensor=AccelerometerModel.with_noise_std(0.02, 250.0))
    ex = Release(0.02, 1.0)
    rec = simulate_test(HEALTHY, ex, config)
    n_int = rec.t_s.shape[0] * config.oversample + 64
    t_int = np.arange(n_int) / (config.rate_hz * config.oversample)
    cmd = ex.commands(t_int, config.coupling, HEALTHY.params.k_p)
    whole = RigSimulator(HEALTHY, config, ex.initial_state()).advance(cmd.mode, cmd.inputs())
    rig = RigSimulator(HEALTHY, config, ex.initial_state())
    parts = []
    i = 0
    for size in [1, 3, 1000, 1, 4, 517, 2] * 1000:
        if i >= n_int:
            break
        parts.append(rig.advance(cmd.mode[i:i + size], cmd.inputs()[i:i + size]))
        i += size
    for k in range(4):
        blocks = np.concatenate([p[k] for p in parts])
        scale = max(float(np.max(np.abs(whole[k]))), 1e-300)
        np.testing.assert_allclose(blocks / scale, whole[k] / scale, rtol=0, atol=1e-12)
    # the batch simulator is this rig run in one block
    n = rec.t_s.shape[0]
    np.testing.assert_allclose(rec.frame_specific_force, whole[2][:n], rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec.head_specific_force, whole[3][:n], rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec.true_states, whole[0][::config.oversample][:n], rtol=0, atol=1e-15)


def test_step_settles_at_the_static_deflection() -> None:
    rec = simulate_test(HEALTHY, Step(force_n=4.0, at_s=0.5, on_s=15.0), SimulationConfig(
        rate_hz=100.0, duration_s=30.0))
    end_of_step = np.searchsorted(rec.t_s, 15.5) - 1
    assert rec.true_states[end_of_step, 0] == pytest.approx(4.0 / 256.99, rel=1e-4)
    assert rec.true_states[end_of_step, 1] == pytest.approx(4.0 / 256.99, rel=1e-4)
    assert np.max(np.abs(rec.true_states[-100:, :2])) < 1e-5


def test_sine_dwell_steady_state_matches_the_frequency_response(spec_model) -> None:
    f_hz, force = 4.0, 2.0
    rec = simulate_test(HEALTHY, SineDwell(force_amplitude_n=force, frequency_hz=f_hz, dwell_s=20.0, at_s=0.5),
                        SimulationConfig(rate_hz=400.0, duration_s=25.0))
    m, c, k = spec_model().mck()
    w = 2 * np.pi * f_hz
    h = np.linalg.solve(k - w**2 * m + 1j * w * c, [force, 0.0])
    steady = (rec.t_s > 17.0) & (rec.t_s < 20.5)
    for dof in (0, 1):
        amplitude = 0.5 * np.ptp(rec.true_states[steady, dof])
        assert amplitude == pytest.approx(abs(h[dof]), rel=5e-3)


def test_nonlinear_fault_recording() -> None:
    plant = apply_faults(PantographParams(), [Fault.parse("hinge_friction=0.2")])
    rec = simulate_test(plant, Release(0.02, 0.5), SimulationConfig(rate_hz=200.0, duration_s=8.0))
    assert rec.t_s.shape == (1600,)
    np.testing.assert_allclose(rec.frame_specific_force[rec.t_s < 0.45, 2], G, rtol=1e-9)
    # the frame has stuck for good: its sensor reads g while the head keeps swinging
    np.testing.assert_allclose(rec.frame_specific_force[-200:, 2], G, rtol=1e-9)
    assert np.ptp(rec.head_specific_force[-200:, 2]) > 1e-3
    with pytest.raises(ParameterError, match="nonlinear faults"):
        RigSimulator(plant, SimulationConfig()).advance(np.zeros(3, np.int8), np.zeros((3, 3)))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"rate_hz": 5.0}, "sample rate must be between 10 Hz and 100 kHz"),
        ({"rate_hz": float("nan")}, "sample rate must be between"),
        ({"rate_hz": 2e5}, "sample rate must be between"),
        ({"duration_s": 0.0}, "duration must be between 0 and 3600 s"),
        ({"duration_s": float("inf")}, "duration must be between"),
        ({"oversample": 0}, "oversample must be an integer from 1 to 64"),
        ({"oversample": 2.0}, "oversample must be an integer"),
        ({"seed": -1}, "seed must be a non-negative integer, got -1"),
        ({"seed": 1.5}, "seed must be a non-negative integer"),
    ],
)
def test_bad_simulation_config_refused(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        SimulationConfig(**kwargs)  # type: ignore[arg-type]


def test_measure_feeds_the_sensors_the_mean_accelerations_of_the_steps() -> None:
    """Each internal step's mean acceleration ``(v[i+1] - v[i]) / dt``, the last one up to the state after the
    block, to the bit."""
    config = SimulationConfig(rate_hz=1000.0, seed=2, frame_sensor=AccelerometerModel.with_noise_std(0.01, 1000.0))
    rig = RigSimulator(HEALTHY, config)
    ref = RigSimulator(HEALTHY, config)
    rng = np.random.default_rng(3)
    for n in (40, 1, 7, 40):
        states, after = rng.normal(size=(n, 4)), rng.normal(size=4)
        frame, head = rig.measure(states, after)
        mean = np.diff(np.vstack([states[:, 2:], after[None, 2:]]), axis=0) / rig.dt_internal_s
        np.testing.assert_array_equal(frame, ref.frame_sensor.process(mean[:, 0]))
        np.testing.assert_array_equal(head, ref.head_sensor.process(mean[:, 1]))


# --- accelerometers on clocks of their own ------------------------------------------------------------------

def _clocked(frame: SensorClock, head: SensorClock, noise: float = 0.0, seed: int = 2, duration_s: float = 8.0,
             rate_hz: float = 1000.0) -> SimulationConfig:
    sensor = AccelerometerModel.with_noise_std(noise, rate_hz)
    return SimulationConfig(rate_hz=rate_hz, duration_s=duration_s, seed=seed, frame_sensor=sensor,
                            head_sensor=sensor, frame_clock=frame, head_clock=head)


def test_a_sensor_on_the_plants_own_instants_reads_what_the_shared_clock_reads() -> None:
    """A clock of its own at the rig's rate, no error, no offset: its internal steps are the plant's, the cubic
    interpolation is exact there, and its (noise-free) readings are the shared clock's."""
    shared = simulate_test(HEALTHY, Release(0.02, 1.0), SimulationConfig(rate_hz=1000.0, duration_s=8.0))
    own = simulate_test(HEALTHY, Release(0.02, 1.0), _clocked(SensorClock(), SensorClock()))
    np.testing.assert_allclose(own.stamps("frame"), shared.t_s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(own.frame_specific_force, shared.frame_specific_force, rtol=0, atol=1e-9)
    np.testing.assert_allclose(own.head_specific_force, shared.head_specific_force, rtol=0, atol=1e-9)


def test_a_sensors_clock_rate_offset_delay_and_jitter_in_its_stamps() -> None:
    clock = SensorClock(rate_hz=800.0, clock_ppm=-300.0, offset_s=4e-4, jitter_s=50e-6, delay_s=2e-3)
    rec = simulate_test(HEALTHY, Release(0.02, 1.0), _clocked(SensorClock(), clock))
    stamps = rec.stamps("head")
    period = 1.0 / (800.0 * (1 - 300e-6))
    instants = 4e-4 + period * np.arange(stamps.shape[0])
    err = stamps - instants - 2e-3
    assert float(np.max(np.abs(err))) <= 50e-6 and float(np.std(err)) == pytest.approx(50e-6 / np.sqrt(3), rel=0.05)
    assert stamps.shape[0] == int(np.count_nonzero(instants < 8.0))
    assert rec.frame_specific_force.shape[0] == 8000 and rec.head_specific_force.shape[0] == stamps.shape[0]


def test_own_clocks_block_by_block_equal_one_block() -> None:
    """Noise, jitter and the interpolation across blocks: the live path's blocks give the batch recording."""
    config = _clocked(SensorClock(clock_ppm=150.0, jitter_s=3e-5), SensorClock(rate_hz=700.0, offset_s=1e-3),
                      noise=0.02, duration_s=4.0, rate_hz=500.0)
    ex = Release(0.02, 1.0)
    n_int = 4 * 500 * config.oversample + 200
    cmd = ex.commands(np.arange(n_int) / (500.0 * config.oversample), config.coupling, HEALTHY.params.k_p)
    whole = RigSimulator(HEALTHY, config, ex.initial_state())
    w = whole.advance(cmd.mode, cmd.inputs())
    stamps_whole = whole.last_clocked
    rig = RigSimulator(HEALTHY, config, ex.initial_state())
    parts, stamps = [], []
    i = 0
    for size in [1, 3, 250, 1, 7, 97] * 100:
        if i >= n_int:
            break
        parts.append(rig.advance(cmd.mode[i:i + size], cmd.inputs()[i:i + size]))
        stamps.append(rig.last_clocked)
        i += size
    assert stamps_whole is not None and all(s is not None for s in stamps)
    np.testing.assert_allclose(np.concatenate([p[2] for p in parts]), w[2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.concatenate([p[3] for p in parts]), w[3], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.concatenate([s.head_t_s for s in stamps if s is not None]), stamps_whole.head_t_s)


def test_the_same_noise_in_the_band_whatever_the_sensors_rate() -> None:
    """The same seed at 1 kHz and at 800 Hz: white at each rate, of the same density, and the same realisation
    below 20 Hz (what the analysis sees of it): two recordings of the same test."""
    from pantomon_core.signals import zero_phase_lowpass

    a = simulate_test(HEALTHY, Release(0.02, 1.0), _clocked(SensorClock(), SensorClock(), noise=0.02, duration_s=20))
    b = simulate_test(HEALTHY, Release(0.02, 1.0), _clocked(SensorClock(rate_hz=800.0), SensorClock(), noise=0.02,
                                                            duration_s=20))
    xa, xb = a.frame_specific_force[:, 0], b.frame_specific_force[:, 0]  # the x axis: noise alone
    assert float(np.std(xa)) == pytest.approx(0.02, rel=0.03)
    assert float(np.std(xb)) == pytest.approx(0.02 * np.sqrt(0.8), rel=0.03)
    assert abs(float(np.corrcoef(xb[1:], xb[:-1])[0, 1])) < 0.03
    la = zero_phase_lowpass(xa, 1000.0, 20.0)[::5]  # both at 200 Hz: every 5th and every 4th sample
    lb = zero_phase_lowpass(xb, 800.0, 20.0)[::4]
    n = min(la.shape[0], lb.shape[0]) - 10
    assert float(np.corrcoef(la[10:n], lb[10:n])[0, 1]) > 0.99
