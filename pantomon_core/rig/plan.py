"""Test plans: what the shaker does in a test, from the frame at rest to the end of the recorded response, and
the checks that refuse a plan beyond the shaker's limits before any motion. The same plan runs on the live rig
(the exciter node: :class:`TestRun` says which command to send when) and in ``pantomon simulate``.

A release test starts from the frame at rest at its equilibrium: the shaker first brings it to the preload along
a smooth approach of ``approach_s`` seconds, a polynomial smoothstep whose first five derivatives vanish at both
ends (order 11), so that the pan head, undamped on its springs while the shaker holds the frame, is left at rest
(oscillating by less than 1e-5 of the preload after 5 s: its natural frequency is 2.3 Hz); then it holds the
frame for the profile's ``hold_s`` and releases it. With ``approach_s = 0`` the test starts at the preload, held
(a recording started after the approach).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from math import comb

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import ShakerLimitError
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.plant import LinearPlant
from pantomon_core.rig.shaker import (
    CommandSeries,
    Excitation,
    Release,
    ShakerCommand,
    ShakerCoupling,
    ShakerLimits,
    ShakerMode,
    head_hold_gain,
)

FloatArray = npt.NDArray[np.float64]

SMOOTHSTEP_ORDER = 5
"""Derivatives of the approach that are zero at both of its ends."""
CHECK_RATE_FLOOR_HZ = 200.0
"""The engaged motion is predicted at 20 times the shaker's bandwidth, and at least at this rate (Hz)."""


def parse_options(items: Sequence[str]) -> dict[str, float]:
    """Excitation options ``NAME=VALUE`` (numbers), as the exciter's ``excitation.options`` and ``pantomon simulate
    --set`` give them."""
    out: dict[str, float] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ShakerLimitError(f"excitation option {item!r}: expected NAME=VALUE")
        try:
            out[key.strip()] = float(value)
        except ValueError:
            raise ShakerLimitError(f"excitation option {item!r}: {value!r} is not a number") from None
    return out


def _smoothstep_coefficients(n: int) -> list[tuple[int, int]]:
    return [(comb(n + k, k) * comb(2 * n + 1, n - k) * (-1) ** k, n + 1 + k) for k in range(n + 1)]


def smoothstep(s: float, n: int = SMOOTHSTEP_ORDER) -> tuple[float, float]:
    """The order-(2n+1) smoothstep at ``s`` in [0, 1] and its derivative d/ds (0 and 1 outside)."""
    if s <= 0.0:
        return 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0
    if s > 0.5:  # symmetric about (1/2, 1/2): the polynomial is evaluated where it is small (no cancellation)
        value, slope = smoothstep(1.0 - s, n)
        return 1.0 - value, slope
    value = 0.0
    slope = 0.0
    for c, p in _smoothstep_coefficients(n):
        value += c * s ** p
        slope += c * p * s ** (p - 1)
    return value, slope


def smoothstep_peak_slope(n: int = SMOOTHSTEP_ORDER) -> float:
    """max d/ds of the smoothstep (at s = 1/2)."""
    return smoothstep(0.5, n)[1]


def approach_command(target_m: float, tau_s: float, approach_s: float) -> ShakerCommand:
    """Position command of the smooth approach from rest to ``target_m`` at ``tau_s`` in [0, approach_s]."""
    value, slope = smoothstep(tau_s / approach_s)
    return ShakerCommand(ShakerMode.POSITION, target_m * value, target_m * slope / approach_s, 0.0)


@dataclass(frozen=True)
class TestPlan:
    """A shaker test (see the module docstring). Times are s from the test's start.

    Attributes:
        excitation: the profile (its own times count from the end of the approach).
        approach_s: release tests: the smooth approach from rest to the preload; 0: start at the preload.
        response_s: how long the test lasts after the release (release tests) or after the profile's start.
        params: the model the engaged motion is predicted with; coupling: the shaker's position-mode coupling.
        limits: what the shaker can do: a plan beyond them is refused (:meth:`check`), never clipped.
    """

    excitation: Excitation
    approach_s: float = 0.0
    response_s: float = 75.0
    params: PantographParams = field(default_factory=PantographParams)
    coupling: ShakerCoupling = field(default_factory=ShakerCoupling)
    limits: ShakerLimits = field(default_factory=ShakerLimits)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.approach_s) and self.approach_s >= 0):
            raise ShakerLimitError(f"the approach must last a finite, non-negative time, got {self.approach_s!r} s")
        if self.approach_s > 0 and not isinstance(self.excitation, Release):
            raise ShakerLimitError(f"{self.excitation.kind}: only a release test has an approach to a preload")
        if not (np.isfinite(self.response_s) and self.response_s >= 0):
            raise ShakerLimitError(f"the response must last a finite, non-negative time, got {self.response_s!r} s")

    @property
    def duration_s(self) -> float:
        """From the start to the end of the test."""
        return self.approach_s + (self.excitation.release_s or 0.0) + self.response_s

    @property
    def release_s(self) -> float | None:
        """The release instant (release tests), from the start."""
        r = self.excitation.release_s
        return None if r is None else self.approach_s + r

    @property
    def engaged_until_s(self) -> float:
        """When the shaker lets go of the frame for good, from the start."""
        return self.approach_s + self.excitation.active_s

    @property
    def hold_command_m(self) -> float:
        """Release tests: the commanded position that holds the frame at the preload (0 for other profiles)."""
        if isinstance(self.excitation, Release):
            return self.excitation.hold_command_m(self.coupling, self.params.k_p, self.params.k_s)
        return 0.0

    @property
    def head_gain(self) -> float | None:
        """Release tests holding the pan head away from the frame's offset: the simulated head holder's gain
        (:func:`~pantomon_core.rig.shaker.head_hold_gain`); None when the head is free (the rig's test)."""
        if isinstance(self.excitation, Release):
            return head_hold_gain(self.excitation.head_offset, self.params.k_p, self.params.k_s, self.coupling)
        return None

    def initial_state(self) -> FloatArray:
        """The plant's state at the start, ``(x_p, x_s, v_p, v_s)``: at rest at equilibrium before an approach,
        else the profile's own start (a release test held at its preload)."""
        return np.zeros(4) if self.approach_s > 0 else self.excitation.initial_state()

    def engage_command(self) -> ShakerCommand:
        """The command that engages the shaker with the frame at rest before the plan's first command (at rest it
        exerts no force): position 0 before an approach, no force otherwise. A plant that waits for commands while
        engaged (the simulated rig's lockstep) then waits for the plan, however late its first command arrives."""
        if self.approach_s > 0:
            return ShakerCommand(ShakerMode.POSITION, 0.0, 0.0, 0.0)
        return ShakerCommand(ShakerMode.FORCE, 0.0, 0.0, 0.0)

    def command_at(self, tau_s: float) -> ShakerCommand:
        """The command ``tau_s`` after the start."""
        if tau_s < self.approach_s:
            return approach_command(self.hold_command_m, tau_s, self.approach_s)
        return self.excitation.commands(np.array([tau_s - self.approach_s]), self.coupling, self.params.k_p,
                                        self.params.k_s).at(0)

    def commands(self, t_s: FloatArray) -> CommandSeries:
        """The commands at times ``t_s`` from the start (shape (n,)); zero-order hold between them."""
        t = np.asarray(t_s, float)
        series = self.excitation.commands(t - self.approach_s, self.coupling, self.params.k_p, self.params.k_s)
        if self.approach_s > 0:
            for i in np.flatnonzero(t < self.approach_s):
                cmd = approach_command(self.hold_command_m, float(t[i]), self.approach_s)
                series.mode[i] = cmd.mode
                series.position_m[i] = cmd.position_m
                series.velocity_mps[i] = cmd.velocity_mps
                series.force_n[i] = 0.0
        return series

    def check(self) -> None:
        """Refuse, before any motion, a plan that takes the shaker beyond its limits.

        Checks the commanded force, frequency and preload against the limits, the approach's velocity and the
        hold command's stroke, then the frame's predicted motion (stroke, velocity) while the shaker is engaged.

        Raises:
            ShakerLimitError: with the limit and the value that exceeds it.
        """
        limits = self.limits
        exc = self.excitation
        exc.check_commands(limits)
        if isinstance(exc, Release):
            target = self.hold_command_m
            if abs(target) > limits.stroke_m:
                raise ShakerLimitError(f"release: the hold command {abs(target):.4g} m is beyond the shaker's stroke "
                                       f"{limits.stroke_m:.4g} m")
            if self.approach_s > 0:
                v = abs(target) * smoothstep_peak_slope() / self.approach_s
                if v > limits.velocity_mps:
                    raise ShakerLimitError(f"release: the approach to the preload in {self.approach_s:g} s needs "
                                           f"{v:.4g} m/s, beyond the shaker's velocity limit "
                                           f"{limits.velocity_mps:.4g} m/s; approach more slowly")
        until = self.engaged_until_s
        if until > self.duration_s:
            raise ShakerLimitError(f"{exc.kind}: the shaker stays engaged until {until:g} s, beyond the "
                                   f"{self.duration_s:g} s test")
        if until <= 0:
            return
        rate = max(CHECK_RATE_FLOOR_HZ, 20.0 * limits.frequency_hz)
        t = np.arange(0.0, until, 1.0 / rate)
        cmd = self.commands(t)
        states, _ = LinearPlant(self.params, 1.0 / rate, self.coupling, self.initial_state(),
                                self.head_gain).advance(cmd.mode, cmd.inputs())
        engaged = cmd.mode != ShakerMode.RELEASED
        if not engaged.any():
            return
        stroke = float(np.max(np.abs(states[engaged, 0])))
        if stroke > limits.stroke_m:
            raise ShakerLimitError(f"{exc.kind}: predicted frame stroke {stroke:.4g} m is beyond the shaker's stroke "
                                   f"{limits.stroke_m:.4g} m")
        velocity = float(np.max(np.abs(states[engaged, 2])))
        if velocity > limits.velocity_mps:
            raise ShakerLimitError(f"{exc.kind}: predicted frame velocity {velocity:.4g} m/s is beyond the shaker's "
                                   f"velocity limit {limits.velocity_mps:.4g} m/s")

    def describe(self) -> dict[str, float | str]:
        """The plan as a test event's ``excitation``: the profile's kind and options, and the approach."""
        out = self.excitation.describe()
        if self.approach_s > 0:
            out["approach_s"] = self.approach_s
        return out


RELEASED_COMMAND_RATE_HZ = 10.0
"""The rate of the commands while the shaker is released, Hz."""


@dataclass
class TestRun:
    """A plan running on the live rig from ``t0_ns`` (ROS time, ns): which commands to send up to a horizon (on a
    grid of ``command_rate_hz``, and the release at its exact instant) and which events are due.

    Each command is stamped with the instant it applies; the exciter sends them ahead of it by its lead. While the
    shaker is released (after a release: nothing to hold, the plant's command timeout does not act) only every
    command at :data:`RELEASED_COMMAND_RATE_HZ` goes out, a sign of life for the controller.
    """

    test_id: str
    plan: TestPlan
    t0_ns: int
    command_rate_hz: float = 200.0
    next_k: int = 0
    release_sent: bool = False
    release_announced: bool = False
    ended: bool = False
    last_mode: ShakerMode | None = None
    unit_id: str | None = None
    """The pantograph under test (its serial), named in every test event of the run
    (:func:`pantomon_core.io.events.run_event`); None: not named."""

    @property
    def release_ns(self) -> int | None:
        r = self.plan.release_s
        return None if r is None else self.t0_ns + round(r * 1e9)

    @property
    def end_ns(self) -> int:
        return self.t0_ns + round(self.plan.duration_s * 1e9)

    def commands_until(self, horizon_ns: int) -> list[tuple[int, ShakerCommand]]:
        """The stamped commands not yet sent up to ``horizon_ns`` (at least the first, at ``t0_ns``: a plant waiting
        for commands once engaged does not wait for ever; at most up to the test's end), in order."""
        out: list[tuple[int, ShakerCommand]] = []
        horizon = min(max(horizon_ns, self.t0_ns), self.end_ns)
        period_ns = 1e9 / self.command_rate_hz
        release = self.release_ns
        while True:
            stamp = self.t0_ns + round(self.next_k * period_ns)
            if release is not None and not self.release_sent and release <= min(stamp, horizon):
                self.release_sent = True
                cmd = self._at(release)
                self.last_mode = cmd.mode
                out.append((release, cmd))
                continue
            if stamp > horizon:
                return out
            self.next_k += 1
            if stamp == release:
                continue
            cmd = self._at(stamp)
            thin = max(1, round(self.command_rate_hz / RELEASED_COMMAND_RATE_HZ))
            if cmd.mode == ShakerMode.RELEASED == self.last_mode and (self.next_k - 1) % thin:
                continue
            self.last_mode = cmd.mode
            out.append((stamp, cmd))

    def _at(self, stamp_ns: int) -> ShakerCommand:
        return self.plan.command_at((stamp_ns - self.t0_ns) * 1e-9)

    def events_due(self, now_ns: int) -> list[tuple[str, int]]:
        """The test events due at ``now_ns`` (``release`` once its instant has passed, ``end`` at the end), each
        with its stamp (ns); after ``end`` the run is over (:attr:`ended`)."""
        out: list[tuple[str, int]] = []
        release = self.release_ns
        if release is not None and not self.release_announced and now_ns >= release:
            self.release_announced = True
            out.append(("release", release))
        if not self.ended and now_ns >= self.end_ns:
            self.ended = True
            out.append(("end", self.end_ns))
        return out


__all__ = ["TestPlan", "TestRun", "approach_command", "parse_options", "smoothstep", "smoothstep_peak_slope"]

TestPlan.__test__ = False  # type: ignore[attr-defined]
TestRun.__test__ = False  # type: ignore[attr-defined]
