"""The pantomon rig: exciter, phase_space, health_judge and (simulated rig) plant_sim.

    ros2 launch pantomon_ros rig.launch.py                     # simulated rig, on the plant's /clock
    ros2 launch pantomon_ros rig.launch.py simulated:=false    # real rig: shaker driver and sensors elsewhere
    ros2 launch pantomon_ros rig.launch.py fault:=dashpot_leak=0.9 time_scale:=5.0 domain_id:=42

The graph is described once, in pantomon_ros.graph.description (the nodes, share/pantomon_ros/config/rig.yaml, and
what these arguments set on each): `pantomon demo` and the tests start the same description. DDS: the simulated rig
keeps discovery on this host (``localhost_only``) in the domain ``domain_id`` (default: the environment's
ROS_DOMAIN_ID, else 0), so two rigs or test runs on one machine never cross-talk. Each node runs in an SROS2
enclave of its own, /pantomon/<node>, used when security is enabled.
"""

import os
from typing import Any

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import Node

from pantomon_core.live.heap import single_threaded_blas
from pantomon_ros.graph.dds import fastdds_env
from pantomon_ros.graph.description import LAUNCH_ARGUMENTS, PACKAGE, describe, graph_args


def _nodes(context: Any) -> list[Node]:
    args = graph_args({name: LaunchConfiguration(name).perform(context) for name in LAUNCH_ARGUMENTS})
    localhost = LaunchConfiguration("localhost_only").perform(context).strip().lower() == "true"
    # pantomon's Fast DDS profile (a large shared-memory port queue; loopback only on a single host), unless the
    # environment names one; numpy's BLAS single-threaded (its spinning threads would take the nodes' cores)
    env = {k: v for k, v in single_threaded_blas(fastdds_env(dict(os.environ), localhost)).items()
           if os.environ.get(k) != v}
    return [Node(package=PACKAGE, executable=n.spec.executable, name=n.spec.name, output="screen",
                 parameters=[str(n.params_file), n.parameters], ros_arguments=["--enclave", n.spec.enclave],
                 additional_env=env)
            for n in describe(args)]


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
