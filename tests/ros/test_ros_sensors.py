"""The live graph with accelerometers as two drivers give them: each on a clock of its own, at its own rate, stamped
with jitter and a delay, one mounted with its x axis up, both published best effort (sensor-data QoS) as
per-sample ``sensor_msgs/Imu``; the nodes told each sensor's mount and delay. A healthy and a leaking test are judged
right live, and `pantomon analyse` judges their bags the same, to the reason.

The plant: the frame at 500 Hz, its clock 200 ppm fast, 0.3 ms after the rig's start, 50 us of stamp jitter; the
head at 400 Hz, 150 ppm slow, 20 us of jitter, 2 ms late, mounted +x. 0.02 m/s^2 of noise, up to 4x real time; a
short test (2 s approach, 2 s hold, 30 s of response). The recorder takes the batched stream (reliable: nothing
lost by a pytest process starved of CPU). Every process runs in its own session and is ended by signalling its
group.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("rclpy")

from pantomon_ros.graph.client import RigClient
from pantomon_ros.graph.processes import Rig, RigConfig

Judged = Callable[[RigClient, float], tuple[str, dict[str, Any]]]  # the fixture of tests/ros/conftest.py

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[2]
TEST_S = 90.0
HEAD = {"head_sensor.mount": "+x", "head_sensor.delay_s": 0.002}
PLANT = {"sensor.noise_std_mps2": 0.02,
         "frame_sensor.clock_ppm": 200.0, "frame_sensor.offset_s": 3e-4, "frame_sensor.jitter_s": 50e-6,
         "head_sensor.rate_hz": 400.0, "head_sensor.clock_ppm": -150.0, "head_sensor.jitter_s": 20e-6,
         "head_sensor.delay_s": 0.002, "head_sensor.mount": "+x",
         "frame_sensor.best_effort": True, "head_sensor.best_effort": True}


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Rig, RigClient, Any]]:
    from pantomon_core.io.recorder import Recorder

    tmp = tmp_path_factory.mktemp("sensors")
    config = RigConfig(rate_hz=500.0, time_scale=4.0, stream="imu", also_batch=True, approach_s=2.0, hold_s=2.0,
                       duration_s=30.0, early_decision=False,
                       extra={"plant_sim": PLANT, "exciter": {"sensor_reliable": False},
                              "phase_space": {"sensor_reliable": False, **HEAD},
                              "health_judge": {"sensor_reliable": False, **HEAD}})
    r = Rig(config, log_dir=tmp / "logs")  # a domain id free on this host
    recorder = Recorder(tmp / "bags", split_per_test=True, linger_s=600.0)
    client: RigClient | None = None
    try:
        r.start_all()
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


def _offline(bag: Path, *options: str) -> dict[str, Any]:
    out = subprocess.run([sys.executable, "-m", "pantomon_cli.main", "analyse", "--json", *options, str(bag)],
                         capture_output=True, text=True, timeout=300, cwd=REPO)
    assert out.returncode == 0, out.stderr
    result: dict[str, Any] = json.loads(out.stdout.splitlines()[-1])
    return result


@pytest.mark.parametrize(("fault", "verdict"), [(None, "HEALTHY"), ("dashpot_leak=0.7", "FAULTY")])
def test_two_drivers_judged_right_live_and_from_their_bags(rig: tuple[Rig, RigClient, Any], fault: str | None,
                                                          verdict: str, judged: Judged) -> None:
    _, client, recorder = rig
    if fault:
        client.set_faults([fault])
    try:
        test_id, live = judged(client, TEST_S)
    finally:
        if fault:
            client.set_faults([])
    assert live["verdict"] == verdict, live["reason"]
    if fault:
        assert live["fault"]["type"] == "dashpot_leak"
        assert live["fault"]["severity"] == pytest.approx(0.7, abs=max(0.05, live["fault"]["uncertainty"]))
    sensors = live["analysis"]["sensors"]
    assert sensors["pairing"] == "resampled" and sensors["time_base"] == "head"
    assert sensors["head"]["mount"] == "+x" and sensors["head"]["delay_s"] == 0.002
    assert sensors["frame"]["rate_hz"] == pytest.approx(500.0 * (1 + 200e-6), rel=2e-6)
    assert sensors["head"]["rate_hz"] == pytest.approx(400.0 * (1 - 150e-6), rel=2e-6)
    assert sensors["frame"]["jitter_s"] <= 52e-6 and sensors["head"]["jitter_s"] <= 22e-6
    # the phase-space node took the same streams
    phase = client.wait_for(lambda: next((p for p in client.phase if p["test_id"] == test_id), None), 10.0,
                            "the phase message")
    assert phase["status"] == "final", phase.get("reason")
    # (the sample rate of stamps in float seconds of ROS time: 0.24 us apart at 1.8e9 s, 100 ppm of 2.5 ms)
    assert phase["rate_hz"] == live["analysis"]["test"]["rate_hz"] == pytest.approx(400.0, rel=2e-4)
    # the test's bag, judged offline: told the head's mount and delay, the same judgement; not told, refused
    client.wait_for(lambda: recorder.current_test != test_id, 10.0, "the test's bag to close")
    bag = next(b.path for b in recorder.bags if b.test_id == test_id)
    offline = _offline(bag, "--head-mount", "+x", "--head-delay", "0.002")
    assert (offline["verdict"], offline["reason"]) == (live["verdict"], live["reason"])
    assert offline["identification"]["params"] == live["analysis"]["identification"]["params"]
    unsaid = _offline(bag)
    assert unsaid["verdict"] == "UNKNOWN" and "--head-mount +x" in unsaid["reason"]
