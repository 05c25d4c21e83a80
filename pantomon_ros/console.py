"""The console node: the operator's live page at the rig (``ros2 run pantomon_ros console``, then a browser on
``http://127.0.0.1:8080/``). A translator: what the graph publishes goes to a
:class:`pantomon_core.console.state.ConsoleState`, which the page's server (:mod:`pantomon_core.console.server`,
its own threads) turns into frames; what the operator asks for goes to the nodes' own services and parameters,
so the rules stay where they are (a start refused by the exciter is refused on the page, with its words).

- subscribes: the two accelerometers (``accel_stream``; decimated for the screen only), ``/pantomon/test_events``,
  ``/pantomon/verdict``, ``/pantomon/phase``, ``/diagnostics``, ``/<exciter>/transition_event``,
  ``/parameter_events`` (the exciter's planned test and unit id), ``/rosout`` (the graph's warnings);
- calls: ``/<exciter>/start``, ``~/abort``, ``~/change_state``, ``~/get_state``, ``~/get_parameters``,
  ``~/set_parameters`` (``unit_id``), from the executor (:class:`pantomon_ros.calls.Calls`);
- reads the unit's history from ``fleet_db`` in a worker thread;
- publishes its own ``/diagnostics`` entry (the page's address, pages connected, frames sent and dropped).

Parameters: :data:`pantomon_ros.parameters.CONSOLE`. It binds to 127.0.0.1 unless ``allow_remote`` (then with a
token); with SROS2 it runs in the operator's enclave, ``/pantomon/operator``.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lifecycle_msgs.msg import Transition, TransitionEvent
from lifecycle_msgs.srv import ChangeState, GetState
from rcl_interfaces.msg import Log, ParameterEvent, ParameterType, ParameterValue
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from std_msgs.msg import String
from std_srvs.srv import Trigger

from pantomon_core.console.history import unit_history
from pantomon_core.console.protocol import TRANSITIONS, Action, ActionResult
from pantomon_core.console.server import ConsoleServer, load_token, new_token
from pantomon_core.console.state import PLAN_PARAMETERS, ConsoleConfig, ConsoleState
from pantomon_core.errors import MessageError
from pantomon_core.io import cdr, messages
from pantomon_core.io.topics import DIAGNOSTICS_TOPIC, PHASE_TOPIC, TEST_EVENTS_TOPIC, VERDICT_TOPIC
from pantomon_core.io.validation import vertical
from pantomon_core.live.judging import load_judge_baseline
from pantomon_core.live.message_builders import prepare_schemas
from pantomon_ros import diagnostics, qos, runtime
from pantomon_ros.accel_input import AccelInput
from pantomon_ros.calls import Calls
from pantomon_ros.parameters import CONSOLE, declare

NODE_NAME = "console"
LOG_LEVELS = {10: "debug", 20: "info", 30: "warning", 40: "error", 50: "error"}


class Console(Node):
    """See the module docstring."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.log = self.get_logger()  # type: ignore[no-untyped-call]
        p = self.p = declare(self, CONSOLE)
        ex = self.exciter = p.text("exciter")
        self.nodes = p.texts("nodes")
        self.judge = load_judge_baseline(p.text("baseline_file"), p.text("params_file"))
        self.vertical_axis = p.text("vertical_axis")
        prepare_schemas("test_event", "verdict", "phase")
        self.inputs = AccelInput(self, self._on_block, p.text("accel_stream"), p.integer("sensor_qos_depth"),
                                 poll_s=p.number("input_poll_s"), reliable=p.flag("sensor_reliable"))
        config = ConsoleConfig(ex, tuple(self.nodes), (self.inputs.topics[0], self.inputs.topics[1]),
                               self.judge.params, trace_points=p.integer("trace_points"),
                               idle_window_s=p.number("idle_window_s"), stale_after_s=p.number("stale_after_s"))
        self.state = ConsoleState(config)
        self.worker = ThreadPoolExecutor(1, thread_name_prefix="console_worker")  # the store, big messages
        self.history_for: tuple[str | None, int] | None = None
        self.finals = 0
        self.create_subscription(String, TEST_EVENTS_TOPIC, self._on_event, qos.EVENTS)
        self.create_subscription(String, VERDICT_TOPIC, self._on_verdict, qos.LATCHED)
        self.create_subscription(String, PHASE_TOPIC, self._on_phase, qos.LATCHED, raw=True)
        self.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics, qos.DIAGNOSTICS)
        self.create_subscription(TransitionEvent, f"/{ex}/transition_event", self._on_transition, 10)
        self.create_subscription(ParameterEvent, "/parameter_events", self._on_parameter_event, 100)
        self.create_subscription(Log, "/rosout", self._on_rosout, 100)
        self.to_exciter = {name: self.create_client(srv, f"/{ex}/{name}") for name, srv in (
            ("start", Trigger), ("abort", Trigger), ("change_state", ChangeState), ("get_state", GetState),
            ("get_parameters", GetParameters), ("set_parameters", SetParameters))}
        self.calls = Calls(self)
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        allow_remote = p.flag("allow_remote")
        token = (load_token(p.text("token_file")) if p.text("token_file") else new_token()) if allow_remote else ""
        self.server = ConsoleServer(self.state, self._act, p.text("address"), p.integer("port"), allow_remote,
                                    token, p.number("frame_rate_hz"))
        self.server.start()
        self.create_timer(1.0, self._on_second, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._read_exciter()
        remote = f" (remote access: open {self.server.url}?token={token})" if allow_remote and \
            not p.text("token_file") else " (remote access with the token of token_file)" if allow_remote else ""
        inputs = ", ".join(self.inputs.topics)
        self.log.info(f"ready: the page {self.server.url}{remote}; exciter /{ex}; inputs {inputs}")

    # --- what the graph publishes ------------------------------------------------------------------------
    def _on_block(self, channel: str, t: Any, xyz: Any, _ns: Any) -> None:
        self.state.on_samples(channel, t, vertical(xyz, self.vertical_axis))

    def _decoded(self, schema: str, text: str | None) -> dict[str, Any] | None:
        try:
            return None if text is None else messages.decode(schema, text)
        except MessageError as exc:
            self.log.warning(f"ignored an invalid {schema} message: {exc}")
            return None

    def _on_event(self, msg: String) -> None:
        if (event := self._decoded("test_event", msg.data)) is not None:
            self.state.on_event(event)

    def _on_verdict(self, msg: String) -> None:
        if (verdict := self._decoded("verdict", msg.data)) is not None:
            self.state.on_verdict(verdict)
            self.finals += verdict["status"] == "final"  # the store has it now: the history is read again

    def _on_phase(self, raw: bytes) -> None:
        if len(raw) < 512:  # a heartbeat: decoded here
            self._phase(raw)
        else:  # the final trajectories: decoded and checked in the worker, not in the executor
            self.worker.submit(self._phase, raw)

    def _phase(self, raw: bytes) -> None:
        if (phase := self._decoded("phase", cdr.decode_string(raw))) is not None:
            self.state.on_phase(phase)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        self.state.on_diagnostics(
            (st.name, st.level[0] if isinstance(st.level, bytes) else int(st.level), st.message,
             {kv.key: kv.value for kv in st.values}) for st in msg.status)

    def _on_transition(self, msg: TransitionEvent) -> None:
        self.state.on_exciter_state(str(msg.goal_state.label))

    def _on_parameter_event(self, msg: ParameterEvent) -> None:
        if msg.node == f"/{self.exciter}":
            self.state.on_exciter_parameters({q.name: parameter_value_to_python(q.value)
                                              for q in (*msg.new_parameters, *msg.changed_parameters)})

    def _on_rosout(self, msg: Log) -> None:
        level = int(msg.level[0] if isinstance(msg.level, bytes) else msg.level)
        if msg.name in self.nodes and (level >= 30 or (msg.name == self.exciter and level >= 20)):
            self.state.on_log(LOG_LEVELS.get(level, "info"), str(msg.name), str(msg.msg))

    # --- what the operator asks for ----------------------------------------------------------------------
    def _act(self, action: Action) -> Future[ActionResult]:
        """An action, from the server's thread: its request sent from the executor, its answer a future."""
        name = action.name
        if name in ("start", "abort"):
            sent = self.calls.ask(self.to_exciter[name], Trigger.Request(), urgent=action.urgent)
            return _then(sent, lambda r: ActionResult(bool(r.success), str(r.message)))
        if name in TRANSITIONS:
            req = ChangeState.Request()
            req.transition = Transition(label=name)
            sent = self.calls.ask(self.to_exciter["change_state"], req)
            return _then(sent, lambda r: self._transition_result(name, r))
        req = SetParameters.Request()
        req.parameters = [ParameterMsg(name="unit_id", value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                                            string_value=action.unit_id))]
        return _then(self.calls.ask(self.to_exciter["set_parameters"], req), lambda r: ActionResult(
            bool(r.results[0].successful), f"unit id {'set to ' + action.unit_id if action.unit_id else 'cleared'}: "
            "named in the next test's events" if r.results[0].successful else
            f"the exciter refused the unit id: {r.results[0].reason}"))

    def _transition_result(self, name: str, response: Any) -> ActionResult:
        self._read_exciter()
        if response.success:
            return ActionResult(True, f"{name}: done")
        state = self.state.exciter_state or "in an unknown state"
        why = self.state.last_words(self.exciter)
        return ActionResult(False, f"{name} refused: the exciter is {state}" + (f"; its log: {why}" if why else ""))

    def _read_exciter(self) -> None:
        """The exciter's lifecycle state and planned test, through its services (at start, after a transition and
        each second until known)."""
        def got_state(f: Future[Any]) -> None:
            if f.exception() is None:
                self.state.on_exciter_state(str(f.result().current_state.label))

        def got_parameters(f: Future[Any]) -> None:
            if f.exception() is None:
                values = (parameter_value_to_python(v) for v in f.result().values)
                self.state.on_exciter_parameters(dict(zip(PLAN_PARAMETERS, values, strict=False)))

        self.calls.ask(self.to_exciter["get_state"], GetState.Request()).add_done_callback(got_state)
        req = GetParameters.Request(names=list(PLAN_PARAMETERS))
        self.calls.ask(self.to_exciter["get_parameters"], req).add_done_callback(got_parameters)

    # --- each second ---------------------------------------------------------------------------------------
    def _on_second(self) -> None:
        if self.state.exciter_state is None or not self.state.plan:
            self._read_exciter()
        unit = self.state.history_unit()
        if (unit, self.finals) != self.history_for:
            self.history_for = (unit, self.finals)
            self.worker.submit(self._read_history, unit)
        stats = self.server.stats()
        st = diagnostics.status(self, "page", DiagnosticStatus.OK, f"serving {stats['url']}", {
            **stats, "samples_received": sum(s.received for s in self.inputs.stats.values())})
        diagnostics.publish(self, self.diag_pub, st)

    def _read_history(self, unit: str | None) -> None:
        location = self.p.text("fleet_db")
        if unit is None:
            self.state.set_history(None)
        elif not location:
            self.state.set_history({"unit_id": unit, "error": "no fleet store configured (the console's fleet_db, "
                                    "the launch argument fleet_db)"})
        else:
            self.state.set_history(unit_history(location, unit, self.judge.baseline, self.judge.description,
                                                self.p.integer("fleet_min_history")))

    def destroy_node(self) -> None:
        self.server.close()
        self.worker.shutdown(wait=False, cancel_futures=True)
        self.inputs.close()
        super().destroy_node()  # type: ignore[no-untyped-call]


def _then(sent: Future[Any], answer: Any) -> Future[ActionResult]:
    """The action's answer from a service's response (``answer(response)``), or the reason there was none."""
    out: Future[ActionResult] = Future()

    def settle(done: Future[Any]) -> None:
        exc = done.exception()
        try:
            out.set_result(ActionResult(False, str(exc)) if exc is not None else answer(done.result()))
        except Exception as err:  # a malformed response: the page says so
            out.set_result(ActionResult(False, f"unexpected answer: {err}"))

    sent.add_done_callback(settle)
    return out


def main(args: Sequence[str] | None = None) -> int:
    return runtime.run_node(Console, args, NODE_NAME, "pantomon console node: the operator's live page at the rig "
                            "(http://127.0.0.1:8080/ by default).")


if __name__ == "__main__":
    sys.exit(main())
