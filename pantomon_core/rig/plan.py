"""Test plans: what the shaker does in a test, from the frame at rest to the end of the recorded response, and
the checks that refuse a plan beyond the shaker's limits before any motion. The same plan runs on the live rig
(the exciter node: :class:`TestRun` says which command to send when) and in ``pantomon simulate``.

A release test starts from the frame at rest at its equilibrium: the shaker first brings it to the preload along
a smooth approach of ``approach_s`` seconds, a polynomial smoothstep whose first five derivatives vanish at both
ends (order 11), so that the pan head, undamped on its springs while the shaker holds the frame, is left at rest
(oscillating by less than 1e-5 of the preload after 5 s: its natural frequency is 2.3 Hz); then it holds the
frame for the profile's ``hold_s`` and releases it. With ``approach_s = 0`` the test starts at the preload, held
(a recording started after the approach).

A release test of several releases (``releases``: k) repeats that cycle: after each release but the last the frame
is left free for ``settle_s``, long enough for the response to die out (to :data:`AT_REST_RELATIVE` of the
preload, by the plan's model) and for the rest level to be measured (:data:`REST_MEASURED_S`), so that the next
approach starts from rest; the last release is followed by ``response_s``. Each release is announced by its own
test event, numbered from 1 (:meth:`TestRun.events_due`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from math import comb

import numpy as np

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
from pantomon_core.typing import FloatArray

SMOOTHSTEP_ORDER = 5
"""Derivatives of the approach that are zero at both of its ends."""
CHECK_RATE_FLOOR_HZ = 200.0
"""The engaged motion is predicted at 20 times the shaker's bandwidth, and at least at this rate (Hz)."""
DEFAULT_SETTLE_S = 15.0
"""A test of several releases: the frame left free after each release but the last this long by default, s (the
paper's pantograph needs :func:`settle_needed_s` = 10.6 s after the rig's release)."""
AT_REST_RELATIVE = 1e-4
"""A release's response has died out when the model's free response stays below this fraction of the preload (both
DOFs): the next approach then starts from rest (the pan head, undamped while the frame is held, keeps what is left
of its motion through the hold: 2 um at a 20 mm preload, far below what the identification can see)."""
REST_MEASURED_S = 2.0
"""After a release's response has died out, this much rest before the next approach: its rest level and noise are
measured there, s (the reconstruction needs at least 1 s)."""
MAX_RELEASES = 20
"""The most releases one test holds."""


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
        except ValueError as exc:
            raise ShakerLimitError(f"excitation option {item!r}: {value!r} is not a number") from exc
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


def smoothstep_array(s: FloatArray, n: int = SMOOTHSTEP_ORDER) -> tuple[FloatArray, FloatArray]:
    """:func:`smoothstep` of each element of ``s`` (the same arithmetic, element by element, in numpy)."""
    s = np.asarray(s, float)
    mirrored = s > 0.5
    x = np.where(mirrored, 1.0 - s, s)
    value = np.zeros_like(x)
    slope = np.zeros_like(x)
    for c, p in _smoothstep_coefficients(n):
        value = value + c * x ** p
        slope = slope + c * p * x ** (p - 1)
    value = np.where(mirrored, 1.0 - value, value)
    value = np.where(s <= 0.0, 0.0, np.where(s >= 1.0, 1.0, value))
    slope = np.where((s <= 0.0) | (s >= 1.0), 0.0, slope)
    return value, slope


def smoothstep_peak_slope(n: int = SMOOTHSTEP_ORDER) -> float:
    """max d/ds of the smoothstep (at s = 1/2)."""
    return smoothstep(0.5, n)[1]


def approach_command(target_m: float, tau_s: float, approach_s: float) -> ShakerCommand:
    """Position command of the smooth approach from rest to ``target_m`` at ``tau_s`` in [0, approach_s]."""
    value, slope = smoothstep(tau_s / approach_s)
    return ShakerCommand(ShakerMode.POSITION, target_m * value, target_m * slope / approach_s, 0.0)


def die_out_s(params: PantographParams, initial_state: FloatArray, relative: float = AT_REST_RELATIVE) -> float:
    """How long the model's free response from rest at ``initial_state`` ``(x_p, x_s, v_p, v_s)`` takes to stay
    below ``relative`` times the largest initial displacement, on both DOFs, s: the modal envelope
    ``sum_i |c_i v_i| exp(Re(lambda_i) t)``, which bounds the displacement from above, reaches it then."""
    from pantomon_core.model.lumped import state_matrix

    z0 = np.asarray(initial_state, float)
    scale = float(np.max(np.abs(z0[:2])))
    if scale == 0.0:
        return 0.0
    lam, vec = np.linalg.eig(state_matrix(params))
    weights = np.abs(vec[:2] * np.linalg.solve(vec, z0.astype(complex)))  # (DOF, mode)
    rates = lam.real
    if np.any(rates >= 0):
        return float("inf")

    def envelope(t: float) -> float:
        return float(np.max(weights @ np.exp(rates * t)))

    target = relative * scale
    lo, hi = 0.0, 1.0
    while envelope(hi) > target:
        lo, hi = hi, 2.0 * hi
        if hi > 1e6:
            return float("inf")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if envelope(mid) > target else (lo, mid)
    return hi


def settle_needed_s(params: PantographParams, excitation: Release) -> float:
    """The shortest settle after a release of a test of several releases, s: its response dies out
    (:func:`die_out_s`) and :data:`REST_MEASURED_S` of rest follow."""
    return die_out_s(params, excitation.initial_state()) + REST_MEASURED_S


@dataclass(frozen=True)
class TestPlan:
    """A shaker test (see the module docstring). Times are s from the test's start.

    Attributes:
        excitation: the profile (its own times count from the end of the approach).
        approach_s: release tests: the smooth approach from rest to the preload; 0: start at the preload.
        response_s: how long the test lasts after the release (release tests) or after the profile's start.
        params: the model the engaged motion is predicted with; coupling: the shaker's position-mode coupling.
        limits: what the shaker can do: a plan beyond them is refused (:meth:`check`), never clipped.
        releases: release tests: how many releases the test holds (each: approach, hold, release; see the module
            docstring); settle_s: the frame left free after each release but the last, s.
    """

    excitation: Excitation
    approach_s: float = 0.0
    response_s: float = 75.0
    params: PantographParams = field(default_factory=PantographParams)
    coupling: ShakerCoupling = field(default_factory=ShakerCoupling)
    limits: ShakerLimits = field(default_factory=ShakerLimits)
    releases: int = 1
    settle_s: float = DEFAULT_SETTLE_S

    def __post_init__(self) -> None:
        if isinstance(self.releases, bool) or not isinstance(self.releases, int) or not \
                1 <= self.releases <= MAX_RELEASES:
            raise ShakerLimitError(f"a test holds 1 to {MAX_RELEASES} releases, got {self.releases!r}")
        if self.releases > 1:
            if not isinstance(self.excitation, Release):
                raise ShakerLimitError(f"{self.excitation.kind}: only a release test has several releases")
            if not self.approach_s > 0:
                raise ShakerLimitError(f"a test of {self.releases} releases brings the frame back to the preload "
                                       "along the approach before each release: the approach must last more than 0 s")
            if not (np.isfinite(self.settle_s) and self.settle_s > 0):
                raise ShakerLimitError(f"the settle after each release must last a finite, positive time, got "
                                       f"{self.settle_s!r} s")
        if not (np.isfinite(self.approach_s) and self.approach_s >= 0):
            raise ShakerLimitError(f"the approach must last a finite, non-negative time, got {self.approach_s!r} s")
        if self.approach_s > 0 and not isinstance(self.excitation, Release):
            raise ShakerLimitError(f"{self.excitation.kind}: only a release test has an approach to a preload")
        if not (np.isfinite(self.response_s) and self.response_s >= 0):
            raise ShakerLimitError(f"the response must last a finite, non-negative time, got {self.response_s!r} s")

    @property
    def cycle_s(self) -> float:
        """A test of several releases: from one approach's start to the next, s (approach, hold, settle)."""
        return self.approach_s + (self.excitation.release_s or 0.0) + self.settle_s

    @property
    def duration_s(self) -> float:
        """From the start to the end of the test."""
        if self.releases > 1:
            return (self.releases - 1) * self.cycle_s + self.approach_s + (self.excitation.release_s or 0.0) + \
                self.response_s
        return self.approach_s + (self.excitation.release_s or 0.0) + self.response_s

    @property
    def release_s(self) -> float | None:
        """The (first) release instant (release tests), from the start."""
        r = self.excitation.release_s
        return None if r is None else self.approach_s + r

    @property
    def release_times_s(self) -> tuple[float, ...]:
        """Every release instant in order (release tests; empty for other profiles), from the start."""
        first = self.release_s
        if first is None:
            return ()
        return tuple(first + j * self.cycle_s if j else first for j in range(self.releases))

    @property
    def engaged_until_s(self) -> float:
        """When the shaker lets go of the frame for good, from the start."""
        if self.releases > 1:
            return self.release_times_s[-1]
        return self.approach_s + self.excitation.active_s

    def release_number_at(self, tau_s: float) -> int:
        """The number (from 1) of the release whose cycle ``tau_s`` (from the start) falls in."""
        if self.releases == 1:
            return 1
        return 1 + int(min(self.releases - 1, max(0.0, np.floor(tau_s / self.cycle_s))))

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

    def _cycle_time(self, t_s: FloatArray) -> FloatArray:
        """The times from the start of each one's release cycle (a test of several releases)."""
        cycle = np.clip(np.floor(t_s / self.cycle_s), 0, self.releases - 1)
        return np.asarray(t_s - cycle * self.cycle_s, float)

    def command_at(self, tau_s: float) -> ShakerCommand:
        """The command ``tau_s`` after the start."""
        if self.releases > 1:
            tau_s = float(self._cycle_time(np.array([tau_s]))[0])
        if tau_s < self.approach_s:
            return approach_command(self.hold_command_m, tau_s, self.approach_s)
        return self.excitation.commands(np.array([tau_s - self.approach_s]), self.coupling, self.params.k_p,
                                        self.params.k_s).at(0)

    def commands(self, t_s: FloatArray) -> CommandSeries:
        """The commands at times ``t_s`` from the start (shape (n,)); zero-order hold between them."""
        t = np.asarray(t_s, float)
        if self.releases > 1:
            t = self._cycle_time(t)
        series = self.excitation.commands(t - self.approach_s, self.coupling, self.params.k_p, self.params.k_s)
        if self.approach_s > 0:
            moving = np.flatnonzero(t < self.approach_s)
            value, slope = smoothstep_array(t[moving] / self.approach_s)
            series.mode[moving] = ShakerMode.POSITION
            series.position_m[moving] = self.hold_command_m * value
            series.velocity_mps[moving] = self.hold_command_m * slope / self.approach_s
            series.force_n[moving] = 0.0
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
        if self.releases > 1 and isinstance(exc, Release):
            needed = settle_needed_s(self.params, exc)
            if self.settle_s < needed:
                raise ShakerLimitError(f"release: a settle of {self.settle_s:g} s after each release is too short: the "
                                       f"model's response takes {needed - REST_MEASURED_S:.1f} s to die out and "
                                       f"{REST_MEASURED_S:g} s of rest must follow before the next approach; settle "
                                       f"for at least {np.ceil(needed):g} s")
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
        """The plan as a test event's ``excitation``: the profile's kind and options, the approach, and for a test of
        several releases their number and the settle after each."""
        out = self.excitation.describe()
        if self.approach_s > 0:
            out["approach_s"] = self.approach_s
        if self.releases > 1:
            out["releases"] = self.releases
            out["settle_s"] = self.settle_s
        return out


RELEASED_COMMAND_RATE_HZ = 10.0
"""The rate of the commands while the shaker is released, Hz."""


@dataclass
class TestRun:
    """A plan running on the live rig from ``t0_ns`` (ROS time, ns): which commands to send up to a horizon (on a
    grid of ``command_rate_hz``, and each release at its exact instant) and which events are due.

    Each command is stamped with the instant it applies; the exciter sends them ahead of it by its lead. While the
    shaker is released (after a release: nothing to hold, the plant's command timeout does not act) only every
    command at :data:`RELEASED_COMMAND_RATE_HZ` goes out, a sign of life for the controller.
    """

    test_id: str
    plan: TestPlan
    t0_ns: int
    command_rate_hz: float = 200.0
    next_k: int = 0
    releases_sent: int = 0
    releases_announced: int = 0
    ended: bool = False
    last_mode: ShakerMode | None = None
    unit_id: str | None = None
    """The pantograph under test (its serial), named in every test event of the run
    (:func:`pantomon_core.io.events.run_event`); None: not named."""

    @property
    def release_ns(self) -> int | None:
        """The first release instant (ns), None for a profile without one."""
        r = self.plan.release_s
        return None if r is None else self.t0_ns + round(r * 1e9)

    @property
    def release_times_ns(self) -> tuple[int, ...]:
        """Every release instant in order, ns."""
        return tuple(self.t0_ns + round(r * 1e9) for r in self.plan.release_times_s)

    def release_number(self, stamp_ns: int) -> int | None:
        """The number (from 1) of the release at ``stamp_ns``, None when no release is there."""
        releases = self.release_times_ns
        return releases.index(stamp_ns) + 1 if stamp_ns in releases else None

    @property
    def end_ns(self) -> int:
        return self.t0_ns + round(self.plan.duration_s * 1e9)

    def commands_until(self, horizon_ns: int) -> list[tuple[int, ShakerCommand]]:
        """The stamped commands not yet sent up to ``horizon_ns`` (at least the first, at ``t0_ns``: a plant waiting
        for commands once engaged does not wait for ever; at most up to the test's end), in order."""
        out: list[tuple[int, ShakerCommand]] = []
        horizon = min(max(horizon_ns, self.t0_ns), self.end_ns)
        period_ns = 1e9 / self.command_rate_hz
        releases = self.release_times_ns
        while True:
            stamp = self.t0_ns + round(self.next_k * period_ns)
            due = releases[self.releases_sent] if self.releases_sent < len(releases) else None
            if due is not None and due <= min(stamp, horizon):
                if self.plan.release_s is None:  # (a plan with release instants has a first one)
                    raise ShakerLimitError("the excitation plans release instants but no first release")
                cmd = self.plan.command_at(self.plan.release_s)  # every release lets go alike: the first's command
                self.releases_sent += 1
                self.last_mode = cmd.mode
                out.append((due, cmd))
                continue
            if stamp > horizon:
                return out
            self.next_k += 1
            if stamp in releases:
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
        """The test events due at ``now_ns`` (each ``release`` once its instant has passed, ``end`` at the end),
        each with its stamp (ns); after ``end`` the run is over (:attr:`ended`). A release's number is
        :meth:`release_number` of its stamp."""
        out: list[tuple[str, int]] = []
        releases = self.release_times_ns
        while self.releases_announced < len(releases) and now_ns >= releases[self.releases_announced]:
            out.append(("release", releases[self.releases_announced]))
            self.releases_announced += 1
        if not self.ended and now_ns >= self.end_ns:
            self.ended = True
            out.append(("end", self.end_ns))
        return out


__all__ = ["AT_REST_RELATIVE", "DEFAULT_SETTLE_S", "MAX_RELEASES", "REST_MEASURED_S", "TestPlan", "TestRun",
           "approach_command", "die_out_s", "parse_options", "settle_needed_s", "smoothstep", "smoothstep_peak_slope"]

TestPlan.__test__ = False  # type: ignore[attr-defined]
TestRun.__test__ = False  # type: ignore[attr-defined]
