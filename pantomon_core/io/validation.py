"""Checks on a raw recording before it is judged: bad input gives a reason, never a false HEALTHY.

Each check either cleans the data in a way that cannot change the result beyond the analysis' own
accuracy, and says so in a warning, or refuses with :class:`~pantomon_core.errors.AnalysisError` whose
message tells the user what is wrong with the recording (the caller turns it into ``UNKNOWN``).

Policy (the README's table "Bad input: what pantomon does" lists every case):

- NaN or infinite stamps or readings: refused (the topic, how many, the first one's time).
- Stamps out of order: sorted by stamp (warning). Duplicates (same stamp, same reading): dropped
  (warning). The same stamp with different readings, or every sample on one stamp: refused.
- Each sensor's stamps less its delay (:class:`~pantomon_core.io.sensors.Sensors`). Two accelerometers that share
  their stamps (at least :data:`PAIR_FRACTION` of them, to 1 us) are paired by stamp, the exact path; a sample that
  has no partner is a dropped sample. Two on clocks of their own (their own rates, a clock rate difference, an
  offset, stamp jitter) are brought onto one time base (:mod:`pantomon_core.io.clocks`: each clock fitted from its
  stamps in the order received, the stream of the higher rate resampled at the other's samples); refused only where
  they cannot be reconciled (stamps going backwards beyond the jitter, a rate that changes during the test, an
  overlap under 90 % of the test).
- Dropped samples: gaps of at most :data:`MAX_FILLED_GAP_SAMPLES` consecutive missing samples, and at most
  :data:`MAX_FILLED_FRACTION` of the recording, are filled by linear interpolation (warning: the motion
  is below 10 Hz, and what enters the result is its integral); longer gaps, and any gap at the release
  step (whose area is the velocity the frame gains), are refused.
- Gravity (the median reading, the recording being mostly at rest) must be ``+9.81 m/s^2`` along each sensor's
  up (its mount: ``+z`` by default, REP 103): readings near 1 (g) or 1000 (milli-g) are refused naming the unit;
  another magnitude, no gravity at all (a gravity-compensated driver), gravity on another axis or sign (the
  sensor mounted otherwise than said) and a tilt beyond :data:`MAX_TILT_DEG` are refused naming what was found.
  The vertical is read along the mount's up within :data:`PROJECT_TILT_DEG`, and beyond that projected on the
  direction of gravity measured at rest.
- Saturation: a flat top (at least 3 equal samples at the largest or smallest reading, away from rest,
  many more than a smooth quantised peak leaves in its top step) is refused: the sensor's range is too
  small.
- A vertical reading constant over the whole recording (a dead sensor, or a range below gravity): refused.
- Linear range: a release test's preload beyond :data:`LINEAR_RANGE_M` is refused: from the test event's
  excitation when recorded, from the initial state both accelerometers' first readings after the release imply
  (``K x0 = -M a0``, any initial state: the paper's, the rig's; before the reconstruction), and from the
  reconstructed initial displacement (after it, :func:`check_result`).
- Test events (JSON on ``std_msgs/String``) failing their schema are ignored (warning); an aborted test,
  or an excitation other than a release, is refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import AnalysisError, ParameterError
from pantomon_core.io import clocks
from pantomon_core.io.sensors import Sensors
from pantomon_core.model.constants import LINEAR_RANGE_M, STANDARD_GRAVITY_MPS2
from pantomon_core.model.lumped import state_matrix
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.accelerometer import AXIS_MOUNTS, Mount
from pantomon_core.signals import median, robust_noise_std
from pantomon_core.typing import FloatArray

GRAVITY_TOLERANCE = 0.1
"""Accepted relative deviation of the reading at rest from standard gravity (local g, sensor scale)."""
MAX_TILT_DEG = 15.0
"""A sensor whose gravity at rest is further than this from its mount's up is refused (mounted otherwise than
said)."""
WARN_TILT_DEG = 5.0
"""Beyond this tilt a note says the vertical was projected."""
PROJECT_TILT_DEG = 1.0
"""Up to this tilt the vertical is the reading along the mount's up (short of the true vertical by at most
``1 - cos 1 deg`` = 1.5e-4, less than a 0.05 m/s^2 bias across the sensor makes the measured direction uncertain,
0.3 deg); beyond it, the reading projected on the direction of gravity measured at rest."""
MAX_FILLED_GAP_SAMPLES = 3
"""Longest run of consecutive dropped samples that is filled by interpolation."""
MAX_FILLED_FRACTION = 0.01
"""Largest fraction of dropped samples in a recording that is filled by interpolation."""
RELEASE_GUARD_S = 0.05
"""No gap is filled this close (s) to the release step."""
MIN_SAMPLES = 3
PAIR_FRACTION = 0.9
"""At least this fraction of the samples must be shared (by stamp) by the two accelerometers."""
SATURATION_RUN = 3
"""So many equal samples at a channel's extreme make a flat top worth checking for saturation."""
SATURATION_RATIO = 3.0
"""A flat top dwells more than this many times as long at the extreme as in the next step below (+2)."""
EXCITATION_MARGIN = 2.0
"""The acceleration pre-check refuses only when the implied preload exceeds the limit by this factor.

The precise check uses the reconstructed displacement.
"""

def median5(v: FloatArray) -> FloatArray:
    """The running median of 5 samples, the ends repeated: a spike of one or two samples does not pass it.

    Parameters
    ----------
    v : ndarray of float, shape (n,)
        The samples.

    Returns
    -------
    ndarray of float, shape (n,)
        Their running median: ``scipy.ndimage.median_filter(v, 5, mode="nearest")``, with numpy alone.
    """
    padded = np.pad(np.asarray(v, float), 2, mode="edge")
    return np.asarray(median(np.lib.stride_tricks.sliding_window_view(padded, 5), axis=1))


def median3(v: FloatArray) -> FloatArray:
    """The running median of 3 samples, the ends repeated: a one-sample spike does not pass it.

    Parameters
    ----------
    v : ndarray of float, shape (n,)
        The samples.

    Returns
    -------
    ndarray of float, shape (n,)
        Their running median.

    Notes
    -----
    The middle of each three by comparisons (``max(min(a, b), min(max(a, b), c))``: one of the three, as
    ``numpy.median`` picks it, NaN where there is one) rather than a median per window.
    """
    padded = np.pad(np.asarray(v, float), 1, mode="edge")
    a, b, c = padded[:-2], padded[1:-1], padded[2:]
    return np.asarray(np.maximum(np.minimum(a, b), np.minimum(np.maximum(a, b), c)))


def _sorted_median(s: FloatArray) -> float:
    """``numpy.median`` of the values sorted ascending in ``s`` (the middle one, or the mean of the middle two)."""
    n = s.shape[0]
    return float(s[n // 2]) if n % 2 else float(np.mean(s[n // 2 - 1:n // 2 + 1]))


AXES = AXIS_MOUNTS
"""Vertical-axis names (``+z`` is REP 103's up) to (axis index, sign)."""


@dataclass(frozen=True)
class CleanRecording:
    """A recording that passed the checks.

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        Stamps, s (the input's clock), strictly increasing, no gaps.
    frame_xyz : ndarray of float, shape (n, 3)
        The frame accelerometer's readings, m/s^2.
    head_xyz : ndarray of float, shape (n, 3)
        The head accelerometer's readings, m/s^2.
    frame_vertical : ndarray of float, shape (n,)
        The frame's vertical specific force (gravity included), up positive, m/s^2.
    head_vertical : ndarray of float, shape (n,)
        The head's, likewise.
    warnings : tuple of str
        What was cleaned, one sentence each.
    noise_scale : tuple of (float, float)
        Per accelerometer, what the noise measured on its vertical (from first differences) is to be multiplied by
        to be the white noise of the same density in the signal's band (1 unless it was resampled:
        :func:`pantomon_core.io.clocks.resample`).
    sensors : dict of str to object
        How each sensor was read and paired, for the result (JSON: mount, measured gravity direction, tilt, delay;
        the pairing, rates, jitter).
    """

    t_s: FloatArray
    frame_xyz: FloatArray
    head_xyz: FloatArray
    frame_vertical: FloatArray
    head_vertical: FloatArray
    warnings: tuple[str, ...] = ()
    noise_scale: tuple[float, float] = (1.0, 1.0)
    sensors: dict[str, Any] = field(default_factory=dict)


def _as_series(stamps: npt.ArrayLike, xyz: npt.ArrayLike, name: str) -> tuple[FloatArray, FloatArray]:
    t = np.asarray(stamps, dtype=np.float64).reshape(-1)
    a = np.asarray(xyz, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] != t.shape[0]:
        raise AnalysisError(f"{name}: {t.shape[0]} stamps but readings of shape {a.shape}; expected (n, 3)")
    if t.shape[0] == 0:
        raise AnalysisError(f"{name}: no samples")
    return t, a


def check_finite(stamps: FloatArray, xyz: FloatArray, name: str) -> None:
    """Refuse NaN or infinite stamps or readings.

    Parameters
    ----------
    stamps : ndarray of float, shape (n,)
        The samples' stamps, s.
    xyz : ndarray of float, shape (n, 3)
        The readings (x, y, z), m/s^2.
    name : str
        The sensor, in the refusals' words.

    Raises
    ------
    AnalysisError
        A NaN or infinite stamp or reading, naming how many and when the first one is.
    """
    if np.isfinite(stamps).all() and np.isfinite(xyz).all():
        return
    bad_t = ~np.isfinite(stamps)
    if np.any(bad_t):
        raise AnalysisError(f"{name}: {int(np.count_nonzero(bad_t))} sample(s) with a NaN or infinite stamp")
    bad = ~np.all(np.isfinite(xyz), axis=1)
    if np.any(bad):
        first = float(stamps[bad][np.argmin(stamps[bad])] - np.min(stamps))
        axes = "".join(a for i, a in enumerate("xyz") if np.any(~np.isfinite(xyz[:, i])))
        raise AnalysisError(
            f"{name}: {int(np.count_nonzero(bad))} NaN or infinite reading(s) (axis {', '.join(axes)}), the first "
            f"{first:.3f} s into the recording: the sensor or its driver failed; the recording cannot be judged")


def order_stamps(stamps: FloatArray, xyz: FloatArray, name: str) -> tuple[FloatArray, FloatArray, list[str]]:
    """Sort samples by stamp and drop exact duplicates.

    Parameters
    ----------
    stamps : ndarray of float, shape (n,)
        The samples' stamps, s.
    xyz : ndarray of float, shape (n, 3)
        The readings (x, y, z), m/s^2.
    name : str
        The sensor, in the refusals' words.

    Returns
    -------
    stamps : ndarray of float, shape (m,)
        The stamps, strictly increasing.
    xyz : ndarray of float, shape (m, 3)
        Their readings.
    warnings : list of str
        What was sorted or dropped, a sentence each.

    Raises
    ------
    AnalysisError
        Every sample has the same stamp, or repeated stamps carry different readings.
    """
    warnings: list[str] = []
    n = stamps.shape[0]
    if n > 1 and float(np.min(stamps)) == float(np.max(stamps)):
        raise AnalysisError(f"{name}: all {n} samples have the same stamp: the driver does not stamp its messages")
    back = int(np.count_nonzero(np.diff(stamps) < 0))
    if back:
        order = np.argsort(stamps, kind="stable")
        stamps = stamps[order]
        xyz = xyz[order]
        warnings.append(f"{name}: {back} sample(s) arrived out of stamp order; sorted by stamp")
    same = np.diff(stamps) == 0
    if np.any(same):
        differ = same & np.any(xyz[1:] != xyz[:-1], axis=1)
        if np.any(differ):
            k = int(np.nonzero(differ)[0][0])
            raise AnalysisError(
                f"{name}: {int(np.count_nonzero(differ))} stamp(s) repeated with different readings (the first "
                f"{float(stamps[k] - stamps[0]):.3f} s into the recording): the stamps cannot be trusted")
        keep = np.concatenate([[True], ~same])
        warnings.append(f"{name}: {int(np.count_nonzero(same))} duplicate sample(s) (same stamp, same reading) "
                        "dropped")
        stamps = stamps[keep]
        xyz = xyz[keep]
    return stamps, xyz, warnings


def pair_by_stamp(frame_t: FloatArray, frame_xyz: FloatArray, head_t: FloatArray, head_xyz: FloatArray,
                  ) -> tuple[FloatArray, FloatArray, FloatArray, list[str]]:
    """The samples the two accelerometers share (stamps equal to 1 us).

    Parameters
    ----------
    frame_t : ndarray of float, shape (n,)
        The frame accelerometer's stamps, s, strictly increasing.
    frame_xyz : ndarray of float, shape (n, 3)
        Its readings, m/s^2.
    head_t : ndarray of float, shape (k,)
        The head accelerometer's stamps, s, strictly increasing.
    head_xyz : ndarray of float, shape (k, 3)
        Its readings, m/s^2.

    Returns
    -------
    stamps : ndarray of float, shape (m,)
        The shared stamps.
    frame_xyz : ndarray of float, shape (m, 3)
        The frame's readings at them.
    head_xyz : ndarray of float, shape (m, 3)
        The head's.
    warnings : list of str
        The samples without a partner, counted: they are left out (a dropped sample, found by :func:`fill_gaps`).

    Raises
    ------
    AnalysisError
        Too few samples are shared.
    """
    if frame_t.shape == head_t.shape and np.array_equal(frame_t, head_t):
        return frame_t, frame_xyz, head_xyz, []
    common, fi, hi = np.intersect1d(np.round(frame_t, 6), np.round(head_t, 6), return_indices=True)
    most = max(frame_t.shape[0], head_t.shape[0])
    if common.shape[0] < PAIR_FRACTION * most:
        raise AnalysisError(
            f"the two accelerometers' samples do not share stamps ({common.shape[0]} of {most} in common): they "
            "must be sampled together (one clock, the same stamps)")
    warnings = []
    lone_f = frame_t.shape[0] - common.shape[0]
    lone_h = head_t.shape[0] - common.shape[0]
    if lone_f or lone_h:
        warnings.append(f"{lone_f} frame and {lone_h} head sample(s) without a partner on the other accelerometer "
                        "left out")
    return frame_t[fi], frame_xyz[fi], head_xyz[hi], warnings


def release_step_time(stamps: FloatArray, frame_vertical: FloatArray) -> float:
    """Where the frame's acceleration step (the release) is, roughly.

    Parameters
    ----------
    stamps : ndarray of float, shape (n,)
        The samples' stamps, s.
    frame_vertical : ndarray of float, shape (n,)
        The frame's vertical specific force, m/s^2.

    Returns
    -------
    float
        The stamp of the first sample beyond half the largest deviation from the level at the end, s (a 5-sample
        median filter keeps a glitch from counting).
    """
    n = frame_vertical.shape[0]
    smooth = median5(frame_vertical) if n >= 5 else frame_vertical
    dev = np.abs(smooth - float(median(smooth[-max(3, n // 10):])))
    return float(stamps[int(np.argmax(dev > 0.5 * float(np.max(dev))))])


def fill_gaps(stamps: FloatArray, frame_xyz: FloatArray, head_xyz: FloatArray,
              frame_vertical: FloatArray | None = None, max_gap_samples: int = MAX_FILLED_GAP_SAMPLES,
              max_fraction: float = MAX_FILLED_FRACTION) -> tuple[FloatArray, FloatArray, FloatArray, list[str]]:
    """Fill short runs of dropped samples by linear interpolation.

    Parameters
    ----------
    stamps : ndarray of float, shape (n,)
        The stamps, s, strictly increasing.
    frame_xyz : ndarray of float, shape (n, 3)
        The frame accelerometer's readings, m/s^2.
    head_xyz : ndarray of float, shape (n, 3)
        The head accelerometer's.
    frame_vertical : ndarray of float, shape (n,), optional
        The frame's vertical specific force, m/s^2, where the release step is found.
    max_gap_samples : int
        The longest run of dropped samples filled.
    max_fraction : float
        The largest fraction of the recording filled.

    Returns
    -------
    stamps : ndarray of float, shape (m,)
        The stamps, gaps filled.
    frame_xyz : ndarray of float, shape (m, 3)
        The frame's readings.
    head_xyz : ndarray of float, shape (m, 3)
        The head's.
    warnings : list of str
        The gaps filled, counted.

    Raises
    ------
    pantomon_core.errors.AnalysisError
        Too few samples, long or many gaps, or a gap within :data:`RELEASE_GUARD_S` of the release step, whose
        area (the velocity the frame gains) interpolation would change.
    """
    return _fill_gaps(stamps, frame_xyz, head_xyz, frame_vertical, max_gap_samples, max_fraction)[:4]


def _fill_gaps(stamps: FloatArray, frame_xyz: FloatArray, head_xyz: FloatArray, frame_vertical: FloatArray | None,
               max_gap_samples: int, max_fraction: float, step_s: float | None = None
               ) -> tuple[FloatArray, FloatArray, FloatArray, list[str], float | None]:
    """:func:`fill_gaps`, and the median sample period of the stamps returned when no gap was filled (else None), s.

    ``step_s``: the release step's instant when known (instead of finding it in ``frame_vertical``).
    """
    n = stamps.shape[0]
    if n < MIN_SAMPLES:
        raise AnalysisError(f"recording too short: {n} sample(s)")
    dt = np.diff(stamps)
    nominal = float(median(dt))
    gap_at = np.nonzero(dt > 1.5 * nominal)[0]
    if gap_at.size == 0:
        return stamps, frame_xyz, head_xyz, [], nominal
    missing = np.rint(dt[gap_at] / nominal).astype(np.int64) - 1
    missing = np.maximum(missing, 1)
    worst = int(np.argmax(dt[gap_at]))
    where = float(stamps[gap_at[worst]] - stamps[0])
    total = int(np.sum(missing))
    if int(np.max(missing)) > max_gap_samples or total > max_fraction * n:
        raise AnalysisError(
            f"{gap_at.size} gap(s) in the samples (dropped messages), {total} sample(s) missing in all; the "
            f"largest, {float(dt[gap_at[worst]]):.3g} s ({int(missing[worst])} sample(s)), "
            f"{where:.3f} s into the recording. Up to {max_gap_samples} consecutive and "
            f"{100 * max_fraction:g} % of the samples are filled; check the sensor link and the recorder")
    if frame_vertical is not None or step_s is not None:
        step = release_step_time(stamps, frame_vertical) if step_s is None else step_s  # type: ignore[arg-type]
        near = (stamps[gap_at + 1] >= step - RELEASE_GUARD_S) & (stamps[gap_at] <= step + RELEASE_GUARD_S)
        if np.any(near):
            k = int(gap_at[np.nonzero(near)[0][0]])
            raise AnalysisError(
                f"{int(missing[np.nonzero(near)[0][0]])} sample(s) dropped at the release "
                f"({float(stamps[k] - stamps[0]):.3f} s into the recording): the frame's acceleration step cannot "
                "be interpolated; repeat the test")
    new_t = [stamps]
    for k, m in zip(gap_at.tolist(), missing.tolist(), strict=True):
        new_t.append(stamps[k] + (stamps[k + 1] - stamps[k]) * np.arange(1, m + 1) / (m + 1))
    t = np.sort(np.concatenate(new_t))
    f = np.column_stack([np.interp(t, stamps, frame_xyz[:, i]) for i in range(3)])
    h = np.column_stack([np.interp(t, stamps, head_xyz[:, i]) for i in range(3)])
    return t, f, h, [f"{total} dropped sample(s) in {gap_at.size} gap(s) filled by linear interpolation"], None


def check_gravity(xyz: FloatArray, name: str, vertical_axis: str = "+z") -> list[str]:
    """Check that the reading at rest is +9.81 m/s^2 along the vertical axis.

    Parameters
    ----------
    xyz : ndarray of float, shape (n, 3)
        The readings (x, y, z), m/s^2.
    name : str
        The sensor, in the refusals' words.
    vertical_axis : str
        The sensor axis that points up, ``+x`` ... ``-z``.

    Returns
    -------
    list of str
        Warnings: a tilt beyond :data:`WARN_TILT_DEG`.

    Raises
    ------
    AnalysisError
        An unknown axis, or gravity not found along it (the refusal names what was found).

    Notes
    -----
    The reading at rest is the median of each axis (a release test is mostly at rest or nearly so).
    """
    if vertical_axis not in AXES:
        raise AnalysisError(f"unknown vertical axis {vertical_axis!r}; use one of {', '.join(AXES)}")
    return _read_vertical(median(xyz, axis=0), name, Mount.parse(vertical_axis))[1]


@dataclass(frozen=True)
class VerticalReading:
    """How a sensor's vertical is read.

    Parameters
    ----------
    direction : tuple of (float, float, float)
        The unit vector read along, in the sensor's frame: its mount's up, or gravity's measured direction.
    axis : tuple of (int, float) or None
        One axis and its sign, read off exactly; None: along ``direction``.
    record : dict of str to object
        How it was found, for the result (JSON).
    """

    direction: tuple[float, float, float]
    axis: tuple[int, float] | None
    record: dict[str, Any]

    def of(self, xyz: FloatArray) -> FloatArray:
        """The vertical specific force of readings.

        Parameters
        ----------
        xyz : ndarray of float, shape (n, 3)
            The readings, m/s^2.

        Returns
        -------
        ndarray of float, shape (n,)
            Their vertical specific force, up positive, m/s^2.
        """
        if self.axis is not None:
            i, sign = self.axis
            return np.asarray(sign * xyz[:, i], dtype=np.float64)
        return np.asarray(xyz @ np.asarray(self.direction, float), dtype=np.float64)


def _mount_remedy(role: str, found: str = "") -> str:
    """How a user says a sensor's mount (``role``: frame or head), for a refusal's remedy."""
    if not role:
        return ""
    value = found or "rpy:ROLL,PITCH,YAW"
    return (f"; if it is mounted so, say it (`--{role}-mount {value}` on the command line, the nodes' "
            f"`{role}_sensor.mount`, the parameter file's sensors.{role}.mount)")


def _read_vertical(rest: FloatArray, name: str, mount: Mount, role: str = "") -> tuple[VerticalReading, list[str]]:
    """How to read a sensor's vertical from its reading at rest (the median of each axis, (3,)) and its mount.

    With the warnings; refused (AnalysisError) when gravity is not about 9.81 m/s^2 within :data:`MAX_TILT_DEG` of
    the mount's up. ``role``: frame or head (names the setting in the remedy).
    """
    mag = float(np.linalg.norm(rest))
    g = STANDARD_GRAVITY_MPS2
    up_text = mount.text
    shown = "(" + ", ".join(f"{v + 0.0:.3f}" for v in np.round(rest, 3)) + ")"
    if mag < 0.1:
        raise AnalysisError(
            f"{name}: reads {mag:.3g} at rest, with no gravity in it: expected the specific force, about +9.81 "
            f"m/s^2 on {up_text} at rest (a gravity-compensated driver output cannot be checked for axis and "
            "units)")
    for unit, scale in (("g", 1.0), ("milli-g", 1000.0)):
        if abs(mag / scale - 1.0) < GRAVITY_TOLERANCE:
            raise AnalysisError(
                f"{name}: the readings look like {unit}, not m/s^2 (at rest {shown}, magnitude {mag:.4g}; expected "
                f"9.81): convert to m/s^2 (multiply by {g / scale:.6g}) or set the driver to SI units (REP 103)")
    if abs(mag / g - 1.0) > GRAVITY_TOLERANCE:
        raise AnalysisError(
            f"{name}: gravity reads {mag:.4g} at rest {shown}, expected 9.81 m/s^2: the sensor's scale or units "
            "are wrong")
    up = np.asarray(mount.up, float)
    gravity = rest / mag
    tilt = math.degrees(math.acos(float(np.clip(np.dot(gravity, up), -1.0, 1.0))))
    if tilt > MAX_TILT_DEG:
        k = int(np.argmax(np.abs(rest)))
        found = ("+" if rest[k] > 0 else "-") + "xyz"[k]
        found_tilt = math.degrees(math.acos(min(1.0, abs(float(rest[k])) / mag)))
        if mount.axis is not None and found != up_text and found_tilt <= MAX_TILT_DEG:
            raise AnalysisError(
                f"{name}: gravity is on {found} ({float(rest[k]):+.2f} m/s^2 at rest), expected on {up_text} "
                f"(z up, REP 103): the sensor is mounted otherwise (on its side or upside down)"
                f"{_mount_remedy(role, found)}; or mount it with {up_text} up")
        remedy = _mount_remedy(role)
        raise AnalysisError(f"{name}: tilted {tilt:.1f} deg from the vertical its mount {up_text} gives (at rest "
                            f"{shown} m/s^2); at most {MAX_TILT_DEG:g} deg is accepted: mount it with {up_text} up"
                            + (f", or give its mount as the rotation from its frame to the pantograph's{remedy}"
                               if remedy else ""))
    record = {"mount": up_text, "up": [float(x) for x in up],
              "gravity_direction": [round(float(x), 6) for x in gravity], "tilt_deg": round(tilt, 3)}
    if tilt <= PROJECT_TILT_DEG:
        reading = VerticalReading(mount.up, mount.axis, record | {"vertical": "along its mount's up"})
    else:
        direction = (float(gravity[0]), float(gravity[1]), float(gravity[2]))
        reading = VerticalReading(direction, None, record | {"vertical": "along gravity measured at rest"})
    notes = []
    if tilt > WARN_TILT_DEG:
        notes.append(f"{name}: tilted {tilt:.1f} deg from its mount's up: the vertical taken along gravity's "
                     "direction measured at rest")
    return reading, notes


def vertical(xyz: FloatArray, vertical_axis: str = "+z") -> FloatArray:
    """The reading along a vertical axis.

    Parameters
    ----------
    xyz : ndarray of float, shape (n, 3)
        The readings (x, y, z), m/s^2.
    vertical_axis : str
        The sensor axis that points up, ``+x`` ... ``-z``.

    Returns
    -------
    ndarray of float, shape (n,)
        The reading along it, up positive, m/s^2.
    """
    axis, sign = AXES[vertical_axis]
    return np.asarray(sign * xyz[:, axis], dtype=np.float64)


def check_saturation(v: FloatArray, name: str) -> None:
    """Refuse a channel flat-topped at its largest or smallest reading: the sensor saturated.

    Parameters
    ----------
    v : ndarray of float, shape (n,)
        The channel's readings, m/s^2.
    name : str
        The sensor, in the refusals' words.

    Raises
    ------
    pantomon_core.errors.AnalysisError
        A flat top: the sensor's range is too small for the test.

    Notes
    -----
    A flat top is at least :data:`SATURATION_RUN` samples exactly at the extreme (away from the rest level,
    or at it when the signal goes only the other way: the range is below gravity), more than
    :data:`SATURATION_RATIO` times as many as in the next quantisation step below it (plus two, against the
    scatter of small counts). A smooth peak read by a quantised sensor dwells about as long in its top step
    as in the next (at most 2.4 times for a parabolic peak); a clipped one dwells there as long as the signal
    is beyond the range, and an unquantised signal repeats no value at all. A flat top shallower than about
    3 steps (or the noise) is not told from a peak, and matters as little.
    """
    _check_saturation(v, name)


def _check_saturation(v: FloatArray, name: str) -> float | None:
    """:func:`check_saturation`; returns the channel's median (None for too few samples to check)."""
    n = v.shape[0]
    if n < 2 * SATURATION_RUN:
        return None
    ordered = np.sort(v)  # the median, the distinct readings, the extremes and the counts at them from one sort
    rest = _sorted_median(ordered)
    top, bottom = float(ordered[-1]), float(ordered[0])
    same = 1e-9 * max(1.0, abs(top), abs(bottom))  # equal up to the rounding of a quantised reading
    distinct = ordered[np.concatenate([[True], ordered[1:] != ordered[:-1]])]
    steps = np.diff(distinct)
    steps = steps[steps > same]
    lsb = float(np.min(steps)) if steps.size else 0.0
    far = max(3.0 * lsb, 1e-3)
    near = 2.0 * max(same, 1.5 * lsb)  # beyond this from the extreme a reading counts in neither step
    for level, other, sign, side in ((top, bottom, 1.0, "top"), (bottom, top, -1.0, "bottom")):
        if abs(level - rest) <= far and abs(other - rest) <= max(far, 6.0 * robust_noise_std(v)):
            continue  # flat at rest both ways: no motion recorded (refused later as no release), not clipped
        # the readings within ``near`` of the extreme: the end of the sorted readings (``below`` grows
        # monotonically away from the extreme, and ``near`` is many roundings of it)
        if sign > 0:
            end = ordered[int(np.searchsorted(ordered, level - near, side="left")):]
        else:
            end = ordered[:int(np.searchsorted(ordered, level + near, side="right"))]
        below = sign * (level - end)
        at_top = int(np.count_nonzero(below <= same))
        next_step = int(np.count_nonzero((below > same) & (below <= 1.5 * lsb)))
        if at_top >= SATURATION_RUN and at_top > SATURATION_RATIO * (next_step + 2):
            share = f"{100 * at_top / n:.0f} % of the samples" if at_top >= 0.01 * n else f"{at_top} samples"
            raise AnalysisError(
                f"{name}: saturated: flat at its {side} reading {level:.4g} m/s^2 ({share}): the accelerations "
                "went beyond the sensor's range; use a larger range (or a smaller excitation)")
    return rest


def check_not_constant(v: FloatArray, name: str) -> None:
    """Refuse a vertical reading that never changes (no real sensor is that quiet).

    Parameters
    ----------
    v : ndarray of float, shape (n,)
        The vertical reading, m/s^2.
    name : str
        The sensor, in the refusals' words.

    Raises
    ------
    AnalysisError
        It never changes: no motion was recorded, or the sensor is dead or saturated over the whole recording.
    """
    if v.shape[0] >= 2 * SATURATION_RUN and float(np.min(v)) == float(np.max(v)):
        raise AnalysisError(
            f"{name}: reads a constant {float(v[0]):.4g} on the vertical axis over all {v.shape[0]} samples: no "
            "motion was recorded, or the sensor is dead or saturated (its range below that reading)")


FIRST_READINGS_S = 0.005
"""The first readings clear of the anti-alias filter's smear of the release step, s.

This long (at least :data:`FIRST_READINGS_MIN` samples) from this long (at least :data:`SMEAR_SAMPLES`) after the
step on.
"""
SMEAR_SAMPLES = 4.5
"""The anti-alias filter smears the step over about four output samples (a linear-phase FIR of 8 output samples).

At a low rate that is longer than :data:`FIRST_READINGS_S` (45 ms at 100 Hz), and a reading inside it is not yet
the response (at 100 Hz the paper's 20 mm read as 33 mm and the head at 11 mm from its equilibrium).
"""
FIRST_READINGS_MIN = 3


def release_accelerations(frame_vertical: FloatArray, head_vertical: FloatArray, rate_hz: float,
                          params: PantographParams | None = None) -> tuple[float, float]:
    """Both DOFs' accelerations from rest at the release instant, roughly.

    Parameters
    ----------
    frame_vertical : ndarray of float, shape (n,)
        The frame's vertical specific force, m/s^2.
    head_vertical : ndarray of float, shape (n,)
        The head's, m/s^2.
    rate_hz : float
        The sample rate, Hz.
    params : PantographParams, optional
        The model that carries the first clear readings back to the step; None: the default
        :class:`PantographParams`.

    Returns
    -------
    frame_mps2 : float
        The frame's acceleration at the release, m/s^2.
    head_mps2 : float
        The head's, m/s^2.

    Notes
    -----
    The step is the first sample beyond half the frame's largest deviation from its median (the readings 3-sample
    median filtered against a spike; the median is the reading at rest). The anti-alias filter smears it over a
    few samples, so the first readings clear of it (:data:`FIRST_READINGS_S` after the step, at least two samples)
    are carried back to the step by the model: over those milliseconds the frame's damper and the pan head's mode
    already change the readings by several percent (``a(t) = G(t) x0`` with ``G(t)`` the acceleration rows of
    ``A exp(A t)`` on the displacements; ``x0`` by least squares over those readings, and ``a0 = G(0) x0 = -M^-1 K
    x0``). At 100 Hz the first clear reading is 50 ms after the release, and the model carries it back to within
    a few percent of the preload (``tests/core/rig/test_initial_state.py``): enough for a factor-two check of the
    preload.
    """
    p = params or PantographParams()
    n = frame_vertical.shape[0]
    smooth = [median3(v) for v in (frame_vertical, head_vertical)]
    rest = [float(median(v)) for v in smooth]
    dev = np.abs(smooth[0] - rest[0])
    half = 0.5 * float(np.max(dev))
    k = int(np.argmax(dev > half))
    # the step's instant: the sub-sample crossing of half the peak deviation (a linear-phase filter puts the step
    # there), in samples after sample k - 1
    crossing = 1.0
    if k > 0 and dev[k] > dev[k - 1]:
        crossing = float(np.clip((half - dev[k - 1]) / (dev[k] - dev[k - 1]), 0.0, 1.0))
    first = min(n - 1, k + max(2, math.ceil(FIRST_READINGS_S * rate_hz), math.ceil(SMEAR_SAMPLES)))
    idx = np.arange(first, min(n, first + max(FIRST_READINGS_MIN, math.ceil(FIRST_READINGS_S * rate_hz))))
    a = state_matrix(p)
    lam, vec = np.linalg.eig(a)
    inv = np.linalg.inv(vec)
    rows, targets = [], []
    for i in idx:
        tau = (i - (k - 1) - crossing) / rate_hz  # the step lies between samples k - 1 and k
        g = np.real((a @ vec * np.exp(lam * tau)) @ inv)[2:, :2]
        rows.append(g)
        targets.append([smooth[0][i] - rest[0], smooth[1][i] - rest[1]])
    x0 = np.linalg.lstsq(np.vstack(rows), np.concatenate(targets), rcond=None)[0]
    a0 = a[2:, :2] @ x0
    return float(a0[0]), float(a0[1])


def implied_initial_state(a0_mps2: tuple[float, float], params: PantographParams) -> tuple[float, float]:
    """The displacements a release from rest starts from, given both DOFs' first accelerations.

    Parameters
    ----------
    a0_mps2 : tuple of (float, float)
        The frame's and the head's accelerations at the release, m/s^2.
    params : PantographParams
        The model.

    Returns
    -------
    frame_m : float
        The frame's initial displacement, m.
    head_m : float
        The head's, m.

    Notes
    -----
    ``K x0 = -M a0``: at rest the velocities are zero, so the dampers do not act.
    """
    p = params
    m = np.diag([p.m_p, p.m_s])
    k = np.array([[p.k_p + p.k_s, -p.k_s], [-p.k_s, p.k_s]])
    x0 = -np.linalg.solve(k, m @ np.asarray(a0_mps2, float))
    return float(x0[0]), float(x0[1])


def check_excitation_size(frame_vertical: FloatArray, params: PantographParams | None = None,
                          limit_m: float = LINEAR_RANGE_M, head_vertical: FloatArray | None = None,
                          rate_hz: float | None = None) -> None:
    """Refuse accelerations that imply a preload far beyond the linear range.

    Parameters
    ----------
    frame_vertical : ndarray of float, shape (n,)
        The frame's vertical specific force, m/s^2.
    params : PantographParams, optional
        The model; None: the default :class:`PantographParams`.
    limit_m : float
        The linear range, m.
    head_vertical : ndarray of float, shape (n,), optional
        The head's vertical specific force, m/s^2.
    rate_hz : float, optional
        The sample rate, Hz (needed with ``head_vertical``).

    Raises
    ------
    AnalysisError
        The larger implied displacement exceeds ``EXCITATION_MARGIN * limit_m``.

    Notes
    -----
    Just after a release from rest at ``x0`` the accelerations are ``a0 = -M^-1 K x0``, whatever the initial state
    (the paper's, head at its equilibrium: ``-(k_p + k_s) x0 / m_p`` and ``k_s x0 / m_s``; the rig's, head at the
    frame's offset: ``-k_p x0 / m_p`` and 0): the initial state both accelerometers imply is ``x0 = -K^-1 M a0``
    (:func:`release_accelerations`, :func:`implied_initial_state`). Without the head's readings the frame's largest
    deviation from rest (5-sample median filtered) bounds its step, and the head is taken at the frame's offset.
    Refused when the larger implied displacement exceeds ``EXCITATION_MARGIN * limit_m``; :func:`check_result`
    checks the reconstructed ``x0``.
    """
    p = params or PantographParams()
    if frame_vertical.shape[0] < 5:
        return
    if head_vertical is None:
        peak = float(np.max(np.abs(median5(frame_vertical) - float(median(frame_vertical)))))
        x0 = (peak * p.m_p / p.k_p,) * 2
        shown = f"the frame's acceleration reaches {peak:.3g} m/s^2 from rest"
    else:
        a0 = release_accelerations(frame_vertical, head_vertical, 1000.0 if rate_hz is None else rate_hz, p)
        x0 = implied_initial_state(a0, p)
        shown = (f"the accelerations at the release (frame {a0[0]:.3g}, head {a0[1]:.3g} m/s^2 from rest) imply a "
                 f"release from x_p = {x0[0]:.3g} m, x_s = {x0[1]:.3g} m")
    implied = max(abs(x0[0]), abs(x0[1]))
    if implied > EXCITATION_MARGIN * limit_m:
        raise AnalysisError(
            f"{shown}: for a release test that is a preload of about {implied:.3g} m, beyond the linear range of the "
            f"model ({limit_m:g} m); repeat the test with a smaller preload")


def shares_stamps(frame_t: FloatArray, head_t: FloatArray) -> bool:
    """Whether two accelerometers share their stamps.

    Parameters
    ----------
    frame_t : ndarray of float, shape (n,)
        The frame accelerometer's stamps, s.
    head_t : ndarray of float, shape (k,)
        The head accelerometer's, s.

    Returns
    -------
    bool
        True when at least :data:`PAIR_FRACTION` of them are shared, to 1 us: they are then paired by stamp
        (:func:`pair_by_stamp`), else each is on its own clock (:mod:`pantomon_core.io.clocks`).
    """
    if frame_t.shape == head_t.shape and np.array_equal(frame_t, head_t):
        return True
    f, h = np.unique(np.round(frame_t, 6)), np.unique(np.round(head_t, 6))
    return bool(np.intersect1d(f, h).shape[0] >= PAIR_FRACTION * max(f.shape[0], h.shape[0]))


def first_paired_stamp(frame_t: FloatArray, head_t: FloatArray, start_s: float, end_s: float) -> float | None:
    """Where a test's recording as validated starts, from its samples so far.

    Parameters
    ----------
    frame_t : ndarray of float, shape (n,)
        The frame accelerometer's stamps so far, s.
    head_t : ndarray of float, shape (k,)
        The head accelerometer's, s.
    start_s : float
        The test's start, s.
    end_s : float
        Its end (or the latest stamp), s.

    Returns
    -------
    float or None
        The test's first frame stamp that the head shares (to 1 us, as :func:`pair_by_stamp` pairs them), s;
        None before both have a sample in the test, and for sensors on clocks of their own (whose time base is
        fitted to the whole test).
    """
    frame = frame_t[(frame_t >= start_s) & (frame_t <= end_s)]
    head = head_t[(head_t >= start_s) & (head_t <= end_s)]
    if frame.shape[0] == 0 or head.shape[0] == 0:
        return None
    first = np.sort(frame if frame.shape[0] <= 64 else np.partition(frame, 63)[:64])  # the 64 earliest, in order
    near = head[head <= first[-1] + 2e-6]  # the only head stamps that can pair with them
    shared = np.isin(np.round(first, 6), np.round(near, 6))
    return float(first[int(np.argmax(shared))]) if np.any(shared) else None


def validate_recording(frame_stamps: npt.ArrayLike, frame_xyz: npt.ArrayLike, head_stamps: npt.ArrayLike,
                       head_xyz: npt.ArrayLike, params: PantographParams | None = None,
                       vertical_axis: str = "+z", frame_name: str = "frame accelerometer",
                       head_name: str = "head accelerometer", sensors: Sensors | str | None = None
                       ) -> CleanRecording:
    """Every check on the two accelerometer topics, in order.

    Parameters
    ----------
    frame_stamps : array_like of float, shape (n,)
        The frame accelerometer's stamps, s, in the order received.
    frame_xyz : array_like of float, shape (n, 3)
        Its readings, m/s^2.
    head_stamps : array_like of float, shape (k,)
        The head accelerometer's stamps, s.
    head_xyz : array_like of float, shape (k, 3)
        Its readings, m/s^2.
    params : PantographParams, optional
        The model, for the size of the excitation; None: the default :class:`PantographParams`.
    vertical_axis : str
        The axis up of both sensors when ``sensors`` does not say, ``+x`` ... ``-z``.
    frame_name : str
        The frame sensor, in the refusals' words.
    head_name : str
        The head sensor, likewise.
    sensors : Sensors or str, optional
        Each sensor's mount and delay; None: both mounted with ``vertical_axis`` up, no delay.

    Returns
    -------
    CleanRecording
        The cleaned recording, with what was cleaned.

    Raises
    ------
    AnalysisError
        The first check that fails, with the reason and what to change.

    Notes
    -----
    Each topic: shapes, NaN/inf, its delay taken from its stamps; then, for shared stamps, order and duplicates,
    the pairing by stamp, saturation (every axis), gravity (mount, units, tilt), the gaps; for sensors on their own
    clocks, each stream's clock, the overlap, saturation, gravity and gaps on each stream, and the resampling of
    the stream of the higher rate at the other's samples; last, the size of the excitation.
    """
    try:
        spec = Sensors.of(sensors if sensors is not None else vertical_axis)
    except ParameterError as exc:
        raise AnalysisError(str(exc)) from exc
    notes: list[str] = []
    series = []
    for stamps, xyz, name, sensor in ((frame_stamps, frame_xyz, frame_name, spec.frame),
                                      (head_stamps, head_xyz, head_name, spec.head)):
        t, a = _as_series(stamps, xyz, name)
        check_finite(t, a, name)
        if sensor.delay_s:
            t = t - sensor.delay_s
        series.append((t, a))
    names = (frame_name, head_name)
    if not shares_stamps(series[0][0], series[1][0]):
        return _validate_own_clocks(series, names, spec, params)
    for k in range(2):
        t, a, w = order_stamps(series[k][0], series[k][1], names[k])
        notes += w
        series[k] = (t, a)
    t, f, h, w = pair_by_stamp(series[0][0], series[0][1], series[1][0], series[1][1])
    notes += w
    readings = []
    for xyz, name, role in ((f, frame_name, "frame"), (h, head_name, "head")):
        reading, w = _sensor_vertical(xyz, name, spec.spec(role).mount, role)
        readings.append(reading)
        notes += w
    t, f, h, w, period = _fill_gaps(t, f, h, readings[0].of(f), MAX_FILLED_GAP_SAMPLES, MAX_FILLED_FRACTION)
    notes += w
    fv = readings[0].of(f)
    hv = readings[1].of(h)
    if period is None:  # gaps filled: the new stamps' period
        period = float(median(np.diff(t)))
    check_excitation_size(fv, params, head_vertical=hv, rate_hz=1.0 / period)
    record = {"pairing": "shared stamps",
              **{role: r.record | {"delay_s": spec.spec(role).delay_s} for role, r in zip(("frame", "head"), readings,
                                                                                         strict=True)}}
    return CleanRecording(t, f, h, fv, hv, tuple(notes), sensors=record)


def _sensor_vertical(xyz: FloatArray, name: str, mount: Mount, role: str) -> tuple[VerticalReading, list[str]]:
    """A sensor's checks on its own readings, and how its vertical is read.

    The checks: saturation of every axis, a constant vertical, gravity along its mount.
    """
    # first: a range below gravity would read as a wrong scale; each axis' median is its reading at rest
    rest = [_check_saturation(xyz[:, i], f"{name}, axis {axis}") for i, axis in enumerate("xyz")]
    check_not_constant(VerticalReading(mount.up, mount.axis, {}).of(xyz), name)
    medians = np.array(rest) if all(r is not None for r in rest) else median(xyz, axis=0)
    return _read_vertical(medians, name, mount, role)


def _drop_repeats(t: FloatArray, a: FloatArray, name: str) -> tuple[FloatArray, FloatArray, list[str]]:
    """A stream in the order received without the samples that repeat the one before them exactly.

    The same stamp and reading: a message delivered twice.
    """
    same = (np.diff(t) == 0) & np.all(a[1:] == a[:-1], axis=1)
    if not np.any(same):
        return t, a, []
    keep = np.concatenate([[True], ~same])
    return t[keep], a[keep], [f"{name}: {int(np.count_nonzero(same))} duplicate sample(s) (same stamp, same "
                              "reading) dropped"]


def _validate_own_clocks(series: list[tuple[FloatArray, FloatArray]], names: tuple[str, str], spec: Sensors,
                         params: PantographParams | None) -> CleanRecording:
    """:func:`validate_recording` for two accelerometers on clocks of their own (see the module docstring)."""
    notes: list[str] = []
    fitted = []
    for k in range(2):
        t, a, w = _drop_repeats(series[k][0], series[k][1], names[k])
        notes += w
        fitted.append((clocks.fit_clock(t, names[k]), a))
    (fc, fa), (hc, _) = fitted
    lo, hi = clocks.overlap(fc, hc, names[0], names[1])
    readings = []
    for (_, a), name, role in zip(fitted, names, ("frame", "head"), strict=True):
        reading, w = _sensor_vertical(a, name, spec.spec(role).mount, role)
        readings.append(reading)
        notes += w
    step = release_step_time(fc.instants(), readings[0].of(fa))
    complete = []
    for (clock, a), name in zip(fitted, names, strict=True):
        t = clock.instants()
        try:
            filled_t, filled, _, w, _ = _fill_gaps(t, a, a, None, MAX_FILLED_GAP_SAMPLES, MAX_FILLED_FRACTION,
                                                   step_s=step)
        except AnalysisError as exc:
            raise AnalysisError(f"{name}: {exc}") from exc
        notes += [f"{name}: {x}" for x in w]
        if filled_t.shape[0] != int(clock.index[-1]) + 1:
            raise AnalysisError(f"{name}: its dropped samples could not be placed on its clock")
        complete.append(filled)
    base = 0 if fc.rate_hz <= hc.rate_hz else 1  # the time base: the lower rate's samples, kept as they are
    other = 1 - base
    base_clock, other_clock = fitted[base][0], fitted[other][0]
    rate = base_clock.rate_hz
    first_s, last_s = clocks.support(other_clock, rate)
    first_s, last_s = max(first_s, lo), min(last_s, hi)
    k0 = math.ceil((first_s - base_clock.start_s) / base_clock.period_s - 1e-9)
    k1 = math.floor((last_s - base_clock.start_s) / base_clock.period_s + 1e-9)
    k0, k1 = max(k0, 0), min(k1, int(base_clock.index[-1]))
    index = np.arange(k0, k1 + 1)
    t = base_clock.instants(index)
    resampled = clocks.resample(other_clock, complete[other], t, rate)
    paired = [complete[base][index], resampled.values] if base == 0 else [resampled.values, complete[base][index]]
    f, h = paired
    fv, hv = readings[0].of(f), readings[1].of(h)
    roles = ("frame", "head")
    scale = [1.0, 1.0]
    scale[other] = resampled.noise_scale
    notes.append(f"the two accelerometers on their own clocks ({roles[0]} {fc.rate_hz:.7g} Hz, {roles[1]} "
                 f"{hc.rate_hz:.7g} Hz): the {roles[other]}'s samples resampled at the {roles[base]}'s")
    check_excitation_size(fv, params, head_vertical=hv, rate_hz=rate)
    record: dict[str, Any] = {"pairing": "resampled", "time_base": roles[base], "rate_hz": rate}
    for k, (clock, reading) in enumerate(zip((fc, hc), readings, strict=True)):
        record[roles[k]] = reading.record | {
            "delay_s": spec.spec(roles[k]).delay_s, "rate_hz": clock.rate_hz, "jitter_s": clock.jitter_s,
            "dropped": clock.missing, "resampled": k == other, "noise_scale": scale[k]}
    return CleanRecording(t, f, h, fv, hv, tuple(notes), (scale[0], scale[1]), record)


def validate_signals(stamps: npt.ArrayLike, frame_xyz: npt.ArrayLike, head_xyz: npt.ArrayLike,
                     params: PantographParams | None = None, vertical_axis: str = "+z") -> CleanRecording:
    """:func:`validate_recording` for two accelerometers sampled on the same stamps.

    Parameters
    ----------
    stamps : array_like of float, shape (n,)
        The stamps, s.
    frame_xyz : array_like of float, shape (n, 3)
        The frame accelerometer's readings, m/s^2.
    head_xyz : array_like of float, shape (n, 3)
        The head accelerometer's, m/s^2.
    params : PantographParams, optional
        The model; None: the default :class:`PantographParams`.
    vertical_axis : str
        The axis up of both sensors, ``+x`` ... ``-z``.

    Returns
    -------
    CleanRecording
        The cleaned recording.

    Raises
    ------
    pantomon_core.errors.AnalysisError
        As :func:`validate_recording`.
    """
    return validate_recording(stamps, frame_xyz, stamps, head_xyz, params, vertical_axis)


__all__ = [
    "LINEAR_RANGE_M",
    "CleanRecording",
    "check_excitation_size",
    "check_finite",
    "check_gravity",
    "check_not_constant",
    "check_saturation",
    "fill_gaps",
    "first_paired_stamp",
    "implied_initial_state",
    "order_stamps",
    "pair_by_stamp",
    "release_accelerations",
    "release_step_time",
    "shares_stamps",
    "validate_recording",
    "validate_signals",
    "vertical",
]
