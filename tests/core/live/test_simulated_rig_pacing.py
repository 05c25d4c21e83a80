"""pantomon_core.live.simulated_rig: an idle simulated rig keeps real time, a commanded one runs at its time scale."""

from __future__ import annotations

from pantomon_core.live.simulated_rig import IDLE_AFTER_S, IDLE_TIME_SCALE, Pacing, SimulatedRig
from pantomon_core.model.faults import apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.commands import command_dims
from pantomon_core.rig.shaker import SAFE_COMMAND, ShakerCommand, ShakerLimits, ShakerMode
from pantomon_core.rig.simulation import SimulationConfig

BLOCK_HZ = 20.0
TIME_SCALE = 10.0
TOLERANCE_S = 2.5 / BLOCK_HZ  # a block or two at each change of pace


class FakeClock:
    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


def _rig(clock: FakeClock, time_scale: float = TIME_SCALE) -> SimulatedRig:
    config = SimulationConfig(rate_hz=200.0, duration_s=3600.0, oversample=2)
    pacing = Pacing(block_hz=BLOCK_HZ, publish_clock=True, time_scale=time_scale, lockstep=False,
                    command_timeout_s=60.0)
    return SimulatedRig(apply_faults(PantographParams()), config, ShakerLimits(), pacing, origin_ns=0, clock=clock)


def _simulated_s(rig: SimulatedRig, clock: FakeClock, real_s: float, tick_s: float = 0.005) -> float:
    """Simulated seconds the rig advances in ``real_s`` of real time, stepped every ``tick_s``."""
    before = rig.sim_now_ns()
    for _ in range(round(real_s / tick_s)):
        clock.now_s += tick_s
        rig.step(0)
    return (rig.sim_now_ns() - before) * 1e-9


def _command(rig: SimulatedRig, cmd: ShakerCommand, stamp_ns: int) -> None:
    notice = rig.receive(list(cmd.as_array()), command_dims(stamp_ns), 0)
    assert notice is None or notice.level == "info", notice  # taken, not refused


def test_an_idle_rig_keeps_real_time_and_a_commanded_one_its_time_scale() -> None:
    clock = FakeClock()
    rig = _rig(clock)
    assert rig.idle()
    assert abs(_simulated_s(rig, clock, 2.0) - 2.0 * IDLE_TIME_SCALE) <= TOLERANCE_S  # never commanded: idle
    # a test's first command engages the shaker: at once at the time scale
    _command(rig, ShakerCommand(ShakerMode.POSITION, 0.0, 0.0, 0.0), rig.sim_now_ns())
    assert not rig.idle()
    assert abs(_simulated_s(rig, clock, 0.5) - 0.5 * TIME_SCALE) <= TOLERANCE_S
    # released: still fast while commands come, then idle IDLE_AFTER_S (simulated) after the last of them
    _command(rig, SAFE_COMMAND, rig.sim_now_ns())
    released_at_s = rig.sim_now_ns() * 1e-9
    fast = _simulated_s(rig, clock, 0.9 * IDLE_AFTER_S / TIME_SCALE)
    assert abs(fast - 0.9 * IDLE_AFTER_S) <= TOLERANCE_S and not rig.idle()
    _simulated_s(rig, clock, 0.2 * IDLE_AFTER_S / TIME_SCALE)
    assert rig.idle() and rig.sim_now_ns() * 1e-9 - released_at_s >= IDLE_AFTER_S
    assert abs(_simulated_s(rig, clock, 1.0) - 1.0 * IDLE_TIME_SCALE) <= TOLERANCE_S


def test_a_rig_slower_than_real_time_stays_so_when_idle() -> None:
    clock = FakeClock()
    rig = _rig(clock, time_scale=0.5)
    assert rig.idle() and rig.time_scale() == 0.5
    assert abs(_simulated_s(rig, clock, 2.0) - 1.0) <= TOLERANCE_S
