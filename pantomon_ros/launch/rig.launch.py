"""The pantomon rig: exciter, phase_space, health_judge and (simulated rig) plant_sim.

    ros2 launch pantomon_ros rig.launch.py                     # simulated rig, on the plant's /clock
    ros2 launch pantomon_ros rig.launch.py simulated:=false    # real rig: shaker driver and sensors elsewhere
    ros2 launch pantomon_ros rig.launch.py fault:=dashpot_leak=0.9 time_scale:=5.0 domain_id:=42

DDS: the simulated rig keeps discovery on this host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, launch argument
``localhost_only``) in the domain ``domain_id`` (default: the environment's ROS_DOMAIN_ID, else 0), so two rigs or
test runs on one machine never cross-talk. Parameters come from the YAML files in share/pantomon_ros/config/.
"""

import os
from typing import Any

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.condition import Condition
from launch.conditions import IfCondition
from launch.substitutions import EnvironmentVariable, LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    config = os.path.join(get_package_share_directory("pantomon_ros"), "config")
    simulated = LaunchConfiguration("simulated")
    sim = PythonExpression(["'", simulated, "' == 'true'"])
    faults = PythonExpression(["['", LaunchConfiguration("fault"), "']"])
    # the simulated plant honours the commands' stamps: send them ahead, start the motion a little later
    sim_exciter = {"use_sim_time": sim,
                   "command_lead_s": PythonExpression(["0.3 if '", simulated, "' == 'true' else 0.0"]),
                   "start_margin_s": PythonExpression(["1.0 if '", simulated, "' == 'true' else 0.0"])}

    def node(executable: str, extra: list[Any] | None = None, condition: Condition | None = None) -> Node:
        # each node in an SROS2 enclave of its own (used only with ROS_SECURITY_ENABLE=true; see the README)
        return Node(package="pantomon_ros", executable=executable, name=executable, output="screen",
                    parameters=[os.path.join(config, f"{executable}.yaml"), *(extra or [])],
                    ros_arguments=["--enclave", f"/pantomon/{executable}"], condition=condition)

    return LaunchDescription([
        DeclareLaunchArgument("simulated", default_value="true",
                              description="true: simulated plant (plant_sim, publishing /clock); "
                                          "false: real rig, the plant left out"),
        DeclareLaunchArgument("fault", default_value="", description="simulated fault KIND=SEVERITY"),
        DeclareLaunchArgument("time_scale", default_value="1.0", description="simulated seconds per second"),
        DeclareLaunchArgument("domain_id", default_value=EnvironmentVariable("ROS_DOMAIN_ID", default_value="0"),
                              description="ROS_DOMAIN_ID of the rig's nodes"),
        DeclareLaunchArgument("localhost_only", default_value=simulated,
                              description="keep DDS discovery on this host (default: true for the simulated rig)"),
        SetEnvironmentVariable("ROS_DOMAIN_ID", LaunchConfiguration("domain_id")),
        SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST",
                               condition=IfCondition(LaunchConfiguration("localhost_only"))),
        node("plant_sim", [{"publish_clock": True, "time_scale": LaunchConfiguration("time_scale"),
                            "faults": faults}], condition=IfCondition(simulated)),
        node("exciter", [sim_exciter]),
        node("phase_space", [{"use_sim_time": sim}]),
        node("health_judge", [{"use_sim_time": sim}]),
    ])
