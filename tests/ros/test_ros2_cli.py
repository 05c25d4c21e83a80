"""The rig as a ROS 2 user runs it: ``ros2 launch pantomon_ros rig.launch.py`` and the real ``ros2`` verbs against
the launched graph (``tests/ros2_tools.py`` says which tools and which shell).

Three launches: the defaults (the exciter armed by the launch file's lifecycle events, the simulated plant's
clock at real time), a real rig's graph (``simulated:=false arm_exciter:=false``: no plant, the exciter waiting for
an operator), and the simulated rig of an operator's session (``arm_exciter:=false time_scale:=5.0
fault:=dashpot_leak=0.9 domain_id:=N`` from a shell of another domain), which the last four tests share in order:
the arguments on the nodes, ``ros2 param`` with refused sets, the operator's lifecycle walk with an abort and a
deactivation during a test, and a test started with ``ros2 service call`` whose verdict a plain ``ros2 topic echo``
shows.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest
from ros2_tools import NODES, Background, Ros2, free_domain

from pantomon_ros.graph.dds import DomainLock
from pantomon_ros.graph.description import describe, graph_args

pytestmark = pytest.mark.ros

LAUNCH = ("launch", "pantomon_ros", "rig.launch.py")
START = ("service", "call", "/exciter/start", "std_srvs/srv/Trigger")
ABORT = ("service", "call", "/exciter/abort", "std_srvs/srv/Trigger")
DURATION_S = 30.0
"""The operator's test: 30 s of response (the default approach and hold), in which the judge finds the fault."""


@contextmanager
def launched(tmp: Path, args: Sequence[str], nodes: Sequence[str] = NODES, shell_domain: int | None = None,
             absent: Sequence[str] = ()) -> Iterator[tuple[Ros2, Background]]:
    """``ros2 launch pantomon_ros rig.launch.py ARGS`` from a shell of its own domain (``shell_domain``, default a
    free one, which is then the graph's), stopped with Ctrl-C at the end; the tools in the graph's domain (from
    ``domain_id:=N`` in ``args`` if given), with a daemon of it started with the launch, once each node said it is
    ready and ``ros2 node list`` lists them (and not the nodes ``absent``)."""
    locks: list[DomainLock] = []
    if shell_domain is None:
        lock, passed = free_domain()
        locks = [lock, *passed]
    domain = locks[0].domain_id if locks else shell_domain
    assert domain is not None
    graph_domain = next((int(a.split(":=")[1]) for a in args if a.startswith("domain_id:=")), domain)
    ros2 = Ros2(graph_domain)
    print(f"the graph's domain {graph_domain}, the launching shell's {domain}")
    launch = Ros2(domain).popen(*LAUNCH, *args, log=tmp / "launch.log")
    try:
        with ros2.daemon():
            for node in nodes:
                launch.wait_output(rf"\[{node.lstrip('/')}\]: ready", 60.0)
            listed = ros2.wait_for_nodes(nodes)
            assert not set(absent) & set(listed), listed
            yield ros2, launch
    finally:
        launch.stop()
        print(f"--- ros2 launch {' '.join(args)} ---\n{launch.output()[-4000:]}")
        for lock in locks:
            lock.release()


def lifecycle_state(ros2: Ros2) -> str:
    return ros2("lifecycle", "get", "/exciter").strip()


def trigger(ros2: Ros2, *call: str) -> tuple[bool, str]:
    """A std_srvs/Trigger call's answer from ``ros2 service call``'s output."""
    out = ros2(*call)
    found = re.search(r"Trigger_Response\(success=(True|False), message=['\"](.*)['\"]\)", out)
    assert found, out
    return found.group(1) == "True", found.group(2)


def start_test(ros2: Ros2, timeout_s: float = 30.0) -> str:
    """``ros2 service call /exciter/start``, again while the exciter has no accelerometer data yet or the pantograph
    is not at rest yet (a test aborted a moment ago leaves it ringing); the test id."""
    deadline = time.monotonic() + timeout_s
    while True:
        ok, message = trigger(ros2, *START)
        if ok:
            found = re.fullmatch(r"started test (\S+)", message)
            assert found, message
            return found.group(1)
        assert ("no accelerometer data" in message or "not at rest" in message) and time.monotonic() < deadline, \
            message
        time.sleep(0.5)


def echoed(echo: Background) -> list[dict[str, str]]:
    """The JSON messages a plain ``ros2 topic echo`` of a std_msgs/String topic printed, as their first fields
    (the echo cuts long strings): ``{"verdict": ..., "test_id": ..., ...}``."""
    out = []
    for data in re.findall(r"^data: '(.*)'$", echo.output(), re.M):
        out.append(dict(re.findall(r'"(\w+)":"([^"]*)"', data)))
    return out


# --- the defaults, and a real rig's graph ------------------------------------------------------------------------
def test_the_default_launch_arms_the_exciter_through_its_lifecycle_and_stops_on_ctrl_c(tmp_path: Path) -> None:
    with launched(tmp_path, ()) as (ros2, launch):
        state, autostart, topics = ros2.all([("lifecycle", "get", "/exciter"),
                                             ("param", "get", "/exciter", "autostart"), ("topic", "list")])
        assert state.strip() == "active [3]"
        assert autostart.strip() == "Boolean value is: False"  # armed by the launch, not by itself
        assert "/clock" in topics.split()
    assert launch.proc.returncode == 0, launch.output()[-3000:]
    log = launch.output()
    assert "[plant_sim]: ready: 1000 Hz (imu), faults: none, publishing /clock at up to 1x real time" in log
    # the launch file's transition events, in order: configure once the process started, activate once inactive
    configured, armed = log.find("[exciter]: configured:"), log.find("[exciter]: active: the shaker is armed")
    assert 0 <= configured < armed, log[-3000:]
    graph_nodes = [n.spec.name for n in describe(graph_args({}))]  # the simulated rig's nodes, its console among them
    assert "console" in graph_nodes
    assert len(re.findall(r"\]: process has finished cleanly", log)) == len(graph_nodes), log[-3000:]
    assert "Traceback" not in log and "process has died" not in log, log[-3000:]


def test_a_real_rigs_graph_waits_unconfigured_for_the_operator(tmp_path: Path) -> None:
    nodes, args = ("/exciter", "/phase_space", "/health_judge"), ("simulated:=false", "arm_exciter:=false")
    with launched(tmp_path, args, nodes, absent=("/plant_sim",)) as (ros2, launch):
        managed, state, sim_time = ros2.all([("lifecycle", "nodes"), ("lifecycle", "get", "/exciter"),
                                             ("param", "get", "/exciter", "use_sim_time")])
        assert managed.split() == ["/exciter"]
        assert state.strip() == "unconfigured [1]"
        assert sim_time.strip() == "Boolean value is: False"
        assert ros2("lifecycle", "set", "/exciter", "configure").strip() == "Transitioning successful"
        assert ros2("lifecycle", "set", "/exciter", "activate").strip() == "Transitioning successful"
        ok, message = trigger(ros2, *START)  # no accelerometer driver on this rig
        assert not ok and message == "refused: no accelerometer data on /pantograph/accel/frame (never received)"
    assert launch.proc.returncode == 0, launch.output()[-3000:]


# --- an operator's session on the simulated rig ------------------------------------------------------------------
@dataclass(frozen=True)
class Session:
    """The tools in the graph's domain and in the launching shell's, the launch, plain echoes of the test events and
    the verdicts."""

    ros2: Ros2
    shell: Ros2
    launch: Background
    events: Background
    verdicts: Background


@pytest.fixture(scope="module")
def operator(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Session]:
    """The graph launched with ``domain_id:=N`` from a shell of domain M, and the echoes (started at once: each
    topic keeps its messages for late subscribers too)."""
    tmp = tmp_path_factory.mktemp("operator")
    (shell, passed), (graph, passed_too) = free_domain(), free_domain()
    try:
        args = ("arm_exciter:=false", "time_scale:=5.0", "fault:=dashpot_leak=0.9", f"domain_id:={graph.domain_id}")
        with launched(tmp, args, shell_domain=shell.domain_id) as (ros2, launch):
            events = ros2.popen("topic", "echo", "/pantomon/test_events", log=tmp / "events.txt")
            verdicts = ros2.popen("topic", "echo", "/pantomon/verdict", log=tmp / "verdicts.txt")
            try:
                yield Session(ros2, Ros2(shell.domain_id), launch, events, verdicts)
            finally:
                events.stop()
                verdicts.stop()
    finally:
        for lock in (shell, graph, *passed, *passed_too):
            lock.release()


def test_the_launch_arguments_reach_the_nodes_in_the_domain_named(operator: Session) -> None:
    ros2, shell = operator.ros2, operator.shell
    other_domain = shell.all([("node", "list", "--no-daemon", "--spin-time", "2")])[0]
    assert not set(NODES) & set(other_domain.split())
    time_scale, faults, state = ros2.all([("param", "get", "/plant_sim", "time_scale"),
                                          ("param", "get", "/plant_sim", "faults"), ("lifecycle", "get", "/exciter")])
    assert time_scale.strip() == "Double value is: 5.0"
    assert faults.strip() == "String values are: ['dashpot_leak=0.9']"
    assert state.strip() == "unconfigured [1]"


def test_ros2_param_describes_gets_sets_and_refuses(operator: Session) -> None:
    ros2 = operator.ros2
    described, read_only, out_of_range = ros2.all([
        ("param", "describe", "/exciter", "excitation.hold_s"), ("param", "set", "/plant_sim", "rate_hz", "5.0"),
        ("param", "set", "/exciter", "excitation.hold_s", "700.0")])
    assert [line.strip() for line in described.splitlines()] == [
        "Parameter name: excitation.hold_s", "Type: double",
        "Description: release test: hold at the preload before the release [s]", "Constraints:",
        "Min value: 0.0", "Max value: 600.0"]
    assert read_only.strip() == "Setting parameter failed: Trying to set a read-only parameter: rate_hz."
    assert out_of_range.strip().startswith("Setting parameter failed"), out_of_range
    # the operator's test, while the exciter is not armed (loaded at the next configure)
    assert ros2("param", "set", "/exciter", "duration_s", str(DURATION_S)).strip() == "Set parameter successful"
    rate, hold, duration = ros2.all([("param", "get", "/plant_sim", "rate_hz"),
                                     ("param", "get", "/exciter", "excitation.hold_s"),
                                     ("param", "get", "/exciter", "duration_s")])
    assert rate.strip() == "Double value is: 1000.0" and hold.strip() == "Double value is: 3.0"
    assert duration.strip() == f"Double value is: {DURATION_S}"


def test_the_operators_lifecycle_walk(operator: Session) -> None:
    ros2 = operator.ros2
    assert ros2("lifecycle", "nodes").split() == ["/exciter"]
    ok, message = trigger(ros2, *START)
    assert not ok and "unconfigured" in message and "ros2 lifecycle set /exciter configure" in message
    assert ros2("lifecycle", "set", "/exciter", "configure").strip() == "Transitioning successful"
    assert lifecycle_state(ros2) == "inactive [2]"
    ok, message = trigger(ros2, *START)
    assert not ok and "inactive (not armed)" in message and "ros2 lifecycle set /exciter activate" in message
    assert ros2("lifecycle", "set", "/exciter", "activate").strip() == "Transitioning successful"
    refused, state = ros2.all([("param", "set", "/exciter", "duration_s", "9.0"), ("lifecycle", "get", "/exciter")])
    assert refused.strip().startswith("Setting parameter failed: the exciter is active (armed)"), refused
    assert state.strip() == "active [3]"


def test_a_test_started_with_ros2_service_call_and_its_verdict_on_ros2_topic_echo(operator: Session) -> None:
    ros2, launch, verdicts = operator.ros2, operator.launch, operator.verdicts
    test_id = start_test(ros2)
    # the judge's final verdict (its log line gives the reason; a firm one's says when it was firm), then each
    # verdict it published of the test on the echo: the firm one during the test, the final one
    launch.wait_output(rf"\[health_judge\]: test {re.escape(test_id)}: \w+ \[[^\]]*\] \((?!firm after)", 120.0)
    published = len(re.findall(rf"\[health_judge\]: test {re.escape(test_id)}: ", launch.output()))
    deadline = time.monotonic() + 30.0
    while len(judged := [v for v in echoed(verdicts) if v.get("test_id") == test_id]) < published:
        assert time.monotonic() < deadline, f"the echo showed {judged} of {published} verdicts of {test_id}"
        time.sleep(0.2)
    assert [(v["verdict"], v.get("type")) for v in judged] == [("FAULTY", "dashpot_leak")] * published, judged


def test_abort_and_deactivate_during_a_test(operator: Session) -> None:
    # last: an aborted test leaves the leaking plant ringing for long, no start from rest for a test to judge
    ros2, events, verdicts = operator.ros2, operator.events, operator.verdicts
    aborted = start_test(ros2)
    ok, message = trigger(ros2, *ABORT)
    assert ok and message == f"aborted test {aborted}; shaker put in its safe state (released)"
    deactivated = start_test(ros2)
    assert ros2("lifecycle", "set", "/exciter", "deactivate").strip() == "Transitioning successful"
    (ok, message), state = trigger(ros2, *START), lifecycle_state(ros2)
    assert not ok and "inactive" in message and state == "inactive [2]"
    events.wait_output(rf'"event":"abort","test_id":"{re.escape(deactivated)}"', 30.0)
    aborts = {e["test_id"]: e.get("reason") for e in echoed(events) if e.get("event") == "abort"}
    assert aborts == {aborted: "abort requested", deactivated: "the exciter left the active state"}
    verdicts.wait_output(rf'"test_id":"{re.escape(deactivated)}"', 30.0)
    judged = {v["test_id"]: v["verdict"] for v in echoed(verdicts) if v["test_id"] in aborts}
    assert judged == {aborted: "UNKNOWN", deactivated: "UNKNOWN"}
