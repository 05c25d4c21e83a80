"""A client of a running rig, in this process: one rclpy node in a context of its own that calls the exciter's
services, sets the plant's faults, collects test events, verdicts, phase messages and diagnostics, and can record
the rig's topics (:class:`pantomon_ros.recorder_node.RecorderNode`, the recorder of ``pantomon record``). Every wait is
a condition polled against a deadline on the monotonic clock."""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
import rclpy.clock
import rclpy.clock_type
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from pantomon_core.errors import MessageError
from pantomon_core.io import messages
from pantomon_core.io.recorder import Recorder
from pantomon_core.io.topics import (
    DIAGNOSTICS_TOPIC,
    PHASE_TOPIC,
    SHAKER_COMMAND_TOPIC,
    TEST_EVENTS_TOPIC,
    VERDICT_TOPIC,
)
from pantomon_ros import qos, runtime
from pantomon_ros.errors import RigError
from pantomon_ros.graph.dds import graph_env
from pantomon_ros.graph.processes import NODE_NAMES
from pantomon_ros.recorder_node import RecorderNode

DISCOVERY_S = 30.0
DRAIN_S = 0.01
"""The client takes the recorded messages waiting at least this often while it spins (s)."""
SPIN_BURST = 20
"""With a recorder, callbacks run at most this many more times between two of its turns."""


class RigClient:
    """The client node; see the module docstring."""

    def __init__(self, domain_id: int, use_sim_time: bool = True, recorder: Recorder | None = None,
                 stream: str = "imu",
                 keep_commands: bool = True) -> None:
        """``stream``: what the recorder takes, the Imu topics or the batched stream (written to the bag as the
        same Imu records: same stamps, same samples, far fewer messages to receive)."""
        env = graph_env(domain_id)
        for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE"):
            if key in env:  # read when this process's first DDS participant is made
                os.environ[key] = env[key]
        self.context = rclpy.Context()  # type: ignore[attr-defined]
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node("pantomon_rig_client", context=self.context, parameter_overrides=[
            Parameter("use_sim_time", Parameter.Type.BOOL, use_sim_time)])  # type: ignore[no-untyped-call]
        self.executor = runtime.make_executor(self.context)
        self.executor.add_node(self.node)
        self.events: list[dict[str, Any]] = []
        self.verdicts: list[dict[str, Any]] = []
        self.phase: list[dict[str, Any]] = []
        self.diagnostics: list[tuple[float, Any]] = []   # (monotonic receipt, DiagnosticStatus)
        self.commands: list[tuple[float, list[float], list[str]]] = []
        self.keep_commands = keep_commands
        self.event_seen: dict[tuple[str, str], float] = {}   # (test id, event) -> monotonic receipt
        self.verdict_seen: dict[str, float] = {}   # final verdicts: when each arrived (monotonic)
        self.firm_verdicts: list[dict[str, Any]] = []
        self.firm_seen: dict[str, float] = {}
        self._clients: dict[str, Any] = {}
        self._drained_at = 0.0
        n = self.node
        self._events_sub = n.create_subscription(String, TEST_EVENTS_TOPIC, self._on_event,
                                                 qos.profile(100, True, True))
        n.create_subscription(String, VERDICT_TOPIC, self._on_verdict, qos.profile(10, True, True))
        n.create_subscription(String, PHASE_TOPIC, self._on_phase, qos.profile(10, True, True))
        n.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics, qos.DIAGNOSTICS)
        if keep_commands:  # else none: at 10x real time they are thousands of callbacks a second for nothing
            n.create_subscription(Float64MultiArray, SHAKER_COMMAND_TOPIC, self._on_command, qos.COMMANDS, raw=True)
        self.recorder: RecorderNode | None = None
        if recorder is not None:
            self.recorder = RecorderNode(recorder, stream, use_sim_time, "pantomon_rig_recorder", self.context)
            self.executor.add_node(self.recorder)
            self.node.create_timer(DRAIN_S, self._drain_recorded, clock=rclpy.clock.Clock(
                clock_type=rclpy.clock_type.ClockType.STEADY_TIME))

    # --- subscriptions -------------------------------------------------------------------------------
    def _on_event(self, msg: String) -> None:
        try:
            event = messages.decode("test_event", msg.data)
        except MessageError:
            return
        number = event.get("release")  # each release of a test of several is an event of its own: "release 2"
        key = (event["test_id"], event["event"] if number in (None, 1) else f"{event['event']} {number}")
        if key not in self.event_seen:
            self.event_seen[key] = time.monotonic()
            self.events.append(event)

    def _on_verdict(self, msg: String) -> None:
        try:
            verdict = messages.decode("verdict", msg.data)
        except MessageError:
            return
        if verdict["status"] == "firm":  # published during the test; the final one follows
            if verdict["test_id"] not in self.firm_seen:
                self.firm_seen[verdict["test_id"]] = time.monotonic()
                self.firm_verdicts.append(verdict)
            return
        if verdict["test_id"] not in self.verdict_seen:
            self.verdict_seen[verdict["test_id"]] = time.monotonic()
            self.verdicts.append(verdict)

    def _on_phase(self, msg: String) -> None:
        with contextlib.suppress(MessageError):
            p = messages.decode("phase", msg.data)
            if p["status"] != "recording":
                self.phase.append(p)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        now = time.monotonic()
        for st in msg.status:
            self.diagnostics.append((now, st))
        if len(self.diagnostics) > 20000:
            del self.diagnostics[:10000]

    def _on_command(self, raw: bytes) -> None:
        if self.keep_commands:
            m: Any = deserialize_message(raw, Float64MultiArray)
            self.commands.append((time.monotonic(), [float(x) for x in m.data], [d.label for d in m.layout.dim]))

    # --- waiting -------------------------------------------------------------------------------------
    def _spin_once(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)
        if self.recorder is not None:
            # one callback per turn would leave the rest (a service's response, /clock, the verdicts) queued behind
            # the recorder's writing, seconds late at 10x real time: the callbacks waiting first, a burst of them
            for _ in range(SPIN_BURST):
                self.executor.spin_once(timeout_sec=0.0)
        if self.recorder is not None and time.monotonic() - self._drained_at >= DRAIN_S:
            # not only by the timer: on a busy machine its turn comes after every callback queued before it (the
            # shaker commands, the diagnostics), seconds late, while the accelerometers' queues fill up
            self._drain_recorded()

    def spin_for(self, duration_s: float) -> None:
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            self._spin_once(max(0.0, min(0.05, end - time.monotonic())))

    def wait_for(self, condition: Callable[[], Any], timeout_s: float, what: str) -> Any:
        deadline = time.monotonic() + timeout_s
        while True:
            value = condition()
            if value:
                return value
            if time.monotonic() > deadline:
                raise RigError(f"timed out after {timeout_s:g} s waiting for {what}")
            self._spin_once(0.05)

    # --- services and parameters ---------------------------------------------------------------------
    def _client(self, srv_type: Any, name: str) -> Any:
        if name not in self._clients:
            self._clients[name] = self.node.create_client(srv_type, name)
        return self._clients[name]

    def call(self, service: str, timeout_s: float = DISCOVERY_S, srv_type: Any = Trigger, request: Any = None) -> Any:
        client = self._client(srv_type, service)
        self.wait_for(client.service_is_ready, timeout_s, f"service {service}")
        future = client.call_async(request if request is not None else srv_type.Request())
        self.wait_for(future.done, timeout_s, f"the response of {service}")
        return future.result()

    def lifecycle_state(self, node: str = "exciter") -> str:
        """A managed node's state (``ros2 lifecycle get``): unconfigured, inactive, active, finalized."""
        from lifecycle_msgs.srv import GetState

        return str(self.call(f"/{node}/get_state", srv_type=GetState).current_state.label)

    def lifecycle(self, transition: str, node: str = "exciter") -> bool:
        """A managed node's transition by its label (``ros2 lifecycle set``: configure, activate, deactivate,
        cleanup, shutdown); whether it succeeded."""
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        req = ChangeState.Request()
        req.transition = Transition(label=transition)
        return bool(self.call(f"/{node}/change_state", srv_type=ChangeState, request=req).success)

    def wait_ready(self, nodes: Sequence[str] = NODE_NAMES, timeout_s: float = DISCOVERY_S, since: float = 0.0,
                   pids: dict[str, int] | None = None) -> None:
        """Until each node's diagnostics (received after ``since``, monotonic; from process ``pids[name]`` if
        given) say it receives accelerometer data (the plant's: that it runs)."""
        for name in nodes:  # the exciters' start services: discovered both ways while the nodes warm up, not at the
            if name.split(":")[0].startswith("exciter"):  # first start (its response would wait for it)
                self._client(Trigger, f"/{name.split(':')[0]}/start")

        def not_ready(name: str) -> str | None:
            """None if ready, else what the node's newest diagnostics lack (its entries' values merged, newest
            last)."""
            values: dict[str, str] = {}
            for st in self.statuses(f"{name}:", since):
                entry = {kv.key: kv.value for kv in st.values}
                if not (pids and name in pids and entry.get("pid") != str(pids[name])):
                    values |= entry
            if not values:
                return "no diagnostics heard" + (f" from process {pids[name]}" if pids and name in pids else "")
            if name == "plant_sim":
                return None
            if values.get("frame_received", "0") in ("", "0"):
                return "no accelerometer data received yet"
            # connected to the exciter's events (phase_space, health_judge) and to the plant (exciter)
            if values.get("event_publishers", "1") == "0":
                return "no test-event publisher matched"
            if values.get("command_subscribers", "1") == "0":
                return "no command subscriber matched"
            if values.get("worker", "ready") != "ready":
                return "its analysis worker is warming up"
            return None

        def connected() -> bool:
            """This client's own subscriptions matched: the exciter's test events (a test's start is not heard
            late, after the samples it covers), and the recorder's accelerometer inputs."""
            exciters = any(n.split(":")[0].startswith("exciter") for n in nodes)
            if exciters and self._events_sub.get_publisher_count() == 0:
                return False
            return "plant_sim" not in nodes or self.recorder is None or self.recorder.accelerometers_matched()

        try:
            self.wait_for(lambda: all(not_ready(n) is None for n in nodes) and connected(), timeout_s,
                          f"the nodes {', '.join(nodes)} to receive the accelerometers (and this client to hear them)")
        except RigError as exc:
            missing = [f"{n}: {why}" for n in nodes if (why := not_ready(n)) is not None]
            missing += [] if connected() else ["this client: its subscriptions not matched"]
            raise RigError(f"{exc} ({'; '.join(missing)})") from exc

    def start_test(self, exciter: str = "exciter", timeout_s: float = DISCOVERY_S) -> str:
        """Start a test (retrying, up to ``timeout_s``, while the exciter has not heard the accelerometers yet or
        the pantograph is not at rest yet); its test id."""
        deadline = time.monotonic() + timeout_s
        while True:
            resp = self.call(f"/{exciter}/start", timeout_s)
            if resp.success:
                return str(resp.message.removeprefix("started test ").split()[0])
            waiting = "no accelerometer data" in resp.message or "not at rest" in resp.message
            if not waiting or time.monotonic() > deadline:
                raise RigError(f"{exciter} refused the test: {resp.message}")
            self.spin_for(0.2)

    def set_parameter(self, node: str, name: str, value: Any) -> None:
        """``ros2 param set``: raises RigError with the node's reason when it refuses."""
        req = SetParameters.Request()
        if isinstance(value, list) and all(isinstance(v, str) for v in value):
            pv = ParameterValue(type=ParameterType.PARAMETER_STRING_ARRAY, string_array_value=list(value) or [""])
        else:
            pv = Parameter(name, value=value).get_parameter_value()  # type: ignore[no-untyped-call]
        req.parameters = [ParameterMsg(name=name, value=pv)]
        resp = self.call(f"/{node}/set_parameters", srv_type=SetParameters, request=req)
        result = resp.results[0]
        if not result.successful:
            raise RigError(f"{node} refused {name} = {value}: {result.reason}")

    def set_faults(self, faults: Sequence[str], node: str = "plant_sim") -> None:
        self.set_parameter(node, "faults", list(faults))

    # --- results -------------------------------------------------------------------------------------
    def events_of(self, test_id: str) -> list[str]:
        return [e["event"] for e in self.events if e["test_id"] == test_id]

    def verdict_of(self, test_id: str) -> dict[str, Any] | None:
        """The test's final verdict, if it has arrived."""
        return next((v for v in self.verdicts if v["test_id"] == test_id), None)

    def firm_verdict_of(self, test_id: str) -> dict[str, Any] | None:
        """The verdict published during the test as soon as it was firm, if it has arrived."""
        return next((v for v in self.firm_verdicts if v["test_id"] == test_id), None)

    def wait_verdict(self, test_id: str, timeout_s: float) -> dict[str, Any]:
        verdict: dict[str, Any] = self.wait_for(lambda: self.verdict_of(test_id), timeout_s,
                                                f"the verdict of {test_id}")
        return verdict

    def newest_values(self, prefix: str) -> dict[str, str]:
        """The values of the newest diagnostics entry whose name starts with ``prefix`` (empty: none heard)."""
        found = self.statuses(prefix)
        return {kv.key: kv.value for kv in found[-1].values} if found else {}

    def graph_health(self) -> dict[str, int]:
        """From the newest diagnostics: samples the plant published, samples each node lost, and how often the
        plant's command timeout released an engaged shaker (-1: not heard)."""
        def number(values: dict[str, str], key: str) -> int:
            return int(values[key]) if key in values else -1

        plant = self.newest_values("plant_sim:")
        out = {"published": number(plant, "samples_published"), "safety_releases": number(plant, "safety_releases")}
        for node, entry in (("exciter", "exciter: shaker tests"), ("phase_space", "phase_space: phase"),
                            ("health_judge", "health_judge: inputs")):
            values = self.newest_values(entry)
            out[f"{node}_lost"] = number(values, "frame_lost") + max(0, number(values, "head_lost"))
        return out

    def statuses(self, prefix: str, since: float = 0.0) -> list[Any]:
        return [st for t, st in self.diagnostics if t >= since and st.name.startswith(prefix)]

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.executor.shutdown()
        if self.recorder is not None:
            with contextlib.suppress(Exception):
                self._drain_recorded()
            with contextlib.suppress(Exception):
                self.recorder.destroy_node()
        with contextlib.suppress(Exception):
            self.node.destroy_node()  # type: ignore[no-untyped-call]
        rclpy.try_shutdown(context=self.context)  # type: ignore[attr-defined]


    def _drain_recorded(self) -> None:
        self._drained_at = time.monotonic()
        if self.recorder is not None:
            self.recorder.drain()
