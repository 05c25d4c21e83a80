"""A node started with SROS2 enabled (docs/live-graph.md, "Security on the rig") whose keystore or enclave is
missing refuses to start with one line naming what is missing and what to do, exit code 2 (pantomon_ros.runtime),
never rclpy's traceback."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

pytestmark = pytest.mark.ros


def _start(node: str, keystore: Path, *ros_args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, ROS_SECURITY_ENABLE="true", ROS_SECURITY_STRATEGY="Enforce",
               ROS_SECURITY_KEYSTORE=str(keystore), ROS_DOMAIN_ID=str(1 + os.getpid() % 200))
    return subprocess.run([sys.executable, "-m", f"pantomon_ros.{node}", *ros_args], capture_output=True, text=True,
                          timeout=60, env=env, check=False)


@pytest.mark.parametrize(("node", "enclaves", "missing"), [
    ("phase_space", False, "enclaves' does not exist"),  # a keystore without enclaves, the default enclave
    ("exciter", True, "enclaves/pantomon/exciter' does not exist"),  # the launch file's enclave, not created
])
def test_a_node_whose_enclave_is_missing_refuses_in_one_line(tmp_path: Path, node: str, enclaves: bool,
                                                              missing: str) -> None:
    if enclaves:
        (tmp_path / "enclaves").mkdir()
    proc = _start(node, tmp_path, *(["--ros-args", "--enclave", f"/pantomon/{node}"] if enclaves else []))
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    line = lines[0]
    assert line.startswith(f"{node}: error: cannot start ROS 2: SECURITY ERROR: directory '{tmp_path}/")
    assert missing in line
    assert "ROS_SECURITY_STRATEGY=Enforce" in line and f"ROS_SECURITY_KEYSTORE={tmp_path}" in line
    assert "ros2 security create_enclave" in line
    assert ".c:" not in line  # not the C source's place
