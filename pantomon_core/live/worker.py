"""The judge's worker: the analyses of a live test run in a process of their own, so the node keeps receiving.

One worker process (spawned, not forked: a ROS node's DDS threads must not be forked), warmed up at its start
with a simulated test, so the first real test is judged as fast as the rest; in-process (a thread) with
``processes=False``. Its numpy's BLAS is single-threaded (:func:`pantomon_core.live.heap.single_threaded_blas`):
the analysis's small matrices gain nothing from more threads, which would spin on the cores the nodes need.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Sequence
from typing import Any

from pantomon_core.io.sensors import Sensors
from pantomon_core.live import heap
from pantomon_core.live.judging import (
    FleetConfig,
    JudgeBaseline,
    Judged,
    judge_and_record,
    judge_segment,
    load_judge_baseline,
    look_at_segment,
    record_judged,
    resolve_unit_baseline,
)
from pantomon_core.live.segmenter import Segment
from pantomon_core.method.baseline import Baseline
from pantomon_core.method.decision import FIRST_LOOK_S, Look, NoLook
from pantomon_core.method.fleet_judgement import UnitBaseline
from pantomon_core.model.params import PantographParams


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


def warm_up() -> bool:
    """A simulated healthy test judged once and looked at once: the imports, caches and memory the analysis needs
    are in place before the first real test (its verdict is not delayed, and the memory held from then on is
    what the worker keeps). The look runs the early decision's code, which the final judgement replays."""
    from pantomon_core.live.segmenter import warm_up_segment

    seg = warm_up_segment()
    judge = load_judge_baseline()
    judge_segment(seg, judge.baseline, judge.params, early=False)
    look_at_segment(seg, judge.baseline, judge.params, window_s=FIRST_LOOK_S)
    return True


class JudgeWorker:
    """Runs final judgements and looks, one at a time (see the module docstring)."""

    def __init__(self, processes: bool = True) -> None:
        self.processes = processes
        self.pool: concurrent.futures.Executor
        if processes:
            heap.single_threaded_blas()  # the worker's environment, before it imports numpy
            ctx = multiprocessing.get_context("spawn")
            self.pool = concurrent.futures.ProcessPoolExecutor(1, mp_context=ctx, initializer=_worker_init,
                                                               initargs=(os.getpid(),))
            self.warm: concurrent.futures.Future[bool] = self.pool.submit(warm_up)
        else:
            self.pool = concurrent.futures.ThreadPoolExecutor(1)
            self.warm = concurrent.futures.Future()
            self.warm.set_result(True)

    @property
    def ready(self) -> bool:
        """The worker has warmed up (its first judgement will not wait for it)."""
        return self.warm.done()

    def judge(self, seg: Segment, baseline: Baseline, params: PantographParams, sensors: Sensors,
              early: bool) -> concurrent.futures.Future[Judged]:
        return self.pool.submit(judge_segment, seg, baseline, params, sensors, early)

    def look(self, seg: Segment, baseline: Baseline, params: PantographParams, sensors: Sensors,
             start: Sequence[float] | None, window_s: float) -> concurrent.futures.Future[Look | NoLook]:
        return self.pool.submit(look_at_segment, seg, baseline, params, sensors, start, window_s)

    def judge_and_record(self, seg: Segment, judge: JudgeBaseline, sensors: Sensors, early: bool,
                         fleet: FleetConfig, unit: UnitBaseline | None) -> concurrent.futures.Future[Judged]:
        """The final judgement with a fleet store (against the unit's history when it has one) and its record."""
        return self.pool.submit(judge_and_record, seg, judge, sensors, early, fleet, unit)

    def unit_baseline(self, fleet: FleetConfig, events: Sequence[dict[str, Any]], start_s: float,
                      judge: JudgeBaseline) -> concurrent.futures.Future[UnitBaseline]:
        """The baseline of a test's unit from the fleet store (read in the worker)."""
        return self.pool.submit(resolve_unit_baseline, fleet, events, start_s, judge)

    def record(self, seg: Segment, judged: Judged, fleet: FleetConfig, judge: JudgeBaseline
               ) -> concurrent.futures.Future[Judged]:
        """Record a final verdict the loop made itself (UNKNOWN without analysis) in the fleet store."""
        return self.pool.submit(record_judged, seg, judged, fleet, UnitBaseline(judge.baseline, judge.description))

    def restarted(self) -> JudgeWorker:
        """A new worker of the same kind, this one shut down (after it died)."""
        self.shutdown()
        return JudgeWorker(self.processes)

    def shutdown(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)
