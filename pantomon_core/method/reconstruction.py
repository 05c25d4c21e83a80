"""From two accelerometer signals to phase trajectories: the first step of the paper's method.

Only what a real rig has is used: the vertical specific force of each DOF (gravity included, bias
unknown). The free response starts and ends at rest, which fixes what integration cannot:

1. *Release*: the test event when recorded; otherwise detected from the data as the onset of the
   acceleration step (the released frame jumps from 0 to ``-k_p x_0 / m_p`` with the pan head at the frame's
   offset, to ``-(k_p + k_s) x_0 / m_p`` with the head at its equilibrium), refined to the crossing of half the
   step, which is where a linear-phase anti-alias filter puts the true instant.
2. *At rest*: the hold before the release (when recorded) and the tail once the response has died out:
   the last time either DOF's low-passed acceleration leaves a band of ``max(6 sigma, 3e-4 peak)``
   around its tail level, ``sigma`` being the noise measured in the tail.
3. *Gravity and bias*: the mean reading at rest (the hold when recorded, else the tail); a residual
   constant bias is then fitted so the velocity is zero wherever the DOF is at rest (hold and tail).
4. *Integration*: trapezoidal integration of the raw (gravity- and bias-free) readings to velocity (zero at
   the release) and displacement (the zero-phase low-pass at 25 Hz or 0.4 of the sample rate only finds the
   release, the settling and the quiet hold),
   whose constant is fixed by the tail: at rest the DOF is at its static equilibrium, ``x = 0``. That gives
   the preload too, so any amplitude is reconstructed.

Accuracy reached (``bench/reconstruction.py``, noise-free 1 kHz): x and v within 0.1 % of their
amplitude of the simulator's true states. With a real sensor's noise the double integration walks away (at
0.02 m/s^2 and 1 kHz, several percent of the amplitude and more on a lightly damped response): the analysis then
takes the phase trajectories from the Kalman/RTS smoother on the identified model
(:func:`pantomon_core.method.smoother.smoothed_reconstruction`), which starts from what this module finds (the
release, the rest, the gravity-free accelerations) and keeps them within 1 % of the amplitude.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pantomon_core.errors import AnalysisError
from pantomon_core.rig.rest import hold_refusal
from pantomon_core.rig.shaker import RIG_HEAD_OFFSET
from pantomon_core.signals import (
    cumulative_trapezoid,
    lowpass_noise_gain,
    median,
    robust_noise_std,
    sample_rate,
    zero_phase_lowpass,
)
from pantomon_core.typing import FloatArray

LOWPASS_HZ = 25.0
MIN_TAIL_S = 1.0
MIN_HOLD_S = 0.2
SETTLE_RELATIVE = 3e-4
SETTLE_MARGIN_S = 4.0
NEARLY_AT_REST_RELATIVE = 0.05
HOLD_USED_S = 1.0
"""At most this much of the hold (just before the release) gives the gravity level and the noise, and is checked to
be at rest (:func:`pantomon_core.rig.rest.hold_refusal`), s."""


@dataclass(frozen=True)
class DofTrajectory:
    """The reconstructed motion of one DOF from the release on.

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        Time from the release, s.
    x_m : ndarray of float, shape (n,)
        Displacement from the equilibrium, m.
    v_mps : ndarray of float, shape (n,)
        Velocity, m/s.
    a_mps2 : ndarray of float, shape (n,)
        Acceleration, gravity- and bias-free and low-passed, m/s^2.
    """

    t_s: FloatArray
    x_m: FloatArray
    v_mps: FloatArray
    a_mps2: FloatArray


@dataclass(frozen=True)
class Reconstruction:
    """Both DOFs reconstructed, with what was found about the test.

    Parameters
    ----------
    frame : DofTrajectory
        The frame's trajectory from the release to the end of the recording.
    head : DofTrajectory
        The pan head's.
    release_index : int
        The release's sample index in the recording.
    release_time_s : float
        The release instant, s from the recording's first sample.
    release_detected : bool
        True if found in the data, False if taken from a test event.
    hold_s : float
        The duration of the recorded hold before the release, s (0: the recording starts at the release).
    settle_s : float
        When the response had died out, s from the release.
    noise_std_mps2 : tuple of (float, float)
        The per-sample noise measured at rest per DOF (frame, head), m/s^2.
    rate_hz : float
        The sample rate, Hz.
    settled : bool
        False when the recording ends still moving a little (< 5 % of the peak): the last second was taken as the
        rest.
    rest_level_mps2 : tuple of (float, float)
        The vertical reading at rest per DOF (gravity and bias), m/s^2.
    method : str
        How the trajectories were found: ``integration`` (:func:`reconstruct`: the accelerations integrated twice,
        the drift removed) or ``smoother`` (:func:`pantomon_core.method.smoother.smoothed_reconstruction`: the
        Kalman/RTS smoother on the identified model).
    initial_state_m : tuple of (float, float) or None
        The smoother's displacements at the release itself (frame, head), m; None: the first sample's.
    displacement_std_m : tuple of (float, float)
        The smoother's standard deviation of each DOF's displacement from the noise, m (0 for an integration).
    velocity_std_mps : tuple of (float, float)
        The same of each DOF's velocity, m/s.
    """

    frame: DofTrajectory
    head: DofTrajectory
    release_index: int
    release_time_s: float
    release_detected: bool
    hold_s: float
    settle_s: float
    noise_std_mps2: tuple[float, float]
    rate_hz: float
    settled: bool = True
    rest_level_mps2: tuple[float, float] = (0.0, 0.0)
    method: str = "integration"
    initial_state_m: tuple[float, float] | None = None
    displacement_std_m: tuple[float, float] = (0.0, 0.0)
    velocity_std_mps: tuple[float, float] = (0.0, 0.0)

    @property
    def initial_displacement_m(self) -> tuple[float, float]:
        """The displacements at the release (frame, head), m: the smoother's, else the first samples'."""
        if self.initial_state_m is not None:
            return self.initial_state_m
        return float(self.frame.x_m[0]), float(self.head.x_m[0])


HOLD_POSITION_RELATIVE_STD = 1e-3
HOLD_POSITION_FLOOR_M = 1e-5
"""The stated uncertainty of where the shaker holds the frame before the release: 0.1 % of the preload, at least
10 um (the servo holds the commanded position through a coupling 1e6 N/m stiff; a unit's springs a few percent off
the nominal ones the command was planned with move the frame by well under a micrometre)."""


@dataclass(frozen=True)
class InitialStatePrior:
    """The initial displacements the test's plan states, and how well.

    A measurement the accelerometers cannot make: they see displacements only through the response.

    The shaker held the frame at the commanded preload; the pan head is where the test's kind puts it: at the
    frame's offset on the rig's test (it follows the frame, at rest on its springs), at its equilibrium on the
    paper's, ``head_offset`` times the preload in between (held by the head holder).

    Parameters
    ----------
    displacement_m : tuple of (float, float)
        The displacements at the release (frame, head), m.
    std_m : tuple of (float, float)
        Their stated 1-sigma uncertainty (frame, head), m, positive.

    Raises
    ------
    ValueError
        A displacement not finite, or an uncertainty not positive (a caller's error: the plan and the events
        are checked before).
    """

    displacement_m: tuple[float, float]
    std_m: tuple[float, float]

    def __post_init__(self) -> None:
        """Refuse what is no prior (see Raises)."""
        if not all(np.isfinite(v) for v in self.displacement_m) or not all(
                np.isfinite(s) and s > 0 for s in self.std_m):
            raise ValueError(f"an initial-state prior needs finite displacements and positive standard deviations, "
                             f"got {self.displacement_m} m +- {self.std_m} m")

    @classmethod
    def from_plan(cls, amplitude_m: float, head_offset: float = RIG_HEAD_OFFSET,
                  relative_std: float = HOLD_POSITION_RELATIVE_STD,
                  floor_m: float = HOLD_POSITION_FLOOR_M) -> InitialStatePrior:
        """A release test's prior, from its plan.

        Parameters
        ----------
        amplitude_m : float
            The preload: the frame's displacement at the release, m.
        head_offset : float
            The head's displacement as a fraction of the frame's (1: the rig's test, 0: the paper's).
        relative_std : float
            The uncertainty of where the shaker holds the frame, a fraction of the preload.
        floor_m : float
            Its least value, m.

        Returns
        -------
        InitialStatePrior
            The frame at ``amplitude_m``, the head at ``head_offset * amplitude_m``, both with that uncertainty.
        """
        std = max(relative_std * abs(amplitude_m), floor_m)
        return cls((float(amplitude_m), float(head_offset * amplitude_m)), (std, std))

    @classmethod
    def from_events(cls, events: Iterable[Any]) -> InitialStatePrior | None:
        """The prior of the one release test the (checked) test events start.

        Parameters
        ----------
        events : iterable of object
            The test events, parsed JSON.

        Returns
        -------
        InitialStatePrior or None
            From its ``start`` event's excitation (``kind`` release, ``amplitude_m``, ``head_offset``, 1 when
            left out: the rig's test); None when the events do not describe exactly one release test with its
            preload.
        """
        starts = [e for e in events if isinstance(e, dict) and e.get("event") == "start"]
        if len(starts) != 1:
            return None
        exc = starts[0].get("excitation")
        if not isinstance(exc, dict) or exc.get("kind") != "release":
            return None
        amp, offset = exc.get("amplitude_m"), exc.get("head_offset", RIG_HEAD_OFFSET)
        if not (isinstance(amp, (int, float)) and isinstance(offset, (int, float))) or isinstance(amp, bool):
            return None
        if not (np.isfinite(amp) and np.isfinite(offset)) or amp == 0.0:
            return None
        return cls.from_plan(float(amp), float(offset))


def _lowpass(a: FloatArray, rate_hz: float) -> FloatArray:
    # even (mirror) padding: an odd extension about a noisy end sample would leave a transient there
    return zero_phase_lowpass(a, rate_hz, min(LOWPASS_HZ, 0.4 * rate_hz))


def _lowpass_noise(noise_std: float, rate_hz: float) -> float:
    """The std of white noise ``noise_std`` after :func:`_lowpass`."""
    return noise_std * lowpass_noise_gain(rate_hz, min(LOWPASS_HZ, 0.4 * rate_hz))


def detect_release(a_frame: FloatArray, rate_hz: float, noise_std: float) -> tuple[int, float]:
    """The release, found in the frame's vertical reading.

    Parameters
    ----------
    a_frame : ndarray of float, shape (n,)
        The frame's vertical specific force, m/s^2.
    rate_hz : float
        The sample rate, Hz.
    noise_std : float
        The reading's per-sample noise, m/s^2.

    Returns
    -------
    index : int
        The release's sample index; 0 when the recording starts at the release.
    fractional_index : float
        Its instant, in samples from the first.

    Raises
    ------
    AnalysisError
        The reading never leaves its rest level: no release.

    Notes
    -----
    The release step is the frame's largest acceleration: the first sample beyond half the peak marks it; the
    level just before it (the hold) and the half-step crossing give the instant. Motion earlier in the recording
    (the shaker bringing the frame to the preload) does not count.
    """
    n = a_frame.shape[0]
    # found on the low-passed reading (zero phase: a step still crosses half-way at its instant)
    smooth = _lowpass(a_frame, rate_hz) if n > 64 else a_frame
    noise_lp = _lowpass_noise(noise_std, rate_hz)
    tail_level = float(median(smooth[-max(3, n // 10):]))
    dev = np.abs(smooth - tail_level)
    peak = float(np.max(dev))
    if peak <= max(10.0 * noise_lp, 1e-6):
        raise AnalysisError("no release found: the frame accelerometer never leaves its rest level")
    big = int(np.nonzero(dev > 0.5 * peak)[0][0])
    before = int(0.05 * rate_hz)
    hold_window = smooth[max(0, big - int(0.3 * rate_hz)): max(0, big - before)]
    if hold_window.shape[0] < max(3, int(0.05 * rate_hz)):
        return 0, 0.0  # no quiet stretch before the step: the recording starts at the release
    # refine on the raw reading: the low-pass rounds the step's corner, the raw samples do not
    raw_hold = a_frame[max(0, big - int(0.3 * rate_hz)): max(0, big - before)]
    hold_level = float(median(raw_hold))
    after = a_frame[min(n - 1, big + 2): min(n, big + 2 + max(3, int(0.005 * rate_hz)))]
    jump = float(median(after) - hold_level)
    half = hold_level + 0.5 * jump
    lo = max(1, big - int(0.03 * rate_hz))
    above = np.nonzero((a_frame[lo: big + int(0.03 * rate_hz)] - half) * np.sign(jump) > 0)[0]
    if above.size == 0:
        return 0, 0.0
    k = lo + int(above[0])
    if k <= 0:
        return 0, 0.0
    a0 = a_frame[k - 1] - half
    a1 = a_frame[k] - half
    frac = float(k - 1 + a0 / (a0 - a1)) if a1 != a0 else float(k)
    return int(np.floor(frac + 0.5)), frac


def _settle_index(signals: list[FloatArray], rate_hz: float, noise: list[float]) -> int:
    """Index (from the start of ``signals``) after which every DOF stays at rest."""
    last = 0
    for a, s in zip(signals, noise, strict=True):
        smooth = _lowpass(a, rate_hz)
        tail_level = float(median(smooth[-max(3, smooth.shape[0] // 20):]))
        dev = np.abs(smooth - tail_level)
        band = max(6.0 * _lowpass_noise(s, rate_hz) + 1e-12,
                   SETTLE_RELATIVE * float(np.max(dev)))
        outside = np.nonzero(dev > band)[0]
        if outside.size:
            last = max(last, int(outside[-1]))
    return last


def _nearly_at_rest(signals: list[FloatArray], rate_hz: float) -> bool:
    """True when the last second of every DOF moves by less than NEARLY_AT_REST_RELATIVE (5 %) of its peak."""
    last = round(MIN_TAIL_S * rate_hz)
    for a in signals:
        smooth = _lowpass(a, rate_hz)
        level = float(median(smooth[-last:]))
        dev = np.abs(smooth - level)
        if float(np.max(dev[-last:])) > NEARLY_AT_REST_RELATIVE * float(np.max(dev)):
            return False
    return True


def _quiet_start(signals: list[FloatArray], rate_hz: float, noise: list[float]) -> int:
    """Start of the at-rest stretch that ends the pre-release segment.

    A recording may begin before the shaker brought the frame to the preload, and only the quiet hold tells gravity
    and bias.
    """
    n = int(signals[0].shape[0])
    if n < 8:
        return n
    first = 0
    for a, s in zip(signals, noise, strict=True):
        smooth = _lowpass(a, rate_hz) if n > 64 else a
        end_level = float(median(smooth[-max(3, min(n, int(0.2 * rate_hz))):]))
        band = max(6.0 * _lowpass_noise(s, rate_hz), 1e-4)
        outside = np.nonzero(np.abs(smooth - end_level) > band)[0]
        if outside.size:
            first = max(first, int(outside[-1]) + 1)
    return first


def hold_samples(release_index: int, rate_hz: float) -> slice | None:
    """The samples of the hold that give the gravity level and the noise, and that must be at rest.

    Parameters
    ----------
    release_index : int
        The index of the first sample of the response.
    rate_hz : float
        The sample rate, Hz.

    Returns
    -------
    slice or None
        At most :data:`HOLD_USED_S` just before the release, less the anti-alias filter's smear of the release
        step; None when there is less than ``MIN_HOLD_S`` of them.
    """
    margin = max(2, int(0.01 * rate_hz))  # the anti-alias filter's smear of the release step starts early
    hold_end = release_index - margin
    hold = slice(max(0, hold_end - int(HOLD_USED_S * rate_hz)), max(0, hold_end))
    return hold if hold_end - hold.start >= MIN_HOLD_S * rate_hz else None


def release_and_hold(t_s: FloatArray, release_time_s: float, rate_hz: float) -> tuple[int, slice | None]:
    """The first sample of the response, and the samples of the hold before it.

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        The stamps, s.
    release_time_s : float
        The release instant, s.
    rate_hz : float
        The sample rate, Hz.

    Returns
    -------
    index : int
        The index of the first sample of the response.
    hold : slice or None
        The samples of the hold (:func:`hold_samples`); None when there is less than ``MIN_HOLD_S`` of them.
    """
    idx = int(np.searchsorted(t_s, release_time_s - 0.5 / rate_hz))
    return idx, hold_samples(idx, rate_hz)


def reconstruct(t_s: FloatArray, frame_vertical: FloatArray, head_vertical: FloatArray,
                release_time_s: float | None = None, noise_scale: tuple[float, float] = (1.0, 1.0)
                ) -> Reconstruction:
    """Reconstruct displacement and velocity of both DOFs from their vertical specific force.

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        Sample stamps, s, strictly increasing at a constant rate.
    frame_vertical : ndarray of float, shape (n,)
        The frame's vertical specific force (gravity included), m/s^2.
    head_vertical : ndarray of float, shape (n,)
        The head's, m/s^2.
    release_time_s : float, optional
        The release instant on the clock of ``t_s``, s, if a test event recorded it; None: found in the data.
    noise_scale : tuple of (float, float)
        Per DOF, the factor that makes the noise measured from the first differences the white noise of the same
        density in the signal's band (not 1 for a resampled accelerometer:
        :attr:`pantomon_core.io.validation.CleanRecording.noise_scale`).

    Returns
    -------
    Reconstruction
        Both DOFs' trajectories from the release on, and what was found about the test.

    Raises
    ------
    AnalysisError
        The data cannot support a reconstruction (the message says why), among them a hold before the release
        that is not at rest (:func:`pantomon_core.rig.rest.hold_refusal`).
    """
    t = np.asarray(t_s, float)
    af = np.asarray(frame_vertical, float)
    ah = np.asarray(head_vertical, float)
    if not (t.shape == af.shape == ah.shape) or t.ndim != 1:
        raise AnalysisError("the two accelerometer signals do not have the same samples")
    for name, arr in (("stamps", t), ("frame accelerometer", af), ("head accelerometer", ah)):
        if not np.all(np.isfinite(arr)):
            raise AnalysisError(f"{name}: {int(np.count_nonzero(~np.isfinite(arr)))} NaN or infinite sample(s)")
    rate = sample_rate(t)
    n = t.shape[0]
    tail_n = max(3, n // 10)
    noise = (robust_noise_std(af[-tail_n:]), robust_noise_std(ah[-tail_n:]))
    if noise_scale != (1.0, 1.0):
        noise = (noise[0] * noise_scale[0], noise[1] * noise_scale[1])

    if release_time_s is None:
        idx, frac = detect_release(af, rate, noise[0])
        detected = True
        t_release = float(t[0] + frac / rate)
    else:
        if not (t[0] - 0.5 / rate <= release_time_s <= t[-1]):
            raise AnalysisError("the recorded release instant lies outside the recording")
        idx = int(np.clip(np.searchsorted(t, release_time_s - 0.5 / rate), 0, n - 1))
        detected = False
        t_release = float(release_time_s)
    hold_n = idx
    if n - idx < 4 * rate:
        raise AnalysisError(f"recording too short after the release: {(n - idx) / rate:.2f} s")
    checked = hold_samples(idx, rate)
    if checked is not None and (refusal := hold_refusal(af[checked], ah[checked], rate)) is not None:
        raise AnalysisError(refusal)  # judged only from rest: a swing carried into the release is not the model's

    settle_rel = _settle_index([af[idx:], ah[idx:]], rate, list(noise))
    settle_idx = idx + settle_rel
    tail_start = settle_idx + 1
    settled = True
    tail_needed = round(MIN_TAIL_S * rate)
    if n - tail_start < tail_needed and _nearly_at_rest([af[idx:], ah[idx:]], rate):
        # still moving a little at the end (a long decay, or a pan head oscillating on a stuck frame):
        # take the last second as the rest, and say so
        settled = False
        settle_idx = n - 1 - tail_needed
        tail_start = settle_idx + 1
    if n - tail_start < tail_needed:
        raise AnalysisError(
            f"the response never settles: less than {MIN_TAIL_S:g} s at rest at the end of the recording "
            f"(still moving {(settle_idx - idx) / rate:.1f} s after the release); record longer")

    margin = max(2, int(0.01 * rate))  # keep the anti-alias filter's smear of the release out of the hold
    hold_start = _quiet_start([af[: max(0, hold_n - margin)], ah[: max(0, hold_n - margin)]], rate, list(noise))
    has_hold = hold_n - margin - hold_start >= MIN_HOLD_S * rate
    trajectories = []
    levels = []
    tt_all = t - t[0]
    start = max(0, idx - margin) if has_hold else idx
    end = min(n - 1, settle_idx + int(SETTLE_MARGIN_S * rate))  # at rest from settle_idx to end
    for a in (af, ah):
        # gravity + bias: the mean reading at rest. The hold is preferred: the tail may still carry a
        # trace of the response. A constant residual is removed below from the velocity.
        level = float(np.mean(a[hold_start: hold_n - margin])) if has_hold else float(np.mean(a[tail_start:]))
        acc = a - level
        if not has_hold and idx == 0:
            # the recording starts at the release: its first samples hold only the tail of the anti-alias
            # filter's smear of the release step (the rest lies before the first sample). Replace them by
            # the post-release signal extrapolated back to the release, so no step area is lost.
            acc = acc.copy()
            smear = max(2, int(np.ceil(0.006 * rate)))
            fit = slice(smear, smear + max(4, int(0.01 * rate)))
            coef = np.polyfit(tt_all[fit], acc[fit], 2)
            acc[:smear] = np.polyval(coef, tt_all[:smear])
        # integrate over the response only, from just before the release (at rest, v = 0; the
        # anti-alias smear of the step starts a few samples early) to the settling; integrating through
        # the at-rest segments would only add the random walk of the noise
        window = slice(start, end + 1)
        tt = t[window] - t[start]
        v_raw = cumulative_trapezoid(acc[window], tt)
        # the residual bias b makes v drift linearly; after the settling the DOF is at rest, v = 0 and
        # x = 0 (its static equilibrium): fit both over a few seconds of rest, which also averages out
        # what is left of the response there
        rest = slice(settle_idx - start, None)
        drift = float(np.dot(v_raw[rest], tt[rest]) / np.dot(tt[rest], tt[rest]))
        v = v_raw - drift * tt
        x_raw = cumulative_trapezoid(v, tt)
        x = x_raw - float(np.mean(x_raw[rest]))
        seg_t = t[idx:end + 1] - t_release
        seg_a = acc[idx:end + 1] - drift
        x = x[idx - start:]
        v = v[idx - start:]
        trajectories.append(DofTrajectory(t_s=seg_t, x_m=x, v_mps=v, a_mps2=seg_a))
        levels.append(level + drift)
    return Reconstruction(
        frame=trajectories[0], head=trajectories[1], release_index=idx, release_time_s=t_release - t[0],
        release_detected=detected, hold_s=(hold_n - hold_start) / rate if has_hold else 0.0,
        settle_s=(settle_idx - idx) / rate,
        noise_std_mps2=noise, rate_hz=rate, settled=settled, rest_level_mps2=(levels[0], levels[1]),
    )
