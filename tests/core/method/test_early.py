"""Early (firm) verdicts on a test under way: pantomon_core.method.early."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from pantomon_core.errors import AnalysisError
from pantomon_core.method.analysis import analyse_signals
from pantomon_core.method.baseline import model_baseline
from pantomon_core.method.decision import FILTER_EDGE_S, FirmVerdict, Look
from pantomon_core.method.early import (
    DIED_OUT_WINDOW_S,
    died_out,
    early_fit_data,
    initial_displacement_guess,
    look,
    replay,
)
from pantomon_core.method.identification import identify
from pantomon_core.method.verdict import FaultEstimate
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import Recording, SimulationConfig, simulate_test

PARAMS = PantographParams()
NOISE = 0.02  # m/s^2 per sample


@cache
def _test(fault: str = "", seed: int = 1, noise: float = NOISE, hold_s: float = 2.0) -> Recording:
    faults = [Fault.parse(fault)] if fault else []
    sensor = AccelerometerModel.with_noise_std(noise, 1000.0)
    return simulate_test(apply_faults(PARAMS, faults), Release(hold_s=hold_s),
                         SimulationConfig(rate_hz=1000.0, duration_s=45.0, seed=seed, frame_sensor=sensor,
                                          head_sensor=sensor))


def _live(r: Recording, step_s: float = 0.1) -> tuple[FirmVerdict, Look | None]:
    """Looks as the judge takes them: the samples up to now, every ``step_s`` of arrival."""
    assert r.release_s is not None
    baseline = model_baseline(PARAMS)
    firm = FirmVerdict()
    t, f, h = r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2]
    for now in np.arange(r.release_s, t[-1], step_s):
        if not firm.due(now - r.release_s):
            continue
        k = int(np.searchsorted(t, now, side="right"))
        try:
            new: Look | None = look(t[:k], f[:k], h[:k], r.release_s, PARAMS, baseline, firm.start)
        except AnalysisError:
            new = None
        if firm.add(new) is not None:
            return firm, firm.firm
    return firm, None


def test_initial_displacement_guess_is_the_true_release_position() -> None:
    r = _test(noise=0.0)
    assert r.release_s is not None
    k = int(np.searchsorted(r.t_s, r.release_s)) + 3000
    data = early_fit_data(r.t_s[:k], r.frame_specific_force[:k, 2], r.head_specific_force[:k, 2], r.release_s)
    true = r.true_states[int(np.searchsorted(r.t_s, r.release_s)) - 1, :2]  # at rest, just before the release
    np.testing.assert_allclose(initial_displacement_guess(data, PARAMS), true, rtol=2e-3)


def test_early_fit_data_measures_the_hold_and_leaves_out_the_filter_edge() -> None:
    r = _test()
    assert r.release_s is not None
    k = int(np.searchsorted(r.t_s, r.release_s)) + 3000  # 3 s of response
    data = early_fit_data(r.t_s[:k], r.frame_specific_force[:k, 2], r.head_specific_force[:k, 2], r.release_s)
    assert data.t_s[0] > 0.0 and data.t_s[-1] == pytest.approx(3.0 - FILTER_EDGE_S, abs=0.03)
    # the noise of the fit's samples: the sensor's 0.02 through the 20 Hz low-pass at 1 kHz
    np.testing.assert_allclose(data.noise_std_mps2, NOISE * np.sqrt(2 * 20.0 / 1000.0), rtol=0.15)
    # gravity was removed with the hold's level: the accelerations are the true ones (low-passed, weighted by their
    # noise), and raw next to the release (weighted by the sensor's noise)
    true = np.interp(data.t_s + r.release_s, r.t_s, r.true_accelerations[:, 0])
    low = np.isclose(data.weight[:, 0], 1.0 / data.noise_std_mps2[0], rtol=1e-9)
    assert np.count_nonzero(~low) > 100 and np.all(data.t_s[~low] < data.t_s[low][0])
    np.testing.assert_allclose(1.0 / data.weight[~low, 0], NOISE, rtol=0.15)
    assert np.max(np.abs(data.accel_mps2[low, 0] - true[low])) < 0.05 * np.max(np.abs(true))
    assert np.max(np.abs(data.accel_mps2[~low, 0] - true[~low])) < 5.0 * NOISE


def test_early_fit_data_refuses_a_test_without_rest_before_the_release() -> None:
    r = _test()
    assert r.release_s is not None
    k0 = int(np.searchsorted(r.t_s, r.release_s)) - 50  # 50 ms before the release
    sl = slice(k0, k0 + 3000)
    with pytest.raises(AnalysisError, match="rest before the release"):
        early_fit_data(r.t_s[sl], r.frame_specific_force[sl, 2], r.head_specific_force[sl, 2], r.release_s)
    with pytest.raises(AnalysisError, match="outside"):
        early_fit_data(r.t_s[:1000], r.frame_specific_force[:1000, 2], r.head_specific_force[:1000, 2],
                       r.release_s)


def test_a_dashpot_leak_is_firm_within_seconds_and_agrees_with_the_full_analysis() -> None:
    r = _test("dashpot_leak=0.9")
    firm_tracker, firm = _live(r)
    assert firm is not None and firm.fault is not None
    assert firm.key == ("FAULTY", "dashpot_leak")
    assert firm.after_release_s <= 3.0  # of the 45 s recorded
    assert firm.fault.severity == pytest.approx(0.9, abs=max(0.05, firm.fault.uncertainty or 0.0))
    assert [lk.key for lk in firm_tracker.looks[-3:]] == [firm.key] * 3
    full = analyse_signals(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2], PARAMS, r.release_s,
                           early=False)
    assert full.fault is not None and (full.verdict, full.fault.type) == firm.key


def test_healthy_is_firm_only_once_the_response_has_died_out() -> None:
    r = _test()
    firm_tracker, firm = _live(r)
    assert firm is not None and firm.key == ("HEALTHY", None) and firm.died_out
    assert r.release_s is not None
    # independently: the true response over the look's last second is down in the fit's noise (0.02 through
    # the 20 Hz low-pass: 0.0040 m/s^2) ...
    end = r.release_s + firm.after_release_s
    last = (r.t_s > end - DIED_OUT_WINDOW_S) & (r.t_s <= end)
    assert np.max(np.abs(r.true_accelerations[last, :2])) < 4 * NOISE * np.sqrt(2 * 20.0 / 1000.0)
    # ... and a look a second earlier still saw it: the earlier HEALTHY looks were not firm
    earlier = [lk for lk in firm_tracker.looks if lk.after_release_s <= firm.after_release_s - 1.0]
    assert earlier and all(lk.verdict == "HEALTHY" and not lk.died_out for lk in earlier)
    first = (r.t_s > r.release_s) & (r.t_s <= r.release_s + 1.0)
    assert np.max(np.abs(r.true_accelerations[first, :2])) > 25 * NOISE


def test_died_out_is_false_while_the_response_rings() -> None:
    r = _test("dashpot_leak=0.9")
    assert r.release_s is not None
    k = int(np.searchsorted(r.t_s, r.release_s)) + 6000
    data = early_fit_data(r.t_s[:k], r.frame_specific_force[:k, 2], r.head_specific_force[:k, 2], r.release_s)
    assert not died_out(data)  # the leaking dashpot leaves the frame mode ringing after 6 s
    r = _test()
    data = early_fit_data(r.t_s[:k], r.frame_specific_force[:k, 2], r.head_specific_force[:k, 2], r.release_s)
    assert died_out(data)


def _lk(t: float, verdict: str, fault: str | None = None, out: bool = False) -> Look:
    return Look(t, verdict, "", FaultEstimate(fault, 0.5, 0.05) if fault else None, out)  # type: ignore[arg-type]


def test_firm_rule_three_agreeing_looks_reset_by_a_change_or_a_failure() -> None:
    fv = FirmVerdict()
    assert fv.add(_lk(1.0, "FAULTY", "dashpot_leak")) is None
    assert fv.add(_lk(1.5, "FAULTY", "head_spring_loss")) is None  # another type: the run starts again
    assert fv.add(_lk(2.0, "FAULTY", "head_spring_loss")) is None
    assert fv.add(None) is None                                     # a failed look breaks the run
    assert fv.add(_lk(3.0, "FAULTY", "head_spring_loss")) is None
    assert fv.add(_lk(3.5, "FAULTY", "head_spring_loss")) is None
    firm = fv.add(_lk(4.0, "FAULTY", "head_spring_loss"))
    assert firm is not None and firm.after_release_s == 4.0 and fv.firm is firm
    assert fv.add(_lk(4.5, "HEALTHY", out=True)) is None and fv.firm is firm  # firm once
    assert not fv.due(10.0)


def test_firm_rule_healthy_needs_the_response_died_out_and_unknown_is_never_firm() -> None:
    fv = FirmVerdict()
    for t in (1.0, 1.5, 2.0, 2.5):
        assert fv.add(_lk(t, "HEALTHY")) is None
    assert fv.add(_lk(3.0, "HEALTHY", out=True)) is not None
    fv = FirmVerdict()
    for t in (1.0, 1.5, 2.0, 2.5, 3.0):
        assert fv.add(_lk(t, "UNKNOWN", out=True)) is None
    fv = FirmVerdict()
    for t in (1.0, 1.5):
        assert fv.add(_lk(t, "DEGRADED", "dashpot_leak")) is None
    assert fv.add(_lk(2.0, "DEGRADED", "dashpot_leak")) is not None


def test_looks_are_due_every_step_from_the_first_until_the_last() -> None:
    fv = FirmVerdict(step_s=0.5, first_s=1.0, last_s=3.0)
    assert not fv.due(1.0 + FILTER_EDGE_S - 0.01) and fv.due(1.0 + FILTER_EDGE_S)
    fv.add(_lk(1.0, "HEALTHY"))
    assert not fv.due(1.4 + FILTER_EDGE_S) and fv.due(1.5 + FILTER_EDGE_S)
    fv.add(_lk(3.0, "HEALTHY"))
    assert not fv.due(30.0)  # looked long enough: the end-of-test verdict decides


BASELINE = model_baseline(PARAMS)
"""One baseline for the replays compared (a baseline made again may carry another creation time: another look)."""


def _replay_counting(monkeypatch: pytest.MonkeyPatch, r: Recording, frame: np.ndarray) -> tuple[FirmVerdict, int]:
    """:func:`replay` on ``r`` (frame readings ``frame``), and how many identifications it ran."""
    from pantomon_core.method import early

    calls = []

    def counted(*args: object, **kwargs: object) -> object:
        calls.append(1)
        return identify(*args, **kwargs)

    monkeypatch.setattr(early, "identify", counted)
    assert r.release_s is not None
    rule = replay(r.t_s, frame, r.head_specific_force[:, 2], r.release_s, PARAMS, BASELINE)
    monkeypatch.setattr(early, "identify", identify)
    return rule, len(calls)


def test_a_replay_reuses_the_looks_already_taken_on_the_same_samples(monkeypatch: pytest.MonkeyPatch) -> None:
    """The judge's worker takes a test's looks while it runs; its final judgement's replay of them, on the same
    samples, finds each one taken (no identification) and decides exactly as a replay that took them all; one
    sample changed is another look, taken afresh from there."""
    from pantomon_core.method import early

    r = _test("dashpot_leak=0.9", seed=4)
    frame = r.frame_specific_force[:, 2]
    early.forget_looks()
    fresh, fresh_calls = _replay_counting(monkeypatch, r, frame)
    assert fresh.firm is not None and fresh_calls >= len(fresh.looks) >= 3
    again, again_calls = _replay_counting(monkeypatch, r, frame)
    assert again_calls == 0
    assert again.looks == fresh.looks and again.firm == fresh.firm
    assert r.release_s is not None
    changed = frame.copy()
    k = int(np.searchsorted(r.t_s, r.release_s + fresh.looks[1].after_release_s - 0.2))
    changed[k] += 1e-6  # within the second look's window: the first look stands, the others are taken again
    other, other_calls = _replay_counting(monkeypatch, r, changed)
    assert 1 <= other_calls <= fresh_calls - 1
    assert other.looks[0] == fresh.looks[0] and other.looks[1] != fresh.looks[1]
    early.forget_looks()
    for w in np.arange(1, early.LOOKS_KEPT + 10):  # the memory of looks is bounded
        early._LOOKS[bytes([w % 256, w // 256])] = fresh.looks[0]
    look(r.t_s, frame, r.head_specific_force[:, 2], r.release_s, PARAMS, BASELINE, window_s=1.0)
    assert len(early._LOOKS) == early.LOOKS_KEPT
