"""What the live-graph tests share: the ``ros`` marker on every test under tests/ros/ (so that tests/conftest.py
runs them on one pytest-xdist worker), and as fixtures a rig started for a test and always torn down (with the
nodes' logs printed, so that a failure shows what each node said), and a test run to its verdict."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:  # imported where a rig starts: without rclpy, each test file skips itself (importorskip)
    from pantomon_ros.graph.client import RigClient
    from pantomon_ros.graph.processes import Rig, RigConfig

NODES = ("plant_sim", "exciter", "phase_space", "health_judge")
HERE = Path(__file__).resolve().parent


@pytest.hookimpl(tryfirst=True)  # before tests/conftest.py's hook, which groups the tests marked ros
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Every test in this directory starts ROS 2 nodes or runs the ros2 tools: marked ``ros``."""
    for item in items:
        if HERE in item.path.parents:
            item.add_marker(pytest.mark.ros)


@contextmanager
def _running_rig(config: RigConfig, tmp: Path, nodes: Sequence[str] = NODES, **client_args: Any
                ) -> Iterator[tuple[Rig, RigClient]]:
    """``nodes`` of a rig in a domain of its own, and a client that has heard each of them; both closed at the end,
    and the last lines of every node's log printed."""
    from pantomon_ros.graph.client import RigClient
    from pantomon_ros.graph.processes import Rig

    r = Rig(config, log_dir=tmp / "logs")
    client: RigClient | None = None
    try:
        r.start_all(tuple(nodes))
        client = RigClient(r.domain_id, stream=config.stream, **client_args)
        client.wait_ready(tuple(nodes), timeout_s=60.0)
        yield r, client
    finally:
        if client is not None:
            client.close()
        r.close()
        for log in sorted((tmp / "logs").glob("*.log")):
            print(f"--- {log.name} ---\n{log.read_text(errors='replace')[-2500:]}")


def _judged(client: RigClient, timeout_s: float) -> tuple[str, dict[str, Any]]:
    """Start a test, wait for its end (or abort) and its verdict: the test id and the verdict message."""
    test_id = client.start_test()
    client.wait_for(lambda: {"end", "abort"} & set(client.events_of(test_id)), timeout_s, f"the end of {test_id}")
    return test_id, client.wait_verdict(test_id, timeout_s)


@pytest.fixture(scope="session")
def running_rig() -> Callable[..., AbstractContextManager[tuple[Rig, RigClient]]]:
    """``running_rig(config, tmp, nodes=NODES, **client_args)``: ``nodes`` of a rig in a domain of its own and a
    client that has heard each of them, as a context manager (both closed at its end, the nodes' logs printed)."""
    return _running_rig


@pytest.fixture(scope="session")
def judged() -> Callable[[RigClient, float], tuple[str, dict[str, Any]]]:
    """``judged(client, timeout_s)``: a test started and run to its verdict; its test id and verdict message."""
    return _judged
