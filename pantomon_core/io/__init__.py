"""Data in and out.

Topic names, rosbag2 bags, accelerometer records on the wire, JSON messages and their schemas, test events, and
the checks a recording passes before it is judged.
"""
