"""Reconstruction of simulated recordings against the simulator's true states."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from pantomon_core.errors import AnalysisError
from pantomon_core.method.phase_plot import frame_labels, head_labels, pair_distances, reference_points
from pantomon_core.method.reconstruction import reconstruct
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test


def _recording(hold_s: float, faults: tuple[str, ...] = (), duration_s: float = 40.0, amplitude: float = 0.02):
    plant = apply_faults(PantographParams(), [Fault.parse(f) for f in faults])
    return simulate_test(plant, Release(amplitude_m=amplitude, hold_s=hold_s), SimulationConfig(duration_s=duration_s))


@pytest.mark.parametrize("hold_s", [2.0, 0.0], ids=["with-hold", "starts-at-release"])
@pytest.mark.parametrize("faults", [(), ("head_spring_loss=0.5",)], ids=["healthy", "head-spring"])
def test_x_and_v_within_one_percent_of_amplitude(hold_s: float, faults: tuple[str, ...]) -> None:
    r = _recording(hold_s, faults)
    rec = reconstruct(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2])
    i = rec.release_index
    for dof, traj in ((0, rec.frame), (1, rec.head)):
        m = traj.t_s.shape[0]
        x_true = r.true_states[i:i + m, dof]
        v_true = r.true_states[i:i + m, 2 + dof]
        assert np.max(np.abs(traj.x_m - x_true)) < 0.01 * np.max(np.abs(x_true))
        assert np.max(np.abs(traj.v_mps - v_true)) < 0.01 * np.max(np.abs(v_true))


def test_release_detected_from_data_within_a_sample() -> None:
    r = _recording(2.0)
    rec = reconstruct(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2])
    assert rec.release_detected
    assert abs(rec.release_time_s - 2.0) < 1.0 / r.rate_hz
    assert rec.hold_s == pytest.approx(2.0, abs=2.0 / r.rate_hz)


def test_initial_displacement_recovered_for_other_amplitudes() -> None:
    r = _recording(1.0, amplitude=0.01, duration_s=30.0)
    rec = reconstruct(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2])
    assert rec.initial_displacement_m == pytest.approx((0.01, 0.01), rel=0.01)


def test_pair_distances_match_true_states() -> None:
    r = _recording(2.0, ("dashpot_leak=0.5",))
    rec = reconstruct(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2])
    i = rec.release_index
    for dof, traj, labels in ((0, rec.frame, "frame"), (1, rec.head, "head")):
        m = traj.t_s.shape[0]
        from pantomon_core.method.reconstruction import DofTrajectory

        truth = DofTrajectory(traj.t_s, r.true_states[i:i + m, dof], r.true_states[i:i + m, 2 + dof], traj.a_mps2)
        d = pair_distances(reference_points(traj, labels))
        d_true = pair_distances(reference_points(truth, labels))
        assert len(d) >= 3
        np.testing.assert_allclose(d[:3], d_true[:3], rtol=0.01)
        # the first pair distance is of the order of the preload
        assert 0.005 < d_true[0] < 0.04


def test_reference_points_are_velocity_zeros_labelled_in_order() -> None:
    r = _recording(0.0)
    rec = reconstruct(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2])
    pts = reference_points(rec.head, "head")
    assert [p.label for p in pts[:3]] == ["alpha", "beta", "gamma"]
    times = [p.t_s for p in pts]
    assert all(b > a for a, b in itertools.pairwise(times))
    assert times[0] > 0.05  # the release itself is not a reference point
    v_at = np.interp(times, rec.head.t_s, rec.head.v_mps)
    assert np.max(np.abs(v_at)) < 1e-3 * np.max(np.abs(rec.head.v_mps))


def test_labels() -> None:
    assert frame_labels(28)[-3:] == ["Z", "AA", "AB"]
    assert head_labels(26)[:2] == ["alpha", "beta"] and head_labels(26)[24] == "alpha2"


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda t, f, h: (t, np.where(np.arange(f.size) == 100, np.nan, f), h), "NaN"),
        (lambda t, f, h: (t[:2], f[:2], h[:2]), "too short"),
        (lambda t, f, h: (np.r_[t[:500], t[501:]], np.r_[f[:500], f[501:]], np.r_[h[:500], h[501:]]), "gap"),
        (lambda t, f, h: (np.r_[t[:500], t[499:]], np.r_[f[:500], f[499:]], np.r_[h[:500], h[499:]]), "increasing"),
        (lambda t, f, h: (t, np.full_like(f, 9.80665), np.full_like(h, 9.80665)), "no release"),
        (lambda t, f, h: (t[:6000], f[:6000], h[:6000]), "settle"),  # 5 s of a 90 % leak
    ],
    ids=["nan", "short", "gap", "duplicate", "no-release", "never-settles"],
)
def test_bad_data_refused_with_reason(mutate, message: str) -> None:  # type: ignore[no-untyped-def]
    r = _recording(1.0, ("dashpot_leak=0.9",), duration_s=20.0)
    t, f, h = mutate(r.t_s, r.frame_specific_force[:, 2].copy(), r.head_specific_force[:, 2].copy())
    with pytest.raises(AnalysisError, match=message):
        reconstruct(t, f, h)


def test_motion_before_the_hold_is_not_taken_for_the_release() -> None:
    """A recording may start while the shaker brings the frame to the preload."""
    r = _recording(3.0, duration_s=30.0)
    t_pre = np.arange(2000) / r.rate_hz
    approach = 0.2 * np.sin(2 * np.pi * 4 * t_pre) * np.exp(-2 * t_pre)
    f = np.r_[9.80665 + approach, r.frame_specific_force[:, 2]]
    h = np.r_[9.80665 + approach, r.head_specific_force[:, 2]]
    t = np.arange(f.size) / r.rate_hz
    rec = reconstruct(t, f, h)
    assert abs(rec.release_time_s - 5.0) < 1.0 / r.rate_hz
    assert rec.hold_s == pytest.approx(3.0, abs=0.05)
    assert rec.initial_displacement_m == pytest.approx((0.02, 0.02), rel=0.01)
