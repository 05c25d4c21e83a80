"""The live graph with the simulated plant: plant_sim and exciter in their own processes, as on a rig.

Each graph keeps DDS on this host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) with a domain id of its own,
derived from this process's id, so parallel runs never cross-talk. Every wait is a condition polled
against a deadline on the monotonic clock; every process started is ended by signalling its group.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")


from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from pantomon_core import messages  # noqa: E402
from pantomon_core.topics import (  # noqa: E402
    DIAGNOSTICS_TOPIC,
    FRAME_ACCEL_TOPIC,
    HEAD_ACCEL_TOPIC,
    PHASE_TOPIC,
    SHAKER_COMMAND_TOPIC,
    TEST_EVENTS_TOPIC,
    VERDICT_TOPIC,
)

pytestmark = pytest.mark.ros

DISCOVERY_S = 20.0


def _domain_id(offset: int) -> int:
    return 1 + (os.getpid() % 50) * 4 + offset  # 1..200, four per run


def _env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _start(module: str, domain: int, *ros_args: str) -> subprocess.Popen[bytes]:
    cmd = [sys.executable, "-m", f"pantomon_ros.{module}", "--ros-args", *ros_args]
    return subprocess.Popen(cmd, env=_env(domain), start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)


def _stop(procs: list[subprocess.Popen[bytes]]) -> dict[int, str]:
    """SIGINT each process group, then SIGKILL what is left after a bounded wait; return their output."""
    out: dict[int, str] = {}
    for p in procs:
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGINT)
    for p in procs:
        try:
            text, _ = p.communicate(timeout=5)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            text, _ = p.communicate(timeout=5)
        out[p.pid] = (text or b"").decode(errors="replace")
    return out


@dataclass
class Probe:
    """The test side: one rclpy node in its own context, recording what the graph publishes."""

    domain: int
    imu: dict[str, list[Any]] = field(default_factory=lambda: {FRAME_ACCEL_TOPIC: [], HEAD_ACCEL_TOPIC: []})
    events: list[dict[str, Any]] = field(default_factory=list)
    commands: list[list[float]] = field(default_factory=list)
    phase: list[dict[str, Any]] = field(default_factory=list)
    verdicts: list[dict[str, Any]] = field(default_factory=list)
    diagnostics: list[Any] = field(default_factory=list)

    def __post_init__(self) -> None:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=self.domain)
        self.node = rclpy.create_node("test_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        sensor = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        for topic in self.imu:
            self.node.create_subscription(Imu, topic, lambda m, t=topic: self.imu[t].append(m), sensor)
        events_qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(String, TEST_EVENTS_TOPIC,
                                      lambda m: self.events.append(messages.decode("test_event", m.data)),
                                      events_qos)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(String, PHASE_TOPIC,
                                      lambda m: self.phase.append(messages.decode("phase", m.data)), latched)
        self.node.create_subscription(String, VERDICT_TOPIC,
                                      lambda m: self.verdicts.append(messages.decode("verdict", m.data)), latched)
        self.node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self.diagnostics.append, 10)
        self.node.create_subscription(Float64MultiArray, SHAKER_COMMAND_TOPIC,
                                      lambda m: self.commands.append(list(m.data)), 10)

    def wait_for(self, condition: Callable[[], bool], timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.05)

    def spin_for(self, duration_s: float) -> None:
        """Process callbacks for ``duration_s`` (between retries of a request)."""
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=max(0.0, min(0.05, end - time.monotonic())))

    def call(self, service: str, timeout_s: float = DISCOVERY_S) -> Any:
        client = self.node.create_client(Trigger, service)
        try:
            self.wait_for(client.service_is_ready, timeout_s, f"service {service}")
            future = client.call_async(Trigger.Request())
            self.wait_for(future.done, timeout_s, f"the response of {service}")
            return future.result()
        finally:
            self.node.destroy_client(client)

    def start_test(self, service: str, timeout_s: float = DISCOVERY_S) -> Any:
        """Call a start service, retrying while the exciter has not yet heard the accelerometers."""
        deadline = time.monotonic() + timeout_s
        while True:
            resp = self.call(service, timeout_s)
            if resp.success or "no accelerometer data" not in resp.message or time.monotonic() > deadline:
                return resp
            self.spin_for(0.2)

    def events_of(self, test_id: str) -> list[str]:
        return [e["event"] for e in self.events if e["test_id"] == test_id]

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture()
def graph() -> Iterator[tuple[Probe, list[subprocess.Popen[bytes]], int]]:
    """plant_sim (publishing /clock, 4x real time, 200 Hz) and two exciters on sim time: ``exciter``
    (a short release test) and ``exciter_big`` (a preload beyond the stroke)."""
    domain = _domain_id(0)
    procs: list[subprocess.Popen[bytes]] = []
    probe: Probe | None = None
    try:
        procs.append(_start("plant_sim", domain, "-p", "publish_clock:=true", "-p", "time_scale:=4.0",
                            "-p", "rate_hz:=200.0"))
        common = ["-p", "use_sim_time:=true", "-p", "excitation.approach_s:=1.0", "-p", "excitation.hold_s:=1.0",
                  "-p", "duration_s:=2.0"]
        procs.append(_start("exciter", domain, *common))
        procs.append(_start("exciter", domain, *common, "-r", "__node:=exciter_big",
                            "-p", "excitation.amplitude_m:=0.08"))
        procs.append(_start("phase_space", domain, "-p", "use_sim_time:=true", "-p", "auto_detect:=false"))
        procs.append(_start("health_judge", domain, "-p", "use_sim_time:=true", "-p", "auto_detect:=false"))
        probe = Probe(domain)
        yield probe, procs, domain
    finally:
        if probe is not None:
            probe.close()
        outputs = _stop(procs)
        for pid, text in outputs.items():
            print(f"--- process {pid} ---\n{text}")


def test_release_test_runs_on_the_live_graph(graph: tuple[Probe, list[subprocess.Popen[bytes]], int]) -> None:
    probe, procs, _ = graph
    # at rest: +9.81 m/s^2 on z of both accelerometers, frame ids and unknown orientation marked
    probe.wait_for(lambda: all(len(v) >= 20 for v in probe.imu.values()), DISCOVERY_S, "Imu samples at rest")
    for topic, msgs in probe.imu.items():
        m = msgs[-1]
        assert m.linear_acceleration.z == pytest.approx(9.80665, abs=1e-6), topic
        assert m.linear_acceleration.x == pytest.approx(0.0, abs=1e-9)
        assert m.orientation_covariance[0] == -1.0 and m.angular_velocity_covariance[0] == -1.0
        assert m.header.frame_id.startswith("pantograph_")
    resp = probe.start_test("/exciter/start")
    assert resp.success, resp.message
    test_id = resp.message.split()[-1]
    probe.wait_for(lambda: "end" in probe.events_of(test_id), 30.0, "the end of the test")
    assert probe.events_of(test_id) == ["start", "release", "end"]
    evs = {e["event"]: e for e in probe.events if e["test_id"] == test_id}
    assert evs["start"]["excitation"]["kind"] == "release"
    assert evs["release"]["stamp_s"] - evs["start"]["stamp_s"] == pytest.approx(2.0, abs=1e-6)
    assert evs["end"]["stamp_s"] - evs["start"]["stamp_s"] == pytest.approx(4.0, abs=1e-6)
    # the shaker was commanded in position mode, then released
    modes = [c[0] for c in probe.commands]
    assert 1.0 in modes and modes[-1] == 0.0
    # the frame moved: the preload shows as a deviation of the specific force after the release
    zs = [m.linear_acceleration.z for m in probe.imu[FRAME_ACCEL_TOPIC]]
    assert max(abs(z - 9.80665) for z in zs) > 0.1
    # the phase-space node and the judge answer for that test (a 2 s test: the verdict may be UNKNOWN)
    probe.wait_for(lambda: any(p["test_id"] == test_id and p["status"] != "recording" for p in probe.phase),
                   20.0, "the phase message")
    probe.wait_for(lambda: any(v["test_id"] == test_id for v in probe.verdicts), 20.0, "the verdict")
    verdict = next(v for v in probe.verdicts if v["test_id"] == test_id)
    assert verdict["verdict"] in ("HEALTHY", "FAULTY", "UNKNOWN") and verdict["reason"]
    probe.wait_for(lambda: any(st.name.startswith("health_judge") for a in probe.diagnostics for st in a.status),
                   10.0, "the judge's diagnostics")
    # a second start while idle works again; a start during a test is refused
    resp2 = probe.start_test("/exciter/start")
    assert resp2.success, resp2.message
    resp3 = probe.call("/exciter/start")
    assert not resp3.success and "is running" in resp3.message
    abort = probe.call("/exciter/abort")
    assert abort.success and "aborted" in abort.message
    test_id2 = resp2.message.split()[-1]
    probe.wait_for(lambda: "abort" in probe.events_of(test_id2), 10.0, "the abort event")
    probe.wait_for(lambda: probe.commands[-1][0] == 0.0, 10.0, "the safe command")
    assert all(p.poll() is None for p in procs)


def test_start_beyond_the_stroke_is_refused(graph: tuple[Probe, list[subprocess.Popen[bytes]], int]) -> None:
    probe, _, _ = graph
    resp = probe.start_test("/exciter_big/start")
    assert not resp.success
    assert "stroke" in resp.message and "0.08" in resp.message
    assert not any(json.dumps(e).find("exciter_big") >= 0 for e in probe.events)


def test_watchdog_aborts_when_the_plant_goes_silent() -> None:
    domain = _domain_id(1)
    procs: list[subprocess.Popen[bytes]] = []
    probe: Probe | None = None
    try:
        plant = _start("plant_sim", domain, "-p", "rate_hz:=200.0")
        procs.append(plant)
        procs.append(_start("exciter", domain, "-p", "duration_s:=60.0", "-p", "watchdog_timeout_s:=0.5"))
        probe = Probe(domain)
        resp = probe.start_test("/exciter/start")
        assert resp.success, resp.message
        test_id = resp.message.split()[-1]
        probe.wait_for(lambda: "start" in probe.events_of(test_id), 10.0, "the start event")
        os.killpg(plant.pid, signal.SIGKILL)
        probe.wait_for(lambda: "abort" in probe.events_of(test_id), 10.0, "the watchdog's abort")
        abort = next(e for e in probe.events if e["test_id"] == test_id and e["event"] == "abort")
        assert "watchdog" in abort["reason"] and "/pantograph/accel/" in abort["reason"]
        probe.wait_for(lambda: bool(probe.commands) and probe.commands[-1][0] == 0.0, 10.0, "the safe command")
    finally:
        if probe is not None:
            probe.close()
        _stop(procs)
