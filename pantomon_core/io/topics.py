"""Topic names and frame ids shared by the nodes, the bags and the offline analysis."""

FRAME_ACCEL_TOPIC = "/pantograph/accel/frame"
HEAD_ACCEL_TOPIC = "/pantograph/accel/head"
SHAKER_COMMAND_TOPIC = "/shaker_controller/commands"
TEST_EVENTS_TOPIC = "/pantomon/test_events"
PHASE_TOPIC = "/pantomon/phase"
VERDICT_TOPIC = "/pantomon/verdict"
DIAGNOSTICS_TOPIC = "/diagnostics"

FRAME_ACCEL_FRAME_ID = "pantograph_frame_accel"
HEAD_ACCEL_FRAME_ID = "pantograph_head_accel"

SHAKER_COMMAND_LAYOUT = ("mode", "position", "velocity", "effort")
"""Interfaces of the shaker's MultiInterfaceForwardCommandController, in command-array order.
``mode`` is a :class:`~pantomon_core.rig.shaker.ShakerMode` value (0 released, 1 position, 2 force)."""
