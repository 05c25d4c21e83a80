"""Looks at a release test while its response is still coming in, and their replay on a recording.

A *look* judges the response from the release up to a window of ``w`` seconds: the accelerations, with the
gravity level and the noise measured during the hold before the release, are fitted by the same identification as
the full analysis (:func:`pantomon_core.method.identification.identify`, warm-started from the previous look) and
judged against the same baseline (:func:`pantomon_core.method.judgement.decide`). The decision rule, the grid of
windows and a look's result are :mod:`pantomon_core.method.decision`'s; :func:`replay` applies the rule to every
window of a recorded test.

A test of several releases is looked at across its releases as they come (:func:`look_releases`,
:func:`replay_releases`): a look at release ``j``'s window judges the releases before it whole (each from its
release to the start of the next one's approach, :class:`~pantomon_core.io.events.ReleaseSpan`) and release ``j`` up
to the window, all of them fitted jointly (:func:`~pantomon_core.method.identification.identify_joint`), the shared
parameters warm-started from the previous look.
"""

from __future__ import annotations

import hashlib
import pickle
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pantomon_core.errors import AnalysisError
from pantomon_core.io.events import ReleaseSpan
from pantomon_core.method.baseline import Baseline
from pantomon_core.method.decision import FILTER_EDGE_S, FirmVerdict, Look, NoLook
from pantomon_core.method.identification import (
    RELEASE_UNKNOWNS,
    FitData,
    Identification,
    fit_samples,
    free_response_accel,
    identify,
    identify_joint,
)
from pantomon_core.method.judgement import decide
from pantomon_core.method.reconstruction import MIN_HOLD_S, release_and_hold
from pantomon_core.model.params import FITTED, PantographParams
from pantomon_core.rig.rest import hold_refusal
from pantomon_core.signals import median, robust_noise_std, sample_rate
from pantomon_core.typing import FloatArray

DIED_OUT_WINDOW_S = 1.0
DIED_OUT_SIGMAS = 4.0
"""The response has died out when, over the last ``DIED_OUT_WINDOW_S`` of a look, both DOFs' fitted
accelerations stay within ``DIED_OUT_SIGMAS`` of their noise: later samples carry no more information."""


@dataclass(frozen=True)
class RestLevels:
    """The vertical reading at rest of each DOF and its noise, known from elsewhere than a hold.

    A recording that starts at the release: its reconstruction's at-rest tail.

    Parameters
    ----------
    level_mps2 : tuple of (float, float)
        The reading at rest (gravity and bias) of each DOF (frame, head), m/s^2.
    noise_std_mps2 : tuple of (float, float)
        Its per-sample noise, m/s^2.
    """

    level_mps2: tuple[float, float]
    noise_std_mps2: tuple[float, float]


def early_fit_data(t_s: FloatArray, frame_vertical: FloatArray, head_vertical: FloatArray,
                   release_time_s: float, window_s: float | None = None, rest: RestLevels | None = None,
                   rate_hz: float | None = None, noise_scale: tuple[float, float] = (1.0, 1.0)) -> FitData:
    """The fit's samples of a test cut short.

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        The stamps, s (no gaps: validated and paired).
    frame_vertical : ndarray of float, shape (n,)
        The frame's vertical specific force (gravity included), m/s^2.
    head_vertical : ndarray of float, shape (n,)
        The head's, m/s^2.
    release_time_s : float
        The release instant (from the test event), s.
    window_s : float, optional
        How much response after the release, s; None: as far as the samples go, less :data:`FILTER_EDGE_S`.
    rest : RestLevels, optional
        The levels at rest when there is no hold before the release to measure them.
    rate_hz : float, optional
        ``sample_rate(t_s)`` when known already (the looks of one recording share it), Hz.
    noise_scale : tuple of (float, float)
        Per DOF, the factor of the noise measured in the hold
        (:func:`pantomon_core.method.reconstruction.reconstruct`).

    Returns
    -------
    FitData
        The samples from the release to ``window_s`` after it.

    Raises
    ------
    AnalysisError
        The release outside the samples, no rest before the release (and no ``rest``), a hold before the
        release not at rest (:func:`pantomon_core.rig.rest.hold_refusal`), samples that end before the window, or
        too little response yet.
    """
    t = np.asarray(t_s, float)
    rate = sample_rate(t) if rate_hz is None else rate_hz
    if not (t[0] <= release_time_s <= t[-1]):
        raise AnalysisError("the release instant lies outside the samples received")
    idx, hold = release_and_hold(t, release_time_s, rate)
    if hold is None and rest is None:
        raise AnalysisError(f"less than {MIN_HOLD_S:g} s of rest before the release to measure gravity and noise")
    if hold is not None and (refusal := hold_refusal(np.asarray(frame_vertical, float)[hold],
                                                     np.asarray(head_vertical, float)[hold], rate)) is not None:
        raise AnalysisError(refusal)
    stop = t.shape[0] if window_s is None else int(np.searchsorted(t, release_time_s + window_s + FILTER_EDGE_S,
                                                                   side="right"))
    if window_s is not None and stop >= t.shape[0] and t[-1] < release_time_s + window_s + FILTER_EDGE_S - 0.5 / rate:
        raise AnalysisError(f"the samples end before the look's window of {window_s:g} s")
    noise, acc = [], []
    for k, a in enumerate((np.asarray(frame_vertical, float), np.asarray(head_vertical, float))):
        if hold is not None:
            level, sigma = float(np.mean(a[hold])), robust_noise_std(a[hold])
            if noise_scale[k] != 1.0:
                sigma *= noise_scale[k]
        elif rest is not None:  # (neither a hold nor a rest is refused above)
            level, sigma = rest.level_mps2[k], rest.noise_std_mps2[k]
        noise.append(sigma)
        acc.append(a[idx:stop] - level)
    return fit_samples(t[idx:stop] - release_time_s, np.column_stack(acc), np.array(noise), rate,
                       drop_end_s=FILTER_EDGE_S)


def initial_displacement_guess(data: FitData, params: PantographParams) -> tuple[float, float]:
    """The initial displacements that best explain the accelerations with the healthy model.

    Parameters
    ----------
    data : FitData
        The samples.
    params : PantographParams
        The healthy model.

    Returns
    -------
    tuple of (float, float)
        The displacements (frame, head), m: the free response is linear in them, so this is a weighted linear
        least-squares fit (with a bias per DOF).
    """
    n = data.t_s.shape[0]
    columns = [free_response_accel(params, unit, data.t_s) for unit in ((1.0, 0.0), (0.0, 1.0))]
    bias = [np.zeros((n, 2)) for _ in range(2)]
    bias[0][:, 0] = 1.0
    bias[1][:, 1] = 1.0
    w = data.weight
    design = np.column_stack([(c * w).ravel() for c in (*columns, *bias)])
    coef, *_ = np.linalg.lstsq(design, (data.accel_mps2 * w).ravel(), rcond=None)
    return float(coef[0]), float(coef[1])


def died_out(data: FitData) -> bool:
    """Whether the response has died out.

    Parameters
    ----------
    data : FitData
        The samples.

    Returns
    -------
    bool
        Whether the last ``DIED_OUT_WINDOW_S`` of the samples are noise only (see the module constants).
    """
    if data.t_s[-1] - data.t_s[0] < 2 * DIED_OUT_WINDOW_S:
        return False
    last = data.t_s >= data.t_s[-1] - DIED_OUT_WINDOW_S
    y = data.accel_mps2[last]
    spread = np.max(np.abs(y - median(y, axis=0)), axis=0)
    return bool(np.all(spread <= DIED_OUT_SIGMAS * data.noise_std_mps2))


def look(t_s: FloatArray, frame_vertical: FloatArray, head_vertical: FloatArray, release_time_s: float,
         params: PantographParams, baseline: Baseline, start: Sequence[float] | None = None,
         window_s: float | None = None, rest: RestLevels | None = None, rate_hz: float | None = None,
         noise_scale: tuple[float, float] = (1.0, 1.0)) -> Look:
    """Judge the response so far.

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        The stamps, s (no gaps: validated and paired).
    frame_vertical : ndarray of float, shape (n,)
        The frame's vertical specific force (gravity included), m/s^2.
    head_vertical : ndarray of float, shape (n,)
        The head's, m/s^2.
    release_time_s : float
        The release instant, s.
    params : PantographParams
        The model identified from.
    baseline : Baseline
        What healthy looks like.
    start : sequence of float, optional
        The previous look's ``solution`` (warm start).
    window_s : float, optional
        How much response after the release, s; None: all received.
    rest : RestLevels, optional
        As :func:`early_fit_data`.
    rate_hz : float, optional
        ``sample_rate(t_s)`` when known, Hz.
    noise_scale : tuple of (float, float)
        Per DOF, the factor of the noise measured in the hold
        (:func:`pantomon_core.method.reconstruction.reconstruct`).

    Returns
    -------
    Look
        The look's verdict and its identification.

    Raises
    ------
    AnalysisError
        Not enough to look at yet, no rest before the release, or a model that cannot be identified from it.
    pantomon_core.errors.BaselineError
        A baseline of another rate.
    """
    rate = sample_rate(np.asarray(t_s, float)) if rate_hz is None else rate_hz
    data = early_fit_data(t_s, frame_vertical, head_vertical, release_time_s, window_s, rest, rate, noise_scale)
    baseline.check_fits(rate_hz=rate)
    after = float(data.t_s[-1]) if window_s is None else float(window_s)
    start = start or None
    key = _look_key(data, params, baseline, start, after)
    seen = _LOOKS.get(key)
    if seen is not None:
        _LOOKS.move_to_end(key)
        return seen
    x0 = initial_displacement_guess(data, params)
    try:
        ident = identify(data, params, x0, start=start)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise AnalysisError(f"cannot identify the model from this response: {exc}") from exc
    decision = decide(ident, baseline)
    taken = Look(after, decision.verdict, decision.reason, decision.fault, died_out(data), ident.solution,
                 threshold=decision.threshold, threshold_of=decision.threshold_of)
    _LOOKS[key] = taken
    while len(_LOOKS) > LOOKS_KEPT:
        _LOOKS.popitem(last=False)
    return taken


LOOKS_KEPT = 64
"""The last looks taken in this process, kept by a digest of everything they are computed from (:func:`look`): the
health judge's worker takes a test's looks while it runs, and its final judgement replays them (:func:`replay`)
on the same samples, where each then costs a digest instead of an identification. A replay whose samples, warm
start, parameters or baseline differ in any bit finds none and computes its own."""
_LOOKS: OrderedDict[bytes, Look] = OrderedDict()


def forget_looks() -> None:
    """Forget the looks kept (:data:`LOOKS_KEPT`): the next ones are taken afresh, as in a new process."""
    _LOOKS.clear()


def _look_key(data: FitData | Sequence[FitData], params: PantographParams, baseline: Baseline,
              start: Sequence[float] | None, after_s: float) -> bytes:
    """A digest of what a look computes its result from.

    Its fit data (each release's, for a look across releases), parameters, baseline, warm start and window.
    """
    h = hashlib.blake2b(digest_size=24)
    for part in (data,) if isinstance(data, FitData) else data:
        for a in (part.t_s, part.accel_mps2, part.noise_std_mps2, part.weight, part.sample_index, part.filtered,
                  part.taps):
            arr = np.ascontiguousarray(a)
            h.update(f"{arr.dtype.str}{arr.shape}".encode())
            h.update(arr.data)
    h.update(repr((params, None if start is None else tuple(float(x) for x in start), after_s)).encode())
    h.update(pickle.dumps(baseline, protocol=pickle.HIGHEST_PROTOCOL))
    return h.digest()


def replay(t_s: FloatArray, frame_vertical: FloatArray, head_vertical: FloatArray, release_time_s: float,
           params: PantographParams, baseline: Baseline, rest: RestLevels | None = None,
           noise_scale: tuple[float, float] = (1.0, 1.0)) -> FirmVerdict:
    """Every look of the grid on a recorded test, in order, until the verdict is firm.

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        The stamps, s (no gaps: validated and paired).
    frame_vertical : ndarray of float, shape (n,)
        The frame's vertical specific force (gravity included), m/s^2.
    head_vertical : ndarray of float, shape (n,)
        The head's, m/s^2.
    release_time_s : float
        The release instant, s.
    params : PantographParams
        The model identified from.
    baseline : Baseline
        What healthy looks like.
    rest : RestLevels, optional
        As :func:`early_fit_data`.
    noise_scale : tuple of (float, float)
        Per DOF, the factor of the noise measured in the hold
        (:func:`pantomon_core.method.reconstruction.reconstruct`).

    Returns
    -------
    FirmVerdict
        What a live judge that keeps up decides, offline: its firm verdict and when, or none.
    """
    rule = FirmVerdict()
    t = np.asarray(t_s, float)
    available = float(t[-1]) - release_time_s
    try:
        rate: float | None = sample_rate(t)  # the same for every look
    except AnalysisError:
        rate = None  # each look refuses the stamps in turn
    while (window := rule.next_window(available, newest=False)) is not None:
        try:
            seen: Look | NoLook = look(t, frame_vertical, head_vertical, release_time_s, params, baseline,
                                       rule.start, window, rest, rate, noise_scale)
        except AnalysisError as exc:
            seen = NoLook(str(exc))
        rule.add(seen, window)
    return rule


def look_releases(t_s: FloatArray, frame_vertical: FloatArray, head_vertical: FloatArray,
                  spans: Sequence[ReleaseSpan], params: PantographParams, baseline: Baseline,
                  start: Sequence[float] | None = None, window_s: float | None = None,
                  rate_hz: float | None = None, noise_scale: tuple[float, float] = (1.0, 1.0)) -> Look:
    """A look at a test of several releases under way.

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        The stamps, s (no gaps: validated and paired).
    frame_vertical : ndarray of float, shape (n,)
        The frame's vertical specific force (gravity included), m/s^2.
    head_vertical : ndarray of float, shape (n,)
        The head's, m/s^2.
    spans : sequence of ReleaseSpan
        Its releases so far, on the clock of ``t_s``: each but the last whole, from its release to the end of its
        span.
    params : PantographParams
        The model identified from.
    baseline : Baseline
        What healthy looks like.
    start : sequence of float, optional
        The previous look's ``solution`` (warm start).
    window_s : float, optional
        How much of the last release's response, s after it; None: all received.
    rate_hz : float, optional
        ``sample_rate(t_s)`` when known, Hz.
    noise_scale : tuple of (float, float)
        Per DOF, the factor of the noise measured in the hold
        (:func:`pantomon_core.method.reconstruction.reconstruct`).

    Returns
    -------
    Look
        The look at all the releases so far; one release: :func:`look`'s.

    Raises
    ------
    AnalysisError
        No release to look at, or as :func:`look`.
    """
    if len(spans) <= 1:
        only = spans[0].release_s if spans else None
        if only is None:
            raise AnalysisError("no release to look at")
        return look(t_s, frame_vertical, head_vertical, only, params, baseline, start, window_s, None, rate_hz,
                    noise_scale)
    t = np.asarray(t_s, float)
    rate = sample_rate(t) if rate_hz is None else rate_hz
    datas = [early_fit_data(t, frame_vertical, head_vertical, span.release_s,
                            span.end_s - span.release_s - FILTER_EDGE_S, None, rate, noise_scale)
             for span in spans[:-1]]
    datas.append(early_fit_data(t, frame_vertical, head_vertical, spans[-1].release_s, window_s, None, rate,
                                noise_scale))
    baseline.check_fits(rate_hz=rate)
    current = datas[-1]
    after = float(current.t_s[-1]) if window_s is None else float(window_s)
    start = start or None
    key = _look_key(datas, params, baseline, start, after)
    seen = _LOOKS.get(key)
    if seen is not None:
        _LOOKS.move_to_end(key)
        return seen
    x0 = [initial_displacement_guess(d, params) for d in datas]
    unknowns = len(start) if start is not None else 0
    if unknowns not in (_joint_size(len(datas)), _joint_size(len(datas) - 1)):
        start = None  # no fit of these releases, or of all but the last, to start from
    try:
        if start is None:  # each release alone first
            singles: list[Identification] | None = [identify(d, params, g) for d, g in zip(datas, x0, strict=True)]
        else:
            singles = None
        ident = identify_joint(datas, params, x0, singles, start=start)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise AnalysisError(f"cannot identify the model from this response: {exc}") from exc
    decision = decide(ident, baseline)
    taken = Look(after, decision.verdict, decision.reason, decision.fault, died_out(current), ident.solution,
                 spans[-1].number, decision.threshold, decision.threshold_of)
    _LOOKS[key] = taken
    while len(_LOOKS) > LOOKS_KEPT:
        _LOOKS.popitem(last=False)
    return taken


def _joint_size(releases: int) -> int:
    """The unknowns of a joint fit of ``releases`` releases."""
    return len(FITTED) + RELEASE_UNKNOWNS * releases


def replay_releases(t_s: FloatArray, frame_vertical: FloatArray, head_vertical: FloatArray,
                    spans: Sequence[ReleaseSpan], params: PantographParams, baseline: Baseline,
                    noise_scale: tuple[float, float] = (1.0, 1.0)) -> FirmVerdict:
    """Every look of the grid on a recorded test of several releases, release after release, until firm.

    Parameters
    ----------
    t_s : ndarray of float, shape (n,)
        The stamps, s (no gaps: validated and paired).
    frame_vertical : ndarray of float, shape (n,)
        The frame's vertical specific force (gravity included), m/s^2.
    head_vertical : ndarray of float, shape (n,)
        The head's, m/s^2.
    spans : sequence of ReleaseSpan
        The releases on the clock of ``t_s`` (:func:`pantomon_core.io.events.release_spans`).
    params : PantographParams
        The model identified from.
    baseline : Baseline
        What healthy looks like.
    noise_scale : tuple of (float, float)
        Per DOF, the factor of the noise measured in the hold
        (:func:`pantomon_core.method.reconstruction.reconstruct`).

    Returns
    -------
    FirmVerdict
        What a live judge that keeps up decides: its firm verdict, the release and when, or none.
    """
    rule = FirmVerdict(releases=len(spans))
    t = np.asarray(t_s, float)
    try:
        rate: float | None = sample_rate(t)  # the same for every look
    except AnalysisError:
        rate = None
    for j, span in enumerate(spans):
        rule.new_release(span.number)
        available = span.end_s - span.release_s
        while (window := rule.next_window(available, newest=False)) is not None:
            try:
                seen: Look | NoLook = look_releases(t, frame_vertical, head_vertical, spans[:j + 1], params, baseline,
                                                    rule.start, window, rate, noise_scale)
            except AnalysisError as exc:
                seen = NoLook(str(exc))
            rule.add(seen, window)
        if rule.firm is not None:
            break
    return rule


__all__ = ["RestLevels", "died_out", "early_fit_data", "initial_displacement_guess", "look", "look_releases",
           "replay", "replay_releases"]
