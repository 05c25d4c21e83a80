"""The ``pantomon`` command: everything a user does on the rig computer without the ``ros2`` tool.

The offline verbs (``modal``, ``simulate``, ``analyse``, ``baseline``, ``report``) need only pantomon_core;
the live ones (``record``, ``demo``) import pantomon_ros, and so rclpy, when they run.
"""
