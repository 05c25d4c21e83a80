"""The exact-discretisation plant against independent references (solve_ivp, cont2discrete/dlsim),
streaming against batch, the coupled hold, and energy in free responses."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.signal import cont2discrete, dlsim

from pantomon_core.errors import ParameterError
from pantomon_core.model.lumped import mechanical_energy
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.plant import LinearPlant, zoh_discretise
from pantomon_core.rig.shaker import Release, ShakerCoupling, ShakerMode

RELEASED, POSITION, FORCE = int(ShakerMode.RELEASED), int(ShakerMode.POSITION), int(ShakerMode.FORCE)
K_C, C_C = 1.0e6, 4000.0


def _rel_err(x: np.ndarray, ref: np.ndarray) -> float:
    """Largest error per column, relative to the column's largest magnitude."""
    scale = np.max(np.abs(ref), axis=0)
    return float(np.max(np.abs(x - ref) / scale))


def _dlsim(a: np.ndarray, b: np.ndarray, u: np.ndarray, dt: float, x0: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """Independent ZOH reference: states and accelerations (rows 2, 3 of A z + B w) at the samples."""
    c = np.vstack([np.eye(4), a[2:]])
    d = np.vstack([np.zeros((4, b.shape[1])), b[2:]])
    ad, bd, cd, dd, _ = cont2discrete((a, b, c, d), dt, method="zoh")
    _, y, _ = dlsim((ad, bd, cd, dd, dt), u, x0=x0)
    return y[:, :4], y[:, 4:]


def test_zoh_discretise_against_cont2discrete(spec_model) -> None:
    a, b = spec_model().state_space(K_C, C_C)
    for dt in (1e-4, 1e-3, 0.05):
        phi, gamma = zoh_discretise(a, b, dt)
        ad, bd, *_ = cont2discrete((a, b, np.eye(4), np.zeros((4, 3))), dt, method="zoh")
        np.testing.assert_allclose(phi, ad, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(gamma, bd, rtol=1e-10, atol=1e-14)


def test_free_response_against_tight_solve_ivp(spec_model) -> None:
    a, _ = spec_model().state_space()
    dt, n = 1e-3, 15_000
    z0 = np.array([0.02, 0.0, 0.0, 0.0])
    plant = LinearPlant(PantographParams(), dt, initial_state=z0)
    states, accels = plant.advance(np.zeros(n, np.int8), np.zeros((n, 3)))
    t = np.arange(n) * dt
    sol = solve_ivp(lambda _t, z: a @ z, (0.0, t[-1]), z0, method="DOP853", t_eval=t, rtol=1e-12, atol=1e-15)
    ref = sol.y.T
    assert _rel_err(states, ref) < 1e-6
    assert _rel_err(accels, ref @ a[2:].T) < 1e-6
    # the state after the block continues the reference
    sol_end = solve_ivp(lambda _t, z: a @ z, (0.0, n * dt), z0, method="DOP853", rtol=1e-12, atol=1e-15)
    assert np.max(np.abs(plant.state - sol_end.y[:, -1]) / np.max(np.abs(ref), axis=0)) < 1e-6


def test_forced_zoh_response_against_dlsim(spec_model) -> None:
    a, b = spec_model().state_space()
    dt, n = 5e-4, 20_000
    rng = np.random.default_rng(7)
    force = np.repeat(rng.normal(0.0, 20.0, n // 50), 50)  # a staircase force, held over each step
    force[: n // 4] += 10.0 * np.sin(2 * np.pi * 4.0 * np.arange(n // 4) * dt)
    inputs = np.column_stack([np.zeros(n), np.zeros(n), force])
    z0 = np.array([0.001, -0.002, 0.01, 0.0])
    plant = LinearPlant(PantographParams(), dt, initial_state=z0)
    states, accels = plant.advance(np.full(n, FORCE, np.int8), inputs)
    ref_states, ref_accels = _dlsim(a, b, inputs, dt, z0)
    assert _rel_err(states, ref_states) < 1e-6
    assert _rel_err(accels, ref_accels) < 1e-6


def test_coupled_response_against_dlsim(spec_model) -> None:
    a, b = spec_model(c_s=3.0).state_space(K_C, C_C)
    dt, n = 2.5e-4, 8000
    t = np.arange(n) * dt
    u = 0.01 * np.sin(2 * np.pi * 2.0 * t)
    inputs = np.column_stack([u, 0.01 * 2 * np.pi * 2.0 * np.cos(2 * np.pi * 2.0 * t), 3.0 * np.ones(n)])
    plant = LinearPlant(PantographParams(c_s=3.0), dt)
    states, accels = plant.advance(np.full(n, POSITION, np.int8), inputs)
    ref_states, ref_accels = _dlsim(a, b, inputs, dt, np.zeros(4))
    assert _rel_err(states, ref_states) < 1e-6
    assert _rel_err(accels, ref_accels) < 1e-6
    # the stiff servo makes the frame follow the commanded position
    assert np.max(np.abs(states[2000:, 0] - u[2000:])) < 0.05 * 0.01


def test_piecewise_constant_commands_against_dlsim(spec_model) -> None:
    # long stretches of constant input, a single change, two changes, in the free configuration
    a, b = spec_model().state_space()
    dt, n = 1e-3, 30_000
    force = np.zeros(n)
    force[5000:15000] = 3.0                    # a step on, then off
    force[20000:20001] = 50.0                  # a one-sample kick
    inputs = np.column_stack([np.zeros(n), np.zeros(n), force])
    modes = np.where(force != 0, FORCE, RELEASED).astype(np.int8)
    z0 = np.array([0.02, 0.01, -0.1, 0.05])
    plant = LinearPlant(PantographParams(), dt, initial_state=z0)
    states, accels = plant.advance(modes, inputs)
    ref_states, ref_accels = _dlsim(a, b, inputs, dt, z0)
    assert _rel_err(states, ref_states) < 1e-6
    assert _rel_err(accels, ref_accels) < 1e-6
    assert states[14999, 0] == pytest.approx(3.0 / 256.99, rel=1e-4)


def _switching_commands(n: int, seed: int, held: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Modes switching every 100 samples; inputs new every sample, or (``held``) every 100 samples
    (stretches of constant input, as in a hold, a step or a release: the batch form's closed-form path)."""
    rng = np.random.default_rng(seed)
    modes = np.repeat(rng.choice([RELEASED, POSITION, FORCE], n // 100), 100).astype(np.int8)
    modes[:300] = [POSITION] * 100 + [RELEASED] * 100 + [FORCE] * 100
    inputs = np.column_stack([rng.normal(0, 0.01, n), rng.normal(0, 0.05, n), rng.normal(0, 5.0, n)])
    if held:
        inputs = np.repeat(inputs[::100], 100, axis=0)
        inputs[1000:1300] = 0.0
        inputs[2000:2600] = [0.01, 0.0, 2.0]
    return modes, inputs


@pytest.mark.parametrize("held", [False, True], ids=["varying", "held"])
@pytest.mark.parametrize("params", [PantographParams(), PantographParams(c_p=5000.0)],
                         ids=["healthy", "overdamped"])
def test_streaming_equals_batch_across_switches(params: PantographParams, held: bool) -> None:
    n, dt = 6000, 2.5e-4
    modes, inputs = _switching_commands(n, 3, held)
    z0 = np.array([0.02, 0.02, 0.0, 0.0])
    batch = LinearPlant(params, dt, initial_state=z0)
    states, accels = batch.advance(modes, inputs)
    stream = LinearPlant(params, dt, initial_state=z0)
    stream_states = np.empty_like(states)
    stream_accels = np.empty_like(accels)
    for i in range(n):
        stream_states[i] = stream.state
        stream_accels[i] = stream.step(ShakerMode(int(modes[i])), *inputs[i])
    scale_z = np.max(np.abs(states), axis=0)
    scale_a = np.max(np.abs(accels), axis=0)
    np.testing.assert_allclose(stream_states / scale_z, states / scale_z, rtol=0, atol=1e-12)
    np.testing.assert_allclose(stream_accels / scale_a, accels / scale_a, rtol=0, atol=1e-12)
    np.testing.assert_allclose(stream.state / scale_z, batch.state / scale_z, rtol=0, atol=1e-12)


def test_streaming_without_reading_the_state_and_mixed_with_batch() -> None:
    n, dt = 6000, 2.5e-4
    modes, inputs = _switching_commands(n, 11)
    ref = LinearPlant(PantographParams(), dt, initial_state=np.array([0.02, 0.0, 0.0, 0.0]))
    _, accels = ref.advance(modes, inputs)
    # pure streaming (the live node's path: the state is never read in between)
    stream = LinearPlant(PantographParams(), dt, initial_state=np.array([0.02, 0.0, 0.0, 0.0]))
    got = np.array([stream.step(int(m), float(w[0]), float(w[1]), float(w[2]))
                    for m, w in zip(modes, inputs, strict=True)])
    scale = np.max(np.abs(accels), axis=0)
    np.testing.assert_allclose(got / scale, accels / scale, rtol=0, atol=1e-12)
    # blocks of any size, and single steps, in between
    mixed = LinearPlant(PantographParams(), dt, initial_state=np.array([0.02, 0.0, 0.0, 0.0]))
    out = []
    i = 0
    for size in [1, 7, 250, 1, 1, 1200, 33] * 100:
        if i >= n:
            break
        stop = min(n, i + size)
        if size == 1:
            out.append(mixed.step(int(modes[i]), *inputs[i]))
        else:
            out.extend(mixed.advance(modes[i:stop], inputs[i:stop])[1])
        i = stop
    np.testing.assert_allclose(np.array(out) / scale, accels / scale, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mixed.state, ref.state, rtol=1e-11, atol=1e-16)


def test_coupled_hold_keeps_the_frame_at_the_preload(spec_model) -> None:
    amplitude, dt = 0.02, 2.5e-4
    ex = Release(amplitude_m=amplitude, hold_s=2.0)
    t = np.arange(0.0, 5.0, dt)
    cmd = ex.commands(t, ShakerCoupling(), 256.99)
    plant = LinearPlant(PantographParams(), dt, initial_state=ex.initial_state())
    states, accels = plant.advance(cmd.mode, cmd.inputs())
    held = cmd.mode == POSITION
    assert held.sum() == 8000
    np.testing.assert_allclose(states[held, :2], amplitude, rtol=1e-10)
    np.testing.assert_allclose(states[held, 2:], 0.0, atol=1e-10)
    np.testing.assert_allclose(accels[held], 0.0, atol=1e-7)
    # released: the free response from (A, A, 0, 0), against an independent solution
    a, _ = spec_model().state_space()
    free = ~held
    t_free = t[free] - t[free][0]
    sol = solve_ivp(lambda _t, z: a @ z, (0.0, t_free[-1]), states[free][0], method="DOP853", t_eval=t_free,
                    rtol=1e-12, atol=1e-15)
    assert _rel_err(states[free], sol.y.T) < 1e-6
    assert states[free][0] == pytest.approx([amplitude, amplitude, 0.0, 0.0], abs=1e-10)
    # right after the release the frame accelerates down under k_p alone
    assert accels[free][0, 0] == pytest.approx(-256.99 * amplitude / 8.0621, rel=1e-6)


def test_static_deflection_under_a_held_force(spec_model) -> None:
    _m, _, k = spec_model().mck()
    dt, n = 1e-3, 40_000
    plant = LinearPlant(PantographParams(), dt)
    states, _ = plant.advance(np.full(n, FORCE, np.int8), np.tile([0.0, 0.0, 4.0], (n, 1)))
    np.testing.assert_allclose(states[-1, :2], np.linalg.solve(k, [4.0, 0.0]), rtol=1e-9)
    assert states[-1, 0] == pytest.approx(4.0 / 256.99, rel=1e-9)


def test_energy_never_grows_in_a_free_response() -> None:
    for params in (PantographParams(), PantographParams(c_p=52.81 * 0.1), PantographParams(c_s=5.0),
                   PantographParams(k_s=1621.0, m_s=18.0)):
        plant = LinearPlant(params, 1e-3, initial_state=np.array([0.02, 0.0, 0.0, 0.0]))
        n = 75_000
        states, _ = plant.advance(np.zeros(n, np.int8), np.zeros((n, 3)))
        e = mechanical_energy(params, states)
        assert np.max(np.diff(e)) <= 1e-12 * e[0]
        assert e[-1] < 1e-3 * e[0]


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-0.05, 0.05), min_size=2, max_size=2), st.lists(st.floats(-1, 1), min_size=2,
                                                                          max_size=2),
       st.floats(0.0, 200.0), st.floats(0.0, 10.0))
def test_energy_never_grows_from_any_state(q: list[float], v: list[float], c_p: float, c_s: float) -> None:
    params = PantographParams(c_p=c_p, c_s=c_s)
    z0 = np.array(q + v)
    plant = LinearPlant(params, 2e-3, initial_state=z0)
    states, _ = plant.advance(np.zeros(5000, np.int8), np.zeros((5000, 3)))
    e = mechanical_energy(params, states)
    assert np.all(np.diff(e) <= 1e-12 * max(float(e[0]), 1e-300))


def test_state_round_trip_and_bad_input() -> None:
    plant = LinearPlant(PantographParams(), 1e-3)
    np.testing.assert_array_equal(plant.state, np.zeros(4))
    z = np.array([0.01, -0.02, 0.3, -0.4])
    plant.set_state(z)
    np.testing.assert_allclose(plant.state, z, rtol=1e-12, atol=1e-17)
    plant.step(POSITION, 0.01)
    plant.set_state(z)  # in the coupled configuration too
    np.testing.assert_allclose(plant.state, z, rtol=1e-12, atol=1e-17)
    for dt in (0.0, -1e-3, float("nan")):
        with pytest.raises(ParameterError, match="sample time must be positive"):
            LinearPlant(PantographParams(), dt)
    with pytest.raises(ValueError, match=r"inputs must have shape \(3, 3\)"):
        plant.advance(np.zeros(3, np.int8), np.zeros((3, 2)))


def test_blocks_of_one_length_reuse_the_powers_and_give_the_same_numbers() -> None:
    """The live node's pattern: many short held blocks of one length, alternating configurations (the powers of
    the modal multipliers are kept per configuration and length); each block bit for bit what a plant computing
    them afresh gives, through more lengths than are kept."""
    kept = LinearPlant(PantographParams(), 2.5e-4, initial_state=np.array([0.02, 0.01, 0.0, 0.0]))
    fresh = LinearPlant(PantographParams(), 2.5e-4, initial_state=np.array([0.02, 0.01, 0.0, 0.0]))
    sizes = [40] * 30 + [7, 40, 13, 40] + list(range(20, 40)) + [40] * 5
    for i, size in enumerate(sizes):
        mode = (POSITION, RELEASED, FORCE)[i % 3]
        w = np.tile([0.01 * (i % 2), 0.0, 3.0 * (mode == FORCE)], (size, 1))
        modes = np.full(size, mode, np.int8)
        got = kept.advance(modes, w)
        fresh._powers_cache.clear()
        want = fresh.advance(modes, w)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
    assert 0 < len(kept._powers_cache) <= 8
    np.testing.assert_array_equal(kept.state, fresh.state)


def test_a_used_plant_is_freed_by_reference_counting_alone() -> None:
    """A plant that has streamed (fast path loaded) and advanced in blocks (powers cached) holds no reference
    cycle: it is freed as soon as it is dropped, not at the next full garbage collection (the exciter builds one
    per start request to check the limits; a cycle held each, cached powers and all, and its memory grew)."""
    import gc
    import weakref

    gc.collect()
    gc.disable()
    try:
        plant = LinearPlant(PantographParams(), 1e-3, initial_state=np.array([0.02, 0.01, 0.0, 0.0]))
        plant.step(POSITION, 0.01)
        plant.step(RELEASED)
        plant.advance(np.full(50, FORCE, np.int8), np.tile([0.0, 0.0, 2.0], (50, 1)))
        plant.step(RELEASED)  # the fast path loaded again
        assert plant._powers_cache
        alive = weakref.ref(plant)
        del plant
        assert alive() is None
        assert gc.collect() == 0
    finally:
        gc.enable()
