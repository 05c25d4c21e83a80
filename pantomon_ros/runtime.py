"""A node's process: its command line before rclpy starts, the executor, the spin loop, the Jazzy shutdown.

One ``Node`` subclass lives in each node module; its ``main()`` is :func:`run_node`.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.node import Node

import pantomon_core
from pantomon_core.errors import EXIT_ERROR, EXIT_OK, PantomonError
from pantomon_core.live import heap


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


def make_executor(context: Any = None) -> Any:
    """The executor the nodes spin with: rclpy's EventsExecutor (several times less CPU per message than the
    SingleThreadedExecutor, which matters at 1 kHz), or the SingleThreadedExecutor with
    ``PANTOMON_EXECUTOR=single`` or where the EventsExecutor is not available."""
    if os.environ.get("PANTOMON_EXECUTOR", "events") != "single":
        try:
            from rclpy.experimental import EventsExecutor  # type: ignore[attr-defined]

            return EventsExecutor(context=context)
        except ImportError:
            pass
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor(context=context)


def one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


_C_SOURCE = re.compile(r"[.,]*\s*,?\s*at \S+\.(c|cpp):\d+$")
_SECURITY_VARIABLES = ("ROS_SECURITY_ENABLE", "ROS_SECURITY_STRATEGY", "ROS_SECURITY_KEYSTORE")


def rcl_failure(exc: BaseException) -> str:
    """An error of ROS 2's C layer (rcl, rmw) in one line for a person: without the C source's place, and for
    SROS2 (a missing keystore or enclave, keys that do not fit) with the security settings and what to do."""
    text = _C_SOURCE.sub("", one_line(exc)).removeprefix("failed to initialize rcl: ").rstrip(". ")
    if "SECURITY" in text.upper() or "enclave" in text.lower():
        settings = ", ".join(f"{k}={os.environ.get(k, '')}" for k in _SECURITY_VARIABLES)
        text += (f" ({settings}): create the keystore and the node's enclave (ros2 security create_enclave "
                 "KEYSTORE /pantomon/<node>) as docs/live-graph.md says, or run without ROS_SECURITY_ENABLE")
    return f"cannot start ROS 2: {text}"


def run_node(factory: Callable[[], Node], argv: Sequence[str] | None, prog: str, description: str,
             on_exit: Callable[[Any], None] | None = None) -> int:
    """A node's ``main``: command line, ``rclpy.init``, the node, spin until SIGINT/SIGTERM, a clean exit.

    The signals only set a flag (rclpy's own handlers would invalidate the context in the middle of a callback), and
    a SIGINT during the shutdown is ignored:
    the spin loop ends, ``on_exit(node)`` runs (e.g. the shaker's safe command), the node is destroyed.
    The process keeps a fixed mmap threshold (:func:`pantomon_core.live.heap.fix_mmap_threshold`), so that its
    memory stays flat test after test.
    A node refusing to start (bad parameters, files) prints one line and exits with ``EXIT_ERROR``.
    """
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.signals import SignalHandlerOptions

    ros_args = parse_cli(argv, prog, description)
    heap.fix_mmap_threshold()
    stop = threading.Event()

    def on_signal(_signum: int, _frame: Any) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    except RuntimeError as exc:  # rclpy's RCLError: e.g. SROS2 enabled and the node's enclave missing
        print(f"{prog}: error: {rcl_failure(exc)}", file=sys.stderr)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        return EXIT_ERROR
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
        print(f"{prog}: error: {one_line(exc)}", file=sys.stderr)
        code = EXIT_ERROR
    except RuntimeError as exc:  # rclpy's RCLError while making the node (its middleware, its security)
        print(f"{prog}: error: {rcl_failure(exc)}", file=sys.stderr)
        code = EXIT_ERROR
    finally:
        # a SIGINT from now on is ignored, to the end of the process (Python's exit would reset a handler of its own):
        # `ros2 launch` relays to each node the Ctrl-C that the terminal already sent to the whole process group, and
        # that second SIGINT must not interrupt the shutdown (a KeyboardInterrupt, or death by the signal)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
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
    return code


def now_s(node: Node) -> float:
    """The node's clock (ROS time: /clock when use_sim_time is true), s."""
    return float(node.get_clock().now().nanoseconds) * 1e-9


def now_ns(node: Node) -> int:
    return int(node.get_clock().now().nanoseconds)


def log(logger: Any, level: str, text: str) -> None:
    """Log ``text`` at ``level`` (``info``, ``warning`` or ``error``). rclpy binds a logging call site to one
    severity, so each severity has its own call here."""
    if level == "error":
        logger.error(text)
    elif level == "warning":
        logger.warning(text)
    else:
        logger.info(text)
