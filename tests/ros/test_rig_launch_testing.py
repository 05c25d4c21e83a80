"""``rig.launch.py`` tested the ROS way: a launch_testing test (pytest collects it through launch_testing's plugin;
``launch_test tests/ros/test_rig_launch_testing.py`` runs it alone), on a real rig's graph (``simulated:=false``: no
plant), with the exciter armed by the launch file's lifecycle events.

The launch's own transition events are recorded as launch_ros emits them, and the nodes' output read as the launch
system collects it; after the shutdown every process must have exited cleanly.
"""

from __future__ import annotations

import sys
import time
import unittest
from pathlib import Path
from typing import Any

import pytest

# `launch_test tests/ros/test_rig_launch_testing.py` loads this file by its path, without pytest's pythonpath
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from ros2_tools import free_domain, unavailable

try:
    import launch_testing
    import launch_testing.actions
    import launch_testing.asserts
    from launch import LaunchContext, LaunchDescription
    from launch.actions import (
        GroupAction,
        IncludeLaunchDescription,
        OpaqueFunction,
        RegisterEventHandler,
        SetEnvironmentVariable,
    )
    from launch.event_handler import EventHandler
    from launch.launch_description_sources import PythonLaunchDescriptionSource
    from launch_ros.events.lifecycle import StateTransition
except ImportError as exc:
    unavailable(f"{exc.name} is not installed (Jazzy's launch, launch_ros and launch_testing)", module=True)

from pantomon_ros.graph.dds import DomainLock

LAUNCH_FILE = Path(sys.prefix, "share", "pantomon_ros", "launch", "rig.launch.py")
ARMED = [("unconfigured", "configuring"), ("configuring", "inactive"), ("inactive", "activating"),
         ("activating", "active")]


@pytest.mark.launch_test
@pytest.mark.ros
def generate_test_description() -> tuple[Any, dict[str, Any]]:
    domain, passed = free_domain()
    print(f"the graph's domain: {domain.domain_id}")
    transitions: list[tuple[str, str]] = []

    def record(context: LaunchContext) -> None:
        event = context.locals.event
        transitions.append((event.start_state, event.goal_state))

    rig = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(str(LAUNCH_FILE)),
        launch_arguments={"simulated": "false", "localhost_only": "true", "domain_id": str(domain.domain_id)}.items())
    return LaunchDescription([
        RegisterEventHandler(EventHandler(matcher=lambda event: isinstance(event, StateTransition),
                                          entities=[OpaqueFunction(function=record)])),
        # scoped: the launch's environment (the domain, the ament prefix) is this process's only while it runs
        GroupAction([SetEnvironmentVariable("AMENT_PREFIX_PATH", sys.prefix), rig], scoped=True),
        launch_testing.actions.ReadyToTest(),
    ]), {"transitions": transitions, "domains": [domain, *passed]}


class TestTheLaunchedRealRig(unittest.TestCase):
    def test_the_launch_configures_then_activates_the_exciter(self, proc_output: Any,
                                                             transitions: list[tuple[str, str]]) -> None:
        proc_output.assertWaitFor("[exciter]: active: the shaker is armed", timeout=60.0)
        deadline = time.monotonic() + 10.0
        while len(transitions) < len(ARMED) and time.monotonic() < deadline:
            time.sleep(0.1)
        self.assertEqual(transitions, ARMED)

    def test_the_nodes_of_a_real_rig(self, proc_output: Any, proc_info: Any) -> None:
        for node in ("phase_space", "health_judge"):
            proc_output.assertWaitFor(f"[{node}]: ready", timeout=60.0)
        names = sorted(name.rsplit("-", 1)[0] for name in proc_info.process_names())
        self.assertEqual(names, ["exciter", "health_judge", "phase_space"])


@launch_testing.post_shutdown_test()
class TestTheShutdown(unittest.TestCase):
    def test_every_node_exits_cleanly(self, proc_info: Any, proc_output: Any, domains: list[DomainLock]) -> None:
        for lock in domains:
            lock.release()
        launch_testing.asserts.assertExitCodes(proc_info)
        for process in proc_output.processes():
            text = "".join(line.text.decode(errors="replace") for line in proc_output[process])
            self.assertNotIn("Traceback", text)
