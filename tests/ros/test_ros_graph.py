"""The live graph with the simulated plant: every node in its own process, as on a rig.

One rig for the module (``pantomon_ros.graph``): DDS on this host in a domain of its own, the plant's simulated
clock at up to 6x real time, 500 Hz ``sensor_msgs/Imu`` accelerometers. Every wait is a condition polled against
a deadline on the monotonic clock; every process is ended by signalling its process group.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy")

from pantomon_ros.errors import RigError
from pantomon_ros.graph.client import RigClient
from pantomon_ros.graph.processes import Rig, RigConfig

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[2]
TEST_S = 120.0


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Rig, RigClient, Any]]:
    from pantomon_core.io.recorder import Recorder

    tmp = tmp_path_factory.mktemp("graph")
    # the plant publishes the batched stream as well, for the recorder here: the same samples, 60 times fewer
    # messages (the nodes take the Imu topics); a pytest process starved of CPU by a busy machine does not lose
    # samples of the recording (the plant does not wait for it)
    config = RigConfig(rate_hz=500.0, time_scale=6.0, duration_s=75.0, also_batch=True,
                       extra={"exciter_big": {"excitation.amplitude_m": 0.08}})
    r = Rig(config, log_dir=tmp / "logs")  # a domain id free on this host
    # one bag per test, closed by the test's final verdict (the linger, receive time, only if none comes)
    recorder = Recorder(tmp / "bags", split_per_test=True, linger_s=600.0)
    client: RigClient | None = None
    try:
        r.start_all()
        with pytest.raises(RigError, match=r"exciter_big was not armed .*beyond the shaker's stroke 0.05 m"):
            r.start("exciter_big", module="exciter")  # its test is beyond the stroke: configure refused
        client = RigClient(r.domain_id, recorder=recorder, stream="batch")
        client.wait_ready(("plant_sim", "exciter", "phase_space", "health_judge"), timeout_s=60.0)
        yield r, client, recorder
    finally:
        if client is not None:
            client.close()
        recorder.close()
        codes = r.close()
        for name in ("plant_sim", "exciter", "phase_space", "health_judge"):
            log = tmp / "logs" / f"{name}.log"
            if log.exists():
                print(f"--- {name} (exit {codes.get(name)}) ---\n{log.read_text(errors='replace')[-3000:]}")


def run_test(client: RigClient) -> tuple[str, dict[str, Any]]:
    test_id = client.start_test()
    client.wait_for(lambda: {"end", "abort"} & set(client.events_of(test_id)), TEST_S, f"the end of {test_id}")
    return test_id, client.wait_verdict(test_id, TEST_S)


def _bag_verdicts(bag: Path) -> list[dict[str, Any]]:
    from rosbags.rosbag2 import Reader

    from pantomon_core.io.bag import typestore
    from pantomon_core.io.topics import VERDICT_TOPIC

    store = typestore()
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == VERDICT_TOPIC]
        return [json.loads(store.deserialize_cdr(raw, "std_msgs/msg/String").data)
                for _, _, raw in (reader.messages(connections=conns) if conns else ())]


def judge_status(client: RigClient, test_id: str) -> Any:
    return client.wait_for(
        lambda: next((st for st in reversed(client.statuses("health_judge: pantograph health"))
                      if any(kv.key == "test_id" and kv.value == test_id for kv in st.values)), None),
        10.0, f"the judge's diagnostics for {test_id}")


def test_healthy_test_is_healthy_on_verdict_and_diagnostics(rig: tuple[Rig, RigClient, Any]) -> None:
    from diagnostic_msgs.msg import DiagnosticStatus

    r, client, _ = rig
    test_id, verdict = run_test(client)
    assert verdict["verdict"] == "HEALTHY", verdict["reason"]
    assert verdict["fault"] is None and verdict["status"] == "final"
    # the firm verdict came during the test: HEALTHY once the response had died out (a few s of the 75 s)
    firm = client.firm_verdict_of(test_id)
    assert firm is not None and firm["verdict"] == "HEALTHY" and firm["fault"] is None
    assert 2.0 < firm["decided_after_s"] < 15.0
    assert client.firm_seen[test_id] < client.event_seen[(test_id, "end")]
    assert verdict["analysis"]["test"]["release_detected"] is False  # the release event's instant was used
    # the events: start, release after the approach and the hold (exact), end after the response
    assert client.events_of(test_id) == ["start", "release", "end"]
    ev = {e["event"]: e["stamp_s"] for e in client.events if e["test_id"] == test_id}
    cfg = r.config
    assert ev["release"] - ev["start"] == pytest.approx(cfg.approach_s + cfg.hold_s, abs=1e-6)
    assert ev["end"] - ev["release"] == pytest.approx(cfg.duration_s, abs=1e-6)
    # the hold was at rest: the reconstruction found it (the approach did not leave the pan head moving)
    plant = {kv.key: kv.value for kv in client.statuses("plant_sim")[-1].values}
    assert verdict["analysis"]["test"]["hold_s"] > 0.5 * cfg.hold_s, \
        f"no quiet hold found before the release; the plant: {plant}; {r.procs['plant_sim'].output()[-1500:]}"
    # the verdict on /diagnostics too
    st = judge_status(client, test_id)
    values = {kv.key: kv.value for kv in st.values}
    assert st.level == DiagnosticStatus.OK and values["verdict"] == "HEALTHY"
    # the phase-space node's final message for the test, with reference points on both DOFs
    phase = client.wait_for(lambda: next((p for p in client.phase if p["test_id"] == test_id), None), 10.0,
                            "the phase message")
    assert phase["status"] == "final"
    assert len(phase["dofs"]["frame"]["reference_points"]) >= 6 and len(phase["dofs"]["head"]["reference_points"]) >= 6
    # no sample lost by the judge
    inputs = {kv.key: kv.value for kv in client.statuses("health_judge: inputs")[-1].values}
    assert inputs["frame_lost"] == "0" and inputs["head_lost"] == "0"


def test_dashpot_leak_is_faulty_and_matches_pantomon_analyse(rig: tuple[Rig, RigClient, Any]) -> None:
    from diagnostic_msgs.msg import DiagnosticStatus

    from pantomon_core.io.bag import read_bag
    from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC

    _, client, recorder = rig
    client.set_faults(["dashpot_leak=0.9"])
    try:
        test_id, verdict = run_test(client)
    finally:
        client.set_faults([])
    assert verdict["verdict"] == "FAULTY", verdict["reason"]
    fault = verdict["fault"]
    assert fault["type"] == "dashpot_leak"
    assert fault["severity"] == pytest.approx(0.9, abs=max(0.05, fault["uncertainty"]))
    # firm during the test, seconds after the release, with the same fault
    firm = client.firm_verdict_of(test_id)
    assert firm is not None and (firm["verdict"], firm["fault"]["type"]) == ("FAULTY", "dashpot_leak")
    assert firm["decided_after_s"] < 10.0 and firm["fault"]["severity"] == pytest.approx(0.9, abs=0.1)
    assert client.firm_seen[test_id] < client.event_seen[(test_id, "end")]
    st = judge_status(client, test_id)
    assert st.level == DiagnosticStatus.ERROR
    assert {kv.key: kv.value for kv in st.values}["fault"] == "dashpot_leak"
    # the recording of the same test, judged offline by `pantomon analyse`: the same samples (the test's span of
    # the bag, from its start event to its end event, as the judge cuts it live), the same verdict to the last digit
    client.wait_for(lambda: recorder.current_test != test_id, 10.0, "the test's bag to close")
    bag = next(b.path for b in recorder.bags if b.test_id == test_id)
    out = subprocess.run([sys.executable, "-m", "pantomon_cli.main", "analyse", "--json", str(bag)],
                         capture_output=True, text=True, timeout=300, cwd=REPO)
    assert out.returncode == 0, out.stderr
    offline = json.loads(out.stdout.splitlines()[-1])
    contents = read_bag(bag, [FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC])
    ev = {e["event"]: e["stamp_s"] for e in contents.events if e["test_id"] == test_id}
    in_test = min(int(np.count_nonzero((s.stamps_s >= ev["start"]) & (s.stamps_s <= ev["end"])))
                  for s in contents.imu.values())
    assert (offline["verdict"], offline["reason"]) == (verdict["verdict"], verdict["reason"]), \
        f"live: {verdict['samples']} samples; the bag: {in_test} samples in the test"
    assert verdict["samples"] == in_test  # the recorder lost none of the samples the judge had
    assert {k: v for k, v in offline["fault"].items() if k in fault} == fault
    assert offline["decided_after_s"] == verdict["decided_after_s"]
    assert offline["test"] == verdict["analysis"]["test"]
    # the live verdict, which closed the bag, is in it
    assert [(v["status"], v["verdict"]) for v in _bag_verdicts(bag) if v["test_id"] == test_id][-1:] == \
        [("final", "FAULTY")]


def test_start_beyond_the_limits_is_refused_before_any_motion(rig: tuple[Rig, RigClient, Any]) -> None:
    r, client, _ = rig
    # said at start-up already, in the node's log
    log = r.procs["exciter_big"].output()
    assert "configure refused" in log and "stroke" in log, log
    assert "configure refused" not in r.procs["exciter"].output()
    before = len(client.events)
    n_commands = len(client.commands)
    resp = client.call("/exciter_big/start")
    assert not resp.success
    assert "stroke" in resp.message and "0.08" in resp.message
    client.spin_for(0.5)
    assert len(client.events) == before
    assert all(c[1][0] == 0.0 for c in client.commands[n_commands:])  # nothing but the safe state commanded


def test_plant_refuses_a_command_beyond_the_stroke(rig: tuple[Rig, RigClient, Any]) -> None:
    from std_msgs.msg import Float64MultiArray

    from pantomon_core.io.topics import SHAKER_COMMAND_TOPIC
    from pantomon_ros import qos

    _, client, _ = rig

    def refused() -> int:
        sts = client.statuses("plant_sim")
        return int(next(kv.value for kv in sts[-1].values if kv.key == "commands_refused")) if sts else -1

    base = client.wait_for(lambda: refused() >= 0 and refused() + 1, 10.0, "the plant's diagnostics") - 1
    pub = client.node.create_publisher(Float64MultiArray, SHAKER_COMMAND_TOPIC, qos.COMMANDS)
    try:
        client.wait_for(lambda: pub.get_subscription_count() > 0, 10.0, "the plant's command subscription")
        pub.publish(Float64MultiArray(data=[1.0, 0.2, 0.0, 0.0]))  # 0.2 m: beyond the 0.05 m stroke
        client.wait_for(lambda: refused() > base, 10.0, "the plant to refuse the command")
    finally:
        client.node.destroy_publisher(pub)
    plant = client.statuses("plant_sim")[-1]
    assert plant.message.startswith("shaker released")


def test_abort_puts_the_shaker_in_its_safe_state_at_once(rig: tuple[Rig, RigClient, Any]) -> None:
    _, client, _ = rig
    test_id = client.start_test()
    client.wait_for(lambda: any(c[1][0] == 1.0 for c in client.commands[-20:]), 20.0, "position commands")
    t_abort = time.monotonic()
    resp = client.call("/exciter/abort")
    assert resp.success and "aborted" in resp.message
    # the safe command: unstamped (a controller applies it on receipt, the plant drops its queued plan)
    safe = client.wait_for(lambda: next((c for c in client.commands if c[0] >= t_abort - 0.05 and c[1][0] == 0.0
                                         and not any(lb.startswith("stamp_ns=") for lb in c[2])), None), 5.0,
                           "the unstamped safe command")
    assert safe[0] - t_abort < 1.0
    client.wait_for(lambda: "abort" in client.events_of(test_id), 5.0, "the abort event")
    client.wait_for(lambda: any(st.message.startswith("shaker released") for st in client.statuses("plant_sim",
                                                                                                   t_abort + 0.2)),
                    10.0, "the plant released")
    verdict = client.wait_verdict(test_id, 30.0)
    assert verdict["verdict"] == "UNKNOWN" and "aborted" in verdict["reason"]
