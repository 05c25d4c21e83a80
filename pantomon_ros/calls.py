"""Service calls asked for from any thread (the console's web server), made on the node's executor: a steady timer
takes what was asked every ``poll_s`` and sends it with the client's ``call_async``, whose response the executor
delivers; rclpy's clients are then used from one thread only, and no callback ever waits for an answer. The abort
(``urgent``) goes before anything asked earlier."""

from __future__ import annotations

import threading
from collections import deque
from concurrent.futures import Future
from typing import Any

from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node

from pantomon_ros.errors import RigError


class Calls:
    """Requests to send on ``node``'s executor; see the module docstring."""

    def __init__(self, node: Node, poll_s: float = 0.05) -> None:
        self._waiting: deque[tuple[Any, Any, Future[Any]]] = deque()
        self._lock = threading.Lock()
        node.create_timer(poll_s, self._send, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def ask(self, client: Any, request: Any, urgent: bool = False) -> Future[Any]:
        """The future response of ``request`` to ``client`` (a RigError when its service is not available)."""
        future: Future[Any] = Future()
        with self._lock:
            (self._waiting.appendleft if urgent else self._waiting.append)((client, request, future))
        return future

    def _send(self) -> None:
        while True:
            with self._lock:
                if not self._waiting:
                    return
                client, request, future = self._waiting.popleft()
            if not client.service_is_ready():
                future.set_exception(RigError(f"the service {client.srv_name} is not available (is its node "
                                              "running, in this ROS domain?)"))
                continue
            sent = client.call_async(request)
            sent.add_done_callback(lambda done, out=future: _settle(done, out))


def _settle(done: Any, out: Future[Any]) -> None:
    exc = done.exception()
    if exc is not None:
        out.set_exception(exc)
    else:
        out.set_result(done.result())


__all__ = ["Calls"]
