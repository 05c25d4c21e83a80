"""The ODE path for nonlinear faults: equal to the linear plant when the faults vanish, dry friction that
stops the frame inside its dead band, free play that frees the pan head."""

from __future__ import annotations

import numpy as np
import pytest

from pantomon_core.model.faults import Fault, PlantModel, apply_faults
from pantomon_core.model.lumped import mechanical_energy
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.nonlinear import NonlinearSimulator
from pantomon_core.rig.plant import LinearPlant
from pantomon_core.rig.shaker import Impulse, Release, ShakerCoupling, Step

HEALTHY = PantographParams()
M_P, M_S, K_P, K_S, C_P = 8.0621, 15.0, 256.99, 3242.0, 52.81


def _linear(excitation, t: np.ndarray, refine: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """The exact-discretisation reference on a uniform grid (``refine`` plant steps per sample)."""
    dt = float(t[1] - t[0]) / refine
    plant = LinearPlant(HEALTHY, dt, initial_state=excitation.initial_state())
    t_fine = np.arange(t.shape[0] * refine) * dt
    cmd = excitation.commands(t_fine, ShakerCoupling(), K_P)
    states, accels = plant.advance(cmd.mode, cmd.inputs())
    return states[::refine], accels[::refine]


def _rel_err(x: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.abs(x - ref) / np.max(np.abs(ref), axis=0)))


@pytest.mark.parametrize("excitation", [Release(0.02, 0.5), Impulse(40.0, 0.02, 0.3), Step(3.0, 0.2, 1.0)],
                         ids=["release", "impulse", "step"])
def test_ode_path_without_nonlinear_forces_equals_the_linear_plant(excitation) -> None:
    t = np.arange(0.0, 6.0, 1e-3)
    states, accels = NonlinearSimulator(PlantModel(HEALTHY)).simulate(excitation, t)
    # the ODE sees a smooth profile (the impulse's half sine) in continuous time, the linear plant holds
    # it over each step: a fine step makes that difference small
    smooth = excitation.kind == "impulse"
    ref_states, ref_accels = _linear(excitation, t, refine=100 if smooth else 1)
    tol = 1e-3 if smooth else 1e-6
    assert _rel_err(states, ref_states) < tol
    assert _rel_err(accels, ref_accels) < tol  # also at the switching samples (the command from there on)


def test_vanishing_friction_and_free_play_follow_the_linear_plant() -> None:
    plant = apply_faults(HEALTHY, [Fault.parse("hinge_friction=1e-9"), Fault.parse("head_free_play=1e-9")])
    assert not plant.is_linear
    t = np.arange(0.0, 6.0, 1e-3)
    sim = NonlinearSimulator(plant)
    states, _ = sim.simulate(Release(0.02, 0.5), t)
    assert sim.event_count > 5  # the event machinery ran
    assert _rel_err(states, _linear(Release(0.02, 0.5), t)[0]) < 1e-6


def test_friction_stops_the_frame_inside_the_dead_band() -> None:
    plant = apply_faults(HEALTHY, [Fault.parse("hinge_friction=0.2")])
    friction = 0.2 * K_P * 0.02
    assert plant.hinge_friction_n == pytest.approx(friction)
    t = np.arange(0.0, 15.0, 2e-3)
    sim = NonlinearSimulator(plant)
    states, accels = sim.simulate(Release(0.02, 0.5), t)
    moving = np.nonzero(states[:, 2] != 0.0)[0]
    assert moving.size > 0 and t[moving[0]] == pytest.approx(0.5, abs=3e-3)  # slides at the release
    t_stop = t[moving[-1] + 1]
    assert 0.6 < t_stop < 10.0  # stops at a finite time, well before the end
    after = t >= t_stop
    x_stop = states[after, 0]
    assert np.all(x_stop == x_stop[0]) and np.all(states[after, 2] == 0.0) and np.all(accels[after, 0] == 0.0)
    assert abs(K_P * x_stop[0]) <= friction * (1 + 1e-6)  # inside the dead band |k_p x_p| <= F_c
    assert abs(x_stop[0]) < 0.02
    # stuck: the forces on the frame stay within the friction force while the head keeps swinging
    spring = -K_P * states[after, 0] - K_S * (states[after, 0] - states[after, 1])
    assert np.max(np.abs(spring)) <= friction * (1 + 1e-5)
    assert np.max(np.abs(states[after, 3])) > 1e-4
    assert sim.event_count < 100
    # sliding: Newton's law with the Coulomb force against the velocity
    slide = np.abs(states[:, 2]) > 1e-6
    slide &= t > 0.5
    z = states[slide]
    f = -K_P * z[:, 0] - C_P * z[:, 2] - K_S * (z[:, 0] - z[:, 1]) - friction * np.sign(z[:, 2])
    np.testing.assert_allclose(accels[slide, 0], f / M_P, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(accels[:, 1], -K_S * (states[:, 1] - states[:, 0]) / M_S, rtol=1e-9, atol=1e-9)
    # friction only takes energy out
    e = mechanical_energy(HEALTHY, states[t >= 0.5])
    assert np.max(np.diff(e)) <= 1e-8 * e[0]


def test_friction_equal_to_the_preload_force_holds_the_frame() -> None:
    # severity 1: F_c = k_p * 0.02, exactly the spring force at the 0.02 m preload: no breakaway
    plant = apply_faults(HEALTHY, [Fault.parse("hinge_friction=1")])
    t = np.arange(0.0, 3.0, 1e-3)
    states, _ = NonlinearSimulator(plant).simulate(Release(0.02, 0.5), t)
    np.testing.assert_allclose(states[:, 0], 0.02, rtol=1e-9)
    assert np.all(states[:, 2] == 0.0)


def test_free_play_frees_the_pan_head_inside_the_gap() -> None:
    plant = apply_faults(HEALTHY, [Fault.parse("head_free_play=0.1")])
    gap = 0.1 * 0.02
    t = np.arange(0.0, 10.0, 1e-3)
    sim = NonlinearSimulator(plant)
    states, accels = sim.simulate(Release(0.02, 0.5), t)
    r = states[:, 1] - states[:, 0]
    inside = np.abs(r) < gap * (1 - 1e-6)
    outside = np.abs(r) > gap * (1 + 1e-6)
    assert inside.sum() > 100 and outside.sum() > 100
    assert np.all(accels[inside, 1] == 0.0)  # no spring force on the head inside the play
    head = -K_S * (r[outside] - np.sign(r[outside]) * gap) / M_S
    np.testing.assert_allclose(accels[outside, 1], head, rtol=1e-9, atol=1e-9)
    e_spring = 0.5 * K_S * np.maximum(np.abs(r) - gap, 0.0) ** 2
    e = 0.5 * M_P * states[:, 2] ** 2 + 0.5 * M_S * states[:, 3] ** 2 + 0.5 * K_P * states[:, 0] ** 2 + e_spring
    released = t >= 0.5
    assert np.max(np.diff(e[released])) <= 1e-8 * e[released][0]
    assert sim.event_count > 10
