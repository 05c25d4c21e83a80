"""The exciter as a managed (lifecycle) node, driven through its lifecycle services as ``ros2 lifecycle`` does:
only an active exciter moves the shaker; every way out of the active state commands the safe state first.

The simulated plant and an exciter left unconfigured (``arm_exciter`` false, as ``arm_exciter:=false`` launches
it); short tests at 200 Hz on the batched stream. How the rig arms the exciter otherwise (through the same
services) is tested last.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager

import pytest

pytest.importorskip("rclpy")

from pantomon_core.io.topics import TEST_EVENTS_TOPIC
from pantomon_core.rig.shaker import SAFE_COMMAND
from pantomon_ros.errors import RigError
from pantomon_ros.graph.client import RigClient
from pantomon_ros.graph.processes import Rig, RigConfig

RunningRig = Callable[..., AbstractContextManager[tuple[Rig, RigClient]]]  # the fixture of tests/ros/conftest.py

pytestmark = pytest.mark.ros

SAFE_MODE = SAFE_COMMAND.as_array()[0]


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory, running_rig: RunningRig) -> Iterator[tuple[Rig, RigClient]]:
    tmp = tmp_path_factory.mktemp("lifecycle")
    config = RigConfig(rate_hz=200.0, time_scale=2.0, stream="batch", approach_s=3.0, hold_s=1.0, duration_s=8.0,
                       arm_exciter=False)
    with running_rig(config, tmp, nodes=("plant_sim", "exciter")) as rig_and_client:
        yield rig_and_client


def _safe_since(client: RigClient, since: float) -> bool:
    return any(at >= since and data[0] == SAFE_MODE for at, data, _ in client.commands)


def _moving_since(client: RigClient, since: float) -> bool:
    return any(at >= since and data[0] != SAFE_MODE for at, data, _ in client.commands)


def test_an_unconfigured_or_inactive_exciter_refuses_to_start_and_moves_nothing(rig: tuple[Rig, RigClient]) -> None:
    _, client = rig
    assert client.lifecycle_state() == "unconfigured"
    since = time.monotonic()
    resp = client.call("/exciter/start")
    assert not resp.success and "unconfigured" in resp.message and "configure" in resp.message
    assert client.lifecycle("configure")
    assert client.lifecycle_state() == "inactive"
    resp = client.call("/exciter/start")
    assert not resp.success and "inactive" in resp.message and "activate" in resp.message
    client.spin_for(0.5)
    assert not _moving_since(client, since)
    assert not any(e for e in client.events if e["event"] == "start")
    # configure is not a transition of the inactive state (the lifecycle's own rule)
    assert not client.lifecycle("configure")


def test_parameters_change_only_while_not_armed_and_load_at_configure(rig: tuple[Rig, RigClient]) -> None:
    _, client = rig
    assert client.lifecycle_state() == "inactive"
    client.set_parameter("exciter", "excitation.amplitude_m", 0.08)  # beyond the 0.05 m stroke
    assert client.lifecycle("cleanup") and client.lifecycle_state() == "unconfigured"
    assert not client.lifecycle("configure")  # refused: the plan is beyond the shaker's stroke
    assert client.lifecycle_state() == "unconfigured"
    resp = client.call("/exciter/start")
    assert not resp.success and "stroke" in resp.message and "0.08" in resp.message
    with pytest.raises(RigError, match="expected 1 to 64"):
        client.set_parameter("exciter", "unit_id", "no spaces allowed")
    client.set_parameter("exciter", "excitation.amplitude_m", 0.02)
    assert client.lifecycle("configure") and client.lifecycle("activate")
    assert client.lifecycle_state() == "active"
    with pytest.raises(RigError, match="active"):
        client.set_parameter("exciter", "excitation.amplitude_m", 0.01)


def test_active_it_runs_a_test_and_deactivate_puts_the_shaker_in_its_safe_state(rig: tuple[Rig, RigClient]) -> None:
    _, client = rig
    assert client.lifecycle_state() == "active"
    test_id = client.start_test()
    started = time.monotonic()
    client.wait_for(lambda: _moving_since(client, started - 1.0), 20.0, "position commands")
    before = time.monotonic()
    assert client.lifecycle("deactivate")
    assert client.lifecycle_state() == "inactive"
    client.wait_for(lambda: _safe_since(client, before), 10.0, "the safe command")
    client.wait_for(lambda: "abort" in client.events_of(test_id), 10.0, "the abort event")
    after = time.monotonic() + 0.5
    client.spin_for(1.5)
    assert not _moving_since(client, after), "the exciter moved the shaker after it was deactivated"
    resp = client.call("/exciter/start")
    assert not resp.success and "inactive" in resp.message


def _event_publishers(client: RigClient, node: str = "exciter") -> int:
    """How many publishers ``node`` has on the test events."""
    return sum(1 for info in client.node.get_publishers_info_by_topic(TEST_EVENTS_TOPIC) if info.node_name == node)


def test_unconfigured_it_still_answers_publishes_its_events_topic_and_reports_rclpys_state(
        rig: tuple[Rig, RigClient]) -> None:
    _, client = rig
    assert client.lifecycle_state() == "inactive"
    assert client.lifecycle("cleanup") and client.lifecycle_state() == "unconfigured"
    since = time.monotonic()
    client.wait_for(lambda: any(kv.key == "lifecycle_state" and kv.value == "unconfigured"
                                for st in client.statuses("exciter:", since) for kv in st.values), 10.0,
                    "the diagnostics' lifecycle state")
    # its test-event publisher stays, matched by the graph before any test; its services answer with the reason
    assert _event_publishers(client) == 1
    resp = client.call("/exciter/start")
    assert not resp.success and "unconfigured" in resp.message
    assert client.lifecycle("configure") and client.lifecycle_state() == "inactive"


def test_cleanup_and_shutdown_command_the_safe_state(rig: tuple[Rig, RigClient]) -> None:
    r, client = rig
    assert client.lifecycle("activate")
    before = time.monotonic()
    assert client.lifecycle("deactivate") and client.lifecycle("cleanup")
    client.wait_for(lambda: sum(1 for at, d, _ in client.commands if at >= before and d[0] == SAFE_MODE) >= 2,
                    10.0, "a safe command on deactivate and on cleanup")
    assert client.lifecycle("configure") and client.lifecycle("activate")
    before = time.monotonic()
    assert client.lifecycle("shutdown")
    assert client.lifecycle_state() == "finalized"
    client.wait_for(lambda: _safe_since(client, before), 10.0, "the safe command on shutdown")
    resp = client.call("/exciter/start")
    assert not resp.success and "finalized" in resp.message
    assert "shut down: shaker in its safe state" in r.procs["exciter"].output()


def test_the_rig_arms_a_started_exciter_through_its_lifecycle_services(rig: tuple[Rig, RigClient]) -> None:
    r, client = rig
    r.config.arm_exciter = True
    since = time.monotonic()
    new = r.start("exciter_armed", module="exciter")  # returns once it is active
    assert client.lifecycle_state("exciter_armed") == "active"
    client.wait_for(lambda: "active: the shaker is armed" in new.output(), 10.0, "the exciter's log")
    out = new.output()
    assert "ready (unconfigured)" in out and out.index("configured:") < out.index("active: the shaker is armed")
    assert not any(at >= since and data[0] != SAFE_MODE for at, data, _ in client.commands)
    # a plan beyond the stroke: the rig says the exciter refused, with the transition
    with pytest.raises(RigError, match=r"exciter_refused was not armed \(configure, activate\): exciter_refused "
                                       r"refused the lifecycle transition configure .*its log: .*configure refused: "
                                       r"release: preload 0.08 m is beyond the shaker's stroke 0.05 m"):
        r.start("exciter_refused", module="exciter", **{"excitation.amplitude_m": 0.08})
    assert client.lifecycle_state("exciter_refused") == "unconfigured"


def test_a_start_right_after_an_abort_is_refused_until_the_plant_is_at_rest(rig: tuple[Rig, RigClient]) -> None:
    # the exciter armed by the rig in the test above; a test aborted at its preload leaves the plant ringing
    _, client = rig
    first = client.start_test("exciter_armed")
    client.wait_for(lambda: any(d[0] != SAFE_MODE and d[1] > 0.019 for _, d, _ in client.commands[-20:]), 30.0,
                    "the frame held at its 20 mm preload")
    assert client.call("/exciter_armed/abort").success
    refusals: list[str] = []
    deadline = time.monotonic() + 60.0
    while not (resp := client.call("/exciter_armed/start")).success:
        refusals.append(resp.message)
        assert time.monotonic() < deadline, refusals[-1]
        client.spin_for(0.1)
    assert refusals, "started at once after the abort"
    assert refusals[0].startswith("refused: the pantograph is not at rest yet: no accelerometer data yet over the 2 s "
                                  "(rest.window_s) since the shaker let the frame go"), refusals
    moving = [r for r in refusals if r.startswith("refused: the pantograph is not at rest: /pantograph/accel/")]
    assert moving, refusals  # once a whole window after the abort is in: the swing measured and named
    # a 20 mm release rings by 0.8 m/s^2 over its first 2 s (simulated), more than twice the 0.1 allowed in the
    # window of the first refusal that holds a whole window after the abort, a few tenths of a second later
    assert float(moving[0].split(" moved ")[1].split()[0]) > 0.2, moving[0]
    assert set(refusals) <= {*moving, *(r for r in refusals if "not at rest yet" in r)}, refusals
    second = resp.message.removeprefix("started test ")
    assert second != first
    client.wait_for(lambda: "start" in client.events_of(second), 10.0, "the second test's start event")
    assert client.call("/exciter_armed/abort").success


def test_the_exciter_creates_its_test_timers_at_configure_and_destroys_them_at_cleanup_and_shutdown() -> None:
    # in this process, driven as rclpy's lifecycle services drive it: the managed entities as ros2/demos' lifecycle
    # talker has them, the state read from rclpy, the events publisher enabled only while active
    import rclpy
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.parameter import Parameter

    from pantomon_ros.exciter import Exciter
    from pantomon_ros.graph.dds import DomainLock

    lock = DomainLock()
    rclpy.init(args=["exciter"], domain_id=lock.domain_id)
    node = Exciter()
    try:
        unmanaged = len(list(node.timers))  # the diagnostics' and the inputs' poll
        assert node.lifecycle_state() == node.arming.state == "unconfigured" and node.test_timers == []
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert node.lifecycle_state() == "inactive" and len(list(node.timers)) == unmanaged + 2
        assert not node.event_pub.is_activated
        assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
        assert node.arming.state == "active" and node.event_pub.is_activated
        assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
        assert not node.event_pub.is_activated and len(list(node.timers)) == unmanaged + 2
        assert node.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
        assert node.lifecycle_state() == "unconfigured" and len(list(node.timers)) == unmanaged
        node.set_parameters([Parameter("excitation.amplitude_m", value=0.08)])  # beyond the stroke
        assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert node.lifecycle_state() == "unconfigured" and len(list(node.timers)) == unmanaged
        node.set_parameters([Parameter("excitation.amplitude_m", value=0.02)])
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert node.trigger_shutdown() == TransitionCallbackReturn.SUCCESS
        assert node.lifecycle_state() == "finalized" and len(list(node.timers)) == unmanaged
        assert node.test_timers == [] and node.arming.plan is None
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        lock.release()
