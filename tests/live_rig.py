"""What the live-graph tests share: a rig started for a test and always torn down (with the nodes' logs printed,
so that a failure shows what each node said), and a test run to its verdict."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from pantomon_ros.graph.client import RigClient
from pantomon_ros.graph.processes import Rig, RigConfig

NODES = ("plant_sim", "exciter", "phase_space", "health_judge")


@contextmanager
def running_rig(config: RigConfig, tmp: Path, nodes: Sequence[str] = NODES, **client_args: Any
                ) -> Iterator[tuple[Rig, RigClient]]:
    """``nodes`` of a rig in a domain of its own, and a client that has heard each of them; both closed at the end,
    and the last lines of every node's log printed."""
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


def judged(client: RigClient, timeout_s: float) -> tuple[str, dict[str, Any]]:
    """Start a test, wait for its end (or abort) and its verdict: the test id and the verdict message."""
    test_id = client.start_test()
    client.wait_for(lambda: {"end", "abort"} & set(client.events_of(test_id)), timeout_s, f"the end of {test_id}")
    return test_id, client.wait_verdict(test_id, timeout_s)
