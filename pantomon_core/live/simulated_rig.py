"""The simulated rig as the plant-simulator node runs it, ROS-free: the plant and its accelerometers advanced
block by block, the shaker commands applied at their stamps, and the pacing against a steady clock passed in.

Time: with ``publish_clock`` the simulated rig is the graph's clock (the node publishes it on ``/clock``) and runs
up to ``time_scale`` times faster than real time; otherwise it follows the node's clock (``node_now_ns``).
Commands take effect at their stamps (:class:`~pantomon_core.rig.commands.CommandSchedule`); with ``lockstep``
(and ``publish_clock``) the rig does not simulate past the commands it has while the shaker is engaged: it waits
for them (at most ``lockstep_timeout_s`` of real time, then goes on as a real plant would), so a busy machine slows
the simulated rig down instead of changing its motion. No command for ``command_timeout_s`` (simulated time):
the shaker is taken to be in its safe state (released).

Idle, the simulated rig keeps real time: with ``publish_clock``, once the shaker is released and no command has come
(or is queued) for :data:`IDLE_AFTER_S` of simulated time, it runs at :data:`IDLE_TIME_SCALE` (at most
``time_scale``), and at ``time_scale`` again from the next command on (a test's first command engages the shaker
at once). Between tests there is nothing to hurry, and a rig at ten times real time would make every node receive
ten times the samples for nothing, on the cores a test's judgement or a node's start-up needs.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import ParameterError
from pantomon_core.live.watchdog import Notice
from pantomon_core.model.faults import Fault, PlantModel, apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.accelerometer import SensorClock
from pantomon_core.rig.commands import CommandSchedule, parse_command
from pantomon_core.rig.plant import LinearPlant
from pantomon_core.rig.shaker import RIG_HEAD_OFFSET, ShakerLimits, head_hold_gain
from pantomon_core.rig.simulation import RigSimulator, SimulationConfig
from pantomon_core.typing import FloatArray

Clock = Callable[[], float]
IDLE_TIME_SCALE = 1.0
"""Simulated seconds per real second of an idle rig (at most ``time_scale``; see the module docstring)."""
IDLE_AFTER_S = 2.0
"""The rig is idle this long (simulated) after the last command activity with the shaker released, s."""
MAX_BLOCKS_PER_STEP = 2
"""Blocks simulated between two looks at the commands received: a burst of catching up would otherwise run past
commands on their way (the exciter's lead is a few blocks)."""


@dataclass(frozen=True)
class Pacing:
    """How the simulated rig keeps time (see the module docstring).

    Attributes:
        block_hz: blocks per simulated second (the /clock and publish period), Hz.
        publish_clock: the rig is the graph's clock.
        time_scale: with publish_clock, simulated seconds per real second at most.
        lockstep: with publish_clock, wait for the exciter's commands while the shaker is engaged.
        lockstep_timeout_s: longest such wait, s of real time.
        command_timeout_s: no command for this long (simulated): the shaker is released, s.
    """

    block_hz: float = 100.0
    publish_clock: bool = False
    time_scale: float = 1.0
    lockstep: bool = True
    lockstep_timeout_s: float = 3.0
    command_timeout_s: float = 0.5


@dataclass(frozen=True)
class SampleBlock:
    """Accelerometer samples completed in one block: stamps (ns, the rig's clock) and readings (k, 3) of each;
    ``head_stamps_ns``: the head's own stamps when each accelerometer has its own clock (``stamps_ns`` then the
    frame's), else None (both on ``stamps_ns``)."""

    stamps_ns: npt.NDArray[np.int64]
    frame: FloatArray
    head: FloatArray
    head_stamps_ns: npt.NDArray[np.int64] | None = None

    def stamps_of(self, channel: str) -> npt.NDArray[np.int64]:
        """The stamps of ``frame`` or ``head``."""
        return self.head_stamps_ns if channel == "head" and self.head_stamps_ns is not None else self.stamps_ns


def own_clocks(frame: SensorClock, head: SensorClock) -> tuple[SensorClock | None, SensorClock | None]:
    """The accelerometers' clocks for :class:`~pantomon_core.rig.simulation.SimulationConfig`: both None (the two
    sample together at the rig's rate) when neither says anything else than that."""
    if frame == SensorClock() and head == SensorClock():
        return None, None
    return frame, head


def plant_with_faults(params: PantographParams, faults: Sequence[str]) -> PlantModel:
    """The live rig's plant with its faults (``KIND=SEVERITY``); nonlinear ones are refused: the block-by-block
    simulation is linear (the nonlinear integrator needs the whole test up front: ``pantomon simulate``)."""
    plant = apply_faults(params, [Fault.parse(f) for f in faults])
    if not plant.is_linear:
        raise ParameterError(
            f"faults {', '.join(str(f) for f in plant.faults)}: nonlinear faults (hinge_friction, head_free_play) "
            "are not simulated live (the nonlinear integrator needs the whole excitation up front); simulate them "
            "offline with `pantomon simulate`")
    return plant


class SimulatedRig:
    """See the module docstring. ``origin_ns``: the rig's clock at its start (with publish_clock); ``clock``:
    seconds, steady. ``head_offset``: where the simulated head holder keeps the pan head while the shaker holds the
    frame, as a fraction of the frame's offset (1: no holder, the head follows the frame as on the rig; 0: the
    paper's test, the head at its equilibrium; :func:`~pantomon_core.rig.shaker.head_hold_gain`). The exciter's
    release test must name the same (``excitation.options: [head_offset=0]``) for its hold command to put the frame
    exactly at the preload against the stretched head spring."""

    def __init__(self, plant: PlantModel, config: SimulationConfig, limits: ShakerLimits, pacing: Pacing,
                 origin_ns: int | None = None, clock: Clock = time.monotonic, head_offset: float = RIG_HEAD_OFFSET
                 ) -> None:
        self.config = config
        self.limits = limits
        self.pacing = pacing
        self.clock = clock
        self.head_offset = head_offset
        self.sim = RigSimulator(plant, config, head_gain=self._head_gain(plant))
        self.internal_hz = config.rate_hz * config.oversample
        self.block_inputs = max(1, round(self.internal_hz / pacing.block_hz))
        self.schedule = CommandSchedule(round(pacing.command_timeout_s * 1e9))
        self.origin_ns = origin_ns if pacing.publish_clock else None
        self.inputs_done = 0     # internal samples simulated
        self.samples_out = 0     # accelerometer samples completed
        self.blocks_done = 0
        self.commands_received = 0
        self.commands_refused = 0
        self.lockstep_waits = 0
        self.lockstep_giveups = 0
        self.safety_releases = 0   # the command timeout released an engaged shaker
        self.longest_wait_s = 0.0
        self._waiting_since: float | None = None
        self._lagging = False
        self._sched_t0 = clock()
        self._sched_blocks = 0
        self._scale = self.time_scale()

    @property
    def plant(self) -> PlantModel:
        return self.sim.plant

    def _head_gain(self, plant: PlantModel) -> float | None:
        p = plant.params
        return head_hold_gain(self.head_offset, p.k_p, p.k_s, self.config.coupling)

    def swap_plant(self, plant: PlantModel) -> None:
        """New parameters from the current state on (the accelerometers' filters keep their history)."""
        old = self.sim.linear
        if old is None:
            raise ParameterError("plants with nonlinear faults are not simulated live: the plant cannot be swapped")
        self.sim.plant = plant
        self.sim.linear = LinearPlant(plant.params, self.sim.dt_internal_s, self.config.coupling, old.state,
                                      self._head_gain(plant))

    def sim_now_ns(self) -> int:
        """The rig's time reached (the end of the last block), ns."""
        origin = self.origin_ns or 0
        return origin + round(self.inputs_done * 1e9 / self.internal_hz)

    # --- commands ------------------------------------------------------------------------------------
    def receive(self, data: Sequence[float], dims: Sequence[tuple[str, int, int]], node_now_ns: int
                ) -> Notice | None:
        """A shaker command ``[mode, position, velocity, effort]`` with its layout; refused (counted, a warning) when
        malformed or beyond the limits."""
        self.commands_received += 1
        try:
            cmd, stamp = parse_command(data, dims, self.limits)
            was_timed_out = self.schedule.timed_out
            self.schedule.receive(cmd, stamp, self._now_for_commands(node_now_ns))
        except (ValueError, TypeError) as exc:
            self.commands_refused += 1
            return Notice("warning", f"refused shaker command ({self.commands_refused} so far): {exc}")
        self._lagging = False
        return Notice("info", "receiving shaker commands") if was_timed_out else None

    def _now_for_commands(self, node_now_ns: int) -> int:
        return node_now_ns if self.origin_ns is None else self.sim_now_ns()

    # --- the simulation ------------------------------------------------------------------------------
    def idle(self) -> bool:
        """The shaker is released and no command has come or is queued for :data:`IDLE_AFTER_S` (simulated)."""
        last = self.schedule.last_activity_ns
        return not self.schedule.engaged() and (last is None or self.sim_now_ns() - last >= IDLE_AFTER_S * 1e9)

    def time_scale(self) -> float:
        """Simulated seconds per real second now, at most (with publish_clock)."""
        scale = self.pacing.time_scale
        return min(scale, IDLE_TIME_SCALE) if self.idle() else scale

    def blocks_due(self, node_now_ns: int) -> int:
        """How many blocks the rig is behind its clock."""
        if self.pacing.publish_clock:
            scale = self.time_scale()
            if scale != self._scale:  # from now on at the new pace (nothing owed at the old one is caught up)
                self._sched_t0, self._sched_blocks, self._scale = self.clock(), self.blocks_done, scale
            due = self._sched_blocks + math.floor((self.clock() - self._sched_t0) * scale * self.pacing.block_hz)
            return min(due - self.blocks_done, MAX_BLOCKS_PER_STEP)
        if self.origin_ns is None:
            self.origin_ns = node_now_ns
        target = math.floor((node_now_ns - self.origin_ns) * 1e-9 * self.internal_hz)
        n = target - self.inputs_done
        return min(n // self.block_inputs, 10) if n >= self.block_inputs else 0

    def must_wait(self) -> Notice | bool:
        """Lockstep: the shaker is engaged and the commands received do not cover the next block (True: wait; a
        Notice: waited too long, going on)."""
        if not (self.pacing.publish_clock and self.pacing.lockstep) or self._lagging or not self.schedule.engaged():
            self._waiting_since = None
            return False
        latest = self.schedule.latest_stamp_ns
        block_end = self.sim_now_ns() + round(self.block_inputs * 1e9 / self.internal_hz)
        if latest is not None and latest >= block_end:
            self._waiting_since = None
            return False
        now = self.clock()
        if self._waiting_since is None:
            self._waiting_since = now
            self.lockstep_waits += 1
        waited = now - self._waiting_since
        self.longest_wait_s = max(self.longest_wait_s, waited)
        if waited < self.pacing.lockstep_timeout_s:
            return True
        self._lagging = True
        self._waiting_since = None
        self.lockstep_giveups += 1
        return Notice("warning", f"no shaker command covering the next block for {self.pacing.lockstep_timeout_s:g} s "
                                 "of real time: going on without (the command timeout releases the shaker)")

    def step(self, node_now_ns: int) -> tuple[list[SampleBlock], list[Notice]]:
        """Simulate the blocks due now (none while lockstep waits): their samples, and what to log."""
        blocks: list[SampleBlock] = []
        notices: list[Notice] = []
        for _ in range(max(0, self.blocks_due(node_now_ns))):
            wait = self.must_wait()
            if isinstance(wait, Notice):
                notices.append(wait)
            elif wait:
                # re-base the schedule: the time spent waiting is not caught up afterwards
                self._sched_t0 = self.clock()
                self._sched_blocks = self.blocks_done
                break
            engaged, last = self.schedule.engaged(), self.schedule.last_activity_ns
            block, released = self._advance_block()
            if released:
                self.safety_releases += 1
                origin = self.origin_ns or 0
                state = "engaged" if engaged else "not engaged"
                now_s = (self.sim_now_ns() - origin) * 1e-9
                notices.append(Notice("warning", f"no shaker command for {self.pacing.command_timeout_s:g} s: shaker "
                                                 f"released (safe state) at {now_s:.3f} s; last command activity "
                                                 f"{((last or origin) - origin) * 1e-9:.3f} s, shaker {state}, "
                                                 f"lagging {self._lagging}"))
            blocks.append(block)
        return blocks, notices

    def _advance_block(self) -> tuple[SampleBlock, bool]:
        n = self.block_inputs
        t0 = self.sim_now_ns()
        inputs = self.schedule.block(t0, 1e9 / self.internal_hz, n)
        _, _, frame, head = self.sim.advance(inputs.modes, inputs.inputs)
        self.inputs_done += n
        self.blocks_done += 1
        k = frame.shape[0]
        origin = self.origin_ns or 0
        clocked = self.sim.last_clocked
        if clocked is not None:  # each accelerometer on its own clock: its own stamps (s from the rig's start)
            self.samples_out += k
            return SampleBlock(origin + np.round(clocked.frame_t_s * 1e9).astype(np.int64), frame, head,
                               origin + np.round(clocked.head_t_s * 1e9).astype(np.int64)), inputs.timed_out
        stamps = origin + np.round((self.samples_out + np.arange(k)) * (1e9 / self.config.rate_hz)).astype(np.int64)
        self.samples_out += k
        return SampleBlock(stamps, frame, head), inputs.timed_out


__all__ = ["IDLE_AFTER_S", "IDLE_TIME_SCALE", "Pacing", "SampleBlock", "SimulatedRig", "own_clocks",
           "plant_with_faults"]
