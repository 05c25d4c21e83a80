"""Per-test buffering of two accelerometer streams, ROS-free (unit-tested without rclpy).

A test is delimited by the exciter's test events (start, release, end, abort) when there are any; with a
real accelerometer driver and no exciter, by auto-detection: the vertical specific force leaving its
at-rest level by more than ``threshold_mps2`` starts a test (``pre_s`` of rest before it kept), and
``quiet_s`` back at rest ends it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


class Channel:
    """A growable buffer of stamped samples: stamps (s) and specific force (x, y, z)."""

    def __init__(self, capacity: int = 4096) -> None:
        self._t = np.empty(capacity)
        self._a = np.empty((capacity, 3))
        self.n = 0

    def append(self, t_s: float, xyz: tuple[float, float, float]) -> None:
        if self.n == self._t.shape[0]:
            self._t = np.concatenate([self._t, np.empty_like(self._t)])
            self._a = np.concatenate([self._a, np.empty_like(self._a)])
        self._t[self.n] = t_s
        self._a[self.n] = xyz
        self.n += 1

    @property
    def t(self) -> FloatArray:
        return self._t[:self.n]

    @property
    def a(self) -> FloatArray:
        return self._a[:self.n]

    def keep_after(self, t0_s: float) -> None:
        """Drop samples stamped before ``t0_s``."""
        i = int(np.searchsorted(self.t, t0_s, side="left"))
        if i:
            self._t[:self.n - i] = self._t[i:self.n]
            self._a[:self.n - i] = self._a[i:self.n]
            self.n -= i

    def latest(self) -> float:
        return float(self._t[self.n - 1]) if self.n else -np.inf


@dataclass(frozen=True)
class Segment:
    """One test's data, both channels on the frame channel's stamps.

    Attributes:
        test_id: from the test events, or ``auto-N``.
        t_s: stamps, s (ROS time), shape (n,).
        frame_xyz, head_xyz: specific force, m/s^2, shape (n, 3).
        release_s: the release instant (ROS time) from a release event, or None.
        aborted: the exciter aborted the test (reason in ``reason``).
    """

    test_id: str
    t_s: FloatArray
    frame_xyz: FloatArray
    head_xyz: FloatArray
    release_s: float | None
    aborted: bool = False
    reason: str = ""


def align(tf: FloatArray, af: FloatArray, th: FloatArray, ah: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Both channels on common stamps: identical stamps as they are, else the head interpolated onto the
    frame's stamps inside the span both cover."""
    if tf.shape == th.shape and np.array_equal(tf, th):
        return tf.copy(), af.copy(), ah.copy()
    if tf.size == 0 or th.size == 0:
        return np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
    inside = (tf >= th[0]) & (tf <= th[-1])
    t = tf[inside]
    head = np.column_stack([np.interp(t, th, ah[:, k]) for k in range(3)])
    return t.copy(), af[inside].copy(), head


class Segmenter:
    """Cuts the two streams into tests; see the module docstring."""

    def __init__(self, auto: bool = True, threshold_mps2: float = 0.05, quiet_s: float = 10.0,
                 pre_s: float = 2.0, max_s: float = 900.0) -> None:
        self.auto = auto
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
        self._rest: float | None = None
        self._last_active_s: float | None = None

    @property
    def recording(self) -> bool:
        return self.test_id is not None

    # --- events --------------------------------------------------------------------------------------
    def on_event(self, event: dict[str, object]) -> Segment | None:
        """A test event (validated): may complete an aborted test at once."""
        kind = event["event"]
        test_id = str(event["test_id"])
        stamp = float(event["stamp_s"])  # type: ignore[arg-type]
        if kind == "start":
            self._begin(test_id, stamp, from_events=True)
        elif kind == "release" and test_id == self.test_id:
            self.release_s = stamp
        elif kind == "end" and test_id == self.test_id:
            self.end_s = stamp
            return self._maybe_complete()
        elif kind == "abort" and test_id == self.test_id:
            seg = self._cut(self.latest(), aborted=True, reason=str(event.get("reason", "aborted")))
            self._reset()
            return seg
        return None

    def _begin(self, test_id: str, start_s: float, from_events: bool) -> None:
        self.test_id = test_id
        self.start_s = start_s
        self.release_s = None
        self.end_s = None
        self.from_events = from_events
        self._last_active_s = None
        for ch in (self.frame, self.head):
            ch.keep_after(start_s)

    def _reset(self) -> None:
        self.test_id = None
        self.start_s = self.release_s = self.end_s = None
        self.from_events = False
        self._rest = None

    # --- samples -------------------------------------------------------------------------------------
    def add(self, channel: str, t_s: float, xyz: tuple[float, float, float]) -> Segment | None:
        ch = self.frame if channel == "frame" else self.head
        ch.append(t_s, xyz)
        if not self.recording:
            if ch is self.frame:
                for c in (self.frame, self.head):
                    c.keep_after(t_s - self.pre_s)
                if self.auto:
                    self._auto_idle(t_s, xyz)
            return None
        if self.start_s is not None and t_s - self.start_s > self.max_s:
            seg = self._cut(t_s, aborted=True, reason=f"test longer than {self.max_s:g} s: cut")
            self._reset()
            return seg
        if not self.from_events and ch is self.frame:
            return self._auto_recording(t_s, xyz)
        return self._maybe_complete()

    def latest(self) -> float:
        return min(self.frame.latest(), self.head.latest())

    def _deviation(self, xyz: tuple[float, float, float]) -> float:
        g = float(np.linalg.norm(xyz))
        if self._rest is None:
            self._rest = g
        return abs(g - self._rest)

    def _auto_idle(self, t_s: float, xyz: tuple[float, float, float]) -> None:
        dev = self._deviation(xyz)
        if dev > self.threshold_mps2:
            self.auto_count += 1
            self._begin(f"auto-{self.auto_count}", max(self.frame.t[0], t_s - self.pre_s), from_events=False)
            self._last_active_s = t_s
        else:
            assert self._rest is not None
            self._rest += 0.01 * (float(np.linalg.norm(xyz)) - self._rest)  # slow tracking of the rest level

    def _auto_recording(self, t_s: float, xyz: tuple[float, float, float]) -> Segment | None:
        if self._deviation(xyz) > self.threshold_mps2:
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

    def _maybe_complete(self) -> Segment | None:
        if self.end_s is not None and self.latest() >= self.end_s:
            seg = self._cut(self.end_s, aborted=False)
            self._reset()
            return seg
        return None

    def _cut(self, end_s: float, aborted: bool, reason: str = "") -> Segment:
        assert self.test_id is not None and self.start_s is not None
        parts = []
        for ch in (self.frame, self.head):
            sel = (ch.t >= self.start_s) & (ch.t <= end_s)
            parts.append((ch.t[sel], ch.a[sel]))
        t, f, h = align(parts[0][0], parts[0][1], parts[1][0], parts[1][1])
        return Segment(self.test_id, t, f, h, self.release_s, aborted, reason)
