"""A managed node's lifecycle transitions requested from outside it, as ``ros2 lifecycle set`` requests them: how
:class:`pantomon_ros.graph.processes.Rig` arms the exciter (:data:`pantomon_ros.graph.description.ARMING`), where
the launch file requests the same transitions through launch_ros's lifecycle events.

It runs as a short-lived process of its own in the rig's environment (its domain, discovery range and Fast DDS
profile), so that the caller's process makes no DDS participant for it::

    python -m pantomon_ros.graph.lifecycle [--timeout S] NODE TRANSITION...

Each transition is requested once the one before it has succeeded. Exit code 0 when all succeeded; 2, with one line
on stderr, when the node refused one (its log says why) or did not answer within the timeout.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from typing import Any

from pantomon_core.errors import EXIT_ERROR, EXIT_OK
from pantomon_ros.errors import RigError


def change_state_request(transition: str) -> Any:
    """A ``lifecycle_msgs/srv/ChangeState`` request of the transition labelled ``transition`` (configure,
    activate, deactivate, cleanup, shutdown)."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState

    request = ChangeState.Request()
    request.transition = Transition(label=transition)
    return request


def request_transitions(node: str, transitions: Sequence[str], timeout_s: float = 60.0) -> None:
    """Request ``transitions`` of the managed node ``node`` (a name, ``/`` optional) in order, through its
    ``change_state`` service; raises :class:`RigError` when it refuses one or does not answer within
    ``timeout_s`` (all of them together)."""
    import rclpy
    from lifecycle_msgs.srv import ChangeState
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    service = f"/{node.lstrip('/')}/change_state"
    deadline = time.monotonic() + timeout_s
    context = rclpy.Context()  # type: ignore[attr-defined]
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        caller = rclpy.create_node(f"_pantomon_lifecycle_{os.getpid()}", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(caller)
        client = caller.create_client(ChangeState, service)
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                raise RigError(f"{service} did not become available within {timeout_s:g} s")
            executor.spin_once(timeout_sec=0.05)
        for transition in transitions:
            future = client.call_async(change_state_request(transition))
            while not future.done():  # type: ignore[no-untyped-call]
                if time.monotonic() > deadline:
                    raise RigError(f"no answer from {service} to {transition} within {timeout_s:g} s")
                executor.spin_once(timeout_sec=0.05)
            if not future.result().success:  # type: ignore[no-untyped-call]
                raise RigError(f"{node.lstrip('/')} refused the lifecycle transition {transition} (its log says why)")
    finally:
        rclpy.try_shutdown(context=context)  # type: ignore[attr-defined]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pantomon_ros.graph.lifecycle",
                                     description="Request lifecycle transitions of a managed node, in order.")
    parser.add_argument("--timeout", type=float, default=60.0, metavar="S",
                        help="give up after S seconds in all (default: 60)")
    parser.add_argument("node", help="the managed node's name, e.g. exciter")
    parser.add_argument("transitions", nargs="+", metavar="TRANSITION",
                        help="configure, activate, deactivate, cleanup or shutdown")
    args = parser.parse_args(argv)
    try:
        request_transitions(args.node, args.transitions, args.timeout)
    except RigError as exc:
        print(f"pantomon_ros.graph.lifecycle: {exc}", file=sys.stderr)
        return EXIT_ERROR
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
