"""The QoS profiles of the graph's topics, each defined once."""

from __future__ import annotations

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)


def profile(depth: int, reliable: bool, transient_local: bool) -> QoSProfile:
    """Keep-last ``depth``, reliable or best effort, transient-local or volatile."""
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,  # type: ignore[no-untyped-call]
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if transient_local else DurabilityPolicy.VOLATILE)


LATCHED = profile(1, True, True)
"""Latched (transient-local): a late subscriber gets the last message (phase, verdict)."""

EVENTS = profile(50, True, True)
"""Test events: reliable, and the last few kept for late joiners (a test's start is never missed)."""

COMMANDS = profile(1000, True, False)
"""Shaker commands: reliable, deep (the exciter sends ``command_lead_s`` of commands at once when it catches up)."""

DIAGNOSTICS = profile(100, True, False)
"""``/diagnostics``: reliable, volatile."""


def sensor(depth: int, reliable: bool = False) -> QoSProfile:
    """``qos_profile_sensor_data`` (best effort, volatile) with a deeper queue: the plant publishes samples
    in bursts of a block, and the stock depth of 5 would drop some of a burst at the subscriber.

    With ``reliable`` the same, reliable: a publisher offering it still matches best-effort subscribers (what
    any tool subscribes with), and a subscriber requesting it has every sample the middleware could not deliver
    at once sent again (up to the publisher's depth) instead of lost; but it matches only reliable publishers,
    so a node requests it only from a publisher known to offer it (the simulated plant, the batched stream).
    Keep-last in both: a publisher never blocks on a slow subscriber."""
    return QoSProfile(depth=depth,  # type: ignore[no-untyped-call]
                      reliability=ReliabilityPolicy.RELIABLE if reliable else qos_profile_sensor_data.reliability,
                      durability=qos_profile_sensor_data.durability, history=qos_profile_sensor_data.history)
