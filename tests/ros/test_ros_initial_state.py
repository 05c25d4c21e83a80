"""The paper's test on the live graph: the simulated plant's head holder keeps the pan head at its equilibrium
(``head_offset`` 0) while the shaker holds the frame, the exciter's release test names the same, and the judge gets
the verdict right from that initial state, which the test events and the test's bag carry.

A short run (2 s approach, 2 s hold, 30 s of response, enough for a 90 % leak to settle; 200 Hz with 0.02 m/s^2
of sensor noise, at up to 4x real time, the batched stream): seconds per test. Every process runs in its own session
and is ended by signalling its group.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy")

from pantomon_ros.graph.client import RigClient
from pantomon_ros.graph.processes import Rig, RigConfig

RunningRig = Callable[..., AbstractContextManager[tuple[Rig, RigClient]]]  # the fixture of tests/ros/conftest.py
Judged = Callable[[RigClient, float], tuple[str, dict[str, Any]]]  # the fixture of tests/ros/conftest.py

pytestmark = pytest.mark.ros

TEST_S = 90.0
X0 = 0.02


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory, running_rig: RunningRig) -> Iterator[tuple[Rig, RigClient, Any]]:
    from pantomon_core.io.recorder import Recorder

    tmp = tmp_path_factory.mktemp("paper")
    config = RigConfig(rate_hz=200.0, time_scale=4.0, stream="batch", approach_s=2.0, hold_s=2.0, duration_s=30.0,
                       early_decision=False,
                       extra={"plant_sim": {"head_offset": 0.0, "sensor.noise_std_mps2": 0.02},
                              "exciter": {"excitation.options": ["head_offset=0"]}})
    recorder = Recorder(tmp / "bags", split_per_test=True, linger_s=600.0)
    try:
        with running_rig(config, tmp, recorder=recorder) as (r, client):  # a domain id free on this host
            yield r, client, recorder
    finally:
        recorder.close()


def test_the_papers_test_live_from_the_head_holder(rig: tuple[Rig, RigClient, Any], judged: Judged) -> None:
    from pantomon_core.io.bag import read_bag
    from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC

    _, client, recorder = rig
    test_id, verdict = judged(client, TEST_S)
    assert verdict["verdict"] == "HEALTHY", verdict["reason"]
    test = verdict["analysis"]["test"]
    # judged from the paper's state: the frame at the preload, the head at its equilibrium (0.02 m/s^2 of noise at
    # 200 Hz: the displacements within 1 % of the preload, the plan's fused)
    start = next(e for e in client.events if e["test_id"] == test_id and e["event"] == "start")
    np.testing.assert_allclose(test["initial_displacement_m"], (X0, 0.0), atol=1e-2 * X0,
                               err_msg=f"{test}, {start}, {verdict['analysis']['identification']}")
    assert test["initial_state_prior"] == "fused"
    # the paper's first frame pair (19.4 mm; the rig's test swings 8.6 mm: the head follows the frame there)
    assert verdict["analysis"]["dofs"]["frame"]["pair_distances_m"][0] == pytest.approx(0.019367, rel=0.02)
    # the start event carries the initial state, and so does the test's bag
    assert start["excitation"]["kind"] == "release" and start["excitation"]["head_offset"] == 0.0
    assert start["excitation"]["amplitude_m"] == pytest.approx(X0)
    client.wait_for(lambda: recorder.current_test != test_id, 10.0, "the test's bag to close")
    bag = next(b.path for b in recorder.bags if b.test_id == test_id)
    recorded = [e for e in read_bag(bag, [FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC]).events
                if e["test_id"] == test_id and e["event"] == "start"]
    assert recorded == [start]

    # the same state with a 90 % dashpot leak: found, from the same initial state
    client.set_faults(["dashpot_leak=0.9"])
    try:
        _, leak = judged(client, TEST_S)
    finally:
        client.set_faults([])
    assert leak["verdict"] == "FAULTY", leak["reason"]
    assert leak["fault"]["type"] == "dashpot_leak"
    assert leak["fault"]["severity"] == pytest.approx(0.9, abs=max(0.05, leak["fault"]["uncertainty"]))
    np.testing.assert_allclose(leak["analysis"]["test"]["initial_displacement_m"], (X0, 0.0), atol=1e-2 * X0)
