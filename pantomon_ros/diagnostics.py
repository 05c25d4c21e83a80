"""``/diagnostics`` entries (``diagnostic_msgs/DiagnosticArray``) of the nodes: how each judges its own state,
as ``ros2 topic echo /diagnostics``, rqt_robot_monitor and the rig client read it."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from typing import Any, assert_never

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from pantomon_core.method.verdict import Verdict
from pantomon_ros.accel_input import AccelInput

HARDWARE_ID = "pantograph"
MESSAGE_CHARS = 500


def level_of(verdict: Verdict) -> bytes:
    """A verdict's diagnostic level: OK (HEALTHY), WARN (DEGRADED, UNKNOWN), ERROR (FAULTY)."""
    match verdict:
        case Verdict.HEALTHY:
            return DiagnosticStatus.OK  # type: ignore[no-any-return]
        case Verdict.DEGRADED | Verdict.UNKNOWN:
            return DiagnosticStatus.WARN  # type: ignore[no-any-return]
        case Verdict.FAULTY:
            return DiagnosticStatus.ERROR  # type: ignore[no-any-return]
        case _:
            assert_never(verdict)


def status(node: Node, what: str, level: bytes, message: str, values: Mapping[str, Any],
           hardware_id: str = HARDWARE_ID) -> DiagnosticStatus:
    """One entry, named ``<node>: <what>``, its values as text (the process id first)."""
    st = DiagnosticStatus(name=f"{node.get_name()}: {what}", hardware_id=hardware_id, level=level,
                          message=message[:MESSAGE_CHARS])
    st.values = [KeyValue(key=k, value=str(v)) for k, v in {"pid": os.getpid(), **values}.items()]
    return st


def publish(node: Node, pub: Any, *statuses: DiagnosticStatus) -> None:
    arr = DiagnosticArray(status=list(statuses))
    arr.header.stamp = node.get_clock().now().to_msg()
    pub.publish(arr)


def input_status(node: Node, what: str, inputs: AccelInput, invalid_messages: int = 0,
                 extra: Mapping[str, Any] | None = None) -> DiagnosticStatus:
    """A node's entry about its accelerometer inputs: samples received, lost and invalid, and the latency from a
    sample's stamp to the end of its processing (mean and largest since the last entry)."""
    silence = inputs.silence_s()
    message = ("no accelerometer data yet" if math.isinf(silence)
               else f"accelerometer data silent for {silence:.1f} s" if silence > 1.0 else "receiving")
    values: dict[str, Any] = {"invalid_messages": invalid_messages}
    lat_sum, lat_max, lat_n = 0.0, 0.0, 0
    for channel, stats in inputs.stats.items():
        values[f"{channel}_received"] = stats.received
        values[f"{channel}_invalid"] = stats.invalid
        values[f"{channel}_lost"] = stats.lost
        values[f"{channel}_non_finite"] = stats.non_finite
        mean, worst, n = stats.take_latency()
        if n:
            lat_sum += mean * n
            lat_max = max(lat_max, worst)
            lat_n += n
    values["latency_mean_ms"] = f"{lat_sum / lat_n * 1e3:.3f}" if lat_n else "nan"
    values["latency_max_ms"] = f"{lat_max * 1e3:.3f}" if lat_n else "nan"
    return status(node, what, DiagnosticStatus.OK, message, {**values, **(extra or {})})
