"""ROS 2 Jazzy wrappers over pantomon_core, and the ``pantomon`` command line.

Importing this package does not import rclpy: the offline verbs work without ROS.
"""

__version__ = "0.1.0"
