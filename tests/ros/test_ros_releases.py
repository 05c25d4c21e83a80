"""A test of two releases on the live graph: the exciter configured with ``excitation.releases`` runs both (each
approached from rest, held, released), numbers its release events, and the judge judges them together, live as
``pantomon analyse`` judges the test's bag.

A short run (2 s approach, 1 s hold, 12 s settle, 15 s after the last release; 200 Hz with 0.02 m/s^2 of sensor
noise, at up to 4x real time, the batched stream). Every process runs in its own session and is ended by signalling
its group.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from typing import Any

import pytest

pytest.importorskip("rclpy")

from pantomon_ros.graph.client import RigClient
from pantomon_ros.graph.processes import Rig, RigConfig

RunningRig = Callable[..., AbstractContextManager[tuple[Rig, RigClient]]]  # the fixture of tests/ros/conftest.py
Judged = Callable[[RigClient, float], tuple[str, dict[str, Any]]]  # the fixture of tests/ros/conftest.py

pytestmark = pytest.mark.ros

TEST_S = 120.0


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory, running_rig: RunningRig) -> Iterator[tuple[Rig, RigClient, Any]]:
    from pantomon_core.io.recorder import Recorder

    tmp = tmp_path_factory.mktemp("releases")
    config = RigConfig(rate_hz=200.0, time_scale=4.0, stream="batch", approach_s=2.0, hold_s=1.0, duration_s=15.0,
                       extra={"plant_sim": {"sensor.noise_std_mps2": 0.02},
                              "exciter": {"excitation.releases": 2, "excitation.settle_s": 12.0}})
    recorder = Recorder(tmp / "bags", split_per_test=True, linger_s=600.0)
    try:
        with running_rig(config, tmp, recorder=recorder) as (r, client):  # a domain id free on this host
            yield r, client, recorder
    finally:
        recorder.close()


def test_two_releases_live_numbered_and_judged_together(rig: tuple[Rig, RigClient, Any], judged: Judged) -> None:
    from pantomon_core.method.pipeline import analyse_bag

    _, client, recorder = rig
    test_id, verdict = judged(client, TEST_S)
    releases = [e for e in client.events if e["test_id"] == test_id and e["event"] == "release"]
    assert [e.get("release") for e in releases] == [1, 2]
    assert releases[1]["stamp_s"] - releases[0]["stamp_s"] == pytest.approx(2.0 + 1.0 + 12.0, abs=1e-6)
    start = next(e for e in client.events if e["test_id"] == test_id and e["event"] == "start")
    assert start["excitation"]["releases"] == 2 and start["excitation"]["settle_s"] == 12.0
    assert verdict["verdict"] == "HEALTHY", verdict["reason"]
    analysis = verdict["analysis"]
    assert analysis["identification"]["releases"] == 2 and all(r["used"] for r in analysis["releases"])
    assert "2 of 2 releases judged together" in verdict["reason"]
    assert verdict["threshold"]["check"] in ("c_p", "k_p", "k_s", "m_s")
    firm = client.firm_verdict_of(test_id)
    if firm is not None:  # a judge that kept up: healthy is firm in the last release only
        assert firm["verdict"] == "HEALTHY" and firm["decided_release"] == 2
    # the test's bag, judged offline: the same verdict
    client.wait_for(lambda: recorder.current_test != test_id, 10.0, "the test's bag to close")
    bag = next(b.path for b in recorder.bags if b.test_id == test_id)
    offline = analyse_bag(bag).as_dict()
    assert offline["verdict"] == verdict["verdict"]
    assert offline["identification"]["params"] == analysis["identification"]["params"]
    assert offline["decided_after_s"] == verdict["decided_after_s"]
