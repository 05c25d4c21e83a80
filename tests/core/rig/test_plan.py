"""A test plan running on the live rig: the stamped commands the exciter sends and the events it publishes."""

from __future__ import annotations

import numpy as np

from pantomon_core.rig.commands import ShakerMode
from pantomon_core.rig.plan import RELEASED_COMMAND_RATE_HZ, TestPlan, TestRun
from pantomon_core.rig.shaker import Release

T0 = 10_000_000_000  # ns


def _run() -> TestRun:
    # 1 s approach, 0.5 s hold at 20 mm, 3 s of response
    return TestRun("t", TestPlan(Release(0.02, 0.5), approach_s=1.0, response_s=3.0), T0, command_rate_hz=200.0)


def test_engaged_commands_on_the_grid_and_the_release_at_its_instant() -> None:
    run = _run()
    sent = run.commands_until(T0 + round(1.5e9))
    stamps = np.array([s for s, _ in sent])
    assert stamps[0] == T0
    engaged = [s for s, c in sent if c.mode != ShakerMode.RELEASED]
    assert np.allclose(np.diff(engaged), 5e6)  # 200 Hz while the shaker holds the frame
    assert len(engaged) == 300  # 0 .. 1.495 s
    release = [(s, c) for s, c in sent if c.mode == ShakerMode.RELEASED]
    assert [s for s, _ in release] == [T0 + 1_500_000_000]
    assert run.release_ns == T0 + 1_500_000_000
    # the preload is held from the end of the approach (the set point includes the servo coupling's deflection
    # under the frame's spring force, microns)
    hold = [c for s, c in sent if T0 + 1_000_000_000 <= s < T0 + 1_500_000_000]
    assert all(c.mode == ShakerMode.POSITION and c.velocity_mps == 0.0 for c in hold)
    positions = [c.position_m for c in hold]
    assert max(positions) - min(positions) < 1e-12 and abs(positions[0] - 0.02) < 1e-5


def test_released_shaker_gets_a_command_at_the_low_rate_only() -> None:
    run = _run()
    run.commands_until(T0 + round(1.5e9))
    after = run.commands_until(T0 + round(4.5e9))
    assert all(c.mode == ShakerMode.RELEASED for _, c in after)
    gaps = np.diff([s for s, _ in after])
    assert np.allclose(gaps, 1e9 / RELEASED_COMMAND_RATE_HZ)
    assert after[-1][0] <= run.end_ns
    assert run.commands_until(T0 + round(9e9)) == []  # nothing beyond the end


def test_events_release_then_end_once_each() -> None:
    run = _run()
    assert run.events_due(T0 + 1_000_000_000) == []
    assert run.events_due(T0 + 1_600_000_000) == [("release", T0 + 1_500_000_000)]
    assert run.events_due(T0 + 2_000_000_000) == []
    assert run.events_due(run.end_ns) == [("end", T0 + 4_500_000_000)]
    assert run.ended and run.events_due(run.end_ns + 1) == []
