"""The ROS-free core of pantomon: the 2-DOF pantograph model, its faults, the simulated rig and bag I/O.

Nothing here imports rclpy or a ROS message package (tests/test_core_isolation.py checks it).
"""
