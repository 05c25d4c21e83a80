"""The health judge's core calls, ROS-free: the baseline, and one test's verdict by the call ``pantomon analyse``
makes for a bag (``pantomon_core.method.pipeline.judge_recording``: the test events checked, the two
accelerometers validated and paired by stamp, ``analyse_signals`` with the baseline, ``check_result``).

The analysis of a faulty response takes seconds (the identification is repeated to find when the verdict became
firm), so the node runs it in a worker process (:class:`JudgeWorker`) and keeps receiving meanwhile.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import signal
import threading
import time
from typing import Any

from pantomon_core.errors import PantomonError
from pantomon_core.live import heap
from pantomon_core.live.segmenter import Segment
from pantomon_core.model.params import PantographParams, load_params

VERDICT_SCHEMA_ID = "pantomon/verdict/1"


def load_judge_baseline(baseline_file: str, params_file: str = "") -> tuple[Any, PantographParams, str]:
    """The baseline to judge against, the healthy parameters, and a description for the verdicts.

    ``baseline_file``: a baseline from ``pantomon baseline`` (``pantomon_core.method.baseline.load_baseline``), or
    empty for the model's (``model_baseline``, the parameters of ``params_file`` or the paper's).

    Raises:
        PantomonError (BaselineError, ParameterError): a missing, corrupt or mismatched file, with the reason.
    """
    from pantomon_core.method.baseline import load_baseline, model_baseline

    params = load_params(params_file) if params_file else PantographParams()
    if baseline_file:
        baseline = load_baseline(baseline_file)
        baseline.check_fits(params=params)
        desc = f"{baseline.kind} baseline from {baseline_file}"
        if baseline.n_recordings:
            desc += f" ({baseline.n_recordings} healthy recordings)"
    else:
        baseline = model_baseline(params, params_source=params_file or "default")
        desc = f"model baseline ({'parameters from ' + params_file if params_file else 'paper operating point'})"
    return baseline, params, desc


def unknown_verdict(reason: str) -> dict[str, Any]:
    """The verdict fields of a test that cannot be judged (never HEALTHY), with the reason."""
    return {"verdict": "UNKNOWN", "reason": reason, "fault": None, "decided_after_s": None}


def judge_segment(seg: Segment, baseline: Any, params: PantographParams, vertical_axis: str = "+z",
                  early: bool = True) -> dict[str, Any]:
    """One test's verdict fields: ``verdict``, ``reason``, ``fault``, ``decided_after_s`` and ``analysis``
    (``AnalysisResult.as_dict()``, the JSON of ``pantomon analyse --json``). Never raises."""
    from pantomon_core.method.pipeline import judge_recording

    if seg.aborted:
        return unknown_verdict(f"test aborted: {seg.reason}")
    try:
        result = judge_recording(seg.frame_t, seg.frame_xyz, seg.head_t, seg.head_xyz, list(seg.events), params,
                                 baseline, vertical_axis, early, source=seg.test_id)
    except PantomonError as exc:
        return unknown_verdict(" ".join(str(exc).split()))
    except Exception as exc:  # the analysis must never take the judge down; UNKNOWN, never HEALTHY
        return unknown_verdict(f"analysis failed: {type(exc).__name__}: {exc}")
    analysis: dict[str, Any] = result.as_dict()
    fault = analysis.get("fault")
    return {"verdict": result.verdict, "reason": result.reason,
            "fault": None if not fault else {k: fault.get(k) for k in ("type", "severity", "uncertainty", "component")
                                              if k in fault},
            "decided_after_s": result.decided_after_s, "analysis": analysis}


def look_at_segment(seg: Segment, baseline: Any, params: PantographParams, vertical_axis: str = "+z",
                    start: tuple[float, ...] | None = None) -> Any:
    """An early look (``pantomon_core.method.early.look``) at a test under way: its samples so far, validated as
    ``pantomon analyse`` validates a recording. Returns the ``Look``, or a string saying why there is none yet
    (too little response, bad data: the end-of-test verdict will say). Never raises."""
    from pantomon_core.io.validation import validate_recording
    from pantomon_core.method.early import look

    if seg.release_s is None:
        return "no release event"
    try:
        clean = validate_recording(seg.frame_t, seg.frame_xyz, seg.head_t, seg.head_xyz, params, vertical_axis,
                                   frame_name="frame accelerometer", head_name="head accelerometer")
        return look(clean.t_s, clean.frame_vertical, clean.head_vertical, seg.release_s, params, baseline, start)
    except PantomonError as exc:
        return " ".join(str(exc).split())
    except Exception as exc:  # an early look must never take the judge down
        return f"look failed: {type(exc).__name__}: {exc}"


# --- the worker process --------------------------------------------------------------------------------------
def _worker_init(parent: int) -> None:
    """In the worker: leave SIGINT to the node (which shuts the pool down), exit if the node dies, and keep
    the memory of each analysis from staying resident (:func:`pantomon_core.live.heap.fix_mmap_threshold`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    heap.fix_mmap_threshold()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(0)

    threading.Thread(target=watch, daemon=True).start()


def _warm_up() -> bool:
    """A simulated healthy test judged once, at the start: the imports, caches and memory the analysis needs
    are in place before the first real test (its verdict is not delayed, and the memory held from then on is
    what the worker keeps)."""
    from pantomon_core.live.segmenter import Segment, warm_up_segment

    seg = warm_up_segment()
    baseline, params, _ = load_judge_baseline("")
    judge_segment(seg, baseline, params)
    assert seg.release_s is not None
    cut = seg.frame_t <= seg.release_s + 3.0
    look_at_segment(Segment(seg.test_id, seg.frame_t[cut], seg.frame_xyz[cut], seg.head_t[cut], seg.head_xyz[cut],
                            seg.release_s), baseline, params)

    return True


class JudgeWorker:
    """One worker process (spawned, not forked: the node's DDS threads must not be forked) for the analyses,
    or in-process with ``processes=False``."""

    def __init__(self, processes: bool = True) -> None:
        self.pool: concurrent.futures.Executor
        if processes:
            ctx = multiprocessing.get_context("spawn")
            self.pool = concurrent.futures.ProcessPoolExecutor(1, mp_context=ctx, initializer=_worker_init,
                                                               initargs=(os.getpid(),))
            self.pool.submit(_warm_up)
        else:
            self.pool = concurrent.futures.ThreadPoolExecutor(1)

    def submit(self, seg: Segment, baseline: Any, params: PantographParams, vertical_axis: str,
               early: bool) -> concurrent.futures.Future[dict[str, Any]]:
        return self.pool.submit(judge_segment, seg, baseline, params, vertical_axis, early)

    def submit_look(self, seg: Segment, baseline: Any, params: PantographParams, vertical_axis: str,
                    start: tuple[float, ...] | None) -> concurrent.futures.Future[Any]:
        return self.pool.submit(look_at_segment, seg, baseline, params, vertical_axis, start)

    def shutdown(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)
