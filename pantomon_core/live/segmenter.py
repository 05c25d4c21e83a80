"""Per-test buffering of two accelerometer streams, ROS-free (unit-tested without rclpy).

A test is delimited by the exciter's test events (start, release, end, abort) when there are any; with a
real accelerometer driver and no exciter, by auto-detection: the specific force's magnitude leaving its
at-rest level by more than ``threshold_mps2`` starts a test (``pre_s`` of rest before it kept), and
``quiet_s`` back at rest ends it.

Samples arrive in blocks (a burst of messages taken at once). A test's :class:`Segment` holds each channel's
samples from the start to the end stamp as they came (stamps unpaired, each channel at its own rate and in the
order received): the judge hands them to the same validation as ``pantomon analyse`` (the pairing, by stamp or of
clocks of their own, gaps, gravity: :func:`pantomon_core.io.validation.validate_recording`), and so does the
phase-space node. The test's
window is the one rule of :mod:`pantomon_core.io.events`: the samples stamped from its start to its end.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pantomon_core.errors import AnalysisError
from pantomon_core.io import messages
from pantomon_core.io.events import samples_within
from pantomon_core.io.validation import first_paired_stamp
from pantomon_core.model.params import PantographParams
from pantomon_core.signals import median
from pantomon_core.typing import FloatArray

HISTORY_S = 20.0
"""Samples kept while no test is under way, s: a start event heard late (a node descheduled on a busy machine)
still finds its test's first samples."""


class Channel:
    """A growable buffer of stamped samples: stamps (s) and specific force (x, y, z), in arrival order.

    Dropping old samples (:meth:`keep_after`) only moves the buffer's start; the samples are moved down when the
    dropped part is as large as the rest (so a long history kept while idle costs no copy per block).
    """

    def __init__(self, capacity: int = 4096) -> None:
        self._t = np.empty(capacity)
        self._a = np.empty((capacity, 3))
        self._lo = 0
        self._hi = 0

    @property
    def n(self) -> int:
        return self._hi - self._lo

    def _compact(self) -> None:
        n = self.n
        if self._lo:
            self._t[:n] = self._t[self._lo:self._hi]
            self._a[:n] = self._a[self._lo:self._hi]
            self._lo, self._hi = 0, n

    def extend(self, t_s: FloatArray, xyz: FloatArray) -> None:
        k = int(t_s.shape[0])
        if self._hi + k > self._t.shape[0]:
            self._compact()
        if self._hi + k > self._t.shape[0]:
            cap = max(2 * self._t.shape[0], self._hi + k)
            t = np.empty(cap)
            a = np.empty((cap, 3))
            t[:self._hi] = self._t[:self._hi]
            a[:self._hi] = self._a[:self._hi]
            self._t, self._a = t, a
        self._t[self._hi:self._hi + k] = t_s
        self._a[self._hi:self._hi + k] = xyz
        self._hi += k

    def append(self, t_s: float, xyz: tuple[float, float, float]) -> None:
        self.extend(np.array([t_s]), np.array([xyz], float))

    @property
    def t(self) -> FloatArray:
        return self._t[self._lo:self._hi]

    @property
    def a(self) -> FloatArray:
        return self._a[self._lo:self._hi]

    def keep_after(self, t0_s: float) -> None:
        """Drop samples stamped before ``t0_s`` (the buffer is in arrival order, mostly by stamp)."""
        if self.n == 0 or self._t[self._lo] >= t0_s:
            return
        self._lo += int(np.searchsorted(self.t, t0_s, side="left"))
        if self._lo >= self.n:
            self._compact()

    def clear(self) -> None:
        self._lo = self._hi = 0

    def latest(self) -> float:
        return float(self._t[self._hi - 1]) if self.n else -np.inf


@dataclass(frozen=True)
class Segment:
    """One test's data, each channel as received.

    Attributes:
        test_id: from the test events, or ``auto-N``.
        frame_t, head_t: stamps, s (ROS time), shape (n,) and (m,).
        frame_xyz, head_xyz: specific force, m/s^2, shape (n, 3) and (m, 3).
        release_s: the release instant (ROS time) from a release event, or None.
        aborted: the exciter aborted the test, or it was cut (reason in ``reason``).
        events: the test's events as received (for the same checks as ``pantomon analyse``).
        origin_s: the whole test's first frame stamp that the head shares, for a part of it
            (:meth:`Segmenter.snapshot`): the final judgement measures the test's time from there, and a look
            from there is the look its replay takes (:func:`pantomon_core.live.judging.look_at_segment`). None:
            the segment's own first stamp (and for accelerometers on clocks of their own, whose time base the
            validation fits to the samples it is given: :func:`pantomon_core.io.validation.first_paired_stamp`).
    """

    test_id: str
    frame_t: FloatArray
    frame_xyz: FloatArray
    head_t: FloatArray
    head_xyz: FloatArray
    release_s: float | None
    aborted: bool = False
    reason: str = ""
    start_s: float = 0.0
    end_s: float = 0.0
    events: tuple[dict[str, Any], ...] = field(default_factory=tuple)
    origin_s: float | None = None

    @property
    def samples(self) -> int:
        return int(min(self.frame_t.shape[0], self.head_t.shape[0]))


class Segmenter:
    """Cuts the two streams into tests; see the module docstring."""

    def __init__(self, auto: bool = True, threshold_mps2: float = 0.05, quiet_s: float = 10.0,
                 pre_s: float = 2.0, max_s: float = 900.0, history_s: float = HISTORY_S) -> None:
        self.auto = auto
        self.history_s = max(history_s, pre_s)
        self.threshold_mps2 = threshold_mps2
        self.quiet_s = quiet_s
        self.pre_s = pre_s
        self.max_s = max_s
        self.frame = Channel()
        self.head = Channel()
        self.test_id: str | None = None
        self.start_s: float | None = None
        self.release_s: float | None = None
        self.end_s: float | None = None
        self.from_events = False
        self.auto_count = 0
        self.events: list[dict[str, Any]] = []
        self.dropped_tests: list[str] = []
        self.first_sample_s: float | None = None
        self._rest: float | None = None
        self._last_active_s: float | None = None

    @property
    def recording(self) -> bool:
        return self.test_id is not None

    # --- events --------------------------------------------------------------------------------------
    def on_event(self, event: dict[str, Any]) -> Segment | None:
        """A test event (validated): may complete an aborted test at once."""
        kind = event["event"]
        test_id = str(event["test_id"])
        stamp = float(event["stamp_s"])
        if kind == "start":
            if self.test_id == test_id:
                return None  # a replayed start (transient-local) of the test under way
            self._begin(test_id, stamp, from_events=True)
            self.events = [event]
        elif test_id != self.test_id:
            return None
        elif kind == "release":
            self.release_s = stamp
            self.events.append(event)
        elif kind in ("end", "abort"):
            self.events.append(event)
            if self.first_sample_s is None or stamp < self.first_sample_s:
                # a past test's events, replayed (transient-local) to a node that has just joined: not judged
                self.dropped_tests.append(test_id)
                self._reset()
                return None
            _, start_s = self.under_way()
            if start_s < self.first_sample_s - 1e-3:
                seg = self._cut(stamp, aborted=True, reason=(
                    f"this node started {self.first_sample_s - start_s:.1f} s into the test: only part of it "
                    "was received"))
                self._reset()
                return seg
            late = self._late_start()
            if late is not None:
                seg = self._cut(stamp if kind == "end" else self.latest(), aborted=True, reason=late)
                self._reset()
                return seg
            if kind == "end":
                self.end_s = stamp
                return self._maybe_complete()
            seg = self._cut(self.latest(), aborted=True, reason=str(event.get("reason", "aborted")))
            self._reset()
            return seg
        return None

    def _late_start(self) -> str | None:
        """The start event came so late that the samples after the start were no longer kept (only ``pre_s`` of
        them are while no test is under way): the reason, else None."""
        _, start_s = self.under_way()
        t = self.frame.t
        if t.shape[0] < 3:
            return None
        period = float(median(np.diff(t[: min(t.shape[0], 1000)])))
        first = float(t[0])
        if first > start_s + 1.5 * max(period, 0.0) and first - start_s > 1e-3:
            return (f"this node heard the test's start {first - start_s:.1f} s late: the samples of the first "
                    f"{first - start_s:.1f} s were no longer kept")
        return None

    def under_way(self) -> tuple[str, float]:
        """The test under way's id and start instant, s; refused when none is."""
        if self.test_id is None or self.start_s is None:
            raise AnalysisError("no test is under way")
        return self.test_id, self.start_s

    def _begin(self, test_id: str, start_s: float, from_events: bool) -> None:
        self.test_id = test_id
        self.start_s = start_s
        self.release_s = None
        self.end_s = None
        self.from_events = from_events
        self._last_active_s = None
        self.events = []
        for ch in (self.frame, self.head):
            ch.keep_after(start_s)

    def _reset(self) -> None:
        self.test_id = None
        self.start_s = self.release_s = self.end_s = None
        self.from_events = False
        self._rest = None
        self.events = []

    # --- samples -------------------------------------------------------------------------------------
    def add(self, channel: str, t_s: float, xyz: tuple[float, float, float]) -> Segment | None:
        """One sample (see :meth:`add_block`)."""
        return self.add_block(channel, np.array([t_s]), np.array([xyz], float))

    def add_block(self, channel: str, t_s: FloatArray, xyz: FloatArray) -> Segment | None:
        """A block of samples of one channel; returns a test's segment when this block completes it."""
        if t_s.shape[0] == 0:
            return None
        first = float(np.min(t_s))
        if self.first_sample_s is None or first < self.first_sample_s:
            self.first_sample_s = first
        ch = self.frame if channel == "frame" else self.head
        if not self.recording and self.auto and ch is self.frame:
            # auto-detection looks at every frame sample: a test may start inside the block
            g = np.linalg.norm(xyz, axis=1).tolist()
            earliest = min(float(t_s[0]), float(self.frame.t[0]) if self.frame.n else np.inf)
            for k, t in enumerate(t_s.tolist()):
                if self._auto_idle(t, g[k], earliest):
                    ch.extend(t_s[:k], xyz[:k])
                    return self.add_block(channel, t_s[k:], xyz[k:])
        ch.extend(t_s, xyz)
        if not self.recording:
            if ch is self.frame:
                for c in (self.frame, self.head):
                    c.keep_after(float(t_s[-1]) - self.history_s)
            return None
        last = float(t_s[-1])
        if self.start_s is not None and last - self.start_s > self.max_s:
            seg = self._cut(last, aborted=True, reason=f"test longer than {self.max_s:g} s: cut")
            self._reset()
            return seg
        if not self.from_events and ch is self.frame:
            g = np.linalg.norm(xyz, axis=1).tolist()
            for k, t in enumerate(t_s.tolist()):
                done = self._auto_recording(t, g[k])
                if done is not None:
                    return done
            return None
        return self._maybe_complete()

    def latest(self) -> float:
        return min(self.frame.latest(), self.head.latest())

    def _deviation(self, g: float) -> float:
        """Deviation of the magnitude ``g`` of the specific force from the rest level."""
        if not np.isfinite(g):
            return 0.0
        if self._rest is None:
            self._rest = g
        return abs(g - self._rest)

    def _auto_idle(self, t_s: float, g: float, earliest_s: float) -> bool:
        """Track the rest level; True when this sample starts a test (``earliest_s``: the oldest sample kept)."""
        dev = self._deviation(g)
        if dev > self.threshold_mps2:
            self.auto_count += 1
            self._begin(f"auto-{self.auto_count}", max(earliest_s, t_s - self.pre_s), from_events=False)
            self._last_active_s = t_s
            return True
        if np.isfinite(g) and self._rest is not None:  # (a finite g has set the rest level: _deviation)
            self._rest += 0.01 * (g - self._rest)  # slow tracking of the rest level
        return False

    def _auto_recording(self, t_s: float, g: float) -> Segment | None:
        if self._deviation(g) > self.threshold_mps2:
            self._last_active_s = t_s
        if self._last_active_s is not None and t_s - self._last_active_s >= self.quiet_s:
            seg = self._cut(t_s, aborted=False)
            self._reset()
            return seg
        return None

    def force_complete(self) -> Segment | None:
        """End the current test with what has arrived (an end event whose last samples never came)."""
        if not self.recording:
            return None
        seg = self._cut(self.end_s if self.end_s is not None else self.latest(), aborted=False)
        self._reset()
        return seg

    def snapshot(self, since_s: float | None = None) -> Segment | None:
        """The current test so far (from ``since_s`` if later than its start), without ending it; None when no
        test is under way."""
        if not self.recording:
            return None
        return self._cut(self.latest(), aborted=False, since_s=since_s)

    def _maybe_complete(self) -> Segment | None:
        if self.end_s is not None and self.latest() >= self.end_s:
            seg = self._cut(self.end_s, aborted=False)
            self._reset()
            return seg
        return None

    def _cut(self, end_s: float, aborted: bool, reason: str = "", since_s: float | None = None) -> Segment:
        test_id, start_s = self.under_way()
        begin = start_s if since_s is None else max(start_s, since_s)
        parts = [samples_within(ch.t, ch.a, begin, end_s) for ch in (self.frame, self.head)]
        origin = None if since_s is None else first_paired_stamp(self.frame.t, self.head.t, start_s, end_s)
        return Segment(test_id, parts[0][0], parts[0][1], parts[1][0], parts[1][1], self.release_s, aborted,
                       reason, float(start_s), float(end_s), tuple(self.events), origin)


def warm_up_segment(rate_hz: float = 1000.0, duration_s: float = 12.0) -> Segment:
    """A healthy release test from the simulator (no noise; ``duration_s`` after a 2 s hold), as a node would
    receive it: for a node to run its analysis once before its first real test (imports, caches, memory)."""
    from pantomon_core.model.faults import apply_faults
    from pantomon_core.rig.shaker import Release
    from pantomon_core.rig.simulation import SimulationConfig, simulate_test

    r = simulate_test(apply_faults(PantographParams()), Release(hold_s=2.0),
                      SimulationConfig(rate_hz=rate_hz, duration_s=duration_s))
    t = 1.0 + r.t_s
    release = None if r.release_s is None else 1.0 + r.release_s
    events = tuple(messages.test_event("warm-up", kind, stamp, {"kind": "release"} if kind == "start" else None)
                   for kind, stamp in (("start", float(t[0])), ("release", release), ("end", float(t[-1])))
                   if stamp is not None)
    return Segment("warm-up", t, r.frame_specific_force, t.copy(), r.head_specific_force.copy(), release,
                   start_s=float(t[0]), end_s=float(t[-1]), events=events)
