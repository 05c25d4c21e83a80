"""The 1-DOF shaker: its limits, its commands and the excitation profiles it can run.

The shaker is clamped to the frame DOF. In *position* mode it holds/pushes the frame through a stiff
coupling (a servo: stiffness and damping towards the commanded position); in *force* mode it applies a
force; *released* it is disengaged and the pantograph responds freely.

Every profile ends released, so a test always finishes with a free response that dies out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import ShakerLimitError
from pantomon_core.typing import FloatArray


class ShakerMode(IntEnum):
    """What the shaker does with the frame (the numeric values go into the command message)."""

    RELEASED = 0
    POSITION = 1
    FORCE = 2


@dataclass(frozen=True)
class ShakerCommand:
    """One command: mode, commanded position (m) and velocity (m/s) for position mode, force (N)."""

    mode: ShakerMode
    position_m: float = 0.0
    velocity_mps: float = 0.0
    force_n: float = 0.0

    def as_array(self) -> list[float]:
        """``[mode, position_m, velocity_mps, force_n]`` as in the command message."""
        return [float(self.mode), self.position_m, self.velocity_mps, self.force_n]


SAFE_COMMAND = ShakerCommand(ShakerMode.RELEASED)
"""The shaker's safe state: disengaged, no force."""


@dataclass(frozen=True)
class ShakerLimits:
    """What the shaker can do. Commands beyond these are refused, never clipped.

    Attributes:
        stroke_m: largest displacement of the armature (= frame) from equilibrium, m.
        force_n: largest force, N.
        velocity_mps: largest armature velocity, m/s.
        frequency_hz: highest frequency it can drive (its bandwidth), Hz.
    """

    stroke_m: float = 0.05
    force_n: float = 200.0
    velocity_mps: float = 1.0
    frequency_hz: float = 50.0

    def __post_init__(self) -> None:
        for name in ("stroke_m", "force_n", "velocity_mps", "frequency_hz"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ShakerLimitError(f"shaker limit {name} must be a positive number, got {v!r}")


@dataclass(frozen=True)
class ShakerCoupling:
    """The stiff servo coupling of position mode: stiffness (N/m) and damping (N s/m) on the frame.

    ``head_stiffness_n_per_m`` and ``head_damping_ns_per_m`` are the simulated plant's head holder (see
    :func:`head_hold_gain`): the rig's shaker is clamped to the frame alone and cannot hold the pan head, so only a
    simulated test puts the head elsewhere than at the frame's offset before the release.
    """

    stiffness_n_per_m: float = 1.0e6
    damping_ns_per_m: float = 4000.0
    head_stiffness_n_per_m: float = 1.0e6
    head_damping_ns_per_m: float = 5500.0


RIG_HEAD_OFFSET = 1.0
"""The rig's release test: the pan head follows the frame to the preload (``x_s = x_p = x0``)."""
PAPER_HEAD_OFFSET = 0.0
"""The paper's release test: the pan head at its equilibrium (``x_s = 0``, ``x_p = x0``)."""


def hold_command_per_preload(head_offset: float, k_p: float, k_s: float, coupling: ShakerCoupling) -> float:
    """The frame's commanded position per metre of preload that holds the frame exactly at the preload against
    ``k_p`` and the pan-head spring (stretched by ``(1 - head_offset) x0`` when the head is held away)."""
    return 1.0 + (k_p + k_s * (1.0 - head_offset)) / coupling.stiffness_n_per_m


def head_hold_gain(head_offset: float, k_p: float, k_s: float, coupling: ShakerCoupling) -> float | None:
    """The simulated head holder's target per metre of the frame's commanded position, or None (no holder: the
    head free, following the frame; the rig's test, ``head_offset`` 1).

    In position mode the holder pulls the pan head towards ``gain * u`` (``u`` the frame's command) through
    ``head_stiffness_n_per_m`` and ``head_damping_ns_per_m``; the gain puts the head exactly at ``head_offset *
    x0`` when the frame is held at ``x0``. It lets go with the frame. Along the smooth approach both follow the
    command in proportion, so the head stays at rest relative to its target.
    """
    if head_offset == RIG_HEAD_OFFSET:
        return None
    k_h = coupling.head_stiffness_n_per_m
    head_target = head_offset + k_s * (head_offset - 1.0) / k_h
    return head_target / hold_command_per_preload(head_offset, k_p, k_s, coupling)


@dataclass(frozen=True)
class CommandSeries:
    """Sampled shaker commands, one row per sample (zero-order hold), all shape (n,).

    Attributes:
        mode: :class:`ShakerMode` values.
        position_m, velocity_mps, force_n: the commanded quantities.
    """

    mode: npt.NDArray[np.int8]
    position_m: FloatArray
    velocity_mps: FloatArray
    force_n: FloatArray

    def inputs(self) -> FloatArray:
        """Plant inputs ``(u, u_dot, f)``, shape (n, 3)."""
        return np.column_stack([self.position_m, self.velocity_mps, self.force_n])

    def at(self, i: int) -> ShakerCommand:
        return ShakerCommand(ShakerMode(int(self.mode[i])), float(self.position_m[i]),
                             float(self.velocity_mps[i]), float(self.force_n[i]))


def _released(t: FloatArray) -> CommandSeries:
    n = t.shape[0]
    return CommandSeries(np.zeros(n, np.int8), np.zeros(n), np.zeros(n), np.zeros(n))


@dataclass(frozen=True)
class Excitation:
    """Base of the excitation profiles. Times are from the start of the test, s."""

    kind: str = field(init=False, default="")

    @property
    def active_s(self) -> float:
        """When the shaker releases the frame for good."""
        raise NotImplementedError

    @property
    def release_s(self) -> float | None:
        """The release instant of a release test (None for other profiles)."""
        return None

    def commands(self, t_s: FloatArray, coupling: ShakerCoupling, k_p: float, k_s: float = 0.0) -> CommandSeries:
        """The commands at times ``t_s`` (shape (n,)); ``k_p`` and ``k_s`` (N/m) are the model's, for a hold."""
        raise NotImplementedError

    def initial_state(self) -> FloatArray:
        """The plant state at the test start, ``(x_p, x_s, v_p, v_s)``: at rest."""
        return np.zeros(4)

    def check_commands(self, limits: ShakerLimits) -> None:
        """Refuse a profile whose commanded force, frequency or position is beyond the limits."""
        raise NotImplementedError

    def describe(self) -> dict[str, float | str]:
        out: dict[str, float | str] = {"kind": self.kind}
        for name, value in self.__dict__.items():
            if name != "kind":
                out[name] = value
        return out


def _check_force(name: str, force: float, limits: ShakerLimits) -> None:
    if math.isnan(force):
        raise ShakerLimitError(f"{name}: force must be a number, got {force!r}")
    if abs(force) > limits.force_n:
        raise ShakerLimitError(
            f"{name}: force {abs(force):.4g} N is beyond the shaker's force limit {limits.force_n:.4g} N"
        )


def _check_frequency(name: str, f_hz: float, limits: ShakerLimits) -> None:
    if math.isnan(f_hz):
        raise ShakerLimitError(f"{name}: frequency must be a number, got {f_hz!r}")
    if f_hz > limits.frequency_hz:
        raise ShakerLimitError(
            f"{name}: frequency {f_hz:.4g} Hz is beyond the shaker's bandwidth {limits.frequency_hz:.4g} Hz"
        )


def _check_timing(name: str, **values: float) -> None:
    for key, v in values.items():
        if not (math.isfinite(v) and v >= 0):
            raise ShakerLimitError(f"{name}: {key} must be a finite, non-negative time, got {v!r}")


@dataclass(frozen=True)
class Release(Excitation):
    """A release test: hold the frame at ``amplitude_m`` and the pan head at ``head_offset * amplitude_m``, both at
    rest, for ``hold_s``, then release. ``hold_s = 0`` starts at the release itself.

    ``head_offset`` 1 (the default) is the rig's test: the head follows the frame to the same offset. 0 is the
    paper's: the head at its equilibrium. Anything else in between (or beyond) is a head held at that fraction of
    the preload. Only the simulated plant can hold the head (:func:`head_hold_gain`); with ``hold_s = 0`` the test
    starts at the release, from that state.
    """

    amplitude_m: float = 0.02
    hold_s: float = 2.0
    head_offset: float = RIG_HEAD_OFFSET
    kind: str = field(init=False, default="release")

    @property
    def active_s(self) -> float:
        return self.hold_s

    @property
    def release_s(self) -> float | None:
        return self.hold_s

    def initial_state(self) -> FloatArray:
        return np.array([self.amplitude_m, self.head_offset * self.amplitude_m, 0.0, 0.0])

    def hold_command_m(self, coupling: ShakerCoupling, k_p: float, k_s: float = 0.0) -> float:
        """Commanded position that holds the frame exactly at the amplitude against k_p (and the head spring
        ``k_s``, N/m, stretched when the head is held away from the frame's offset)."""
        return self.amplitude_m * hold_command_per_preload(self.head_offset, k_p, k_s, coupling)

    def commands(self, t_s: FloatArray, coupling: ShakerCoupling, k_p: float, k_s: float = 0.0) -> CommandSeries:
        out = _released(t_s)
        held = t_s < self.hold_s
        out.mode[held] = ShakerMode.POSITION
        out.position_m[held] = self.hold_command_m(coupling, k_p, k_s)
        return out

    def describe(self) -> dict[str, float | str]:
        out = super().describe()
        if self.head_offset == RIG_HEAD_OFFSET:
            del out["head_offset"]  # the rig's test, as test events have always described it
        return out

    def check_commands(self, limits: ShakerLimits) -> None:
        _check_timing("release", hold_s=self.hold_s)
        if not math.isfinite(self.head_offset) or abs(self.head_offset) > 2.0:
            raise ShakerLimitError(f"release: head_offset must be a fraction of the preload between -2 and 2 (0 the "
                                   f"paper's test, 1 the rig's), got {self.head_offset!r}")
        if not math.isfinite(self.amplitude_m) or self.amplitude_m == 0.0:
            raise ShakerLimitError(f"release: amplitude must be a finite, non-zero displacement, got "
                                   f"{self.amplitude_m!r} m")
        if abs(self.amplitude_m) > limits.stroke_m:
            raise ShakerLimitError(
                f"release: preload {abs(self.amplitude_m):.4g} m is beyond the shaker's stroke "
                f"{limits.stroke_m:.4g} m"
            )


@dataclass(frozen=True)
class Impulse(Excitation):
    """A hammer-like half-sine force pulse of ``peak_force_n`` lasting ``width_s``, at ``at_s``."""

    peak_force_n: float = 50.0
    width_s: float = 0.02
    at_s: float = 0.5
    kind: str = field(init=False, default="impulse")

    @property
    def active_s(self) -> float:
        return self.at_s + self.width_s

    def commands(self, t_s: FloatArray, coupling: ShakerCoupling, k_p: float, k_s: float = 0.0) -> CommandSeries:
        out = _released(t_s)
        on = (t_s >= self.at_s) & (t_s < self.at_s + self.width_s)
        out.mode[on] = ShakerMode.FORCE
        out.force_n[on] = self.peak_force_n * np.sin(np.pi * (t_s[on] - self.at_s) / self.width_s)
        return out

    def check_commands(self, limits: ShakerLimits) -> None:
        _check_timing("impulse", at_s=self.at_s, width_s=self.width_s)
        if self.width_s <= 0:
            raise ShakerLimitError("impulse: width_s must be positive")
        _check_force("impulse", self.peak_force_n, limits)
        _check_frequency("impulse (1 / (2 width))", 1.0 / (2.0 * self.width_s), limits)


@dataclass(frozen=True)
class Step(Excitation):
    """A force step of ``force_n`` from ``at_s``, held for ``on_s``, then released."""

    force_n: float = 5.0
    at_s: float = 0.5
    on_s: float = 10.0
    kind: str = field(init=False, default="step")

    @property
    def active_s(self) -> float:
        return self.at_s + self.on_s

    def commands(self, t_s: FloatArray, coupling: ShakerCoupling, k_p: float, k_s: float = 0.0) -> CommandSeries:
        out = _released(t_s)
        on = (t_s >= self.at_s) & (t_s < self.at_s + self.on_s)
        out.mode[on] = ShakerMode.FORCE
        out.force_n[on] = self.force_n
        return out

    def check_commands(self, limits: ShakerLimits) -> None:
        _check_timing("step", at_s=self.at_s, on_s=self.on_s)
        _check_force("step", self.force_n, limits)


@dataclass(frozen=True)
class SweptSine(Excitation):
    """A linear swept-sine force of amplitude ``force_amplitude_n`` from ``f0_hz`` to ``f1_hz`` over
    ``sweep_s``, starting at ``at_s``."""

    force_amplitude_n: float = 5.0
    f0_hz: float = 0.2
    f1_hz: float = 10.0
    sweep_s: float = 30.0
    at_s: float = 0.5
    kind: str = field(init=False, default="chirp")

    @property
    def active_s(self) -> float:
        return self.at_s + self.sweep_s

    def commands(self, t_s: FloatArray, coupling: ShakerCoupling, k_p: float, k_s: float = 0.0) -> CommandSeries:
        from scipy.signal import chirp  # here: importing the profiles must not import scipy.signal

        out = _released(t_s)
        on = (t_s >= self.at_s) & (t_s < self.at_s + self.sweep_s)
        tau = t_s[on] - self.at_s
        out.mode[on] = ShakerMode.FORCE
        out.force_n[on] = self.force_amplitude_n * chirp(
            tau, f0=self.f0_hz, t1=self.sweep_s, f1=self.f1_hz, method="linear", phi=-90.0
        )
        return out

    def check_commands(self, limits: ShakerLimits) -> None:
        _check_timing("chirp", at_s=self.at_s, sweep_s=self.sweep_s)
        if self.sweep_s <= 0 or self.f0_hz <= 0 or self.f1_hz <= 0:
            raise ShakerLimitError("chirp: sweep_s, f0_hz and f1_hz must be positive")
        _check_force("chirp", self.force_amplitude_n, limits)
        for f_hz in (self.f0_hz, self.f1_hz):
            _check_frequency("chirp", f_hz, limits)


@dataclass(frozen=True)
class SineDwell(Excitation):
    """A sine force of amplitude ``force_amplitude_n`` at ``frequency_hz`` for ``dwell_s``, from ``at_s``."""

    force_amplitude_n: float = 5.0
    frequency_hz: float = 4.0
    dwell_s: float = 10.0
    at_s: float = 0.5
    kind: str = field(init=False, default="sine")

    @property
    def active_s(self) -> float:
        return self.at_s + self.dwell_s

    def commands(self, t_s: FloatArray, coupling: ShakerCoupling, k_p: float, k_s: float = 0.0) -> CommandSeries:
        out = _released(t_s)
        on = (t_s >= self.at_s) & (t_s < self.at_s + self.dwell_s)
        out.mode[on] = ShakerMode.FORCE
        phase = 2 * np.pi * self.frequency_hz * (t_s[on] - self.at_s)
        out.force_n[on] = self.force_amplitude_n * np.sin(phase)
        return out

    def check_commands(self, limits: ShakerLimits) -> None:
        _check_timing("sine", at_s=self.at_s, dwell_s=self.dwell_s)
        if self.frequency_hz <= 0:
            raise ShakerLimitError("sine: frequency_hz must be positive")
        _check_force("sine", self.force_amplitude_n, limits)
        _check_frequency("sine", self.frequency_hz, limits)


EXCITATIONS: dict[str, type[Excitation]] = {
    "release": Release,
    "impulse": Impulse,
    "step": Step,
    "chirp": SweptSine,
    "sine": SineDwell,
}


def make_excitation(kind: str, **options: float) -> Excitation:
    """An excitation profile by name (release, impulse, step, chirp, sine) with its options."""
    try:
        cls = EXCITATIONS[kind]
    except KeyError as exc:
        raise ShakerLimitError(f"unknown excitation {kind!r}; known: {', '.join(EXCITATIONS)}") from exc
    try:
        return cls(**options)
    except TypeError as exc:
        raise ShakerLimitError(f"excitation {kind}: {exc}") from exc
