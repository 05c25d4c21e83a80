"""ROS 2 Jazzy nodes over pantomon_core (each a translator: parameters, publishers, subscriptions, forwarding
to core objects), their rclpy plumbing, and the graph description the launch file and the tests start.

Importing this package does not import rclpy.
"""
