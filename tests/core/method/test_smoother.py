"""The Kalman/RTS smoother: its numerical pieces against scipy and a plain time-varying implementation, and the
phase trajectories it reconstructs against the simulator's truth."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm, solve_discrete_are, solve_discrete_lyapunov

from pantomon_core.method.analysis import phase_analysis
from pantomon_core.method.phase_plot import pair_distances, reference_points
from pantomon_core.method.reconstruction import DofTrajectory
from pantomon_core.method.smoother import (
    N_STATES,
    SmootherNoise,
    _Model,
    discrete_lyapunov,
    filter_riccati,
    linear_recursion,
    smooth,
    steady_gains,
)
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import PAPER_HEAD_OFFSET, RIG_HEAD_OFFSET, Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test

NOISE = SmootherNoise((0.02, 0.02), (1e-3, 1e-3), 0.5, 1e-8)


def _augmented(spec_model, tau: float) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The 8-state continuous matrix of docs/method.md, from the independent model."""
    a4, _ = spec_model().state_space()
    a = np.zeros((8, 8))
    a[:4, :4] = a4
    a[2, 4] = a[3, 5] = 1.0  # the unexplained accelerations act on the velocities
    a[4, 4] = a[5, 5] = -1.0 / tau
    return a


def test_transition_is_the_matrix_exponential(spec_model) -> None:  # type: ignore[no-untyped-def]
    model = _Model(PantographParams(), 0.5)
    for tau in (1e-3, 0.01, -0.004, 0.3):
        np.testing.assert_allclose(model.transition(tau), expm(_augmented(spec_model, 0.5) * tau), atol=1e-12,
                                   rtol=1e-10)


def test_process_covariance_is_van_loans(spec_model) -> None:  # type: ignore[no-untyped-def]
    dt = 0.01
    a = _augmented(spec_model, NOISE.force_time_s)
    g = np.zeros((8, 4))
    g[4, 0] = g[5, 1] = 1.0
    g[6, 2] = g[7, 3] = 1.0
    s = np.diag([*(2.0 * np.square(NOISE.force_std_mps2) / NOISE.force_time_s), NOISE.bias_psd, NOISE.bias_psd])
    big = np.zeros((16, 16))  # Van Loan: the discrete covariance of the white noise over one step
    big[:8, :8] = -a
    big[:8, 8:] = g @ s @ g.T
    big[8:, 8:] = a.T
    e = expm(big * dt)
    q = e[8:, 8:].T @ e[:8, 8:]
    np.testing.assert_allclose(_Model(PantographParams(), NOISE.force_time_s).process_covariance(dt, NOISE), q,
                               rtol=1e-8, atol=1e-20)


def _system(dt: float = 0.01) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    model = _Model(PantographParams(), NOISE.force_time_s)
    noise = SmootherNoise((0.02, 0.02), (5e-2, 5e-2), 0.5, 1e-4)  # far from the unit circle: scipy solves it
    return (model.transition(dt), model.measurement(), model.process_covariance(dt, noise),
            np.diag([4e-4, 4e-4]))


def test_riccati_by_doubling_matches_scipy() -> None:
    f, h, q, r = _system()
    np.testing.assert_allclose(filter_riccati(f, h, q, r), solve_discrete_are(f.T, h.T, q, r), rtol=1e-7,
                               atol=1e-14)


def test_discrete_lyapunov_matches_scipy() -> None:
    rng = np.random.default_rng(3)
    a = rng.standard_normal((6, 6))
    a *= 0.97 / max(abs(np.linalg.eigvals(a)))
    c = rng.standard_normal((6, 6))
    c = c @ c.T
    np.testing.assert_allclose(discrete_lyapunov(a, c), solve_discrete_lyapunov(a, c), rtol=1e-9)


def test_linear_recursion_matches_the_loop() -> None:
    rng = np.random.default_rng(4)
    m = rng.standard_normal((8, 8))
    m *= 0.9995 / max(abs(np.linalg.eigvals(m)))  # one slow mode, others fast
    u = rng.standard_normal((3000, 8))
    z0 = rng.standard_normal(8)
    ref = np.empty_like(u)
    z = z0
    for k in range(u.shape[0]):
        z = m @ z + u[k]
        ref[k] = z
    np.testing.assert_allclose(linear_recursion(m, u, z0), ref, atol=1e-10 * np.max(np.abs(ref)))


def test_linear_recursion_of_fast_and_slow_modes_matches_the_loop() -> None:
    """Modes that forget within a few samples (a short FIR), slow ones (long blocks) and a complex pair."""
    rng = np.random.default_rng(6)
    lam = np.array([0.05, 0.3 + 0.2j, 0.3 - 0.2j, 0.7, 0.9995, -0.4])
    vec = rng.standard_normal((6, 6))
    pair = vec[:, 1] + 1j * vec[:, 2]
    basis = np.column_stack([vec[:, 0], pair, np.conj(pair), vec[:, 3], vec[:, 4], vec[:, 5]])
    m = np.real(basis @ np.diag(lam) @ np.linalg.inv(basis))
    u = rng.standard_normal((5000, 6))
    z0 = rng.standard_normal(6)
    ref = np.empty_like(u)
    z = z0
    for k in range(u.shape[0]):
        z = m @ z + u[k]
        ref[k] = z
    np.testing.assert_allclose(linear_recursion(m, u, z0), ref, atol=1e-10 * np.max(np.abs(ref)))


def _kalman_rts(f: np.ndarray, h: np.ndarray, q: np.ndarray, r: np.ndarray, y: np.ndarray, z0: np.ndarray,
                p0: np.ndarray) -> np.ndarray:
    """The textbook time-varying Kalman filter and RTS smoother, a loop."""
    n = y.shape[0]
    zp, pp, zf, pf = [], [], [], []
    z, p = z0, p0
    for k in range(n):
        s = h @ p @ h.T + r
        gain = p @ h.T @ np.linalg.inv(s)
        zk = z + gain @ (y[k] - h @ z)
        pk = (np.eye(len(z0)) - gain @ h) @ p
        zp.append(z)
        pp.append(p)
        zf.append(zk)
        pf.append(pk)
        z, p = f @ zk, f @ pk @ f.T + q
    zs = [zf[-1]]
    for k in range(n - 2, -1, -1):
        g = pf[k] @ f.T @ np.linalg.inv(pp[k + 1])
        zs.insert(0, zf[k] + g @ (zs[0] - zp[k + 1]))
    return np.array(zs)


def test_steady_state_smoother_matches_the_time_varying_one_away_from_the_start() -> None:
    f, h, q, r = _system()
    gains = steady_gains(f, h, q, r)
    rng = np.random.default_rng(5)
    z = np.zeros(8)
    z[:2] = 0.02
    truth = []
    for _ in range(600):
        truth.append(z)
        z = f @ z + rng.multivariate_normal(np.zeros(8), q)
    y = np.array(truth) @ h.T + rng.standard_normal((600, 2)) * 0.02
    # started from its stationary covariance, the time-varying smoother is the steady-state one
    reference = _kalman_rts(f, h, q, r, y, np.array(truth[0]), gains.predicted)
    t = np.arange(600) * 0.01
    model_noise = SmootherNoise((0.02, 0.02), (5e-2, 5e-2), 0.5, 1e-4)
    out = smooth(t, y, PantographParams(), np.array(truth[0]), model_noise, box_rate_hz=100.0)
    np.testing.assert_allclose(out.box_states, reference, atol=1e-9)
    np.testing.assert_allclose(out.states, reference[:, :4], atol=1e-9)


def _recording(fault: str, head_offset: float, rate: float = 1000.0, noise: float = 0.02, seed: int = 1,
               duration_s: float = 40.0):  # type: ignore[no-untyped-def]
    sensor = AccelerometerModel.with_noise_std(noise, rate, bias_mps2=(0.0, 0.0, 0.05))
    faults = [Fault.parse(fault)] if fault else []
    return simulate_test(apply_faults(PantographParams(), faults), Release(hold_s=2.0, head_offset=head_offset),
                         SimulationConfig(rate_hz=rate, duration_s=duration_s, seed=seed, frame_sensor=sensor,
                                          head_sensor=sensor))


@pytest.mark.parametrize("head_offset", [PAPER_HEAD_OFFSET, RIG_HEAD_OFFSET], ids=["paper", "rig"])
@pytest.mark.parametrize("fault", ["", "dashpot_leak=0.9"], ids=["healthy", "leak90"])
def test_phase_trajectories_with_noise_and_bias(fault: str, head_offset: float) -> None:
    """0.02 m/s^2 at 1 kHz and a 0.05 m/s^2 bias: x, v over the first 10 s within 1 % of their amplitudes, the
    first four pair distances (those of at least 1 % of the preload) within 2 %, the initial displacement within 1 %
    of the preload. A healthy response dies out in seconds: its initial displacement is known from the
    accelerometers only to about 0.7 % (the fit's Cramer-Rao bound, bench/reconstruction.py), so the healthy cases
    are held to 1.5 % (about two of those) and the smaller pairs of the rig's test, known to about 2.4 %, to 5 %."""
    r = _recording(fault, head_offset)
    phase = phase_analysis(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2], PantographParams())
    rec = phase.reconstruction
    assert rec.method == "smoother"
    healthy = not fault
    i = rec.release_index
    m = rec.frame.t_s.shape[0]
    w = rec.frame.t_s <= 10.0
    x_tol = 0.015 if healthy else 0.01
    for dof, (name, traj) in enumerate((("frame", rec.frame), ("head", rec.head))):
        x_true, v_true = r.true_states[i:i + m, dof], r.true_states[i:i + m, 2 + dof]
        assert np.max(np.abs(traj.x_m[w] - x_true[w])) < x_tol * np.max(np.abs(x_true))
        assert np.max(np.abs(traj.v_mps[w] - v_true[w])) < 0.01 * np.max(np.abs(v_true))
        truth = pair_distances(reference_points(DofTrajectory(traj.t_s, x_true, v_true, x_true), name))[:4]
        truth = [d for d in truth if d >= 0.01 * 0.02]
        got = pair_distances(reference_points(traj, name, noise_std_mps=rec.velocity_std_mps[dof]))[:len(truth)]
        tol = [0.02 if d > 0.1 * 0.02 or not healthy else 0.05 for d in truth]
        np.testing.assert_array_less(np.abs(np.array(got) / np.array(truth) - 1.0), tol)
    x0_true = r.true_states[i - 1, :2]
    np.testing.assert_allclose(rec.initial_displacement_m, x0_true, atol=(0.015 if healthy else 0.01) * 0.02)


def test_trajectories_at_the_sample_bags_rate() -> None:
    """100 Hz, 0.005 m/s^2 quantised to 0.0048 m/s^2, the 90 % leak of bags/dashpot_leak_90: within 3 %."""
    sensor = AccelerometerModel.with_noise_std(0.005, 100.0, resolution_mps2=0.0048)
    r = simulate_test(apply_faults(PantographParams(), [Fault.parse("dashpot_leak=0.9")]), Release(hold_s=2.0),
                      SimulationConfig(rate_hz=100.0, duration_s=75.0, seed=101, frame_sensor=sensor,
                                       head_sensor=sensor))
    phase = phase_analysis(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2], PantographParams())
    rec = phase.reconstruction
    np.testing.assert_allclose(rec.initial_displacement_m, (0.02, 0.02), rtol=0.03)
    i = rec.release_index
    for dof, (name, traj) in enumerate((("frame", rec.frame), ("head", rec.head))):
        x_true, v_true = r.true_states[i:i + traj.t_s.shape[0], dof], r.true_states[i:i + traj.t_s.shape[0], 2 + dof]
        truth = pair_distances(reference_points(DofTrajectory(traj.t_s, x_true, v_true, x_true), name))[:4]
        np.testing.assert_allclose(phase.dofs[name].pair_distances_m[:4], truth, rtol=0.03)
        assert np.max(np.abs(traj.x_m - x_true)) < 0.03 * np.max(np.abs(x_true))


def test_a_nonlinear_fault_still_shows_in_the_trajectory() -> None:
    """Dry friction in the hinges: the linear model fitted cannot follow it, the smoother (allowed the unexplained
    acceleration the fit's residual shows) does, closer than the fitted model's own response."""
    from pantomon_core.method.analysis import reference_response

    r = _recording("hinge_friction=0.1", RIG_HEAD_OFFSET, duration_s=30.0)
    phase = phase_analysis(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2], PantographParams())
    rec, ident = phase.reconstruction, phase.identification
    assert ident is not None and ident.fit_ratio > 1.5
    fitted = reference_response(ident.params, ident.initial_displacement_m,
                                rec.frame.t_s - float(ident.solution[8]) * 1e-3)
    i = rec.release_index
    w = rec.frame.t_s <= 10.0
    v_true = r.true_states[i:i + rec.frame.t_s.shape[0], 2]
    smoothed = np.max(np.abs(rec.frame.v_mps[w] - v_true[w]))
    model_only = np.max(np.abs(fitted[0].v_mps[w] - v_true[w]))
    assert smoothed < 0.6 * model_only


def test_the_smoother_allows_what_the_fit_leaves_unexplained() -> None:
    from pantomon_core.method.identification import FitData, Identification
    from pantomon_core.method.smoother import FORCE_RELATIVE, unexplained_std

    data = FitData(np.arange(100.0), np.zeros((100, 2)), np.array([0.004, 0.002]))
    base = Identification(PantographParams(), np.zeros(4), np.zeros((4, 4)), (0.02, 0.02), 1.0, 40.0, 2000)
    np.testing.assert_allclose(unexplained_std(base, data), (FORCE_RELATIVE * 0.004, FORCE_RELATIVE * 0.002))
    from dataclasses import replace

    nonlinear = unexplained_std(replace(base, fit_ratio=2.0), data)
    assert nonlinear[0] > 1.5 * 0.004 and nonlinear[1] > 1.5 * 0.002
    assert N_STATES == 8
