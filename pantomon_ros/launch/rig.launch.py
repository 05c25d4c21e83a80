"""The pantomon rig: exciter, phase_space, health_judge and (simulated rig) plant_sim.

    ros2 launch pantomon_ros rig.launch.py                     # simulated rig, on the plant's /clock
    ros2 launch pantomon_ros rig.launch.py simulated:=false    # real rig: shaker driver and sensors elsewhere
    ros2 launch pantomon_ros rig.launch.py fault:=dashpot_leak=0.9 time_scale:=5.0 domain_id:=42
    ros2 launch pantomon_ros rig.launch.py arm_exciter:=false      # the exciter waits unconfigured for an operator

The graph is described once, in pantomon_ros.graph.description (the nodes, share/pantomon_ros/config/rig.yaml, and
what these arguments set on each): `pantomon demo` and the tests start the same description. DDS: the simulated rig
keeps discovery on this host (``localhost_only``) in the domain ``domain_id`` (default: the environment's
ROS_DOMAIN_ID, else 0), so two rigs or test runs on one machine never cross-talk. Each node runs in an SROS2
enclave of its own, /pantomon/<node>, used when security is enabled. The exciter is a managed node (a launch_ros
LifecycleNode): with ``arm_exciter`` the launch requests its transitions (description.ARMING: configure once its
process has started, then activate once it is inactive), through launch_ros's lifecycle events.
"""

import itertools
import os
from typing import Any

from launch import Action, LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    OpaqueFunction,
    RegisterEventHandler,
    SetEnvironmentVariable,
)
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessStart
from launch.events import matches_action
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from lifecycle_msgs.msg import Transition

from pantomon_core.live.heap import single_threaded_blas
from pantomon_ros.graph.dds import fastdds_env
from pantomon_ros.graph.description import LAUNCH_ARGUMENTS, PACKAGE, describe, graph_args

# a transition's id, and the transitional state it passes through to the state it ends in
_TRANSITIONS = {"configure": (Transition.TRANSITION_CONFIGURE, "configuring", "inactive"),
                "activate": (Transition.TRANSITION_ACTIVATE, "activating", "active")}


def _arming(node: LifecycleNode, transitions: tuple[str, ...]) -> list[Action]:
    """The first transition requested when the node's process has started, each next one (once) when the one
    before it has ended in its state."""
    def request(transition: str) -> EmitEvent:
        return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(node),
                                           transition_id=_TRANSITIONS[transition][0]))

    if not transitions:
        return []
    handlers = [RegisterEventHandler(OnProcessStart(target_action=node, on_start=[request(transitions[0])]))]
    for before, transition in itertools.pairwise(transitions):
        _, passing, ending = _TRANSITIONS[before]
        handlers.append(RegisterEventHandler(OnStateTransition(
            target_lifecycle_node=node, start_state=passing, goal_state=ending, entities=[request(transition)],
            handle_once=True)))
    return handlers


def _nodes(context: Any) -> list[Action]:
    args = graph_args({name: LaunchConfiguration(name).perform(context) for name in LAUNCH_ARGUMENTS})
    localhost = LaunchConfiguration("localhost_only").perform(context).strip().lower() == "true"
    # pantomon's Fast DDS profile (a large shared-memory port queue; loopback only on a single host), unless the
    # environment names one; numpy's BLAS single-threaded (its spinning threads would take the nodes' cores)
    env = {k: v for k, v in single_threaded_blas(fastdds_env(dict(os.environ), localhost)).items()
           if os.environ.get(k) != v}
    actions: list[Action] = []
    for n in describe(args):
        common: dict[str, Any] = {
            "package": PACKAGE, "executable": n.spec.executable, "name": n.spec.name, "output": "screen",
            "parameters": [str(n.params_file), n.parameters], "ros_arguments": ["--enclave", n.spec.enclave],
            "additional_env": env}
        if n.spec.managed:
            node = LifecycleNode(namespace="", **common)
            actions += [node, *_arming(node, n.transitions)]
        else:
            actions.append(Node(**common))
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        *[DeclareLaunchArgument(name, default_value=default, description=text)
          for name, (default, text) in LAUNCH_ARGUMENTS.items()],
        DeclareLaunchArgument("domain_id", default_value=EnvironmentVariable("ROS_DOMAIN_ID", default_value="0"),
                              description="ROS_DOMAIN_ID of the rig's nodes"),
        DeclareLaunchArgument("localhost_only", default_value=LaunchConfiguration("simulated"),
                              description="keep DDS discovery on this host (default: true for the simulated rig)"),
        SetEnvironmentVariable("ROS_DOMAIN_ID", LaunchConfiguration("domain_id")),
        SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST",
                               condition=IfCondition(LaunchConfiguration("localhost_only"))),
        OpaqueFunction(function=_nodes),
    ])
