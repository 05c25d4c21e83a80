"""Bad accelerometer signals, refused or cleaned by pantomon_core.io.validation (``validate_signals``): NaN and
infinite samples, saturation, gaps, stamps out of order or repeated, the mounting and the units, recordings too
short or without a release, accelerations that imply a preload no release test makes. Rows of docs/bad-input.md's
table, each put through ``pantomon analyse`` (and ``analyse_signals`` where the case allows; tests/bad_input.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from bad_input import (
    NOISE,
    Rec,
    _analyse_cli,
    _same_judgement,
    _signals,
    _simulate,
    _unknown,
    _write,
    healthy,
    healthy_json,
    short,
)

from pantomon_core.model.constants import STANDARD_GRAVITY_MPS2
from pantomon_core.rig.simulation import Recording

__all__ = ["healthy", "healthy_json", "short"]  # the fixtures of tests/bad_input.py, used here


# --- NaN, inf ---------------------------------------------------------------------------------------------

def test_nan_sample(tmp_path: Path, short: Recording) -> None:
    rec = Rec.of(short)
    rec.frame[5000, 2] = np.nan
    _unknown(_write(tmp_path / "b", rec), "frame accelerometer", "NaN", "5.000 s")
    assert _signals(rec).verdict == "UNKNOWN" and "NaN" in _signals(rec).reason


def test_inf_sample_on_another_axis(tmp_path: Path, short: Recording) -> None:
    rec = Rec.of(short)
    rec.head[100:103, 0] = np.inf
    _unknown(_write(tmp_path / "b", rec), "head accelerometer", "3 NaN or infinite", "axis x")


# --- saturation -------------------------------------------------------------------------------------------

def test_saturated_accelerometer(tmp_path: Path) -> None:
    rec = Rec.of(_simulate(range_mps2=9.9, duration_s=25.0))  # flat-topped at 9.9 m/s^2 after the release
    assert np.count_nonzero(rec.frame[:, 2] == 9.9) > 100
    _unknown(_write(tmp_path / "b", rec), "frame accelerometer", "saturated", "9.9")


def test_range_below_gravity(tmp_path: Path) -> None:
    rec = Rec.of(_simulate(range_mps2=9.6, duration_s=25.0))  # reads 9.6 whenever not going down
    _unknown(_write(tmp_path / "b", rec), "saturated", "9.6")


def test_range_far_below_gravity(tmp_path: Path, short: Recording) -> None:
    rec = Rec.of(short)
    np.clip(rec.frame, -2.0, 2.0, out=rec.frame)  # a 0.2 g sensor reads its range throughout
    _unknown(_write(tmp_path / "b", rec), "frame accelerometer", "constant 2", "dead or saturated")


# --- gaps -------------------------------------------------------------------------------------------------

def test_short_gaps_filled_with_a_note(tmp_path: Path, healthy: Recording, healthy_json: dict[str, Any]) -> None:
    keep = np.delete(np.arange(healthy.t_s.shape[0]), [3001, 3002, 3003, 9000, 15000, 15001])
    rec = Rec(healthy.t_s[keep], healthy.frame_specific_force[keep], healthy.head_specific_force[keep])
    code, d, err = _analyse_cli(_write(tmp_path / "b", rec))
    assert code == 0, err
    assert d is not None
    assert "6 dropped sample(s) in 3 gap(s) filled" in d["reason"]
    _same_judgement(d, healthy_json)
    # analyse_signals alone refuses the gaps
    s = _signals(rec)
    assert s.verdict == "UNKNOWN" and "gap" in s.reason


def test_sample_dropped_on_one_topic_only(tmp_path: Path, healthy: Recording, healthy_json: dict[str, Any]) -> None:
    rec = Rec.of(healthy)
    keep = np.delete(np.arange(rec.t.shape[0]), [4000])
    rec.frame_t, rec.frame = rec.t[keep], rec.frame[keep]
    code, d, _ = _analyse_cli(_write(tmp_path / "b", rec))
    assert code == 0 and d is not None
    assert "without a partner" in d["reason"] and "1 dropped sample(s) in 1 gap(s) filled" in d["reason"]
    _same_judgement(d, healthy_json)


def test_gap_at_the_release_refused(tmp_path: Path, short: Recording) -> None:
    keep = np.delete(np.arange(short.t_s.shape[0]), [2001, 2002])  # the release is at 2.000 s
    rec = Rec(short.t_s[keep], short.frame_specific_force[keep], short.head_specific_force[keep])
    _unknown(_write(tmp_path / "b", rec), "2 sample(s) dropped at the release (2.000 s", "cannot be interpolated")


def test_long_gap_refused(tmp_path: Path, short: Recording) -> None:
    keep = np.delete(np.arange(short.t_s.shape[0]), np.arange(3000, 3050))  # 50 ms lost
    rec = Rec(short.t_s[keep], short.frame_specific_force[keep], short.head_specific_force[keep])
    _unknown(_write(tmp_path / "b", rec), "gap", "50 sample(s)", "dropped messages")


def test_many_short_gaps_refused(tmp_path: Path, short: Recording) -> None:
    keep = np.delete(np.arange(short.t_s.shape[0]), np.arange(1000, 5000, 50))  # 80 single gaps, 1.3 %
    rec = Rec(short.t_s[keep], short.frame_specific_force[keep], short.head_specific_force[keep])
    _unknown(_write(tmp_path / "b", rec), "gap", "80 sample(s) missing")


# --- order and duplicates ---------------------------------------------------------------------------------

def test_out_of_order_stamps_sorted_with_a_note(tmp_path: Path, healthy: Recording,
                                                healthy_json: dict[str, Any]) -> None:
    rng = np.random.default_rng(0)
    order = np.arange(healthy.t_s.shape[0])
    for k in rng.choice(order.shape[0] - 1, 40, replace=False):  # 40 swapped neighbours, in the bag's order
        order[k], order[k + 1] = order[k + 1], order[k]
    rec = Rec(healthy.t_s[order], healthy.frame_specific_force[order], healthy.head_specific_force[order])
    code, d, _ = _analyse_cli(_write(tmp_path / "b", rec))
    assert code == 0 and d is not None
    assert "out of stamp order; sorted by stamp" in d["reason"]
    _same_judgement(d, healthy_json)
    s = _signals(rec)  # analyse_signals alone refuses them
    assert s.verdict == "UNKNOWN" and "out-of-order" in s.reason


def test_duplicate_samples_dropped_with_a_note(tmp_path: Path, healthy: Recording,
                                              healthy_json: dict[str, Any]) -> None:
    idx = np.sort(np.concatenate([np.arange(healthy.t_s.shape[0]), [10, 5000, 5000, 15000]]))
    rec = Rec(healthy.t_s[idx], healthy.frame_specific_force[idx], healthy.head_specific_force[idx])
    code, d, _ = _analyse_cli(_write(tmp_path / "b", rec))
    assert code == 0 and d is not None
    assert "4 duplicate sample(s) (same stamp, same reading) dropped" in d["reason"]
    _same_judgement(d, healthy_json)
    s = _signals(rec)
    assert s.verdict == "UNKNOWN" and "repeated" in s.reason


def test_repeated_stamp_with_other_reading_refused(tmp_path: Path, short: Recording) -> None:
    rec = Rec.of(short)
    rec.t[3001] = rec.t[3000]  # two different readings on one stamp
    _unknown(_write(tmp_path / "b", rec), "repeated with different readings", "cannot be trusted")


def test_unstamped_messages_refused(tmp_path: Path, short: Recording) -> None:
    rec = Rec.of(short)
    rec.t = np.zeros_like(rec.t)
    _unknown(_write(tmp_path / "b", rec), "same stamp", "does not stamp")


# --- mounting and units -----------------------------------------------------------------------------------

@pytest.mark.parametrize(("axes", "sign", "found"), [((2, 1, 0), 1.0, "+x"), ((0, 2, 1), 1.0, "+y"),
                                                      ((0, 1, 2), -1.0, "-z"), ((2, 1, 0), -1.0, "-x")])
def test_gravity_on_another_axis(tmp_path: Path, short: Recording, axes: tuple[int, int, int], sign: float,
                                 found: str) -> None:
    rec = Rec.of(short)
    rec.frame = sign * rec.frame[:, list(axes)]
    rec.head = sign * rec.head[:, list(axes)]
    _unknown(_write(tmp_path / "b", rec), f"gravity is on {found}", "expected on +z", "mounted otherwise")


def test_tilted_sensor(tmp_path: Path, short: Recording) -> None:
    rec = Rec.of(short)
    a = np.radians(20.0)
    rot = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    rec.head = rec.head @ rot.T
    _unknown(_write(tmp_path / "b", rec), "head accelerometer", "tilted 20.0 deg")


@pytest.mark.parametrize(("scale", "unit"), [(1 / STANDARD_GRAVITY_MPS2, "look like g, not m/s^2"),
                                             (1000 / STANDARD_GRAVITY_MPS2, "look like milli-g"),
                                             (0.5, "gravity reads 4.9")])
def test_wrong_units(tmp_path: Path, short: Recording, scale: float, unit: str) -> None:
    rec = Rec.of(short)
    rec.frame *= scale
    rec.head *= scale
    _unknown(_write(tmp_path / "b", rec), "frame accelerometer", unit)


def test_gravity_removed_by_the_driver(tmp_path: Path, short: Recording) -> None:
    rec = Rec.of(short)
    rec.frame[:, 2] -= STANDARD_GRAVITY_MPS2
    rec.head[:, 2] -= STANDARD_GRAVITY_MPS2
    _unknown(_write(tmp_path / "b", rec), "no gravity")


def test_g_units_not_judged_healthy_by_analyse_signals_either(healthy: Recording) -> None:
    """analyse_signals sees vertical readings only and cannot tell units; through the bag it is refused."""
    from pantomon_core.errors import AnalysisError
    from pantomon_core.io.validation import validate_signals

    with pytest.raises(AnalysisError, match="look like g"):
        validate_signals(healthy.t_s, healthy.frame_specific_force / 9.80665, healthy.head_specific_force / 9.80665)


# --- length, release, settling ----------------------------------------------------------------------------

def test_recording_too_short(tmp_path: Path) -> None:
    rec = Rec.of(_simulate(duration_s=4.0))  # 2 s after the release
    _unknown(_write(tmp_path / "b", rec), "too short")
    assert "too short" in _signals(rec).reason


def test_two_samples(tmp_path: Path, short: Recording) -> None:
    rec = Rec(short.t_s[:2], short.frame_specific_force[:2], short.head_specific_force[:2])
    _unknown(_write(tmp_path / "b", rec), "too short")


def test_recording_without_a_release(tmp_path: Path, healthy: Recording) -> None:
    rec = Rec(healthy.t_s[:1900], healthy.frame_specific_force[:1900], healthy.head_specific_force[:1900])
    _unknown(_write(tmp_path / "b", rec), "no release")
    assert _signals(rec).verdict == "UNKNOWN"


def test_recording_at_rest_throughout(tmp_path: Path, healthy: Recording) -> None:
    rec = Rec.of(healthy)
    rng = np.random.default_rng(1)
    rec.frame = np.tile([0.0, 0.0, STANDARD_GRAVITY_MPS2], (rec.t.shape[0], 1)) + NOISE * rng.standard_normal(
        (rec.t.shape[0], 3))
    rec.head = rec.frame[::-1].copy()
    _unknown(_write(tmp_path / "b", rec), "no release")


# --- linear range -----------------------------------------------------------------------------------------

def test_accelerations_implying_a_huge_preload(tmp_path: Path) -> None:
    r = _simulate(amplitude_m=0.3, duration_s=25.0)
    _unknown(_write(tmp_path / "b", Rec.of(r)), "for a release test that is a preload", "linear range")
