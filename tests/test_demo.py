"""`pantomon demo`, the README's main command: the live graph (a process per node), a healthy and a faulty
test, their verdicts (firm during the test, final at its end), bags, figures and the offline check; its output is
the README's example output. It runs as docs/live-graph.md shows it, `pantomon demo --domain-id N` (N a domain free
on this host), which the docs test (tests/test_docs_commands.py) leaves to this test with the README's demo."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from doc_commands import VARIES, collect, mismatch

pytest.importorskip("rclpy")

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parent.parent


def test_demo_judges_a_healthy_and_a_leaking_pantograph_live_and_offline(tmp_path: Path) -> None:
    from pantomon_ros.graph.dds import DomainLock

    out = tmp_path / "out" / "demo"  # its default, under the directory it runs in
    lock = DomainLock()  # a domain no other run on this host holds
    try:
        # every process the demo starts is its own and ended by it; the timeout is the test's bound
        run = subprocess.run([sys.executable, "-m", "pantomon_cli.main", "demo", "--domain-id", str(lock.domain_id)],
                             capture_output=True, text=True, timeout=420, cwd=tmp_path)
    finally:
        lock.release()
    text = run.stdout + run.stderr
    assert run.returncode == 0, text
    (shown,) = [c.shown for c in collect(REPO / "README.md") if c.text == "pantomon demo" and c.shown is not None]
    assert mismatch(shown, run.stdout, VARIES) is None, f"{mismatch(shown, run.stdout, VARIES)}\n{run.stdout}"
    assert re.search(r"^ healthy: HEALTHY +no fault", run.stdout, re.M), text
    faulty = re.search(r"^  faulty: FAULTY +dashpot_leak (\d+\.\d) %", run.stdout, re.M)
    assert faulty and abs(float(faulty.group(1)) - 90.0) < 5.0, text
    # both firm during their test, before its end
    firm = re.findall(r"live, during the test: (\w+) .* firm after ([\d.]+) s of response, published ([\d.]+) s "
                      r"before the test's end", run.stdout)
    assert [f[0] for f in firm] == ["HEALTHY", "FAULTY"], text
    assert all(float(f[2]) > 0.0 for f in firm)
    assert run.stdout.count("(the same as live)") == 2, text
    bags = sorted(p for p in (out / "bags").iterdir() if (p / "metadata.yaml").exists())
    assert len(bags) == 2
    for name in ("healthy.png", "faulty.png"):
        assert (out / name).stat().st_size > 10_000
