"""The simulated rig as separate processes, and a client in this process: used by ``pantomon demo``, the
integration tests and the benchmarks.

Each node runs in its own process (``python -m pantomon_ros.<node> --ros-args ...``), in a session of its own
so that its whole process group can be signalled. DDS stays on this host (``ROS_AUTOMATIC_DISCOVERY_RANGE=
LOCALHOST``) in the rig's own ``ROS_DOMAIN_ID``, so two rigs or test runs never cross-talk. Every wait is a
condition polled against a deadline on the monotonic clock.

The client (:class:`RigClient`) is one rclpy node in its own context: it calls the exciter's services, sets the
plant's faults, collects test events, verdicts, phase messages and diagnostics, and can feed
``pantomon_core.io.recorder.Recorder`` (the recorder of ``pantomon record``) to write one bag per test.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import rclpy
import rclpy.clock
import rclpy.clock_type
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from pantomon_core.errors import MessageError, PantomonError
from pantomon_core.io import messages
from pantomon_core.io.imu_codec import ImuEncoder, batch_topic, decode_batch
from pantomon_core.io.topics import (
    DIAGNOSTICS_TOPIC,
    FRAME_ACCEL_FRAME_ID,
    FRAME_ACCEL_TOPIC,
    HEAD_ACCEL_FRAME_ID,
    HEAD_ACCEL_TOPIC,
    PHASE_TOPIC,
    SHAKER_COMMAND_TOPIC,
    TEST_EVENTS_TOPIC,
    VERDICT_TOPIC,
)
from pantomon_ros import rosutil

NODES = ("plant_sim", "exciter", "phase_space", "health_judge")
DISCOVERY_S = 30.0
RECORDER_DEPTH = 100_000
"""Queue depth of each of the client's recorded accelerometer subscriptions (messages): at 3000 samples a second
(500 Hz at 6x real time) the client may fall 30 s behind before one is lost."""
DRAIN_S = 0.01
"""The client takes the recorded accelerometers' waiting messages at least this often while it spins (s)."""
IMU_TYPE = "sensor_msgs/msg/Imu"


class RigError(PantomonError):
    """The rig did not do what was asked within its deadline."""


def default_domain_id() -> int:
    """``PANTOMON_DOMAIN_ID``, else one derived from this process id (1..200), so parallel runs differ."""
    env = os.environ.get("PANTOMON_DOMAIN_ID")
    if env:
        value = int(env)
        if not 0 <= value <= 232:
            raise RigError(f"PANTOMON_DOMAIN_ID must be 0..232, got {value}")
        return value
    return 1 + os.getpid() % 200


class DomainLock:
    """A domain id reserved on this host for one rig: an exclusive ``flock`` on a file per id in the temporary
    directory, held while the rig runs (released when closed or when this process dies). Rigs started through
    :class:`Rig` without an explicit id take the first free one from :func:`default_domain_id` on, so two runs on
    one machine (tests, demos, benchmarks, of any user) never share a domain."""

    def __init__(self, preferred: int | None = None) -> None:
        import fcntl
        import tempfile

        folder = Path(tempfile.gettempdir()) / "pantomon_ros_domains"
        folder.mkdir(mode=0o777, exist_ok=True)
        with contextlib.suppress(OSError):
            folder.chmod(0o777)
        first = default_domain_id() if preferred is None else preferred
        self.fd: int | None = None
        self.domain_id = first
        candidates = [first] if preferred is not None else [1 + (first - 1 + k) % 200 for k in range(200)]
        for domain in candidates:
            path = folder / f"{domain}.lock"
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                continue
            self.fd, self.domain_id = fd, domain
            return
        if preferred is None:
            raise RigError("no free ROS domain id on this host (200 rigs running?)")
        # an explicit id in use by another rig: used anyway (the caller chose it), without the lock

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


FASTDDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<!-- pantomon's simulated rig: Fast DDS on this host only (shared memory, and UDP on the loopback interface for
     what cannot go through shared memory), with a shared-memory segment and port queue large enough that a burst
     of accelerometer samples is not dropped when a receiving process is briefly descheduled on a busy machine. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>pantomon_shm</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
      <port_queue_capacity>8192</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>pantomon_udp_localhost</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="pantomon_rig" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>pantomon_shm</transport_id>
        <transport_id>pantomon_udp_localhost</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""


def fastdds_profile_file() -> Path:
    """:data:`FASTDDS_PROFILE` written once per user in the temporary directory."""
    import tempfile

    path = Path(tempfile.gettempdir()) / f"pantomon_fastdds_{os.getuid()}.xml"
    if not path.exists() or path.read_text() != FASTDDS_PROFILE:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(FASTDDS_PROFILE)
        tmp.replace(path)
    return path


def graph_env(domain_id: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of the rig's processes: DDS on this host (localhost discovery; with Fast DDS, the profile
    :data:`FASTDDS_PROFILE` unless one is configured already or ``PANTOMON_FASTDDS_PROFILE=0``), the rig's
    domain id."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env["PYTHONUNBUFFERED"] = "1"
    if env.get("PANTOMON_FASTDDS_PROFILE", "1") != "0" and "FASTRTPS_DEFAULT_PROFILES_FILE" not in env \
            and "FASTDDS_DEFAULT_PROFILES_FILE" not in env \
            and env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") == "rmw_fastrtps_cpp":
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(fastdds_profile_file())
    return env


def _yaml(value: Any) -> str:
    """A parameter value as the YAML that ``--ros-args -p NAME:=VALUE`` parses back to the same type."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_yaml(v) for v in value) + "]" if value else "['']"
    text = str(value).replace("'", "''")
    return f"'{text}'"


def _param_arg(name: str, value: Any) -> list[str]:
    return ["-p", f"{name}:={_yaml(value)}"]


@dataclass
class RigConfig:
    """How the simulated rig runs (the parameters given to each node; see the nodes' YAML files)."""

    rate_hz: float = 500.0
    time_scale: float = 10.0
    stream: str = "imu"
    approach_s: float = 5.0
    hold_s: float = 3.0
    duration_s: float = 28.0
    lead_s: float = 0.2
    faults: Sequence[str] = ()
    baseline_file: str = ""
    early_decision: bool = True
    realtime: bool = False
    """True: the plant follows the system clock (no /clock, no lockstep), stamps are wall-clock time."""
    also_batch: bool = False
    """With ``stream = "imu"``: the plant publishes the batched stream as well (for a recorder that takes it)."""
    extra: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("rate_hz", "time_scale", "approach_s", "hold_s", "duration_s", "lead_s"):
            setattr(self, name, float(getattr(self, name)))

    @property
    def block_hz(self) -> float:
        """The plant's blocks: 10 ms of real time each (fewer, longer blocks faster than real time: the
        simulation's cost is mostly per block), between 10 and 100 a simulated second."""
        return float(min(100.0, max(10.0, 100.0 / self.time_scale)))

    def node_params(self, node: str) -> dict[str, Any]:
        sim = {"use_sim_time": not self.realtime}
        stream = "batch" if self.stream == "batch" else "imu"
        block_hz = 100.0 if self.realtime else self.block_hz
        base: dict[str, dict[str, Any]] = {
            "plant_sim": {"publish_clock": not self.realtime, "time_scale": self.time_scale, "rate_hz": self.rate_hz,
                          "accel_stream": "both" if self.also_batch and self.stream == "imu" else self.stream,
                          "faults": list(self.faults), "lockstep": True,
                          "block_hz": block_hz},
            "exciter": {**sim, "excitation.approach_s": self.approach_s, "excitation.hold_s": self.hold_s,
                        "duration_s": self.duration_s, "command_lead_s": max(self.lead_s, 3.0 / block_hz),
                        "start_margin_s": 0.2 if self.realtime else 1.0, "accel_stream": stream},
            "phase_space": {**sim, "auto_detect": False, "accel_stream": stream},
            "health_judge": {**sim, "auto_detect": False, "accel_stream": stream,
                             "baseline_file": self.baseline_file, "early_decision": self.early_decision},
        }
        kind = node.split(":")[0]
        return {**base.get(kind, {}), **self.extra.get(node, {})}


class NodeProcess:
    """One node in its own process and session (its group is what is signalled)."""

    def __init__(self, name: str, module: str, params: dict[str, Any], env: dict[str, str], log_path: Path | None,
                 remap_name: str | None = None) -> None:
        self.name = name
        args = [sys.executable, "-m", f"pantomon_ros.{module}", "--ros-args"]
        if remap_name:
            args += ["-r", f"__node:={remap_name}"]
        for k, v in params.items():
            args += _param_arg(k, v)
        self.args = args
        if log_path is not None:
            n = 2
            while log_path.exists():  # a restarted node writes a log of its own
                log_path = log_path.with_name(f"{name}.{n}.log")
                n += 1
        self.log_path = log_path
        self._log: IO[bytes] | None = open(log_path, "ab") if log_path else None  # noqa: SIM115
        self.proc = subprocess.Popen(args, env=env, start_new_session=True,
                                     stdout=self._log if self._log else subprocess.DEVNULL, stderr=subprocess.STDOUT)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def signal(self, sig: int) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, sig)

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """SIGINT the process group, SIGKILL it after ``timeout_s``; the exit code."""
        if self.alive():
            self.signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.signal(signal.SIGKILL)
                self.proc.wait(timeout=timeout_s)
        self.signal(signal.SIGKILL)  # anything left in the group (a judge's worker)
        if self._log:
            self._log.close()
            self._log = None
        return self.proc.returncode

    def kill(self) -> None:
        """SIGKILL the whole group at once (a crash)."""
        self.signal(signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout=5.0)
        if self._log:
            self._log.close()
            self._log = None

    def output(self) -> str:
        if self.log_path and self.log_path.exists():
            return self.log_path.read_text(errors="replace")
        return ""


def _qos(depth: int, reliable: bool, latched: bool) -> QoSProfile:
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,  # type: ignore[no-untyped-call]
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class RigClient:
    """The client node; see the module docstring."""

    def __init__(self, domain_id: int, use_sim_time: bool = True, recorder: Any = None, stream: str = "imu",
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
        self.executor = rosutil.make_executor(self.context)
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
        self.recorder = recorder
        self.stream = stream
        self._clients: dict[str, Any] = {}
        self._polled: list[tuple[Any, Any, str, str]] = []
        self._batch_subs: list[Any] = []
        self._drained_at = 0.0
        n = self.node
        self._events_sub = n.create_subscription(String, TEST_EVENTS_TOPIC, self._on_event, _qos(100, True, True))
        n.create_subscription(String, VERDICT_TOPIC, self._on_verdict, _qos(10, True, True))
        n.create_subscription(String, PHASE_TOPIC, self._on_phase, _qos(10, True, True))
        n.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics, _qos(100, True, False))
        n.create_subscription(Float64MultiArray, SHAKER_COMMAND_TOPIC, self._on_command, _qos(1000, True, False),
                              raw=True)
        if recorder is not None:
            self._setup_recording()

    # --- subscriptions -------------------------------------------------------------------------------
    def _record(self, topic: str, msgtype: str, data: bytes) -> None:
        if self.recorder is not None:
            if topic in (TEST_EVENTS_TOPIC, VERDICT_TOPIC):
                # what cuts the tests: the polled accelerometers received before it are written first, so the
                # recorder sees every message in the order received (the last samples of a test before its end
                # event, however late the drain timer runs on a busy machine)
                self._drain_recorded()
            self.recorder.write(topic, msgtype, int(self.node.get_clock().now().nanoseconds), data)

    def _setup_recording(self) -> None:
        from pantomon_core.io.recorder import RECORDED_TOPICS

        skip = {TEST_EVENTS_TOPIC, VERDICT_TOPIC, PHASE_TOPIC, DIAGNOSTICS_TOPIC, SHAKER_COMMAND_TOPIC}
        # the accelerometers: raw subscriptions of a helper node nobody spins, drained by a timer and between the
        # callbacks the client spins (as the nodes' inputs, pantomon_ros.accel_input), so that recording 2 x 5000
        # samples a second costs little; deep, so that a client starved of CPU (the plant does not wait for it)
        # catches up without losing a sample
        self._helper = rosutil.polled_helper(self.node, "recorder")
        for spec in RECORDED_TOPICS:
            if spec.topic in skip or (spec.msgtype == IMU_TYPE and self.stream == "batch"):
                continue
            msg_class = _message_class(spec.msgtype)
            qos = _qos(max(spec.depth, RECORDER_DEPTH), spec.reliable, spec.transient_local)
            sub = self._helper.create_subscription(msg_class, spec.topic, lambda _m: None, qos, raw=True)
            self._polled.append((sub, msg_class, spec.topic, spec.msgtype))
        self.node.create_timer(0.02, self._drain_recorded, clock=rclpy.clock.Clock(
            clock_type=rclpy.clock_type.ClockType.STEADY_TIME))
        if self.stream == "batch":
            # the batched stream recorded as the standard Imu topics, so the bag is what any tool reads
            for topic, frame_id in ((FRAME_ACCEL_TOPIC, FRAME_ACCEL_FRAME_ID), (HEAD_ACCEL_TOPIC, HEAD_ACCEL_FRAME_ID)):
                encoder = ImuEncoder(frame_id)

                def on_batch(data: bytes, topic: str = topic, encoder: ImuEncoder = encoder) -> None:
                    m: Any = deserialize_message(data, Float64MultiArray)
                    d = decode_batch([(x.label, int(x.size), int(x.stride)) for x in m.layout.dim], m.data)
                    for record in encoder.encode(d.stamps_ns, d.xyz):
                        self._record(topic, IMU_TYPE, record)

                self._batch_subs.append(self.node.create_subscription(Float64MultiArray, batch_topic(topic), on_batch,
                                                                      _qos(1000, False, False), raw=True))

    def _drain_recorded(self) -> None:
        self._drained_at = time.monotonic()
        for sub, msg_class, topic, msgtype in self._polled:
            for raw in rosutil.take_all_raw(sub, msg_class):
                self._record(topic, msgtype, raw)

    def _on_event(self, msg: String) -> None:
        self._record(TEST_EVENTS_TOPIC, "std_msgs/msg/String", _serialize(msg))
        try:
            event = messages.decode("test_event", msg.data)
        except MessageError:
            return
        key = (event["test_id"], event["event"])
        if key not in self.event_seen:
            self.event_seen[key] = time.monotonic()
            self.events.append(event)

    def _on_verdict(self, msg: String) -> None:
        self._record(VERDICT_TOPIC, "std_msgs/msg/String", _serialize(msg))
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
        self._record(PHASE_TOPIC, "std_msgs/msg/String", _serialize(msg))
        with contextlib.suppress(MessageError):
            p = messages.decode("phase", msg.data)
            if p["status"] != "recording":
                self.phase.append(p)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        self._record(DIAGNOSTICS_TOPIC, "diagnostic_msgs/msg/DiagnosticArray", _serialize(msg))
        now = time.monotonic()
        for st in msg.status:
            self.diagnostics.append((now, st))
        if len(self.diagnostics) > 20000:
            del self.diagnostics[:10000]

    def _on_command(self, raw: bytes) -> None:
        self._record(SHAKER_COMMAND_TOPIC, "std_msgs/msg/Float64MultiArray", raw)
        if self.keep_commands:
            m: Any = deserialize_message(raw, Float64MultiArray)
            self.commands.append((time.monotonic(), [float(x) for x in m.data], [d.label for d in m.layout.dim]))

    # --- waiting -------------------------------------------------------------------------------------
    def _spin_once(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)
        if self._polled and time.monotonic() - self._drained_at >= DRAIN_S:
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

    def wait_ready(self, nodes: Sequence[str] = NODES, timeout_s: float = DISCOVERY_S, since: float = 0.0,
                   pids: dict[str, int] | None = None) -> None:
        """Until each node's diagnostics (received after ``since``, monotonic; from process ``pids[name]`` if
        given) say it receives accelerometer data (the plant's: that it runs)."""
        def not_ready(name: str) -> str | None:
            """None if ready, else what the node's newest diagnostics lack."""
            why = "no diagnostics heard" + (f" from process {pids[name]}" if pids and name in pids else "")
            for st in self.statuses(f"{name}:", since):
                values = {kv.key: kv.value for kv in st.values}
                if pids and name in pids and values.get("pid") != str(pids[name]):
                    continue
                if name == "plant_sim":
                    return None
                if values.get("frame_received", "0") in ("", "0"):
                    why = "no accelerometer data received yet"
                # connected to the exciter's events (phase_space, health_judge) and to the plant (exciter)
                elif values.get("event_publishers", "1") == "0":
                    why = "no test-event publisher matched"
                elif values.get("command_subscribers", "1") == "0":
                    why = "no command subscriber matched"
                else:
                    return None
            return why

        def connected() -> bool:
            """This client's own subscriptions matched: the exciter's test events (a test's start is not heard
            late, after the samples it covers), and the recorder's accelerometer inputs."""
            exciters = any(n.split(":")[0].startswith("exciter") for n in nodes)
            if exciters and self._events_sub.get_publisher_count() == 0:
                return False
            inputs = [sub for sub, *_ in self._polled] + self._batch_subs
            return "plant_sim" not in nodes or all(sub.get_publisher_count() > 0 for sub in inputs)

        try:
            self.wait_for(lambda: all(not_ready(n) is None for n in nodes) and connected(), timeout_s,
                          f"the nodes {', '.join(nodes)} to receive the accelerometers (and this client to hear them)")
        except RigError as exc:
            missing = [f"{n}: {why}" for n in nodes if (why := not_ready(n)) is not None]
            missing += [] if connected() else ["this client: its subscriptions not matched"]
            raise RigError(f"{exc} ({'; '.join(missing)})") from None

    def start_test(self, exciter: str = "exciter", timeout_s: float = DISCOVERY_S) -> str:
        """Start a test (retrying while the exciter has not heard the accelerometers yet); its test id."""
        deadline = time.monotonic() + timeout_s
        while True:
            resp = self.call(f"/{exciter}/start", timeout_s)
            if resp.success:
                return str(resp.message.split()[-1])
            if "no accelerometer data" not in resp.message or time.monotonic() > deadline:
                raise RigError(f"{exciter} refused the test: {resp.message}")
            self.spin_for(0.2)

    def set_parameter(self, node: str, name: str, value: list[str]) -> None:
        req = SetParameters.Request()
        req.parameters = [ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_STRING_ARRAY,
                                                                       string_array_value=list(value) or [""]))]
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

    def statuses(self, prefix: str, since: float = 0.0) -> list[Any]:
        return [st for t, st in self.diagnostics if t >= since and st.name.startswith(prefix)]

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.executor.shutdown()
        if self.recorder is not None:
            with contextlib.suppress(Exception):
                self._drain_recorded()
        with contextlib.suppress(Exception):
            self.node.destroy_node()  # type: ignore[no-untyped-call]
        if getattr(self, "_helper", None) is not None:
            with contextlib.suppress(Exception):
                self._helper.destroy_node()  # type: ignore[no-untyped-call]
        rclpy.try_shutdown(context=self.context)  # type: ignore[attr-defined]


def _serialize(msg: Any) -> bytes:
    from rclpy.serialization import serialize_message

    return bytes(serialize_message(msg))


def _message_class(msgtype: str) -> Any:
    import importlib

    package, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class Rig:
    """The simulated rig's processes (see the module docstring)."""

    def __init__(self, config: RigConfig, domain_id: int | None = None, log_dir: Path | None = None) -> None:
        self.config = config
        self.lock = DomainLock(domain_id)
        self.domain_id = self.lock.domain_id
        self.env = graph_env(self.domain_id)
        self.log_dir = log_dir
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
        self.procs: dict[str, NodeProcess] = {}

    def start(self, name: str, module: str | None = None, **params: Any) -> NodeProcess:
        """Start node ``name`` (``module``: the node kind when ``name`` is a renamed instance)."""
        kind = module or name
        merged = {**self.config.node_params(kind), **(self.config.extra.get(name, {}) if name != kind else {}),
                  **params}
        log = self.log_dir / f"{name}.log" if self.log_dir is not None else None
        proc = NodeProcess(name, kind, merged, self.env, log, remap_name=name if name != kind else None)
        self.procs[name] = proc
        return proc

    def start_all(self, nodes: Sequence[str] = NODES) -> None:
        for n in nodes:
            self.start(n)

    def stop(self, name: str) -> int | None:
        proc = self.procs.pop(name)
        return proc.stop()

    def kill(self, name: str) -> None:
        self.procs.pop(name).kill()

    def dead(self) -> list[str]:
        return [n for n, p in self.procs.items() if not p.alive()]

    def close(self) -> dict[str, int | None]:
        codes = {}
        for name in list(self.procs):
            codes[name] = self.stop(name)
        self.lock.release()
        return codes

    def outputs(self) -> str:
        return "\n".join(f"--- {n} ---\n{p.output()}" for n, p in self.procs.items())
