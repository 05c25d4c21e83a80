"""Shaker commands between the exciter and the shaker (a ros2_control controller, or the simulated plant),
ROS-free (unit-tested without rclpy).

The command is ``std_msgs/Float64MultiArray`` ``data = [mode, position, velocity, effort]`` on
``/shaker_controller/commands``, the input of a ros2_control ``MultiInterfaceForwardCommandController``
(mode 0 released, 1 position, 2 force; SI units). The exciter also says *when* each command applies: a second
layout dimension labelled ``stamp_ns=<ROS time in ns>`` (size 1). Controllers read ``data`` only, so a real
driver applies each command on receipt as before; the simulated plant honours the stamp: it queues commands
and applies each at its instant (position commands moving on with their velocity until the next), so the
motion does not depend on when messages arrive, and the exciter sends them ``command_lead_s`` ahead. A
command without a stamp (an abort, another sender) applies at once and drops whatever was queued.
"""

from __future__ import annotations

import bisect
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import ParameterError
from pantomon_core.rig.shaker import SAFE_COMMAND, ShakerCommand, ShakerLimits, ShakerMode
from pantomon_core.typing import FloatArray

STAMP_LABEL = "stamp_ns="
MAX_LEAD_NS = 60 * 1_000_000_000
"""A command stamped further ahead than this is refused (a clock mix-up, not a plan)."""
QUARANTINE_S = 0.5
"""After an unstamped command (an abort), stamped commands are ignored for this long (steady clock): those
still in flight were planned before the abort and must not re-engage the shaker."""


def command_dims(stamp_ns: int | None) -> list[tuple[str, int, int]]:
    """Layout dimensions ``(label, size, stride)`` of a command message."""
    dims = [("mode,position,velocity,effort", 4, 4)]
    if stamp_ns is not None:
        dims.append((f"{STAMP_LABEL}{int(stamp_ns)}", 1, 1))
    return dims


def parse_command(data: Sequence[float], dims: Sequence[tuple[str, int, int]] = (),
                  limits: ShakerLimits | None = None) -> tuple[ShakerCommand, int | None]:
    """A command and its stamp (ns, or None) from a message; anything malformed or beyond ``limits`` is
    refused with :class:`ParameterError` (never clipped)."""
    if len(data) != 4:
        raise ParameterError(f"shaker command must have 4 values [mode, position, velocity, effort], got {len(data)}")
    values = [float(x) for x in data]
    if not all(math.isfinite(v) for v in values):
        raise ParameterError(f"shaker command has a non-finite value: {values}")
    mode = values[0]
    if mode not in (0.0, 1.0, 2.0):
        raise ParameterError(f"shaker command mode must be 0 (released), 1 (position) or 2 (force), got {mode:g}")
    cmd = ShakerCommand(ShakerMode(int(mode)), values[1], values[2], values[3])
    if limits is not None:
        check_command(cmd, limits)
    stamp = None
    for label, _size, _stride in dims:
        if label.startswith(STAMP_LABEL):
            try:
                stamp = int(label[len(STAMP_LABEL):])
            except ValueError as exc:
                raise ParameterError(f"shaker command stamp {label!r} is not an integer") from exc
    return cmd, stamp


def check_command(cmd: ShakerCommand, limits: ShakerLimits) -> None:
    """Refuse a command beyond the shaker's stroke, velocity or force."""
    if cmd.mode == ShakerMode.POSITION:
        if abs(cmd.position_m) > limits.stroke_m:
            raise ParameterError(f"shaker command position {cmd.position_m:.4g} m is beyond the stroke "
                                 f"{limits.stroke_m:.4g} m: refused")
        if abs(cmd.velocity_mps) > limits.velocity_mps:
            raise ParameterError(f"shaker command velocity {cmd.velocity_mps:.4g} m/s is beyond the limit "
                                 f"{limits.velocity_mps:.4g} m/s: refused")
    if cmd.mode == ShakerMode.FORCE and abs(cmd.force_n) > limits.force_n:
        raise ParameterError(f"shaker command force {cmd.force_n:.4g} N is beyond the limit {limits.force_n:.4g} N: "
                             "refused")


@dataclass(frozen=True)
class Block:
    """The plant inputs of a block of internal samples: modes (n,) and ``(u, u_dot, f)`` (n, 3)."""

    modes: npt.NDArray[np.int8]
    inputs: FloatArray
    timed_out: bool


class CommandSchedule:
    """Stamped shaker commands, applied at their instants; see the module docstring.

    Times are ns on the plant's clock. ``timeout_ns``: with no command received and none queued for this
    long, the shaker is in its safe state (released).
    """

    def __init__(self, timeout_ns: int) -> None:
        self.timeout_ns = int(timeout_ns)
        self._stamps: list[int] = []
        self._cmds: list[ShakerCommand] = []
        self._engaged_queued = 0  # how many of _cmds hold or push the frame
        self.current: ShakerCommand = SAFE_COMMAND
        self.current_ns = 0
        self.last_activity_ns: int | None = None  # latest receipt or queued stamp
        self.late = 0
        self.quarantined = 0
        self.timed_out = True  # released by the timeout (or never commanded), until the next command
        self._quarantine_until = -math.inf

    @property
    def latest_stamp_ns(self) -> int | None:
        return self._stamps[-1] if self._stamps else (self.current_ns if self.last_activity_ns is not None else None)

    def receive(self, cmd: ShakerCommand, stamp_ns: int | None, now_ns: int, steady_s: float | None = None) -> None:
        """A command received at ``now_ns`` (the plant's time reached; ``steady_s``: the steady clock)."""
        steady = time.monotonic() if steady_s is None else steady_s
        if stamp_ns is not None and steady < self._quarantine_until:
            self.quarantined += 1
            return
        if stamp_ns is None:
            self._quarantine_until = steady + QUARANTINE_S
        if stamp_ns is not None and stamp_ns - now_ns > MAX_LEAD_NS:
            raise ParameterError(f"shaker command stamped {(stamp_ns - now_ns) * 1e-9:.1f} s ahead: refused")
        if stamp_ns is None or stamp_ns <= now_ns:
            if stamp_ns is not None:
                self.late += 1
            if stamp_ns is None:  # applies at once and replaces any plan
                self._drop_first(len(self._cmds))
                self.current, self.current_ns = cmd, now_ns
            else:  # a late stamped command: what was queued before it is stale; it moves on from its stamp
                self._drop_first(bisect.bisect_right(self._stamps, now_ns))
                if stamp_ns >= self.current_ns:
                    self.current, self.current_ns = cmd, stamp_ns
        else:
            k = bisect.bisect_right(self._stamps, stamp_ns)
            # a stamp equal to a queued one replaces it (the later message wins)
            if k and self._stamps[k - 1] == stamp_ns:
                self._engaged_queued += _holds(cmd) - _holds(self._cmds[k - 1])
                self._cmds[k - 1] = cmd
            else:
                self._stamps.insert(k, stamp_ns)
                self._cmds.insert(k, cmd)
                self._engaged_queued += _holds(cmd)
        activity = max(now_ns, stamp_ns or now_ns)
        self.last_activity_ns = activity if self.last_activity_ns is None else max(self.last_activity_ns, activity)
        self.timed_out = False

    def engaged(self) -> bool:
        """The shaker holds or pushes the frame, or a command queued will."""
        return self.current.mode != ShakerMode.RELEASED or self._engaged_queued > 0

    def _drop_first(self, k: int) -> None:
        """Forget the first ``k`` queued commands."""
        if k:
            self._engaged_queued -= sum(_holds(c) for c in self._cmds[:k])
            del self._stamps[:k]
            del self._cmds[:k]

    def block(self, t0_ns: int, dt_ns: float, n: int) -> Block:
        """Inputs for ``n`` internal samples from ``t0_ns`` every ``dt_ns``; commands take effect at their
        stamps; a position command moves on with its velocity until the next one."""
        times = t0_ns + np.arange(n) * dt_ns
        end_ns = t0_ns + n * dt_ns
        # the commands that take effect inside the block
        k = bisect.bisect_right(self._stamps, math.floor(end_ns - 1))
        stamps = [self.current_ns, *self._stamps[:k]]
        cmds = [self.current, *self._cmds[:k]]
        if k:
            self.current, self.current_ns = cmds[-1], stamps[-1]
            self._drop_first(k)
        idx = np.searchsorted(np.asarray(stamps[1:], float), times, side="right") if k else np.zeros(n, int)
        modes = np.array([int(c.mode) for c in cmds], np.int8)[idx]
        table = np.array([[c.position_m, c.velocity_mps, c.force_n] for c in cmds])
        t_cmd = np.asarray(stamps, float)[idx]
        inputs = table[idx].copy()
        pos = modes == int(ShakerMode.POSITION)
        inputs[pos, 0] += inputs[pos, 1] * (times[pos] - t_cmd[pos]) * 1e-9
        timed_out = False
        if self.last_activity_ns is not None:
            # the timeout is the shaker's safety: it acts where the shaker would hold or push the frame (released,
            # there is nothing to make safe)
            dead = (times > self.last_activity_ns + self.timeout_ns) & (modes != int(ShakerMode.RELEASED))
            if dead.any():
                modes[dead] = int(ShakerMode.RELEASED)
                inputs[dead] = 0.0
                timed_out = not self.timed_out
                self.timed_out = True
                self.current, self.current_ns = SAFE_COMMAND, int(end_ns)
                self._drop_first(len(self._cmds))
        elif self.timed_out:
            modes[:] = int(ShakerMode.RELEASED)
            inputs[:] = 0.0
        return Block(modes, inputs, timed_out)


def _holds(cmd: ShakerCommand) -> int:
    """1 when the command holds or pushes the frame, else 0."""
    return int(cmd.mode != ShakerMode.RELEASED)
