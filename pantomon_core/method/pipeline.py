"""The one judgement call for a test's recording, offline and live.

The test events checked, the two accelerometers validated and paired by stamp (:mod:`pantomon_core.io.validation`),
the analysis (:func:`pantomon_core.method.analysis.analyse_signals`) and the checks on its result.

:func:`analyse_bag` is ``pantomon analyse`` on a bag: a bag holding the events of one complete test (its ``start``
and ``end``) is judged on that test's window (:mod:`pantomon_core.io.events`), as the health judge cuts the test
live, so the same test gives the same verdict live and offline.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from pantomon_core.errors import AnalysisError, BagError
from pantomon_core.io.bag import read_bag
from pantomon_core.io.events import (
    ReleaseSpan,
    check_events,
    release_from_events,
    release_spans,
    samples_within,
    test_window,
)
from pantomon_core.io.sensors import Sensors
from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC, TEST_EVENTS_TOPIC
from pantomon_core.io.validation import validate_recording
from pantomon_core.method.analysis import AnalysisResult, analyse_signals
from pantomon_core.method.baseline import Baseline
from pantomon_core.method.reconstruction import InitialStatePrior
from pantomon_core.method.verdict import Verdict
from pantomon_core.model.constants import LINEAR_RANGE_M
from pantomon_core.model.params import PantographParams
from pantomon_core.typing import FloatArray


def check_result(result: AnalysisResult, notes: Sequence[str] = (), limit_m: float = LINEAR_RANGE_M
                 ) -> AnalysisResult:
    """The result, refused if its reconstructed preload is beyond the linear range, with its notes.

    Parameters
    ----------
    result : AnalysisResult
        The analysis of a test.
    notes : sequence of str
        What was cleaned or left out on the way, appended to its reason.
    limit_m : float
        The linear range of the model, m (the largest initial displacement of either DOF).

    Returns
    -------
    AnalysisResult
        ``result`` with the notes; UNKNOWN, saying why, when the test's preload is beyond ``limit_m``.
    """
    rec = result.reconstruction
    if rec is not None and result.verdict != Verdict.UNKNOWN:
        x0 = max(abs(x) for x in rec.initial_displacement_m)
        if x0 > limit_m:
            result = result.refused(
                f"the test preloaded the pantograph by {x0:.3g} m, beyond the linear range of the model "
                f"({limit_m:g} m): the phase-plot comparison does not hold there; repeat the test with a smaller "
                "preload")
    return result.with_notes(notes)


def judge_recording(frame_t: FloatArray, frame_xyz: FloatArray, head_t: FloatArray, head_xyz: FloatArray,
                    events: Sequence[Any], params: PantographParams | None = None, baseline: Baseline | None = None,
                    vertical_axis: str = "+z", early: bool = True, source: str = "",
                    frame_name: str = "frame accelerometer", head_name: str = "head accelerometer",
                    topics: tuple[str, str] | None = None, sensors: Sensors | None = None,
                    read_notes: Sequence[str] = ()) -> AnalysisResult:
    """Judge one test from its two accelerometers as received and its test events.

    What ``pantomon analyse`` does with a bag and the health judge with a live test.

    Parameters
    ----------
    frame_t : ndarray of float, shape (n,)
        The frame accelerometer's stamps, s.
    frame_xyz : ndarray of float, shape (n, 3)
        Its specific force, m/s^2, in the sensor's axes.
    head_t : ndarray of float, shape (m,)
        The head accelerometer's stamps, s.
    head_xyz : ndarray of float, shape (m, 3)
        Its specific force, m/s^2.
    events : sequence
        The test events as received (invalid ones are left out with a note).
    params : PantographParams, optional
        The healthy model; default: the rig's.
    baseline : Baseline, optional
        The healthy baseline to judge against; default: the model's.
    vertical_axis : str
        The sensors' axis that points up (``+z``, ``-x``, ...), where ``sensors`` does not say.
    early : bool
        Also replay the looks a live judge takes, for the window that decided (``decided_after_s``).
    source : str
        What the result names as its source (a bag's path).
    frame_name : str
        The frame accelerometer's name in messages.
    head_name : str
        The head accelerometer's name in messages.
    topics : tuple of (str, str), optional
        The accelerometer topics, checked against the baseline's (a recording baseline names them).
    sensors : Sensors, optional
        Each accelerometer's mount and delay; default: both mounted with ``vertical_axis`` up.
    read_notes : sequence of str
        What was left out while the recording was read (records that could not be decoded).

    Returns
    -------
    AnalysisResult
        The judgement; UNKNOWN with the reason for bad data (a sensor out of range, events out of order, too
        little response).

    Raises
    ------
    BaselineError
        The baseline is of another rate, parameter set or pair of topics.
    """
    try:
        checked, event_notes = check_events(events)
        clean = validate_recording(frame_t, frame_xyz, head_t, head_xyz, params, vertical_axis,
                                   frame_name=frame_name, head_name=head_name, sensors=sensors)
    except AnalysisError as exc:
        return AnalysisResult.unknown(str(exc), source).with_notes(read_notes)
    notes = [*read_notes, *event_notes, *clean.warnings]
    if baseline is not None and topics is not None:
        baseline.check_fits(topics=topics)
    t = clean.t_s
    t0 = float(t[0])
    try:
        spans = release_spans(checked, t0, float(t[-1]))
    except AnalysisError as exc:
        return check_result(AnalysisResult.unknown(str(exc), source, baseline), notes)
    if len(spans) > 1:  # a test of several releases, judged as one
        from pantomon_core.method.releases import analyse_releases

        shifted = [ReleaseSpan(s.number, s.release_s - t0, s.start_s - t0, s.end_s - t0) for s in spans]
        result = analyse_releases(t - t0, clean.frame_vertical, clean.head_vertical, shifted, params, source,
                                  baseline, early, InitialStatePrior.from_events(checked), clean.noise_scale)
        return check_result(replace(result, sensors=clean.sensors), notes)
    release = release_from_events(checked)
    result = analyse_signals(t - t0, clean.frame_vertical, clean.head_vertical, params,
                             None if release is None else release - t0, source=source, baseline=baseline,
                             early=early, prior=InitialStatePrior.from_events(checked), noise_scale=clean.noise_scale)
    return check_result(replace(result, sensors=clean.sensors), notes)


def analyse_bag(path: str | Path, params: PantographParams | None = None,
                frame_topic: str = FRAME_ACCEL_TOPIC, head_topic: str = HEAD_ACCEL_TOPIC,
                baseline: Baseline | None = None, early: bool = True, sensors: Sensors | None = None
                ) -> AnalysisResult:
    """Judge the release test recorded in a bag.

    Parameters
    ----------
    path : str or Path
        The bag: its directory, or its ``.mcap`` or ``.db3`` file.
    params : PantographParams, optional
        The healthy model; default: the rig's.
    frame_topic : str
        The frame accelerometer's topic (``sensor_msgs/Imu``).
    head_topic : str
        The head accelerometer's topic.
    baseline : Baseline, optional
        The healthy baseline to judge against; default: the model's.
    early : bool
        Also replay the looks a live judge takes (``decided_after_s``).
    sensors : Sensors, optional
        Each accelerometer's mount and delay; default: both upright and on time.

    Returns
    -------
    AnalysisResult
        The judgement, with what was left out while reading in its reason; UNKNOWN, saying why, when a topic has
        no messages (in the test's window, where the bag holds one test's events) or its events are unusable.

    Raises
    ------
    BagError
        The bag cannot be read (missing, corrupt, unknown storage, wrong message type).
    BaselineError
        The baseline is of another rate, parameter set or pair of topics.

    Notes
    -----
    A bag holding the events of one complete test (its ``start`` and ``end``) is judged on that test's window
    (:mod:`pantomon_core.io.events`), as the health judge cuts the test live.
    """
    bag = read_bag(path, [frame_topic, head_topic], TEST_EVENTS_TOPIC)
    frame = bag.imu[frame_topic]
    head = bag.imu[head_topic]
    src = str(path)
    for series, topic in ((frame, frame_topic), (head, head_topic)):
        if series.stamps_s.shape[0] == 0:
            present = ", ".join(sorted(bag.topics)) or "none"
            return AnalysisResult.unknown(f"no messages on {topic} (topics in the bag: {present})",
                                          src).with_notes(bag.notes)
    try:
        events, _ = check_events(bag.events)  # (their notes come with the judgement)
    except AnalysisError as exc:
        return AnalysisResult.unknown(str(exc), src).with_notes(bag.notes)
    (ft, fa), (ht, ha) = ((frame.stamps_s, frame.linear_acceleration), (head.stamps_s, head.linear_acceleration))
    window = test_window(events)
    if window is not None:  # the test's span, as the health judge cuts it
        (ft, fa) = samples_within(ft, fa, window.start_s, window.end_s)
        (ht, ha) = samples_within(ht, ha, window.start_s, window.end_s)
        for stamps, topic in ((ft, frame_topic), (ht, head_topic)):
            if stamps.shape[0] == 0:
                return AnalysisResult.unknown(f"no messages on {topic} between the start and the end of the test "
                                              f"{window.test_id} (its test events)", src).with_notes(bag.notes)
    return judge_recording(ft, fa, ht, ha, bag.events, params, baseline, early=early, source=src,
                           frame_name=f"frame accelerometer ({frame_topic})",
                           head_name=f"head accelerometer ({head_topic})", topics=(frame_topic, head_topic),
                           sensors=sensors, read_notes=bag.notes)


__all__ = ["BagError", "analyse_bag", "check_result", "judge_recording"]
