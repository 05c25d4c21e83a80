# The rig's node graph: what it sets differently from each node's defaults. Every parameter, its default, unit and
# range: `ros2 param describe /<node> <name>` (or pantomon_ros/parameters.py). What depends on the launch arguments
# (the simulated plant's clock and faults, use_sim_time, the exciter's command lead) is set by the launch file.
#   ros2 launch pantomon_ros rig.launch.py
#   ros2 run pantomon_ros exciter --ros-args --params-file $(ros2 pkg prefix pantomon_ros)/share/pantomon_ros/config/rig.yaml
phase_space:
  ros__parameters:
    auto_detect: false        # the exciter's test events cut the tests (auto-detection is for a driver alone)
health_judge:
  ros__parameters:
    auto_detect: false
