"""The pantomon rig: exciter, phase_space, health_judge and (simulated rig) plant_sim.

    ros2 launch pantomon_ros rig.launch.py                     # simulated rig, on the plant's /clock
    ros2 launch pantomon_ros rig.launch.py simulated:=false    # real rig: shaker driver and sensors elsewhere
    ros2 launch pantomon_ros rig.launch.py fault:=dashpot_leak=0.9 time_scale:=5.0

Parameters come from the YAML files in share/pantomon_ros/config/.
"""

import os
from typing import Any

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.condition import Condition
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    config = os.path.join(get_package_share_directory("pantomon_ros"), "config")
    simulated = LaunchConfiguration("simulated")
    sim_time = {"use_sim_time": PythonExpression(["'", simulated, "' == 'true'"])}
    faults = PythonExpression(["['", LaunchConfiguration("fault"), "']"])

    def node(executable: str, extra: list[Any] | None = None, condition: Condition | None = None) -> Node:
        return Node(package="pantomon_ros", executable=executable, name=executable, output="screen",
                    parameters=[os.path.join(config, f"{executable}.yaml"), *(extra or [])],
                    condition=condition)

    return LaunchDescription([
        DeclareLaunchArgument("simulated", default_value="true",
                              description="true: simulated plant (plant_sim, publishing /clock); "
                                          "false: real rig, the plant left out"),
        DeclareLaunchArgument("fault", default_value="", description="simulated fault KIND=SEVERITY"),
        DeclareLaunchArgument("time_scale", default_value="1.0", description="simulated seconds per second"),
        node("plant_sim", [{"publish_clock": True, "time_scale": LaunchConfiguration("time_scale"),
                            "faults": faults}], condition=IfCondition(simulated)),
        node("exciter", [sim_time]),
        node("phase_space", [sim_time]),
        node("health_judge", [sim_time]),
    ])
