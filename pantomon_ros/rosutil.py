"""Helpers shared by the nodes: command-line handling before rclpy starts, parameter declaration with
descriptors and ranges, QoS profiles, stamps and message construction.

No ``Node`` subclass lives here (one per node module). rclpy is imported at module level: only the
node modules import this one.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from collections.abc import Callable, Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

import pantomon_core
from pantomon_core.live import heap

EXIT_OK = 0
EXIT_ERROR = 2

LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)  # type: ignore[no-untyped-call]
"""Latched (transient-local) QoS: a late subscriber gets the last message."""

EVENTS_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)  # type: ignore[no-untyped-call]
"""Test events: reliable, and the last few kept for late joiners (a test's start is never missed)."""

COMMAND_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)  # type: ignore[no-untyped-call]
"""Shaker commands: reliable, deep (the exciter sends ``command_lead_s`` of commands at once when it catches up)."""


def sensor_qos(depth: int) -> QoSProfile:
    """``qos_profile_sensor_data`` (best effort, volatile) with a deeper queue: the plant publishes samples
    in bursts of a block, and the stock depth of 5 would drop some of a burst at the subscriber."""
    return QoSProfile(depth=depth, reliability=qos_profile_sensor_data.reliability,  # type: ignore[no-untyped-call]
                      durability=qos_profile_sensor_data.durability, history=qos_profile_sensor_data.history)


def parse_cli(argv: Sequence[str] | None, prog: str, description: str) -> list[str]:
    """Handle ``--help`` / ``--version`` before rclpy starts; return the arguments for ``rclpy.init``.

    ROS arguments (``--ros-args ...``) pass through untouched; anything else unknown is refused.
    """
    args = list(sys.argv if argv is None else argv)
    own, ros = args[1:], []
    if "--ros-args" in own:
        i = own.index("--ros-args")
        own, ros = own[:i], own[i:]
    parser = argparse.ArgumentParser(
        prog=prog, description=description,
        epilog="ROS arguments follow --ros-args, e.g. --ros-args --params-file FILE -p NAME:=VALUE "
               "-r FROM:=TO -p use_sim_time:=true")
    parser.add_argument("--version", action="version", version=f"%(prog)s {pantomon_core.__version__}")
    parser.parse_args(own)
    return [args[0] if args else prog, *ros]


def _descriptor(description: str, ptype: int, read_only: bool = False) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, type=ptype, read_only=read_only)


def declare_float(node: Node, name: str, default: float, low: float, high: float, description: str,
                  read_only: bool = True) -> float:
    d = _descriptor(description, ParameterType.PARAMETER_DOUBLE, read_only)
    d.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
    value = node.declare_parameter(name, float(default), d).value
    return float(value)


def declare_int(node: Node, name: str, default: int, low: int, high: int, description: str,
                read_only: bool = True) -> int:
    d = _descriptor(description, ParameterType.PARAMETER_INTEGER, read_only)
    d.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
    return int(node.declare_parameter(name, int(default), d).value)


def declare_str(node: Node, name: str, default: str, description: str, read_only: bool = True,
                choices: Sequence[str] | None = None) -> str:
    d = _descriptor(description, ParameterType.PARAMETER_STRING, read_only)
    if choices:
        d.additional_constraints = "one of: " + ", ".join(choices)
    value = str(node.declare_parameter(name, default, d).value)
    if choices and value not in choices:
        raise ValueError(f"parameter {name}: {value!r} is not one of {', '.join(choices)}")
    return value


def declare_bool(node: Node, name: str, default: bool, description: str, read_only: bool = True) -> bool:
    d = _descriptor(description, ParameterType.PARAMETER_BOOL, read_only)
    return bool(node.declare_parameter(name, default, d).value)


def declare_str_list(node: Node, name: str, description: str, read_only: bool = True) -> list[str]:
    """A string-array parameter (empty by default)."""
    d = _descriptor(description, ParameterType.PARAMETER_STRING_ARRAY, read_only)
    value = node.declare_parameter(name, [""], d).value
    return [str(v) for v in (value or []) if str(v).strip()]


def declare_float_list(node: Node, name: str, default: Sequence[float], description: str,
                       read_only: bool = True) -> list[float]:
    d = _descriptor(description, ParameterType.PARAMETER_DOUBLE_ARRAY, read_only)
    value = node.declare_parameter(name, [float(x) for x in default], d).value
    out = [float(x) for x in value]
    if not all(math.isfinite(x) for x in out):
        raise ValueError(f"parameter {name}: values must be finite, got {out}")
    return out


def stamp_s(stamp: Any) -> float:
    """A ``builtin_interfaces/Time`` in seconds."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def now_s(node: Node) -> float:
    """The node's clock (ROS time: /clock when use_sim_time is true) in seconds."""
    return float(node.get_clock().now().nanoseconds) * 1e-9


def polled_helper(node: Node, purpose: str) -> Node:
    """A hidden node (``_<node>_<purpose>``) for subscriptions that no executor spins: their messages are taken
    raw with :func:`take_all_raw` when the owner decides (one wake-up per poll instead of one per message).
    It ignores the process's arguments (a ``__node`` remap would rename it too): subscribe it to names the owner
    resolved (``node.resolve_topic_name``), so remapping rules still apply."""
    return Node(f"_{node.get_name()}_{purpose}", namespace=node.get_namespace(), context=node.context,
                use_global_arguments=False, start_parameter_services=False, enable_rosout=False)


def take_all_raw(sub: Any, msg_type: Any) -> list[bytes]:
    """Every serialised message waiting on a raw subscription, in the order received."""
    raws: list[bytes] = []
    with sub.handle:
        while True:
            taken = sub.handle.take_message(msg_type, True)
            if taken is None:
                return raws
            raws.append(taken[0])


def make_executor(context: Any = None) -> Any:
    """The executor the nodes spin with: rclpy's EventsExecutor (several times less CPU per message than the
    SingleThreadedExecutor, which matters at 1 kHz), or the SingleThreadedExecutor with
    ``PANTOMON_EXECUTOR=single`` or where the EventsExecutor is not available."""
    import os

    if os.environ.get("PANTOMON_EXECUTOR", "events") != "single":
        try:
            from rclpy.experimental import EventsExecutor  # type: ignore[attr-defined]

            return EventsExecutor(context=context)
        except ImportError:
            pass
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor(context=context)


def run_node(factory: Callable[[], Node], argv: Sequence[str] | None, prog: str, description: str,
             on_exit: Callable[[Any], None] | None = None) -> int:
    """A node's ``main``: command line, ``rclpy.init``, the node, spin until SIGINT/SIGTERM, a clean exit.

    The signals only set a flag (rclpy's own handlers would invalidate the context in the middle of a callback):
    the spin loop ends, ``on_exit(node)`` runs (e.g. the shaker's safe command), the node is destroyed.
    The process keeps a fixed mmap threshold (:func:`pantomon_core.live.heap.fix_mmap_threshold`), so that its memory
    stays flat test after test.
    A node refusing to start (bad parameters, files) prints one line and exits with ``EXIT_ERROR``.
    """
    import signal
    import threading

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.signals import SignalHandlerOptions

    from pantomon_core.errors import PantomonError

    ros_args = parse_cli(argv, prog, description)
    heap.fix_mmap_threshold()
    stop = threading.Event()

    def on_signal(_signum: int, _frame: Any) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    node: Node | None = None
    executor: Any = None
    code = EXIT_OK
    try:
        node = factory()
        executor = make_executor(node.context)
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():  # type: ignore[attr-defined]
            executor.spin_once(timeout_sec=0.1)
    except (PantomonError, ValueError, ParameterException) as exc:
        print(f"{prog}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        code = EXIT_ERROR
    finally:
        if node is not None and on_exit is not None:
            with contextlib.suppress(Exception):
                on_exit(node)
        if executor is not None:
            with contextlib.suppress(Exception):
                executor.shutdown()
        if node is not None:
            with contextlib.suppress(Exception):
                node.destroy_node()  # type: ignore[no-untyped-call]
        rclpy.try_shutdown()  # type: ignore[attr-defined]
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code
