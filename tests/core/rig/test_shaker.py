"""The shaker: excitation profiles, and refusal of commands beyond its limits (never clipped)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import scipy.linalg

from pantomon_core.errors import ShakerLimitError
from pantomon_core.model.faults import apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.shaker import (
    EXCITATIONS,
    SAFE_COMMAND,
    Impulse,
    Release,
    ShakerCommand,
    ShakerCoupling,
    ShakerLimits,
    ShakerMode,
    SineDwell,
    Step,
    SweptSine,
    make_excitation,
)
from pantomon_core.rig.simulation import SimulationConfig, plan_of, simulate_test

COUPLING = ShakerCoupling()
K_P = 256.99
HEALTHY = apply_faults(PantographParams())


def test_commands_and_safe_state() -> None:
    assert SAFE_COMMAND.mode is ShakerMode.RELEASED and SAFE_COMMAND.force_n == 0.0
    assert ShakerCommand(ShakerMode.POSITION, 0.02, 0.1, 3.0).as_array() == [1.0, 0.02, 0.1, 3.0]
    assert [int(m) for m in ShakerMode] == [0, 1, 2]


@pytest.mark.parametrize("name", ["stroke_m", "force_n", "velocity_mps", "frequency_hz"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf])
def test_invalid_limits_refused(name: str, value: float) -> None:
    with pytest.raises(ShakerLimitError, match=f"shaker limit {name} must be a positive number"):
        ShakerLimits(**{name: value})


def test_release_holds_at_the_preload_then_releases() -> None:
    ex = Release(amplitude_m=0.02, hold_s=2.0)
    t = np.arange(0.0, 4.0, 0.001)
    c = ex.commands(t, COUPLING, K_P)
    held = t < 2.0
    assert np.all(c.mode[held] == ShakerMode.POSITION) and np.all(c.mode[~held] == ShakerMode.RELEASED)
    # the servo spring k_c (u - x_p) balances k_p x_p at x_p = amplitude (head spring unstretched)
    u = 0.02 * (1e6 + K_P) / 1e6
    np.testing.assert_allclose(c.position_m[held], u, rtol=1e-15)
    assert np.all(c.position_m[~held] == 0) and np.all(c.force_n == 0) and np.all(c.velocity_mps == 0)
    np.testing.assert_array_equal(ex.initial_state(), [0.02, 0.02, 0.0, 0.0])
    assert ex.release_s == 2.0 and ex.active_s == 2.0
    assert ex.describe() == {"kind": "release", "amplitude_m": 0.02, "hold_s": 2.0}


def test_release_refusals() -> None:
    limits = ShakerLimits()
    with pytest.raises(ShakerLimitError, match=r"release: preload 0.06 m is beyond the shaker's stroke 0.05 m"):
        Release(amplitude_m=-0.06).check_commands(limits)
    for bad in (0.0, math.nan, math.inf):
        with pytest.raises(ShakerLimitError, match="release: amplitude must be a finite, non-zero displacement"):
            Release(amplitude_m=bad).check_commands(limits)
    with pytest.raises(ShakerLimitError, match="release: hold_s must be a finite, non-negative time"):
        Release(hold_s=-1.0).check_commands(limits)
    Release(amplitude_m=-0.05, hold_s=0.0).check_commands(limits)


def test_impulse_is_a_half_sine() -> None:
    ex = Impulse(peak_force_n=40.0, width_s=0.02, at_s=0.5)
    dt = 1e-5
    t = np.arange(0.0, 1.0, dt)
    c = ex.commands(t, COUPLING, K_P)
    on = (t >= 0.5) & (t < 0.52)
    assert np.all(c.mode[on] == ShakerMode.FORCE) and np.all(c.mode[~on] == ShakerMode.RELEASED)
    assert np.max(c.force_n) == pytest.approx(40.0, rel=1e-8)
    assert t[np.argmax(c.force_n)] == pytest.approx(0.51, abs=dt)
    assert np.sum(c.force_n) * dt == pytest.approx(2 / np.pi * 40.0 * 0.02, rel=1e-3)  # impulse, N s
    assert ex.active_s == pytest.approx(0.52) and ex.release_s is None


def test_step_force() -> None:
    c = Step(force_n=-7.0, at_s=1.0, on_s=2.0).commands(np.arange(0, 4, 0.01), COUPLING, K_P)
    t = np.arange(0, 4, 0.01)
    on = (t >= 1.0) & (t < 3.0)
    assert np.all(c.force_n[on] == -7.0) and np.all(c.force_n[~on] == 0.0)
    assert np.all(c.mode[on] == ShakerMode.FORCE)


def test_swept_sine_follows_a_linear_chirp() -> None:
    ex = SweptSine(force_amplitude_n=3.0, f0_hz=0.5, f1_hz=8.0, sweep_s=20.0, at_s=1.0)
    t = np.arange(0, 25, 0.001)
    c = ex.commands(t, COUPLING, K_P)
    on = (t >= 1.0) & (t < 21.0)
    tau = t[on] - 1.0
    expected = 3.0 * np.sin(2 * np.pi * (0.5 * tau + 0.5 * (8.0 - 0.5) / 20.0 * tau**2))
    np.testing.assert_allclose(c.force_n[on], expected, atol=1e-9)
    assert np.all(c.force_n[~on] == 0.0)


def test_sine_dwell() -> None:
    ex = SineDwell(force_amplitude_n=2.0, frequency_hz=4.0, dwell_s=5.0, at_s=0.5)
    t = np.arange(0, 8, 0.001)
    c = ex.commands(t, COUPLING, K_P)
    on = (t >= 0.5) & (t < 5.5)
    np.testing.assert_allclose(c.force_n[on], 2.0 * np.sin(2 * np.pi * 4.0 * (t[on] - 0.5)), atol=1e-12)
    assert np.all(c.force_n[~on] == 0.0)


@pytest.mark.parametrize(
    ("ex", "message"),
    [
        (Impulse(peak_force_n=250.0), r"impulse: force 250 N is beyond the shaker's force limit 200 N"),
        (Impulse(peak_force_n=math.nan), r"impulse: force must be a number"),
        (Impulse(width_s=0.005), r"impulse \(1 / \(2 width\)\): frequency 100 Hz is beyond the shaker's "
                                 r"bandwidth 50 Hz"),
        (Impulse(width_s=0.0), r"impulse: width_s must be positive"),
        (Impulse(at_s=-1.0), r"impulse: at_s must be a finite, non-negative time"),
        (Step(force_n=-201.0), r"step: force 201 N is beyond the shaker's force limit 200 N"),
        (Step(force_n=math.nan), r"step: force must be a number"),
        (Step(on_s=math.inf), r"step: on_s must be a finite, non-negative time"),
        (SweptSine(force_amplitude_n=300.0), r"chirp: force 300 N is beyond"),
        (SweptSine(f1_hz=80.0), r"chirp: frequency 80 Hz is beyond the shaker's bandwidth 50 Hz"),
        (SweptSine(f0_hz=60.0, f1_hz=1.0), r"chirp: frequency 60 Hz is beyond"),
        (SweptSine(f1_hz=math.nan), r"chirp: frequency must be a number"),
        (SweptSine(f0_hz=0.0), r"chirp: sweep_s, f0_hz and f1_hz must be positive"),
        (SineDwell(frequency_hz=60.0), r"sine: frequency 60 Hz is beyond the shaker's bandwidth 50 Hz"),
        (SineDwell(frequency_hz=math.nan), r"sine: frequency must be a number"),
        (SineDwell(frequency_hz=0.0), r"sine: frequency_hz must be positive"),
        (SineDwell(force_amplitude_n=math.inf), r"sine: force inf N is beyond"),
    ],
)
def test_commands_beyond_the_limits_refused(ex: object, message: str) -> None:
    with pytest.raises(ShakerLimitError, match=message):
        ex.check_commands(ShakerLimits())  # type: ignore[attr-defined]


def test_within_limits_accepted() -> None:
    for cls in EXCITATIONS.values():
        cls().check_commands(ShakerLimits())
    plan_of(Step(force_n=5.0), HEALTHY, SimulationConfig()).check()


def _peak_step_displacement(force_n: float, duration_s: float, spec_model) -> float:
    """Largest |x_p| of the healthy plant under a force step from rest (independent: expm of A)."""
    a, b = spec_model().state_space()
    t = np.arange(0.0, duration_s, 0.002)
    lam, vec = np.linalg.eig(a)
    inv = np.linalg.inv(vec)
    # z(t) = V diag((e^{lam t} - 1) / lam) V^-1 B f
    coef = (inv @ b[:, 2]) * force_n
    x_p = np.real(((np.exp(np.outer(t, lam)) - 1) / lam * coef) @ vec[0])
    check = scipy.linalg.expm(a * 1.0)
    z1 = np.linalg.solve(a, (check - np.eye(4)) @ b[:, 2] * force_n)
    assert np.real(((np.exp(lam) - 1) / lam * coef) @ vec[0]) == pytest.approx(z1[0], rel=1e-9)
    return float(np.max(np.abs(x_p)))


def test_predicted_stroke_of_a_large_force_step_refused(spec_model) -> None:
    # 150 N is within the force limit, but k_p would let the frame go 0.58 m: beyond the 0.05 m stroke
    with pytest.raises(ShakerLimitError, match="step: predicted frame stroke") as info:
        plan_of(Step(force_n=150.0, at_s=0.5, on_s=10.0), HEALTHY, SimulationConfig()).check()
    stroke = float(re.search(r"stroke ([0-9.]+) m", str(info.value)).group(1))  # type: ignore[union-attr]
    assert stroke == pytest.approx(_peak_step_displacement(150.0, 10.0, spec_model), rel=1e-3)
    assert "beyond the shaker's stroke 0.05 m" in str(info.value)


def test_predicted_stroke_includes_the_overshoot(spec_model) -> None:
    # 11 N statically moves the frame 0.043 m (inside the stroke) but overshoots beyond 0.05 m
    assert 11.0 / K_P < 0.05 < _peak_step_displacement(11.0, 10.0, spec_model)
    with pytest.raises(ShakerLimitError, match="step: predicted frame stroke 0.05[0-9]* m"):
        plan_of(Step(force_n=11.0, at_s=0.5, on_s=10.0), HEALTHY, SimulationConfig()).check()
    with pytest.raises(ShakerLimitError, match="predicted frame stroke"):
        simulate_test(HEALTHY, Step(force_n=11.0), SimulationConfig(duration_s=20.0))


def test_predicted_velocity_refused() -> None:
    # a 50 N, 20 ms half-sine gives the frame about (2 / pi) 50 * 0.02 / m_p = 0.079 m/s
    config = SimulationConfig(limits=ShakerLimits(velocity_mps=0.05))
    with pytest.raises(ShakerLimitError, match=r"impulse: predicted frame velocity 0.07[0-9]* m/s is beyond "
                                               r"the shaker's velocity limit 0.05 m/s"):
        plan_of(Impulse(peak_force_n=50.0, width_s=0.02), HEALTHY, config).check()
    plan_of(Impulse(peak_force_n=50.0, width_s=0.02), HEALTHY, SimulationConfig()).check()


def test_engaged_beyond_the_recording_refused() -> None:
    with pytest.raises(ShakerLimitError, match=r"step: the shaker stays engaged until 10.5 s, beyond the 5 s"):
        plan_of(Step(), HEALTHY, SimulationConfig(duration_s=5.0)).check()


def test_make_excitation() -> None:
    ex = make_excitation("sine", frequency_hz=2.0, dwell_s=3.0)
    assert isinstance(ex, SineDwell) and ex.frequency_hz == 2.0 and ex.kind == "sine"
    assert sorted(EXCITATIONS) == ["chirp", "impulse", "release", "sine", "step"]
    with pytest.raises(ShakerLimitError, match="unknown excitation 'hammer'; known: release, impulse"):
        make_excitation("hammer")
    with pytest.raises(ShakerLimitError, match="excitation step: .*unexpected keyword argument 'width_s'"):
        make_excitation("step", width_s=0.1)
