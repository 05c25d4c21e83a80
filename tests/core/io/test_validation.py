"""pantomon_core.io.validation on synthetic arrays: each check refuses what it must, with a reason naming the
problem, and lets good data through unchanged. The bag-level cases are in test_bad_signals.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pantomon_core.errors import AnalysisError
from pantomon_core.io.events import check_events
from pantomon_core.io.validation import (
    AXES,
    _sorted_median,
    check_excitation_size,
    check_finite,
    check_gravity,
    check_not_constant,
    check_saturation,
    fill_gaps,
    median3,
    order_stamps,
    pair_by_stamp,
    validate_recording,
    validate_signals,
    vertical,
)
from pantomon_core.method.analysis import AnalysisResult
from pantomon_core.method.pipeline import check_result
from pantomon_core.method.reconstruction import DofTrajectory, Reconstruction
from pantomon_core.method.verdict import FaultEstimate, Verdict
from pantomon_core.model.constants import LINEAR_RANGE_M
from pantomon_core.model.params import PantographParams

G = 9.80665
RATE = 500.0
FAST = settings(max_examples=40, deadline=None, derandomize=True)


def _signal(n: int = 3000, amp: float = 0.5, noise: float = 0.002, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Stamps and (n, 3) readings: gravity on +z and a decaying 2 Hz motion, a little noise on every axis."""
    rng = np.random.default_rng(seed)
    t = 100.0 + np.arange(n) / RATE
    xyz = noise * rng.standard_normal((n, 3))
    xyz[:, 2] += G + amp * np.exp(-(t - t[0])) * np.sin(2 * np.pi * 2.0 * (t - t[0]))
    return t, xyz


# --- finite ----------------------------------------------------------------------------------------------

def test_finite_passes_good_data() -> None:
    check_finite(*_signal(), "frame")


def test_nan_stamp_refused() -> None:
    t, a = _signal()
    t[10] = np.nan
    with pytest.raises(AnalysisError, match="frame: 1 sample.* NaN or infinite stamp"):
        check_finite(t, a, "frame")


def test_inf_reading_refused_with_axis_and_time() -> None:
    t, a = _signal()
    a[1000, 1] = -np.inf
    a[1200, 2] = np.nan
    with pytest.raises(AnalysisError, match=r"head: 2 NaN or infinite reading\(s\) \(axis y, z\), the first 2.000 s"):
        check_finite(t, a, "head")


# --- order and duplicates ----------------------------------------------------------------------------------

def test_ordered_data_unchanged() -> None:
    t, a = _signal()
    t2, a2, notes = order_stamps(t, a, "frame")
    assert notes == [] and t2 is t and a2 is a


@FAST
@given(seed=st.integers(0, 2**32 - 1), swaps=st.integers(1, 200))
def test_any_shuffle_is_sorted_back_exactly(seed: int, swaps: int) -> None:
    t, a = _signal(600)
    rng = np.random.default_rng(seed)
    order = np.arange(t.shape[0])
    for _ in range(swaps):
        i, j = rng.integers(0, t.shape[0], 2)
        order[i], order[j] = order[j], order[i]
    t2, a2, notes = order_stamps(t[order], a[order], "frame")
    np.testing.assert_array_equal(t2, t)
    np.testing.assert_array_equal(a2, a)
    if not np.array_equal(order, np.arange(t.shape[0])):
        assert "sorted by stamp" in notes[0]


@FAST
@given(dups=st.lists(st.integers(0, 599), min_size=1, max_size=30))
def test_exact_duplicates_dropped(dups: list[int]) -> None:
    t, a = _signal(600)
    idx = np.sort(np.concatenate([np.arange(600), dups]))
    t2, a2, notes = order_stamps(t[idx], a[idx], "frame")
    np.testing.assert_array_equal(t2, t)
    np.testing.assert_array_equal(a2, a)
    assert f"{len(dups)} duplicate sample(s)" in notes[-1]


def test_repeated_stamp_with_other_reading_refused() -> None:
    t, a = _signal()
    t[501] = t[500]
    with pytest.raises(AnalysisError, match="1 stamp.* repeated with different readings .* 1.000 s"):
        order_stamps(t, a, "frame")


def test_single_stamp_refused() -> None:
    t, a = _signal()
    with pytest.raises(AnalysisError, match="all 3000 samples have the same stamp"):
        order_stamps(np.full_like(t, 5.0), a, "frame")


# --- pairing and gaps --------------------------------------------------------------------------------------

def test_pairing_of_identical_stamps_is_a_no_op() -> None:
    t, a = _signal()
    t2, f, _, notes = pair_by_stamp(t, a, t.copy(), a[::-1].copy())
    assert notes == [] and t2 is t and f is a


def test_pairing_refuses_unshared_stamps() -> None:
    t, a = _signal()
    with pytest.raises(AnalysisError, match="do not share stamps .0 of 3000 in common"):
        pair_by_stamp(t, a, t + 0.5 / RATE, a)


def test_pairing_leaves_out_lone_samples() -> None:
    t, a = _signal()
    keep = np.delete(np.arange(t.shape[0]), [5, 6, 7])
    t2, f, h, notes = pair_by_stamp(t[keep], a[keep], t, a)
    assert t2.shape[0] == t.shape[0] - 3 and "0 frame and 3 head sample(s) without a partner" in notes[0]
    np.testing.assert_array_equal(f, h)


@FAST
@given(starts=st.lists(st.integers(10, 2980), min_size=1, max_size=8, unique=True), width=st.integers(1, 3))
def test_short_gaps_filled_close_to_the_truth(starts: list[int], width: int) -> None:
    t, a = _signal(noise=0.0)
    drop = np.unique(np.concatenate([np.arange(s, s + width) for s in starts]))
    # runs merging into a longer one are refused; keep the example to separate runs
    runs = np.split(drop, np.nonzero(np.diff(drop) > 1)[0] + 1)
    if max(len(r) for r in runs) > 3 or drop.shape[0] > 0.01 * t.shape[0]:
        with pytest.raises(AnalysisError, match="gap"):
            fill_gaps(np.delete(t, drop), np.delete(a, drop, 0), np.delete(a, drop, 0))
        return
    t2, f, _, notes = fill_gaps(np.delete(t, drop), np.delete(a, drop, 0), np.delete(a, drop, 0))
    np.testing.assert_allclose(t2, t, atol=1e-9)
    # linear interpolation of a 2 Hz motion over <= 4 sample periods at 500 Hz: error < 0.5 (2 pi 2 * 4/500)^2 / 8
    assert float(np.max(np.abs(f - a))) < 0.5 * (2 * np.pi * 2 * 4 / RATE) ** 2 / 8 * 1.01 + 1e-12
    assert f"{drop.shape[0]} dropped sample(s) in {len(runs)} gap(s) filled" in notes[0]


def test_gap_at_the_release_step_refused() -> None:
    t, a = _signal(amp=0.0)
    a[1500:, 2] -= 0.6 * np.exp(-2.0 * (t[1500:] - t[1500]))  # a release-like step at 3.000 s
    keep = np.delete(np.arange(t.shape[0]), [1510])
    with pytest.raises(AnalysisError, match=r"1 sample\(s\) dropped at the release \(3.018 s"):
        fill_gaps(t[keep], a[keep], a[keep], a[keep, 2])
    keep = np.delete(np.arange(t.shape[0]), [1600])  # 0.2 s later: filled
    assert fill_gaps(t[keep], a[keep], a[keep], a[keep, 2])[3]


def test_long_gap_refused_with_its_size_and_place() -> None:
    t, a = _signal()
    keep = np.delete(np.arange(t.shape[0]), np.arange(1000, 1010))
    with pytest.raises(AnalysisError, match=r"1 gap\(s\).* 10 sample\(s\) missing.* 0.022 s \(10 sample\(s\)\), "
                                            r"1.998 s into"):
        fill_gaps(t[keep], a[keep], a[keep])


def test_too_few_samples_refused() -> None:
    t, a = _signal(2)
    with pytest.raises(AnalysisError, match="too short: 2 sample"):
        fill_gaps(t, a, a)


# --- gravity: axis, units, tilt ----------------------------------------------------------------------------

@pytest.mark.parametrize("axis", list(AXES))
def test_gravity_axis_found_and_named(axis: str) -> None:
    _, a = _signal()
    i, sign = AXES[axis]
    b = np.zeros_like(a)
    b[:, i] = sign * a[:, 2]
    b[:, (i + 1) % 3] = a[:, 0]
    if axis == "+z":
        assert check_gravity(b, "frame") == []
    else:
        with pytest.raises(AnalysisError, match=f"gravity is on \\{axis}.*expected on \\+z.*mounted otherwise"):
            check_gravity(b, "frame")
    assert check_gravity(b, "frame", vertical_axis=axis) == []  # supported when said so
    np.testing.assert_allclose(vertical(b, axis), a[:, 2])


def test_unknown_vertical_axis_refused() -> None:
    with pytest.raises(AnalysisError, match="unknown vertical axis 'up'"):
        check_gravity(_signal()[1], "frame", vertical_axis="up")


@pytest.mark.parametrize(("deg", "outcome"), [(3.0, None), (7.0, "warn"), (14.5, "warn"), (16.0, "refuse")])
def test_tilt(deg: float, outcome: str | None) -> None:
    _, a = _signal()
    r = math.radians(deg)
    rot = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    b = a @ rot.T
    if outcome == "refuse":
        with pytest.raises(AnalysisError, match=f"tilted {deg:.1f} deg"):
            check_gravity(b, "head")
    else:
        notes = check_gravity(b, "head")
        assert (notes != []) == (outcome == "warn")
        if notes:
            assert f"tilted {deg:.1f} deg" in notes[0]


@pytest.mark.parametrize(("scale", "words"), [(1 / G, "look like g, not m/s^2"), (1000 / G, "look like milli-g"),
                                              (0.0, "no gravity"), (3.2808, "gravity reads 32.17"),
                                              (0.8, "gravity reads 7.845"), (1.15, "gravity reads 11.28")])
def test_units_and_scale(scale: float, words: str) -> None:
    _, a = _signal()
    b = a * scale if scale else a - np.array([0, 0, G])
    with pytest.raises(AnalysisError, match=words.replace("^", r"\^")):
        check_gravity(b, "frame")


@pytest.mark.parametrize("local_g", [9.78, 9.83])
def test_local_gravity_and_bias_accepted(local_g: float) -> None:
    _, a = _signal()
    assert check_gravity(a + np.array([0.2, -0.2, local_g - G]), "frame") == []


# --- saturation --------------------------------------------------------------------------------------------

def _quantise(v: np.ndarray, lsb: float) -> np.ndarray:
    return np.round(v / lsb) * lsb if lsb else v


@pytest.mark.parametrize("lsb", [0.0, 0.0048, 0.02])
@pytest.mark.parametrize("noise", [0.0, 0.003, 0.02])
def test_clipped_signal_refused(lsb: float, noise: float) -> None:
    _, a = _signal(noise=noise, amp=1.0)
    top = G + 0.6  # the first peak is near G + 0.95
    v = _quantise(np.clip(a[:, 2], -top, top), lsb)
    with pytest.raises(AnalysisError, match="saturated: flat at its top reading"):
        check_saturation(v, "frame")
    with pytest.raises(AnalysisError, match="bottom"):
        check_saturation(2 * G - v, "frame")  # the same upside down


@FAST
@given(lsb=st.sampled_from([0.0, 0.001, 0.0048, 0.0195, 0.05]), noise=st.sampled_from([0.0, 0.001, 0.01]),
       amp=st.floats(0.05, 3.0), seed=st.integers(0, 1000), f_hz=st.floats(0.3, 8.0))
def test_unclipped_quantised_signal_passes(lsb: float, noise: float, amp: float, seed: int, f_hz: float) -> None:
    rng = np.random.default_rng(seed)
    t = np.arange(4000) / RATE
    v = G + amp * np.exp(-0.3 * t) * np.sin(2 * np.pi * f_hz * t) + noise * rng.standard_normal(t.shape[0])
    check_saturation(_quantise(v, lsb), "frame")


def test_flat_channel_is_not_called_saturated() -> None:
    check_saturation(np.zeros(1000), "frame, axis x")  # a noise-free horizontal axis
    check_saturation(np.full(1000, G), "frame, axis z")


def test_range_below_gravity_refused() -> None:
    _, a = _signal(noise=0.003)
    with pytest.raises(AnalysisError, match="flat at its top reading 9.7 m/s\\^2 \\(\\d+ % of the samples\\)"):
        check_saturation(np.minimum(a[:, 2], 9.7), "frame")


def test_constant_reading_refused() -> None:
    with pytest.raises(AnalysisError, match="constant 2 .* 1000 samples: no motion was recorded, or the sensor"):
        check_not_constant(np.full(1000, 2.0), "frame")
    check_not_constant(_signal()[1][:, 2], "frame")


# --- size of the excitation --------------------------------------------------------------------------------

def _release_step(x0: float, n: int = 10000) -> np.ndarray:
    p = PantographParams()
    v = np.full(n, G)
    v[1000:] += -p.k_p * x0 / p.m_p * np.exp(-3.0 * np.arange(n - 1000) / RATE)
    return v


def test_excitation_within_range_passes() -> None:
    check_excitation_size(_release_step(0.05))


def test_huge_preload_refused() -> None:
    with pytest.raises(AnalysisError, match=r"preload of about 0\.(19\d|2) m, beyond the linear range"):
        check_excitation_size(_release_step(0.2))


def test_a_spike_is_not_a_preload() -> None:
    v = _release_step(0.02)
    v[2000] += 50.0  # one glitched sample
    check_excitation_size(v)


# --- events ------------------------------------------------------------------------------------------------

def _ev(event: str, **extra: object) -> dict[str, object]:
    return {"schema": "pantomon/test_event/1", "test_id": "t1", "event": event, "stamp_s": 10.0, **extra}


def test_valid_events_kept() -> None:
    events = [_ev("start", excitation={"kind": "release", "amplitude_m": 0.02, "hold_s": 2.0}), _ev("release"),
              _ev("end")]
    assert check_events(events) == (events, [])


def test_invalid_events_dropped_with_a_note() -> None:
    events = [_ev("release"), {"event": "release"}, _ev("release", stamp_s=-1.0), "text", None]
    valid, notes = check_events(events)
    assert valid == [events[0]]
    assert notes[0].startswith("4 test event(s) ignored (test_event message invalid")


def test_aborted_test_refused() -> None:
    with pytest.raises(AnalysisError, match=r"t1 was aborted \(plant silent\)"):
        check_events([_ev("start"), _ev("abort", reason="plant silent")])


def test_other_excitation_refused() -> None:
    with pytest.raises(AnalysisError, match="was a chirp excitation: pantomon analyse judges release tests only"):
        check_events([_ev("start", excitation={"kind": "chirp", "f0_hz": 0.1})])


@pytest.mark.parametrize("amp", [0.051, -0.08])
def test_event_preload_beyond_linear_range_refused(amp: float) -> None:
    with pytest.raises(AnalysisError, match=f"preloaded the frame by {abs(amp):.3g} m"):
        check_events([_ev("start", excitation={"kind": "release", "amplitude_m": amp})])


# --- result ------------------------------------------------------------------------------------------------

def _result(x0: float, verdict: str = "HEALTHY") -> AnalysisResult:
    t = np.arange(10) / RATE
    traj = DofTrajectory(t, np.full(10, x0), np.zeros(10), np.zeros(10))
    rec = Reconstruction(traj, traj, 0, 0.0, True, 0.0, 1.0, (0.0, 0.0), RATE)
    fault = None if verdict == Verdict.HEALTHY else FaultEstimate("dashpot_leak", 0.5, 0.05)
    return AnalysisResult(verdict=Verdict(verdict), reason="fine", reconstruction=rec, fault=fault)


def test_result_within_linear_range_kept() -> None:
    r = _result(0.02)
    assert check_result(r) is r


@pytest.mark.parametrize("verdict", ["HEALTHY", "FAULTY"])
def test_result_beyond_linear_range_unknown(verdict: str) -> None:
    out = check_result(_result(-0.06, verdict))
    assert out.verdict == "UNKNOWN" and out.fault is None and out.decided_after_s is None
    assert f"preloaded the pantograph by 0.06 m, beyond the linear range of the model ({LINEAR_RANGE_M:g} m)" in \
        out.reason


def test_result_notes_appended() -> None:
    out = check_result(_result(0.02), ["a", "b"])
    assert out.verdict == "HEALTHY" and out.reason == "fine; note: a; b"


# --- the whole -------------------------------------------------------------------------------------------

def test_clean_recording_passes_untouched() -> None:
    t, a = _signal()
    clean = validate_signals(t, a, a[::-1].copy())
    assert clean.warnings == ()
    np.testing.assert_array_equal(clean.t_s, t)
    np.testing.assert_array_equal(clean.frame_vertical, a[:, 2])


def test_shape_mismatch_refused() -> None:
    t, a = _signal()
    with pytest.raises(AnalysisError, match=r"head: 3000 stamps but readings of shape \(3000, 2\)"):
        validate_recording(t, a, t, a[:, :2], head_name="head")
    with pytest.raises(AnalysisError, match="frame accelerometer: no samples"):
        validate_recording([], np.zeros((0, 3)), t, a)


def test_supported_vertical_axis_end_to_end() -> None:
    t, a = _signal()
    b = a[:, [2, 0, 1]] * np.array([-1.0, 1.0, 1.0])  # mounted with -x up
    clean = validate_signals(t, b, b, vertical_axis="-x")
    np.testing.assert_allclose(clean.frame_vertical, a[:, 2])
    with pytest.raises(AnalysisError, match="gravity is on -x"):
        validate_signals(t, b, b)
    with pytest.raises(AnalysisError, match="unknown vertical axis 'z'"):
        validate_signals(t, a, a, vertical_axis="z")


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-20.0, 20.0, allow_nan=False), min_size=1, max_size=40), st.integers(0, 39))
def test_median3_and_the_sorted_median_are_numpys(values: list[float], nan_at: int) -> None:
    """The running median of 3 by comparisons picks what ``numpy.median`` of each window does (NaN where a window
    holds one), and the median of sorted readings is ``numpy.median``'s."""
    v = np.round(np.array(values), 1)  # ties, as a quantised sensor reads
    padded = np.pad(v, 1, mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(padded, 3)
    np.testing.assert_array_equal(median3(v), np.median(windows, axis=1))
    assert _sorted_median(np.sort(v)) == np.median(v)
    if nan_at < v.shape[0]:
        v[nan_at] = np.nan
        windows = np.lib.stride_tricks.sliding_window_view(np.pad(v, 1, mode="edge"), 3)
        np.testing.assert_array_equal(median3(v), np.median(windows, axis=1))
