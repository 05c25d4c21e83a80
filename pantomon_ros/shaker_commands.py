"""The shaker command message the exciter sends: std_msgs/Float64MultiArray ``[mode, position, velocity, effort]``,
a ros2_control MultiInterfaceForwardCommandController's input, its layout saying when it applies
(:mod:`pantomon_core.rig.commands`)."""

from __future__ import annotations

from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from pantomon_core.rig.commands import command_dims
from pantomon_core.rig.shaker import ShakerCommand


def command_message(cmd: ShakerCommand, stamp_ns: int | None = None) -> Float64MultiArray:
    """``cmd`` stamped with the instant it applies (ns, ROS time), or unstamped (``None``: applied on receipt)."""
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=lb, size=s, stride=st) for lb, s, st in command_dims(stamp_ns)]
    msg.data = cmd.as_array()
    return msg
