"""Faults in the graph and the shaker's safety, live.

Short tests (12 s of response after a 3 s approach and a 2 s hold, 200 Hz, at up to 4x real time) on the batched
accelerometer stream, so that the restarts dominate the time. Every process runs in its own session and is ended
by signalling its group.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from typing import Any

import pytest

pytest.importorskip("rclpy")

from pantomon_ros.errors import RigError
from pantomon_ros.graph.client import RigClient
from pantomon_ros.graph.dds import graph_env
from pantomon_ros.graph.processes import Rig, RigConfig

RunningRig = Callable[..., AbstractContextManager[tuple[Rig, RigClient]]]  # the fixture of tests/ros/conftest.py
Judged = Callable[[RigClient, float], tuple[str, dict[str, Any]]]  # the fixture of tests/ros/conftest.py

pytestmark = pytest.mark.ros

TEST_S = 90.0


def domain_id(offset: int) -> int:
    return 1 + (os.getpid() * 7 + offset * 53) % 200


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory, running_rig: RunningRig) -> Iterator[tuple[Rig, RigClient]]:
    tmp = tmp_path_factory.mktemp("faults")
    config = RigConfig(rate_hz=200.0, time_scale=4.0, stream="batch", approach_s=3.0, hold_s=2.0, duration_s=12.0,
                       early_decision=False, extra={"plant_sim": {"lockstep_timeout_s": 1.0}})
    with running_rig(config, tmp) as rig_and_client:  # a domain id free on this host
        yield rig_and_client


def restart_after_a_crash(r: Rig, client: RigClient, name: str, join_s: float = 30.0) -> None:
    """Start a killed node again, as a supervisor would; once more if it has not joined the graph in ``join_s``.

    Fast DDS's shared-memory transport can leave the participant that replaces a killed one without its peers'
    data (a known Fast DDS problem with the ports of killed processes; seen here about once in twenty runs: the
    new node ran, and no one heard it). The second start is printed, so that a run shows it.
    """
    new = r.start(name)
    try:
        client.wait_ready((name,), timeout_s=join_s, pids={name: new.pid})
    except RigError as exc:
        print(f"{name} restarted after the crash did not join the graph ({exc}): started once more")
        r.stop(name)
        new = r.start(name)
        client.wait_ready((name,), timeout_s=60.0, pids={name: new.pid})


def test_phase_space_killed_during_a_test_then_restarted(rig: tuple[Rig, RigClient], judged: Judged) -> None:
    from diagnostic_msgs.msg import DiagnosticStatus

    r, client = rig
    test_id = client.start_test()
    client.wait_for(lambda: "start" in client.events_of(test_id), 10.0, "the start event")
    client.spin_for(0.5)
    r.kill("phase_space")
    killed = time.monotonic()
    # How soon STALE follows the kill depends on the machine's load (the watch forgives the time the judge itself
    # was descheduled; its timing is tested with a clock of the test's own in test_watchdog.py): here, only that
    # it comes, and says why, with a silence longer than the timeout. A stall of the accelerometers after the kill
    # (the plant's writers meeting the dead reader) may be reported STALE first, and for itself.
    stale = client.wait_for(lambda: next((st for t, st in client.diagnostics if t > killed
                                          and st.name.startswith("health_judge: pantograph health")
                                          and st.level == DiagnosticStatus.STALE
                                          and "accelerometer data" not in st.message), None), 15.0,
                            "STALE on /diagnostics for the phase-space node")
    silence = re.search(r"no heartbeat for ([0-9.]+) s, timeout ([0-9.]+) s", stale.message)
    assert silence is not None, stale.message
    assert float(silence[1]) > float(silence[2]), stale.message
    client.wait_for(lambda: "end" in client.events_of(test_id), TEST_S, "the end of the test")
    verdict = client.wait_verdict(test_id, TEST_S)
    assert verdict["verdict"] == "UNKNOWN" and "phase-space node" in verdict["reason"]
    restart_after_a_crash(r, client, "phase_space")
    _, verdict2 = judged(client, TEST_S)
    assert verdict2["verdict"] == "HEALTHY", verdict2["reason"]


def test_judge_restarted_reloads_its_baseline_and_goes_on(rig: tuple[Rig, RigClient], judged: Judged) -> None:
    r, client = rig
    assert r.stop("health_judge") == 0
    new = r.start("health_judge")
    client.wait_ready(("health_judge",), timeout_s=60.0, pids={"health_judge": new.pid})
    # it loaded its baseline at the start, and went on: the past tests replayed to it are not judged again
    assert "ready: baseline model baseline" in new.output()
    assert any(kv.key == "baseline" and kv.value.startswith("model baseline")
               for st in client.statuses("health_judge: pantograph health") for kv in st.values)
    n_verdicts = len(client.verdicts)
    test_id, verdict = judged(client, TEST_S)
    assert verdict["verdict"] == "HEALTHY", verdict["reason"]
    assert [v["test_id"] for v in client.verdicts[n_verdicts:]] == [test_id]


def test_losing_the_command_stream_puts_the_shaker_in_its_safe_state(rig: tuple[Rig, RigClient]) -> None:
    r, client = rig
    test_id = client.start_test()
    client.wait_for(lambda: any(c[1][0] == 1.0 for c in client.commands[-10:]), 20.0, "position commands")
    r.kill("exciter")  # in the approach: the plant waits (lockstep), then its command timeout releases
    killed = time.monotonic()
    client.wait_for(lambda: any(st.message.startswith("shaker released")
                                for st in client.statuses("plant_sim", killed + 0.1)), 20.0,
                    "the plant to release the shaker")
    assert "no shaker command for" in r.procs["plant_sim"].output()
    new = r.start("exciter")
    client.wait_ready(("exciter",), timeout_s=60.0, pids={"exciter": new.pid})
    # the judge gets no end for that test; the next start supersedes it
    assert client.verdict_of(test_id) is None or client.verdict_of(test_id)["verdict"] == "UNKNOWN"


def test_plant_silent_the_exciter_aborts_and_commands_the_safe_state(rig: tuple[Rig, RigClient]) -> None:
    r, client = rig
    test_id = client.start_test()
    client.wait_for(lambda: "start" in client.events_of(test_id), 10.0, "the start event")
    client.wait_for(lambda: any(c[1][0] == 1.0 for c in client.commands[-10:]), 20.0, "position commands")
    r.kill("plant_sim")
    killed = time.monotonic()
    client.wait_for(lambda: "abort" in client.events_of(test_id), 10.0, "the watchdog's abort")
    abort = next(e for e in client.events if e["test_id"] == test_id and e["event"] == "abort")
    assert "watchdog" in abort["reason"] and "/pantograph/accel/" in abort["reason"]
    client.wait_for(lambda: any(t > killed and c[0] == 0.0 and not any(lb.startswith("stamp_ns=") for lb in labels)
                                for t, c, labels in client.commands), 10.0, "the safe command")
    verdict = client.wait_verdict(test_id, 30.0)
    assert verdict["verdict"] == "UNKNOWN" and "aborted" in verdict["reason"]


@pytest.mark.parametrize(("node", "arg", "expected"), [
    ("plant_sim", "rate_hz:=5.0", "rate_hz"),
    ("exciter", "limits.stroke_m:=-1.0", "limits.stroke_m"),
    ("phase_space", "heartbeat_s:=0.0", "heartbeat_s"),
    ("health_judge", "stale_timeout_s:=0.0", "stale_timeout_s"),
    ("health_judge", "baseline_file:=/nonexistent/baseline.json", "baseline"),
    ("plant_sim", "faults:=['hinge_friction=0.1']", "nonlinear"),
])
def test_out_of_range_parameters_refuse_the_start(node: str, arg: str, expected: str) -> None:
    env = graph_env(domain_id(2))
    r = subprocess.run([sys.executable, "-m", f"pantomon_ros.{node}", "--ros-args", "-p", arg], env=env,
                       capture_output=True, text=True, timeout=60, start_new_session=True)
    assert r.returncode == 2, r.stdout + r.stderr
    assert expected in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
