"""The health judge's loop, ROS-free: tests in (segments from the :class:`~pantomon_core.live.segmenter.Segmenter`),
verdicts out, in test order.

- At a test's end its segment is queued for the final judgement in the worker (:class:`JudgeWorker`). A test
  whose phase-space node went silent is UNKNOWN, unless the same phase-space process sends its final message
  for it within ``phase_grace_s`` (it had only been descheduled); one restarted during the test is UNKNOWN.
- While a test runs (and no final judgement is pending), looks at its response go to the worker one at a time,
  each at the newest window of the look grid whose samples have arrived: a judge that falls behind skips
  windows instead of queueing stale work. The decision rule (:class:`~pantomon_core.method.early.FirmVerdict`)
  says when the verdict is firm; a firm verdict is published at once, and the looks stop. A test of several
  releases is looked at across its releases as they come: each look from the newest release's window, judging the
  releases before it whole; a look still under way when the next release comes is not counted (the next look holds
  its release whole).
- With a fleet store (``fleet``), the baseline of the test's unit is read from the store by the worker before the
  first look (its own history when it has enough healthy tests, else the judge's); the looks and the final
  judgement use it, and the worker records each final verdict in the store (those the loop makes itself, UNKNOWN
  without analysis, too).

:meth:`JudgeLoop.poll` returns what is ready to publish; the node turns each into a message.
"""

from __future__ import annotations

import concurrent.futures
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

from pantomon_core.errors import AnalysisError
from pantomon_core.io.events import planned_releases, planned_settle_s
from pantomon_core.io.sensors import Sensors
from pantomon_core.live.judging import FleetConfig, JudgeBaseline, Judged, events_unit
from pantomon_core.live.segmenter import Segment, Segmenter
from pantomon_core.live.watchdog import PhaseCover
from pantomon_core.live.worker import JudgeWorker
from pantomon_core.method.baseline import Baseline
from pantomon_core.method.decision import FirmVerdict, Look, NoLook
from pantomon_core.method.fleet_judgement import UnitBaseline

Clock = Callable[[], float]
SNAPSHOT_BEFORE_RELEASE_S = 1.5
"""A look's samples start this long before the release (the hold it measures gravity and noise in), s."""


@dataclass
class _Job:
    seg: Segment
    future: concurrent.futures.Future[Judged] | None
    ended_at: float                       # when the test's end reached the judge (its segment was cut)
    judged: Judged | None = None          # judged without analysis (aborted, pipeline failure)
    phase_session: str | None = None      # the phase-space process that covered the test
    phase_wait_until: float | None = None  # the phase node went silent: waiting this long for its sign of life
    phase_reason: str = ""


@dataclass(frozen=True)
class FirmOut:
    """A firm verdict to publish, for the test under way: of the unit ``unit_id``, judged against ``baseline``
    (its unit's history; empty: the judge's baseline)."""

    test_id: str
    look: Look
    unit_id: str | None = None
    baseline: str = ""


@dataclass(frozen=True)
class FinalOut:
    """A test's final verdict to publish; ``analysis_s``: from the test's end reaching the judge to now, s."""

    seg: Segment
    judged: Judged
    analysis_s: float


class JudgeLoop:
    """See the module docstring.

    Args:
        judge: the baseline and healthy parameters (replace ``loop.judge`` to reload them).
        sensors: each accelerometer's mount and delay (:class:`~pantomon_core.io.sensors.Sensors`; an axis such as
            ``+z``: both mounted with it up).
        early: find when each final verdict was decided (``decided_after_s``).
        firm_verdicts: look at tests under way and say when their verdict is firm.
        phase_grace_s: how long a test whose phase-space node went silent waits for its final message.
        processes: run the worker in a process of its own (else a thread).
        clock: seconds, monotonic.
        fleet: the fleet store the final verdicts are recorded in (None: none).
    """

    def __init__(self, judge: JudgeBaseline, sensors: Sensors | str = "+z", early: bool = True,
                 firm_verdicts: bool = True, phase_grace_s: float = 2.0, processes: bool = True,
                 clock: Clock = time.monotonic, fleet: FleetConfig | None = None) -> None:
        self.judge = judge
        self.sensors = Sensors.of(sensors)
        self.early = early
        self.firm_verdicts = firm_verdicts
        self.phase_grace_s = phase_grace_s
        self.clock = clock
        self.worker = JudgeWorker(processes)
        self.jobs: list[_Job] = []
        self.rule = FirmVerdict()
        self.firm_published = 0
        self.worker_restarts = 0
        self._look: concurrent.futures.Future[Look | NoLook] | None = None
        self._look_test: str | None = None
        self._look_window = 0.0
        self._look_release = 1
        self._look_baseline = ""
        self.fleet = fleet
        self._unit: concurrent.futures.Future[UnitBaseline] | None = None
        self._unit_test: str | None = None

    # --- tests in ------------------------------------------------------------------------------------
    def test_started(self) -> None:
        """A new test from the exciter: its looks start afresh."""
        self.rule = FirmVerdict()

    def finished(self, seg: Segment, cover: PhaseCover) -> None:
        """A test has ended (``cover``: how the phase-space node covered it): queue its final judgement."""
        job = _Job(seg, None, self.clock(), phase_session=cover.session)
        if cover.lost is not None and not seg.aborted:
            if cover.restarted or self.phase_grace_s <= 0:
                job.judged = Judged.unknown(cover.lost)
            else:  # silent, not known dead: its final message for the test (sent at the end) clears it
                job.phase_wait_until = self.clock() + self.phase_grace_s
                job.phase_reason = cover.lost
        else:
            self._submit(job)
        self.jobs.append(job)

    def phase_seen(self, test_id: str, session: str) -> None:
        """A phase message: it clears a finished test waiting for a sign of life of its phase-space process."""
        for job in self.jobs:
            if job.phase_wait_until is not None and job.seg.test_id == test_id and job.phase_session == session:
                job.phase_wait_until = None
                self._submit(job)

    def _submit(self, job: _Job) -> None:
        j = self.judge
        if self.fleet is None:
            job.future = self.worker.judge(job.seg, j.baseline, j.params, self.sensors, self.early)
        else:
            job.future = self.worker.judge_and_record(job.seg, j, self.sensors, self.early, self.fleet,
                                                      self._unit_baseline(job.seg.test_id))

    # --- verdicts out --------------------------------------------------------------------------------
    def poll(self, segmenter: Segmenter, looks_allowed: bool = True) -> list[FirmOut | FinalOut]:
        """What is ready to publish, in order; then the next look, when one is due (``looks_allowed``: the
        test's pipeline is sound)."""
        out: list[FirmOut | FinalOut] = []
        now = self.clock()
        for job in self.jobs:
            if job.phase_wait_until is not None and now > job.phase_wait_until:
                job.phase_wait_until = None
                job.judged = Judged.unknown(job.phase_reason)
        while self.jobs and (self.jobs[0].judged is not None
                             or (self.jobs[0].future is not None and self.jobs[0].future.done())):
            job = self.jobs.pop(0)
            out.append(FinalOut(job.seg, self._final(job), self.clock() - job.ended_at))
        firm = self._take_look(segmenter)
        if firm is not None:
            out.append(firm)
        if looks_allowed:
            self._next_look(segmenter)
        return out

    def _final(self, job: _Job) -> Judged:
        """The job's judgement, naming its unit; one the worker did not record (the loop made it) is sent to the
        store now."""
        judged = self._judged(job)
        if judged.unit_id is None:
            judged = replace(judged, unit_id=events_unit(job.seg.events))
        if self.fleet is not None and not judged.store:
            self.worker.record(job.seg, judged, self.fleet, self.judge)
        return judged

    def _unit_baseline(self, test_id: str) -> UnitBaseline | None:
        """The unit baseline read for ``test_id``, when it has been (else None: the worker reads it itself)."""
        future = self._unit
        if future is None or self._unit_test != test_id or not future.done():
            return None
        try:
            return future.result()
        except Exception:  # the store could not be read: the final judgement tries again, and says so
            return None

    def _looks_baseline(self, s: Segmenter) -> tuple[Baseline, str] | None:
        """The baseline the looks at the test under way use, and its words when it is the unit's history; None
        while the worker reads it from the fleet store."""
        if self.fleet is None:
            return self.judge.baseline, ""
        test_id, start_s = s.under_way()
        if self._unit_test != test_id or self._unit is None:
            self._unit_test = test_id
            self._unit = self.worker.unit_baseline(self.fleet, tuple(s.events), start_s, self.judge)
            return None
        if not self._unit.done():
            return None
        unit = self._unit_baseline(test_id)
        if unit is None:
            return self.judge.baseline, ""
        return unit.baseline, unit.description if unit.unit_history else ""

    def _judged(self, job: _Job) -> Judged:
        if job.judged is not None:
            return job.judged
        if job.future is None:  # (a job is made with its judgement or its future)
            return Judged.unknown("analysis failed: the test was never sent to the analysis")
        try:
            return job.future.result()
        except Exception as exc:  # a dead worker: UNKNOWN, never HEALTHY
            self._restart_worker()
            return Judged.unknown(f"analysis failed: {type(exc).__name__}: {exc}")

    def _take_look(self, s: Segmenter) -> FirmOut | None:
        if self._look is None or not self._look.done():
            return None
        future, test_id, window, self._look = self._look, self._look_test, self._look_window, None
        try:
            seen = future.result()
        except Exception as exc:  # a dead worker: the final judgement will report it
            seen = NoLook(f"look failed: {type(exc).__name__}: {exc}")
        if test_id is None or test_id != s.test_id or s.end_s is not None:
            return None
        if self._look_release != _releases_heard(s):
            return None  # of a release before the newest: the next look holds that release whole
        firm = self.rule.add(seen, window)
        if firm is None:
            return None
        self.firm_published += 1
        return FirmOut(test_id, firm, events_unit(s.events), self._look_baseline)

    def _next_look(self, s: Segmenter) -> None:
        if self._look is not None or not self.firm_verdicts or self.jobs:
            return
        if not (s.recording and s.from_events and s.release_s is not None and s.end_s is None):
            return
        heard = _releases_heard(s)
        self.rule.releases = planned_releases(s.events)
        self.rule.new_release(heard)
        available = s.latest() - s.release_s
        settle = planned_settle_s(s.events)
        if heard < self.rule.releases and settle is not None:  # its part ends where the next approach starts
            available = min(available, settle)
        window = self.rule.next_window(available)
        if window is None:
            return
        looks_baseline = self._looks_baseline(s)
        if looks_baseline is None:
            return
        seg = s.snapshot(since_s=_first_release(s) - SNAPSHOT_BEFORE_RELEASE_S)
        if seg is None:
            return
        j = self.judge
        self._look = self.worker.look(seg, looks_baseline[0], j.params, self.sensors, self.rule.start, window)
        self._look_test, self._look_window, self._look_baseline = s.test_id, window, looks_baseline[1]
        self._look_release = heard

    def _restart_worker(self) -> None:
        self.worker_restarts += 1
        self.worker = self.worker.restarted()
        self._look = None
        self._unit = self._unit_test = None

    def shutdown(self) -> None:
        self.worker.shutdown()


def _release_stamps(s: Segmenter) -> list[float]:
    return [float(e["stamp_s"]) for e in s.events if e.get("event") == "release"]


def _releases_heard(s: Segmenter) -> int:
    """How many releases of the test under way have been heard (at least 1 once one has)."""
    return max(1, len(set(_release_stamps(s))))


def _first_release(s: Segmenter) -> float:
    """The test's first release instant (the newest when the events hold none, which the callers exclude)."""
    stamps = _release_stamps(s)
    if stamps:
        return min(stamps)
    if s.release_s is None:
        raise AnalysisError(f"no release of test {s.test_id} has been heard")
    return s.release_s


__all__ = ["FinalOut", "FirmOut", "JudgeLoop"]
