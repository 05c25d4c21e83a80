"""The live judge's fleet store, end to end: the graph's ``unit_id`` and ``fleet_db`` arguments, the judge
recording each final verdict, and ``pantomon history`` reading what it recorded.

One short test (12 s of response after a 3 s approach and a 2 s hold, 200 Hz, up to 4x real time) on the batched
stream; every process in its own session, ended by signalling its group.
"""

from __future__ import annotations

import contextlib
import io
import json
from collections.abc import Callable
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("rclpy")

from pantomon_cli.main import main
from pantomon_ros.graph.client import RigClient
from pantomon_ros.graph.processes import Rig, RigConfig

RunningRig = Callable[..., AbstractContextManager[tuple[Rig, RigClient]]]  # the fixture of tests/ros/conftest.py
Judged = Callable[[RigClient, float], tuple[str, dict[str, Any]]]  # the fixture of tests/ros/conftest.py

pytestmark = pytest.mark.ros

TEST_S = 90.0
UNIT = "PX-LIVE-1"


def history(*argv: str) -> tuple[int, str]:
    """``pantomon history`` in this process: its exit code and output (no capsys: the ROS client's executor needs
    the real stderr)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["history", *argv])
    return code, out.getvalue()


def test_pantomon_history_lists_the_tests_the_live_judge_recorded(tmp_path: Path, running_rig: RunningRig,
                                                                  judged: Judged) -> None:
    db = tmp_path / "fleet.db"
    config = RigConfig(rate_hz=200.0, time_scale=4.0, stream="batch", approach_s=3.0, hold_s=2.0, duration_s=12.0,
                       early_decision=False, fleet_db=str(db), unit_id=UNIT,
                       extra={"plant_sim": {"sensor.noise_std_mps2": 0.01, "test_variation": 0.003,
                                            "variation_seed": 7}})
    assert config.node_params("health_judge")["fleet_db"] == str(db)
    assert config.node_params("exciter")["unit_id"] == UNIT
    with running_rig(config, tmp_path) as (_, client):
        verdicts = [judged(client, TEST_S) for _ in range(2)]
    assert [v["unit_id"] for _, v in verdicts] == [UNIT, UNIT]
    code, out = history(UNIT, "--db", str(db), "--json")
    assert code == 0
    tests = json.loads(out)
    assert [(t["test_id"], t["verdict"]) for t in tests] == [(tid, v["verdict"]) for tid, v in verdicts]
    assert all(t["unit_id"] == UNIT and t["source"] == "live:/health_judge" for t in tests)
    assert [t["time_s"] for t in tests] == sorted(t["time_s"] for t in tests)
    healthy = [t for t in tests if t["verdict"] == "HEALTHY"]
    assert healthy, "the simulated unit is healthy"
    assert all({"c_p", "k_p", "k_s", "m_s"} <= set(t["params"]) & set(t["sigmas"]) for t in healthy)
    # the table too
    code, out = history(UNIT, "--db", str(db))
    assert code == 0
    assert all(tid in out for tid, _ in verdicts)
