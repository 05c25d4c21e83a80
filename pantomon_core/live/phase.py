"""The phase-space node's core call: a live test's phase trajectories and reference points, validated and
computed as ``pantomon analyse`` computes them for a recording (:func:`pantomon_core.method.analysis.phase_analysis`,
after :func:`pantomon_core.io.validation.validate_recording`)."""

from __future__ import annotations

import math
from typing import Any

from pantomon_core.errors import AnalysisError
from pantomon_core.io.events import release_spans
from pantomon_core.io.sensors import Sensors
from pantomon_core.io.validation import validate_recording
from pantomon_core.live.segmenter import Segment
from pantomon_core.method.analysis import phase_analysis
from pantomon_core.method.reconstruction import InitialStatePrior
from pantomon_core.method.releases import cut
from pantomon_core.model.params import PantographParams

MIN_SAMPLES = 10


def reconstruct_segment(seg: Segment, params: PantographParams, sensors: Sensors | str = "+z",
                        max_points: int = 2000) -> dict[str, Any]:
    """The body of a ``final`` phase message for one test (of a test of several releases: its first release's):
    both DOFs' trajectories decimated to at most
    ``max_points`` points (s from the release, m, m/s), their reference points and pair distances (full
    precision), the release instant (ROS time, s) and the sample rate. ``sensors``: each accelerometer's mount and
    delay (an axis: both mounted with it up).

    Raises:
        AnalysisError: the data cannot support a reconstruction (the reason says why).
    """
    if min(seg.frame_t.shape[0], seg.head_t.shape[0]) < MIN_SAMPLES:
        raise AnalysisError(f"only {seg.samples} samples in the test")
    clean = validate_recording(seg.frame_t, seg.frame_xyz, seg.head_t, seg.head_xyz, params,
                               sensors=Sensors.of(sensors))
    t0 = float(clean.t_s[0])
    t, frame, head = clean.t_s, clean.frame_vertical, clean.head_vertical
    release = None if seg.release_s is None else seg.release_s - t0
    spans = release_spans(seg.events, float(t[0]), float(t[-1]))
    if len(spans) > 1:  # a test of several releases: the first release's, as its verdict's analysis shows it
        t, frame, head = cut(t, spans[0], frame, head)
        release = spans[0].release_s - t0
    phase = phase_analysis(t - t0, frame, head, params, release, prior=InitialStatePrior.from_events(seg.events),
                           noise_scale=clean.noise_scale)
    rec = phase.reconstruction
    step = max(1, math.ceil(rec.frame.t_s.shape[0] / max_points))
    dofs: dict[str, Any] = {}
    for name, traj in (("frame", rec.frame), ("head", rec.head)):
        features = phase.dofs[name]
        dofs[name] = {
            "trajectory": {"t_s": traj.t_s[::step].tolist(), "x_m": traj.x_m[::step].tolist(),
                           "v_mps": traj.v_mps[::step].tolist()},
            "reference_points": [p.as_dict() for p in features.reference_points],
            "pair_distances_m": features.pair_distances_m,
        }
    return {"rate_hz": rec.rate_hz, "release_s": t0 + rec.release_time_s, "release_detected": rec.release_detected,
            "settle_s": max(0.0, rec.settle_s), "decimation": step, "dofs": dofs}
