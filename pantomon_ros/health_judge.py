"""The health-judge node: one verdict per test, live, by the same core calls as ``pantomon analyse``.

Subscribes to the two accelerometer topics (remappable, sensor-data QoS; or the batched stream), the test events
and the phase-space node's messages; cuts each test out of the stream
(:class:`pantomon_core.live.segmenter.Segmenter`) and hands it to the judging loop
(:class:`pantomon_core.live.judge_loop.JudgeLoop`: the final judgement in a worker process, the looks while the test
runs). On ``/pantomon/verdict`` (JSON, ``msgs_json/verdict.schema.json``, transient-local) it publishes the firm
verdict as soon as it is firm (``"status": "firm"``) and the final one at the test's end (``"final"``, the record;
the same as ``pantomon analyse`` of the test's recording).

``/diagnostics``: OK (HEALTHY), WARN (DEGRADED, UNKNOWN, no test yet), ERROR (FAULTY); STALE when the accelerometers
are silent for ``stale_timeout_s``, or the phase-space node's heartbeat stops for ``phase_timeout_s`` during a test
(:class:`pantomon_core.live.watchdog.PhaseWatchdog`; that test is then UNKNOWN).

The accelerometers: each one's mount and delay (``frame_sensor.mount``, ``frame_sensor.delay_s``, ``head_sensor.*``,
the former ``vertical_axis`` for both, the ``params_file``'s sensors section), on clocks of their own or sharing their
stamps (the pairing of :func:`pantomon_core.io.validation.validate_recording`).

The baseline: ``baseline_file`` (from ``pantomon baseline``), or the model's; a missing, corrupt or mismatched file
refuses the start. ``~/reload_baseline`` (std_srvs/Trigger) reloads it (the previous one stays if the file is bad).

The fleet store: with ``fleet_db`` (an SQLite file or a ``postgresql://`` URL; checked at the start) the worker
records each final verdict there, and a unit (``unit_id`` in the test events) with ``fleet_min_history`` healthy
tests in it is judged against its own history (:class:`pantomon_core.live.judge_loop.JudgeLoop`); the verdicts name
the unit.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from pantomon_core.errors import MessageError, PantomonError
from pantomon_core.io import messages
from pantomon_core.io.sensors import node_sensors
from pantomon_core.io.topics import DIAGNOSTICS_TOPIC, PHASE_TOPIC, TEST_EVENTS_TOPIC, VERDICT_TOPIC
from pantomon_core.live.judge_loop import FinalOut, FirmOut, JudgeLoop
from pantomon_core.live.judging import FleetConfig, Judged, check_fleet, load_judge_baseline
from pantomon_core.live.message_builders import final_verdict, firm_verdict, prepare_schemas
from pantomon_core.live.segmenter import Segment, Segmenter
from pantomon_core.live.watchdog import Notice, PhaseWatchdog
from pantomon_core.method.verdict import Verdict
from pantomon_core.report.text import fault_text
from pantomon_ros import diagnostics, qos, runtime
from pantomon_ros.accel_input import AccelInput
from pantomon_ros.parameters import HEALTH_JUDGE, declare

NODE_NAME = "health_judge"
POLL_S = 0.02
"""The judging loop is polled this often (steady clock), s: a look's result is taken at most this late."""


class HealthJudge(Node):
    """See the module docstring."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.log = self.get_logger()  # type: ignore[no-untyped-call]
        p = declare(self, HEALTH_JUDGE)
        self.params_file = p.text("params_file")
        self.end_grace_s = p.number("end_grace_s")
        self.stale_timeout_s = p.number("stale_timeout_s")
        self.segmenter = Segmenter(p.flag("auto_detect"), p.number("auto.threshold_mps2"), p.number("auto.quiet_s"),
                                   p.number("pre_s"), p.number("max_test_s"))
        fleet = FleetConfig(p.text("fleet_db"), p.integer("fleet_min_history"),
                            f"live:{self.get_fully_qualified_name()}") if p.text("fleet_db") else None
        store = check_fleet(fleet) if fleet is not None else "no fleet store"
        self.loop = JudgeLoop(load_judge_baseline(p.text("baseline_file"), self.params_file),
                              node_sensors(p.values, self.params_file), p.flag("early_decision"),
                              p.flag("firm_verdicts"), p.number("phase_grace_s"), p.flag("worker_process"), fleet=fleet)
        self.watchdog = PhaseWatchdog(p.number("phase_timeout_s"))
        self.invalid_messages = 0
        self.verdicts = 0
        self.last_verdict: dict[str, Any] | None = None
        self.end_seen_at: float | None = None
        prepare_schemas("test_event", "phase", "verdict")  # not in the first test's callbacks
        self.verdict_pub = self.create_publisher(String, VERDICT_TOPIC, qos.LATCHED)
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self.inputs = AccelInput(self, self._on_block, p.text("accel_stream"), p.integer("sensor_qos_depth"),
                                 poll_s=p.number("input_poll_s"), reliable=p.flag("sensor_reliable"))
        self.events_sub = self.create_subscription(String, TEST_EVENTS_TOPIC, self._on_event, qos.EVENTS)
        self.create_subscription(String, PHASE_TOPIC, self._on_phase, qos.LATCHED)
        self.create_service(Trigger, "~/reload_baseline", self._on_reload)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(p.number("diagnostics_period_s"), self._publish_diagnostics, clock=steady)
        self.create_timer(POLL_S, self._on_poll, clock=steady)
        self.log.info(f"ready: baseline {self.loop.judge.description}; {store}; inputs "
                      f"{', '.join(self.inputs.topics)}")

    def _log(self, notice: Notice | None) -> None:
        if notice is not None:
            runtime.log(self.log, notice.level, f"test {self.segmenter.test_id}: {notice.text}")
            self._publish_diagnostics()

    # --- inputs --------------------------------------------------------------------------------------
    def _on_block(self, channel: str, t: Any, xyz: Any, _ns: Any) -> None:
        self._finished(self.segmenter.add_block(channel, t, xyz))

    def _on_event(self, msg: String) -> None:
        try:
            event = messages.decode("test_event", msg.data)
        except MessageError as exc:
            self._invalid("test event", exc)
            return
        was = self.segmenter.test_id
        seg = self.segmenter.on_event(event)
        if event["event"] == "start" and self.segmenter.test_id != was:
            self.loop.test_started()
            self.watchdog.start()
        if event["event"] == "end" and event["test_id"] == self.segmenter.test_id:
            self.end_seen_at = time.monotonic()
        self._finished(seg)
        if self.segmenter.end_s is not None:
            self.inputs.poll()  # the samples up to the end may be waiting: the test is judged without a poll's delay

    def _on_phase(self, msg: String) -> None:
        try:
            phase = messages.decode("phase", msg.data)
        except MessageError as exc:
            self._invalid("phase message", exc)
            return
        session = str(phase.get("session", ""))
        self.loop.phase_seen(phase["test_id"], session)
        if phase["test_id"] == self.segmenter.test_id:
            self._log(self.watchdog.heartbeat(session))

    def _invalid(self, what: str, exc: Exception) -> None:
        self.invalid_messages += 1
        self.log.warning(f"ignored {what} ({self.invalid_messages} invalid so far): {exc}")

    def _finished(self, seg: Segment | None) -> None:
        if seg is not None:
            self.end_seen_at = None
            self.loop.finished(seg, self.watchdog.finish())
            self._on_poll()

    def _on_reload(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        try:
            self.loop.judge = load_judge_baseline(str(self.get_parameter("baseline_file").value), self.params_file)
        except PantomonError as exc:
            resp.success = False
            resp.message = f"baseline not reloaded (the previous one stays): {runtime.one_line(exc)}"
            self.log.error(resp.message)
            return resp
        resp.success = True
        resp.message = f"baseline reloaded: {self.loop.judge.description}"
        self.log.info(resp.message)
        return resp

    # --- outputs -------------------------------------------------------------------------------------
    def _on_poll(self) -> None:
        s = self.segmenter
        self._log(self.watchdog.poll(watching=s.recording and s.from_events and s.end_s is None))
        if self.end_seen_at is not None and time.monotonic() - self.end_seen_at > self.end_grace_s:
            self.end_seen_at = None
            self._finished(s.force_complete())
        for out in self.loop.poll(s, looks_allowed=self.watchdog.lost is None):
            if isinstance(out, FirmOut):
                desc = out.baseline or self.loop.judge.description
                self._publish(firm_verdict(out.test_id, runtime.now_s(self), desc, out.look, out.unit_id))
            else:
                self._publish_final(out)

    def _publish_final(self, out: FinalOut) -> None:
        desc = self.loop.judge.description
        msg = final_verdict(out.seg.test_id, runtime.now_s(self), desc, out.judged, out.seg.samples, out.analysis_s)
        if not self._publish(msg):
            judged = Judged.unknown("verdict message invalid (see the judge's log)")
            self._publish(final_verdict(out.seg.test_id, runtime.now_s(self), desc, judged, out.seg.samples,
                                        out.analysis_s))

    def _publish(self, msg: dict[str, Any]) -> bool:
        try:
            text = messages.encode("verdict", msg)
        except MessageError as exc:
            self._invalid("verdict (not published)", exc)
            return False
        self.verdict_pub.publish(String(data=text))
        self.last_verdict = msg
        if msg["status"] == "final":
            self.verdicts += 1
        what = "firm after " + f"{msg['decided_after_s']:.1f} s of response" if msg["status"] == "firm" else \
            msg["reason"]
        self.log.info(f"test {msg['test_id']}: {msg['verdict']} [{fault_text(msg['fault'])}] ({what})")
        self._publish_diagnostics()
        return True

    def _health(self) -> DiagnosticStatus:
        self.inputs.poll()  # what is waiting counts (this node may have been descheduled)
        silence = self.inputs.silence_s()
        v = self.last_verdict
        values: dict[str, Any] = {"event_publishers": self.events_sub.get_publisher_count(),
                                  "baseline": self.loop.judge.description, "invalid_messages": self.invalid_messages,
                                  "recording": self.segmenter.recording, "verdicts": self.verdicts,
                                  "pending": len(self.loop.jobs), "firm_verdicts": self.loop.firm_published,
                                  "worker": "ready" if self.loop.worker.ready else "warming up",
                                  "worker_restarts": self.loop.worker_restarts}
        if silence > self.stale_timeout_s:
            level, message = DiagnosticStatus.STALE, ("no accelerometer data yet" if math.isinf(silence)
                                                      else f"accelerometer data silent for {silence:.1f} s")
        elif self.watchdog.lost is not None:
            level, message = DiagnosticStatus.STALE, self.watchdog.lost
        elif v is None:
            level, message = DiagnosticStatus.WARN, "no test judged yet"
        else:
            level = diagnostics.level_of(Verdict(v["verdict"]))
            message = f"{v['verdict']}{' (firm; the test goes on)' if v['status'] == 'firm' else ''}: {v['reason']}"
        if v is not None:
            fault = v.get("fault")
            values |= {"test_id": v["test_id"], "verdict": v["verdict"], "status": v["status"],
                       "fault": fault["type"] if isinstance(fault, dict) else "none"}
            if isinstance(fault, dict) and fault.get("severity") is not None:
                values["severity"] = f"{fault['severity']:.3f}"
        return diagnostics.status(self, "pantograph health", level, message, values)

    def _publish_diagnostics(self) -> None:
        inputs = diagnostics.input_status(self, "inputs", self.inputs, self.invalid_messages,
                                          {"event_publishers": self.events_sub.get_publisher_count()})
        diagnostics.publish(self, self.diag_pub, self._health(), inputs)


def _stop_worker(node: HealthJudge) -> None:
    node.loop.shutdown()


def main(args: Sequence[str] | None = None) -> int:
    return runtime.run_node(HealthJudge, args, NODE_NAME, "pantomon health-judge node: a verdict per test on "
                            "/pantomon/verdict and /diagnostics.", on_exit=_stop_worker)


if __name__ == "__main__":
    sys.exit(main())
