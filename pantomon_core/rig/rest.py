"""At rest: when the pantograph is still enough for a test to start from it, and for a test to be judged from it.

A release test assumes that the pantograph is at rest before the release: the frame held at the preload and the pan
head still on its springs. A plant still ringing from an earlier release (a test aborted at its preload, a restart
right after one) breaks that assumption, and the pan head, undamped on its springs while the shaker holds the frame,
carries the swing through the approach and the hold into the release: the response then is not the model's, and a
judgement of it is wrong (a leaking dashpot judged "nonlinear"). So one rule, used in two places:

- the exciter (``pantomon_ros.exciter``) starts a test only when both accelerometers have been at rest over its
  settle window (``rest.window_s``, default :data:`REST_WINDOW_S`), and otherwise refuses ``~/start`` naming the
  motion it measured (:class:`RestMonitor`);
- the judgement (``pantomon analyse`` and the live health judge alike) answers UNKNOWN for a test whose hold before
  the release is not at rest (:func:`pantomon_core.method.reconstruction.reconstruct` and the looks'
  :func:`pantomon_core.method.early.early_fit_data`, on the hold's samples that give the gravity level).

The rule (:func:`motion_mps2`, :func:`allowed_motion_mps2`): a reading is at rest when the peak-to-peak spread of its
means over :data:`BLOCK_S` (20 ms: a swing of the pan head, up to ~10 Hz, passes almost whole, the white noise is
averaged down) is at most ``max(limit, NOISE_SIGMAS x its noise over a block)``, with the noise per sample measured
from the reading's second differences (which a swing barely enters) and ``limit`` :data:`REST_MOTION_MPS2` unless
the exciter's ``rest.motion_mps2`` says otherwise. Every axis of the exciter's accelerometers, the vertical of the
hold's. Measured on simulated 20 mm release tests at 1 kHz with 0.02 m/s^2 of noise, the head left swinging by a
chosen amount: a clean hold moves 0.03 m/s^2 (the noise's own spread); a swing of
0.3 m/s^2 is still judged rightly (a healthy unit |z| 0.49 of its 2.99 threshold); one of 1.45 m/s^2 turns a healthy
unit FAULTY "nonlinear" (the issue's leaking dashpot swung by 6). The limit, 0.1, keeps a factor 3 from the
first and from the second.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from pantomon_core.signals import median
from pantomon_core.typing import FloatArray

REST_WINDOW_S = 2.0
"""How long both accelerometers must have been at rest for the exciter to start a test, s (``rest.window_s``)."""
REST_MOTION_MPS2 = 0.1
"""The largest peak-to-peak spread of a reading's 20 ms means in a hold at rest, m/s^2: the judgement's limit."""
REST_START_MOTION_MPS2 = 0.05
"""The exciter's limit before it starts a test, m/s^2 (``rest.motion_mps2``): half the judgement's, so that a test
started at rest is still at rest in its hold, a few seconds later (a start at 0.1 after an abort gave a hold of
0.101)."""
BLOCK_S = 0.02
"""The reading is averaged over blocks this long before its spread is taken, s."""
NOISE_SIGMAS = 8.0
"""A noisy sensor's allowance: this many standard deviations of its white noise over a block."""


def noise_std_mps2(values: FloatArray) -> float:
    """The per-sample white-noise standard deviation of a reading (shape (n,)), m/s^2, from the median absolute
    second difference (a slow swing barely enters it); 0 for fewer than 5 samples."""
    a = np.asarray(values, float)
    if a.shape[0] < 5:
        return 0.0
    return float(median(np.abs(np.diff(a, 2)))) / (0.6744897501960817 * math.sqrt(6.0))


def _block(rate_hz: float) -> int:
    return max(1, round(BLOCK_S * rate_hz))


def motion_mps2(values: FloatArray, rate_hz: float) -> float:
    """The peak-to-peak spread of a reading's means over :data:`BLOCK_S` (``values`` shape (n,), m/s^2, sampled at
    ``rate_hz``), m/s^2; 0 for fewer samples than one block."""
    a = np.asarray(values, float)
    m = _block(rate_hz)
    whole = a.shape[0] // m
    if whole == 0:
        return 0.0
    means = a[a.shape[0] - whole * m:].reshape(whole, m).mean(axis=1)
    return float(np.max(means) - np.min(means))


def allowed_motion_mps2(values: FloatArray, rate_hz: float, limit_mps2: float = REST_MOTION_MPS2) -> float:
    """The largest :func:`motion_mps2` of ``values`` that is at rest: ``limit_mps2``, or a noisy sensor's own
    spread of its block means (:data:`NOISE_SIGMAS` x its noise over a block) when that is larger, m/s^2."""
    return max(limit_mps2, NOISE_SIGMAS * noise_std_mps2(values) / math.sqrt(_block(rate_hz)))


@dataclass(frozen=True)
class Motion:
    """The largest motion measured on one reading: which (``name``), its :func:`motion_mps2` and the most allowed
    at rest (m/s^2), over ``span_s`` (s)."""

    name: str
    motion_mps2: float
    allowed_mps2: float
    span_s: float

    @property
    def at_rest(self) -> bool:
        return self.motion_mps2 <= self.allowed_mps2

    def describe(self) -> str:
        return (f"{self.name} moved {self.motion_mps2:.3g} m/s^2 peak to peak over {self.span_s:.2g} s (at rest: "
                f"at most {self.allowed_mps2:.3g})")


def largest_motion(readings: dict[str, tuple[FloatArray, float]], limit_mps2: float = REST_MOTION_MPS2) -> Motion:
    """The reading of ``readings`` (name -> its samples, shape (n,) or (n, k): each column its own reading, m/s^2,
    and their rate, Hz) that moves most for what is allowed at rest.

    Raises:
        ValueError: no reading.
    """
    worst: Motion | None = None
    for name, (values, rate_hz) in readings.items():
        arr = np.asarray(values, float)
        columns = arr.reshape(arr.shape[0], -1)
        for k in range(columns.shape[1]):
            col = columns[:, k]
            found = Motion(name, motion_mps2(col, rate_hz), allowed_motion_mps2(col, rate_hz, limit_mps2),
                           arr.shape[0] / rate_hz)
            if worst is None or found.motion_mps2 / found.allowed_mps2 > worst.motion_mps2 / worst.allowed_mps2:
                worst = found
    if worst is None:
        raise ValueError("no reading to tell rest from")
    return worst


class RestMonitor:
    """The last ``window_s`` (s, on the samples' own stamps) of each accelerometer's three axes, fed as they arrive,
    and whether they are at rest (:meth:`refusal`): the exciter's check before it starts a test. After the shaker
    let the frame go (:meth:`released`: an abort) the window starts again then: the swing it leaves reaches the
    samples only a moment later."""

    def __init__(self, window_s: float = REST_WINDOW_S, limit_mps2: float = REST_START_MOTION_MPS2) -> None:
        self.window_s = window_s
        self.limit_mps2 = limit_mps2
        self.blocks: dict[str, deque[tuple[FloatArray, FloatArray]]] = {}
        self.released_s = -math.inf
        self.settle_s = 0.0

    def feed(self, channel: str, t_s: FloatArray, xyz: FloatArray) -> None:
        """Samples of ``channel``: stamps ``t_s`` (s, shape (n,)) and specific force ``xyz`` (m/s^2, (n, 3))."""
        if self.window_s <= 0 or t_s.shape[0] == 0:
            return
        blocks = self.blocks.setdefault(channel, deque())
        blocks.append((np.asarray(t_s, float), np.asarray(xyz, float)))
        newest = float(t_s[-1])
        while len(blocks) > 1 and float(blocks[1][0][0]) <= newest - self.window_s:
            blocks.popleft()

    def released(self, t_s: float, settle_s: float = 0.0) -> None:
        """The shaker let the frame go at ``t_s`` (s, the samples' clock): only later samples show rest, and not
        before ``settle_s`` (s) have passed: the frame's slow swing (0.5 Hz) hardly shows in its acceleration (0.2 mm
        of it is 2 mm/s^2), yet a test started on it is misjudged (a start 4 s after an abort: FAULTY, nonlinear)."""
        self.released_s = max(self.released_s, t_s)
        self.settle_s = max(0.0, settle_s)

    def refusal(self, topics: dict[str, str]) -> str | None:
        """Why a test may not start now (None: both at rest over the window, or the check disabled by a window of
        0); ``topics``: each channel's topic, to name it."""
        if self.window_s <= 0:
            return None
        readings: dict[str, tuple[FloatArray, float]] = {}
        for channel, topic in topics.items():
            blocks = self.blocks.get(channel) or deque()
            t = np.concatenate([b[0] for b in blocks]) if blocks else np.zeros(0)
            keep = (t > float(t[-1]) - self.window_s) & (t > self.released_s) if t.shape[0] else np.zeros(0, bool)
            kept = t[keep]
            step = float(median(np.diff(t))) if t.shape[0] > 2 else 0.0
            heard = float(kept[-1] - kept[0]) if kept.shape[0] > 1 else 0.0
            if kept.shape[0] < 3 or heard < self.window_s * 0.999 - 1.5 * step:
                if math.isfinite(self.released_s) and t.shape[0] and float(t[0]) < self.released_s:
                    return (f"refused: the pantograph is not at rest yet: no accelerometer data yet over the "
                            f"{self.window_s:g} s (rest.window_s) since the shaker let the frame go "
                            f"{max(0.0, float(t[-1]) - self.released_s):.2g} s ago (an abort)")
                return (f"refused: no accelerometer data yet over the whole rest window on {topic} ({heard:.2g} s of "
                        f"the {self.window_s:g} s, rest.window_s, that must show the pantograph at rest)")
            readings[topic] = (np.concatenate([b[1] for b in blocks])[keep], (kept.shape[0] - 1) / heard)
        worst = largest_motion(readings, self.limit_mps2)
        if worst.at_rest:
            newest = max((float(b[-1][0][-1]) for b in self.blocks.values() if b), default=-math.inf)
            if math.isfinite(self.released_s) and newest < self.released_s + self.settle_s:
                return (f"refused: the pantograph is not at rest yet: the shaker let the frame go "
                        f"{max(0.0, newest - self.released_s):.2g} s ago (an abort), and it is left "
                        f"{self.settle_s:g} s to settle (the plan's settle_s)")
            return None
        return (f"refused: the pantograph is not at rest: {worst.describe()}, rest.motion_mps2; let it come to rest "
                "(a release or an abort leaves it ringing for seconds, a leaking dashpot for longer) and start again")


def hold_refusal(frame_vertical: FloatArray, head_vertical: FloatArray, rate_hz: float) -> str | None:
    """Why a test cannot be judged from the hold before its release (the vertical readings of the frame and the
    head over the hold's samples that give the gravity level, m/s^2, shape (n,), at ``rate_hz``): the pantograph
    was not at rest there; None when it was."""
    worst = largest_motion({"the frame accelerometer": (frame_vertical, rate_hz),
                            "the head accelerometer": (head_vertical, rate_hz)})
    if worst.at_rest:
        return None
    return (f"the pantograph was not at rest in the hold before the release ({worst.describe()} just before the "
            "release): the test did not start from rest (the plant still ringing from an earlier release or abort), "
            "so its response is not the model's; let it come to rest and test again")
