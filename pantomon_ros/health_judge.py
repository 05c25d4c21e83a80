"""The health-judge node: one verdict per test, live, by the same core calls as ``pantomon analyse``.

Subscribes to the two accelerometer topics (remappable, sensor-data QoS; or the batched stream), the test
events and the phase-space node's messages; buffers each test (:mod:`pantomon_core.live.segmenter`), and at its end
judges it (:func:`pantomon_core.live.judging.judge_segment`: the checks of ``pantomon analyse`` and
``pantomon_core.method.analysis.analyse_signals`` with the baseline) in a worker process, then publishes the verdict
on ``/pantomon/verdict`` (JSON, ``msgs_json/verdict.schema.json``, transient-local): verdict, reason, fault
(type, severity, uncertainty), when it became firm (``decided_after_s``) and the analysis.

Before the end, as soon as the verdict is firm (``pantomon_core.method.early``: looks at the response received so
far, every 0.5 s of it, until three in a row agree; HEALTHY only once the response has died out), the same
topic carries a ``"status": "firm"`` verdict for the test; the end-of-test (``"final"``) verdict follows and
is the record. Looks run in the worker between the final analyses, and stop once the verdict is firm.

``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``, every ``diagnostics_period_s``): OK (HEALTHY), WARN
(DEGRADED, UNKNOWN or no test yet), ERROR (FAULTY); STALE when the accelerometer topics go silent for
``stale_timeout_s``, or when the phase-space node's heartbeat stops for ``phase_timeout_s`` during a test.
That test is then judged UNKNOWN (the rig's pipeline failed while it ran), unless the same phase-space process
comes back (it had only been descheduled: its heartbeats, or its final message within ``phase_grace_s`` of the
end); a phase-space node restarted during the test does not count.

The baseline: ``baseline_file`` (from ``pantomon baseline``), or the model's; a missing, corrupt or mismatched
file refuses the start. ``~/reload_baseline`` (std_srvs/Trigger) reloads it (the previous one stays if the
file is bad).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from pantomon_core.errors import MessageError, PantomonError
from pantomon_core.io import messages
from pantomon_core.io.topics import DIAGNOSTICS_TOPIC, PHASE_TOPIC, TEST_EVENTS_TOPIC, VERDICT_TOPIC
from pantomon_core.io.validation import AXES
from pantomon_core.live.judging import VERDICT_SCHEMA_ID, JudgeWorker, load_judge_baseline, unknown_verdict
from pantomon_core.live.segmenter import Segment, Segmenter
from pantomon_core.method.early import FirmVerdict, Look
from pantomon_core.model.params import PantographParams
from pantomon_ros import rosutil
from pantomon_ros.accel_input import STREAMS, AccelInput, input_status

NODE_NAME = "health_judge"
HARDWARE_ID = "pantograph"
_LEVELS = {"HEALTHY": DiagnosticStatus.OK, "DEGRADED": DiagnosticStatus.WARN, "FAULTY": DiagnosticStatus.ERROR,
           "UNKNOWN": DiagnosticStatus.WARN}


def load_baseline(baseline_file: str, params_file: str = "") -> tuple[Any, PantographParams, str]:
    """Where the judge loads its baseline (:func:`pantomon_core.live.judging.load_judge_baseline`)."""
    return load_judge_baseline(baseline_file, params_file)


@dataclass
class _Job:
    seg: Segment
    future: concurrent.futures.Future[dict[str, Any]] | None
    submitted: float
    body: dict[str, Any] | None = None  # set when judged without analysis (aborted, pipeline failure)
    phase_session: str | None = None    # the phase-space node that covered the test
    phase_wait_until: float | None = None  # the phase node went silent: wait this long for its sign of life
    phase_reason: str = ""


class HealthJudge(Node):
    """See the module docstring."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.log = self.get_logger()  # type: ignore[no-untyped-call]
        d = rosutil
        self.baseline_file = d.declare_str(self, "baseline_file", "",
                                           "baseline file from `pantomon baseline`; empty: the model's", False)
        self.params_file = d.declare_str(self, "params_file", "", "healthy model parameters (YAML/JSON); empty: "
                                         "the paper's")
        auto = d.declare_bool(self, "auto_detect", True, "cut tests from the data when no test events arrive")
        threshold = d.declare_float(self, "auto.threshold_mps2", 0.05, 1e-6, 100.0,
                                    "auto-detection: deviation from rest that starts a test, m/s^2")
        quiet = d.declare_float(self, "auto.quiet_s", 10.0, 0.1, 600.0, "auto-detection: rest that ends a test, s")
        pre = d.declare_float(self, "pre_s", 2.0, 0.0, 60.0, "rest kept before an auto-detected start, s")
        max_s = d.declare_float(self, "max_test_s", 900.0, 1.0, 7200.0, "longest test buffered, s")
        self.end_grace_s = d.declare_float(self, "end_grace_s", 2.0, 0.0, 60.0,
                                           "wait this long (steady) for the last samples after an end event, s")
        self.stale_timeout_s = d.declare_float(self, "stale_timeout_s", 1.0, 0.05, 600.0,
                                               "inputs silent this long (steady clock): diagnostics STALE, s")
        self.phase_timeout_s = d.declare_float(
            self, "phase_timeout_s", 1.5, 0.0, 600.0,
            "the phase-space node's heartbeat silent this long during a test: STALE, and the test UNKNOWN, s; "
            "0: do not watch the phase-space node")
        self.phase_session_grace_s = d.declare_float(
            self, "phase_grace_s", 2.0, 0.0, 60.0,
            "after a test during which the phase-space node went silent: wait this long for its final message "
            "(a node that was only descheduled), else the test is UNKNOWN, s")
        diag_period = d.declare_float(self, "diagnostics_period_s", 0.5, 0.05, 60.0,
                                      "period of /diagnostics (steady clock), s")
        self.early = d.declare_bool(self, "early_decision", True,
                                    "also find when the verdict became firm (decided_after_s; costs analysis time)")
        self.firm_verdicts = d.declare_bool(self, "firm_verdicts", True,
                                            "publish a firm verdict during the test, as soon as it is firm")
        worker = d.declare_bool(self, "worker_process", True, "judge in a worker process (the node keeps receiving)")
        stream = d.declare_str(self, "accel_stream", "imu", "accelerometer input: imu or batch (<topic>/batch)",
                               choices=STREAMS)
        depth = d.declare_int(self, "sensor_qos_depth", 5000, 1, 100_000, "Imu subscription queue depth")
        self.vertical_axis = d.declare_str(self, "vertical_axis", "+z",
                                           "the accelerometers' up axis and sign (REP 103: +z)", choices=tuple(AXES))
        self.baseline, self.params, self.baseline_desc = load_baseline(self.baseline_file, self.params_file)
        self.segmenter = Segmenter(auto, threshold, quiet, pre, max_s)
        self.worker = JudgeWorker(processes=worker)
        self.jobs: list[_Job] = []
        self.invalid_messages = 0
        self.verdicts = 0
        self.last_verdict: dict[str, Any] | None = None
        self.end_seen_at: float | None = None
        self.phase_seen_at: float | None = None   # last phase heartbeat of the current test (steady)
        self.phase_lost: str | None = None        # the phase node went silent during the current test (why)
        self.phase_restarted = False              # ... and came back as another process: the loss stands
        self.phase_session: str | None = None     # the phase node (process) covering the current test
        self._phase_suspect = False
        self._last_poll: float | None = None
        self.firm = FirmVerdict()                 # the looks at the current test
        self.look_future: concurrent.futures.Future[Any] | None = None
        self.look_test: str | None = None
        self.firm_published = 0
        self.verdict_pub = self.create_publisher(String, VERDICT_TOPIC, rosutil.LATCHED_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        poll = d.declare_float(self, "input_poll_s", 0.01, 0.0, 1.0,
                               "take the waiting accelerometer messages this often (steady), s; 0: on arrival")
        self.inputs = AccelInput(self, self._on_block, stream, depth, poll_s=poll)
        self.events_sub = self.create_subscription(String, TEST_EVENTS_TOPIC, self._on_event, rosutil.EVENTS_QOS)
        self.create_subscription(String, PHASE_TOPIC, self._on_phase, rosutil.LATCHED_QOS)
        self.create_service(Trigger, "~/reload_baseline", self._on_reload)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(diag_period, self._on_diagnostics_tick, clock=steady)
        self.create_timer(0.05, self._on_poll, clock=steady)
        self.log.info(f"ready: baseline {self.baseline_desc}; inputs {', '.join(self.inputs.topics)}")

    # --- inputs --------------------------------------------------------------------------------------
    def _on_block(self, channel: str, t: Any, xyz: Any, _ns: Any) -> None:
        seg = self.segmenter.add_block(channel, t, xyz)
        if seg is not None:
            self._judge(seg)

    def _on_event(self, msg: String) -> None:
        try:
            event = messages.decode("test_event", msg.data)
        except MessageError as exc:
            self.invalid_messages += 1
            self.log.warning(f"ignored test event ({self.invalid_messages} invalid so far): {exc}")
            return
        was = self.segmenter.test_id
        seg = self.segmenter.on_event(event)
        if event["event"] == "start" and self.segmenter.test_id != was:
            self.firm = FirmVerdict()
            self.phase_seen_at = time.monotonic()
            self.phase_lost = None
            self.phase_restarted = False
            self.phase_session = None
        if event["event"] == "end" and event["test_id"] == self.segmenter.test_id:
            self.end_seen_at = time.monotonic()
        if seg is not None:
            self._judge(seg)

    def _on_phase(self, msg: String) -> None:
        try:
            phase = messages.decode("phase", msg.data)
        except MessageError as exc:
            self.invalid_messages += 1
            self.log.warning(f"ignored phase message ({self.invalid_messages} invalid so far): {exc}")
            return
        session = str(phase.get("session", ""))
        for job in self.jobs:  # a test judged already, waiting for a sign of life of its phase node
            if job.phase_wait_until is not None and phase["test_id"] == job.seg.test_id \
                    and session == job.phase_session:
                job.phase_wait_until = None
                self._submit(job)
        if phase["test_id"] != self.segmenter.test_id:
            return
        if self.phase_session is None:
            self.phase_session = session
        elif session != self.phase_session:
            if not self.phase_restarted:
                self.phase_restarted = True
                self.phase_lost = (self.phase_lost or "the phase-space node stopped during the test") + \
                    "; it was restarted while the test ran"
                self.log.error(f"test {self.segmenter.test_id}: {self.phase_lost}")
            return
        self.phase_seen_at = time.monotonic()
        if self.phase_lost is not None and not self.phase_restarted:
            # the same node again: it had been descheduled, not stopped
            self.log.warning(f"test {self.segmenter.test_id}: the phase-space node is back ({self.phase_lost})")
            self.phase_lost = None
            self._phase_suspect = False
            self._on_diagnostics_tick()

    def _check_phase(self) -> None:
        """During a test from the exciter: has the phase-space node's heartbeat stopped?"""
        s = self.segmenter
        if self.phase_timeout_s <= 0 or not (s.recording and s.from_events) or self.phase_lost is not None \
                or self.phase_seen_at is None or s.end_s is not None:
            return
        silence = time.monotonic() - self.phase_seen_at
        if silence <= self.phase_timeout_s:
            self._phase_suspect = False
            return
        if not self._phase_suspect:
            # seen on two polls in a row: messages that waited while this node was descheduled are taken first
            self._phase_suspect = True
            return
        if silence > self.phase_timeout_s:
            self.phase_lost = (f"the phase-space node went silent during the test (no heartbeat for {silence:.1f} s, "
                               f"timeout {self.phase_timeout_s:g} s): the rig's pipeline failed while the test ran")
            self.log.error(f"test {s.test_id}: {self.phase_lost}")
            self._on_diagnostics_tick()

    def _on_poll(self) -> None:
        now = time.monotonic()
        if self._last_poll is not None and now - self._last_poll > 0.5 and self.phase_seen_at is not None:
            # this node was descheduled: what it missed meanwhile says nothing about the phase-space node
            self.phase_seen_at = max(self.phase_seen_at, now - (self._last_poll - self.phase_seen_at))
        self._last_poll = now
        self._check_phase()
        if self.end_seen_at is not None and time.monotonic() - self.end_seen_at > self.end_grace_s:
            seg = self.segmenter.force_complete()
            self.end_seen_at = None
            if seg is not None:
                self._judge(seg)
        for job in self.jobs:
            if job.phase_wait_until is not None and time.monotonic() > job.phase_wait_until:
                job.phase_wait_until = None
                job.body = unknown_verdict(job.phase_reason)
        while self.jobs and (self.jobs[0].body is not None
                             or (self.jobs[0].future is not None and self.jobs[0].future.done())):
            self._publish(self.jobs.pop(0))
        self._look()

    # --- the firm verdict, before the end ------------------------------------------------------------
    def _look(self) -> None:
        """Take the finished look's result; start the next look when one is due (the worker is idle)."""
        s = self.segmenter
        if self.look_future is not None:
            if not self.look_future.done():
                return
            future, test_id, self.look_future = self.look_future, self.look_test, None
            try:
                result = future.result()
            except Exception as exc:  # a dead worker: the final analysis will report it
                result = f"look failed: {type(exc).__name__}: {exc}"
            if test_id == s.test_id and s.end_s is None:
                firm = self.firm.add(result if isinstance(result, Look) else None)
                if firm is not None:
                    self._publish_firm(test_id, firm)
        if not (self.firm_verdicts and s.recording and s.from_events and s.release_s is not None
                and s.end_s is None and not self.jobs and self.phase_lost is None):
            return
        if self.firm.due(s.latest() - s.release_s):
            seg = s.snapshot(since_s=s.release_s - 1.5)
            if seg is not None:
                self.look_test = s.test_id
                self.look_future = self.worker.submit_look(seg, self.baseline, self.params, self.vertical_axis,
                                                           self.firm.start)

    def _publish_firm(self, test_id: str | None, firm: Look) -> None:
        assert test_id is not None
        msg = {"schema": VERDICT_SCHEMA_ID, "test_id": test_id, "stamp_s": max(0.0, rosutil.now_s(self)),
               "status": "firm", "baseline": self.baseline_desc, "verdict": firm.verdict,
               "reason": f"{firm.reason} (firm after {firm.after_release_s:.1f} s of response; the test goes on)",
               "fault": None if firm.fault is None else firm.fault.as_dict(),
               "decided_after_s": round(firm.after_release_s, 3)}
        try:
            text = messages.encode("verdict", msg)
        except (MessageError, ValueError) as exc:
            self.invalid_messages += 1
            self.log.error(f"test {test_id}: firm verdict not published (invalid message: {exc})")
            return
        self.verdict_pub.publish(String(data=text))
        self.firm_published += 1
        self.last_verdict = msg
        self.log.info(f"test {test_id}: {firm.verdict} (firm after {firm.after_release_s:.1f} s of response)")
        self._on_diagnostics_tick()

    def _on_reload(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        path = str(self.get_parameter("baseline_file").value)
        try:
            self.baseline, self.params, self.baseline_desc = load_baseline(path, self.params_file)
        except PantomonError as exc:
            resp.success = False
            resp.message = f"baseline not reloaded (the previous one stays): {' '.join(str(exc).split())}"
            self.log.error(resp.message)
            return resp
        resp.success = True
        resp.message = f"baseline reloaded: {self.baseline_desc}"
        self.log.info(resp.message)
        return resp

    # --- the verdict ---------------------------------------------------------------------------------
    def _judge(self, seg: Segment) -> None:
        self.end_seen_at = None
        lost, self.phase_lost = self.phase_lost, None
        restarted, self.phase_restarted = self.phase_restarted, False
        self.phase_seen_at = None
        job = _Job(seg, None, time.monotonic(), phase_session=self.phase_session)
        self.phase_session = None
        if lost is not None and not seg.aborted:
            if restarted or self.phase_session_grace_s <= 0:
                job.body = unknown_verdict(lost)
            else:
                # silent, not known dead: its final message for the test (it publishes one at the end) clears it
                job.phase_wait_until = time.monotonic() + self.phase_session_grace_s
                job.phase_reason = lost
        else:
            self._submit(job)
        self.jobs.append(job)
        self._on_poll()

    def _submit(self, job: _Job) -> None:
        job.future = self.worker.submit(job.seg, self.baseline, self.params, self.vertical_axis, self.early)
        job.submitted = time.monotonic()

    def _publish(self, job: _Job) -> None:
        seg = job.seg
        body = job.body
        if body is None:
            assert job.future is not None
            try:
                body = job.future.result()
            except Exception as exc:  # a dead worker: UNKNOWN, never HEALTHY
                body = unknown_verdict(f"analysis failed: {type(exc).__name__}: {exc}")
                self._restart_worker()
        msg = {"schema": VERDICT_SCHEMA_ID, "test_id": seg.test_id, "stamp_s": max(0.0, rosutil.now_s(self)),
               "status": "final", "baseline": self.baseline_desc, "samples": seg.samples,
               "analysis_s": round(time.monotonic() - job.submitted, 3), **body}
        try:
            text = messages.encode("verdict", msg)
        except (MessageError, ValueError) as exc:
            self.invalid_messages += 1
            msg = {k: msg[k] for k in ("schema", "test_id", "stamp_s", "status", "baseline", "samples")}
            msg |= unknown_verdict(f"verdict message invalid: {exc}"[:2000])
            text = messages.encode("verdict", msg)
        self.verdict_pub.publish(String(data=text))
        self.verdicts += 1
        self.last_verdict = msg
        fault = msg.get("fault")
        self.log.info(f"test {seg.test_id}: {msg['verdict']}"
                      + (f" [{fault['type']}]" if isinstance(fault, dict) else "") + f" ({msg['reason']})")
        self._on_diagnostics_tick()

    def _restart_worker(self) -> None:
        with contextlib.suppress(Exception):
            self.worker.shutdown()
        self.worker = JudgeWorker(processes=isinstance(self.worker.pool, concurrent.futures.ProcessPoolExecutor))

    def diagnostic_status(self) -> DiagnosticStatus:
        self.inputs.poll()  # what is waiting counts (this node may have been descheduled)
        st = DiagnosticStatus(name=f"{self.get_name()}: pantograph health", hardware_id=HARDWARE_ID)
        silence = self.inputs.silence_s()
        v = self.last_verdict
        if silence > self.stale_timeout_s:
            st.level = DiagnosticStatus.STALE
            st.message = ("no accelerometer data yet" if math.isinf(silence)
                          else f"accelerometer data silent for {silence:.1f} s")
        elif self.phase_lost is not None:
            st.level = DiagnosticStatus.STALE
            st.message = self.phase_lost[:500]
        elif v is None:
            st.level = DiagnosticStatus.WARN
            st.message = "no test judged yet"
        else:
            st.level = _LEVELS[v["verdict"]]
            firm = " (firm; the test goes on)" if v["status"] == "firm" else ""
            st.message = f"{v['verdict']}{firm}: {v['reason']}"[:500]
        values = {"pid": str(os.getpid()), "event_publishers": str(self.events_sub.get_publisher_count()),
                  "baseline": self.baseline_desc, "invalid_messages": str(self.invalid_messages),
                  "recording": str(self.segmenter.recording), "verdicts": str(self.verdicts),
                  "pending": str(len(self.jobs)), "firm_verdicts": str(self.firm_published)}
        if v is not None:
            fault = v.get("fault")
            values |= {"test_id": v["test_id"], "verdict": v["verdict"], "status": v["status"],
                       "fault": fault["type"] if isinstance(fault, dict) else "none"}
            if isinstance(fault, dict) and fault.get("severity") is not None:
                values["severity"] = f"{fault['severity']:.3f}"
        st.values = [KeyValue(key=k, value=val) for k, val in values.items()]
        return st

    def _on_diagnostics_tick(self) -> None:
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        inputs = input_status(self, "inputs", self.inputs, self.invalid_messages)
        inputs.values.append(KeyValue(key="event_publishers", value=str(self.events_sub.get_publisher_count())))
        arr.status = [self.diagnostic_status(), inputs]
        self.diag_pub.publish(arr)


def _stop_worker(node: HealthJudge) -> None:
    node.worker.shutdown()


def main(args: Sequence[str] | None = None) -> int:
    return rosutil.run_node(HealthJudge, args, "health_judge", "pantomon health-judge node: a verdict per test on "
                                 "/pantomon/verdict and /diagnostics.", on_exit=_stop_worker)


if __name__ == "__main__":
    sys.exit(main())
