"""At rest (pantomon_core.rig.rest): the rule on readings of known motion and noise, the exciter's monitor of its
last window, and the judgement of a simulated test whose hold is not at rest (offline and through a bag)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pantomon_core.errors import AnalysisError
from pantomon_core.io.recording_bag import write_recording
from pantomon_core.method.analysis import analyse_signals
from pantomon_core.method.early import early_fit_data
from pantomon_core.method.verdict import Verdict
from pantomon_core.model.faults import apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.plan import TestPlan
from pantomon_core.rig.rest import (
    REST_MOTION_MPS2,
    RestMonitor,
    allowed_motion_mps2,
    hold_refusal,
    motion_mps2,
    noise_std_mps2,
)
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import Recording, SimulationConfig, simulate_test

RATE = 1000.0
TOPICS = {"frame": "/pantograph/accel/frame", "head": "/pantograph/accel/head"}


def _reading(seconds: float, swing_pp: float, noise: float, freq_hz: float = 7.0, rate: float = RATE,
             seed: int = 1) -> np.ndarray:
    t = np.arange(round(seconds * rate)) / rate
    rng = np.random.default_rng(seed)
    return 9.81 + 0.5 * swing_pp * np.sin(2 * np.pi * freq_hz * t + 0.3) + noise * rng.standard_normal(t.shape)


def test_a_quiet_reading_is_at_rest_and_a_swing_is_measured_peak_to_peak() -> None:
    quiet = _reading(2.0, 0.0, 0.02)
    assert noise_std_mps2(quiet) == pytest.approx(0.02, rel=0.1)
    assert motion_mps2(quiet, RATE) < 0.035  # the noise averaged over 20 ms: about 5 x 0.02 / sqrt(20)
    assert allowed_motion_mps2(quiet, RATE) == REST_MOTION_MPS2
    swinging = _reading(2.0, 1.0, 0.02)
    # a 7 Hz swing of 1 m/s^2 peak to peak through 20 ms means: sinc(0.14) = 0.968 of it
    assert motion_mps2(swinging, RATE) == pytest.approx(0.968, abs=0.03)
    assert noise_std_mps2(swinging) == pytest.approx(0.02, rel=0.15)  # the second differences barely see the swing
    assert hold_refusal(quiet, quiet, RATE) is None
    why = hold_refusal(quiet, swinging, RATE)
    assert why is not None and "the head accelerometer moved 0.9" in why and "at most 0.1)" in why


def test_a_noisy_sensor_is_allowed_its_own_spread_but_no_swing() -> None:
    noisy = _reading(2.0, 0.0, 0.3, rate=100.0)  # 100 Hz, 0.3 m/s^2: 20 ms means of 2 samples spread ~1.1
    allowed = allowed_motion_mps2(noisy, 100.0)
    assert allowed == pytest.approx(8 * 0.3 / np.sqrt(2), rel=0.15)
    assert motion_mps2(noisy, 100.0) < allowed
    assert motion_mps2(noisy + _reading(2.0, 4.0, 0.0, rate=100.0) - 9.81, 100.0) > allowed


def test_the_monitor_needs_its_whole_window_then_refuses_a_swing_naming_it() -> None:
    monitor = RestMonitor(window_s=2.0)
    quiet = np.column_stack([_reading(3.0, 0.0, 0.02, seed=s) for s in (1, 2, 3)])
    swinging = quiet.copy()
    swinging[:, 2] += _reading(3.0, 2.0, 0.0) - 9.81
    t = np.arange(3000) / RATE
    monitor.feed("frame", t[:500], quiet[:500])
    monitor.feed("head", t[:500], quiet[:500])
    early = monitor.refusal(TOPICS)
    assert early is not None and early.startswith("refused: no accelerometer data yet over the whole rest window")
    for lo in range(500, 3000, 100):  # blocks as a node takes them; only the last 2 s count
        monitor.feed("frame", t[lo:lo + 100], quiet[lo:lo + 100])
        monitor.feed("head", t[lo:lo + 100], swinging[lo:lo + 100])
    why = monitor.refusal(TOPICS)
    assert why is not None
    assert why.startswith("refused: the pantograph is not at rest: /pantograph/accel/head moved 1.9")
    assert "over 2 s" in why
    for lo in range(3000, 5100, 100):  # 2.1 s more, at rest: the swing has left the window
        tt = np.arange(lo, lo + 100) / RATE
        monitor.feed("frame", tt, quiet[:100])
        monitor.feed("head", tt, quiet[:100])
    assert monitor.refusal(TOPICS) is None
    monitor.released(5.05)  # an abort let the frame go: rest must be shown again after it, the swing not in yet
    why = monitor.refusal(TOPICS)
    assert why is not None and why == ("refused: the pantograph is not at rest yet: no accelerometer data yet over "
                                     "the 2 s (rest.window_s) since the shaker let the frame go 0.049 s ago (an abort)")
    assert RestMonitor(window_s=0.0).refusal(TOPICS) is None  # disabled


def test_after_an_abort_the_frame_is_left_to_settle_however_quiet_its_acceleration() -> None:
    monitor = RestMonitor()  # 2 s window
    quiet = np.tile([0.0, 0.0, 9.81], (100, 1))
    monitor.released(1.0, settle_s=6.0)

    def feed(until_s: float) -> None:
        for lo in range(0, int(until_s * RATE), 100):
            tt = np.arange(lo, lo + 100) / RATE
            monitor.feed("frame", tt, quiet)
            monitor.feed("head", tt, quiet)

    feed(4.0)  # 3 s after the abort, 2 s of it perfectly still: not yet, the frame's slow swing barely shows
    why = monitor.refusal(TOPICS)
    assert why == ("refused: the pantograph is not at rest yet: the shaker let the frame go 3 s ago (an abort), and "
                   "it is left 6 s to settle (the plan's settle_s)")
    feed(6.9)
    assert "left 6 s to settle" in (monitor.refusal(TOPICS) or "")
    feed(7.1)  # settled, and still over the last 2 s
    assert monitor.refusal(TOPICS) is None


class _StillSwinging(TestPlan):
    """A release test started while the pan head still swings (the plant ringing from an earlier release)."""

    def initial_state(self) -> np.ndarray:
        return np.array([0.0, 0.0, 0.0, 0.05])  # the head at 0.05 m/s


def _test(plan_type: type[TestPlan]) -> Recording:
    sensor = AccelerometerModel.with_noise_std(0.02, RATE)
    plan = plan_type(Release(hold_s=3.0), 5.0, 60.0, PantographParams())
    return simulate_test(apply_faults(PantographParams()), plan,
                         SimulationConfig(duration_s=68.0, frame_sensor=sensor, head_sensor=sensor))


@pytest.mark.parametrize("release_known", [True, False])
def test_a_test_whose_hold_is_not_at_rest_is_judged_unknown(release_known: bool) -> None:
    clean, swinging = _test(TestPlan), _test(_StillSwinging)
    for rec, verdict in ((clean, Verdict.HEALTHY), (swinging, Verdict.UNKNOWN)):
        release = rec.release_s if release_known else None
        result = analyse_signals(rec.t_s, rec.frame_specific_force[:, 2], rec.head_specific_force[:, 2],
                                 release_time_s=release)
        assert result.verdict == verdict, result.reason
    assert result.reason.startswith("the pantograph was not at rest in the hold before the release (the head "
                                    "accelerometer moved 1.4"), result.reason
    # the live judge's looks refuse the same hold
    with pytest.raises(AnalysisError, match="not at rest in the hold"):
        early_fit_data(swinging.t_s, swinging.frame_specific_force[:, 2], swinging.head_specific_force[:, 2],
                       float(swinging.release_s), window_s=5.0)


def test_pantomon_analyse_of_a_bag_whose_hold_is_not_at_rest(tmp_path: Path) -> None:
    bag = write_recording(_test(_StillSwinging), tmp_path / "swinging")
    out = subprocess.run([sys.executable, "-m", "pantomon_cli.main", "analyse", str(bag), "--json"],
                         capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["verdict"] == "UNKNOWN"
    assert "not at rest in the hold before the release" in result["reason"]
