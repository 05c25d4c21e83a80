"""`pantomon demo`, the README's main command: the live graph (a process per node), a healthy and a faulty
test, their verdicts (firm during the test, final at its end), bags, figures and the offline check; its output is
the README's example output. It runs as docs/live-graph.md shows it, `pantomon demo --domain-id N` (N a domain free
on this host), which the docs test (tests/project/test_docs_commands.py) leaves to this test with the README's demo."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
import urllib.request
from pathlib import Path
from typing import Any

import pytest
from doc_commands import VARIES, collect, mismatch

pytest.importorskip("rclpy")

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[2]


def _get(url: str) -> dict[str, Any]:
    with urllib.request.urlopen(url, timeout=10) as r:
        return json.loads(r.read())  # type: ignore[no-any-return]


def test_demo_judges_a_healthy_and_a_leaking_pantograph_live_and_offline(tmp_path: Path) -> None:
    from pantomon_ros.graph.dds import DomainLock

    out = tmp_path / "out" / "demo"  # its default, under the directory it runs in
    lock = DomainLock()  # a domain no other run on this host holds
    lines: list[str] = []
    seen: dict[str, Any] = {}
    try:
        # every process the demo starts is its own and ended by it; the timeout is the test's bound
        proc = subprocess.Popen([sys.executable, "-m", "pantomon_cli.main", "demo", "--domain-id", str(lock.domain_id),
                                 "--console", "--console-port", "0"], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
        bound = threading.Timer(420.0, proc.kill)  # the test's bound, as the timeout of a run
        bound.start()
        assert proc.stdout is not None
        for line in proc.stdout:  # the console's page is up while the demo runs: asked for while it runs
            lines.append(line)
            url = re.search(r"^the operator's console: (http://127\.0\.0\.1:\d+/) ", line)
            if url:
                seen["url"] = url.group(1)
                seen["health"] = _get(url.group(1) + "api/health")
            if "faulty test" in line and "running" in line and "url" in seen:
                seen["snapshot"] = _get(seen["url"] + "api/snapshot")
        proc.wait(timeout=60)
        bound.cancel()
    finally:
        lock.release()
    run = subprocess.CompletedProcess(proc.args, proc.returncode, "".join(lines), "")
    text = run.stdout + run.stderr
    assert run.returncode == 0, text
    assert seen["health"]["ok"] is True and seen["health"]["url"] == seen["url"], seen
    status = seen["snapshot"]["status"]
    assert status["rig"]["state"] == "active" and status["test"]["stage"] in ("starting", "approach", "hold",
                                                                              "response", "ended"), status
    with pytest.raises(OSError):  # and down once the demo is over
        _get(seen["url"] + "api/health")
    # the README's example is what the demo prints, its console's address line and its node's exit code aside: the
    # README runs it without
    printed = "".join(line for line in lines if not line.startswith("the operator's console: "))
    assert ", 'console': 0})" in printed, printed
    printed = printed.replace(", 'console': 0})", "})")
    (shown,) = [c.shown for c in collect(REPO / "README.md") if c.text == "pantomon demo" and c.shown is not None]
    assert mismatch(shown, printed, VARIES) is None, f"{mismatch(shown, printed, VARIES)}\n{printed}"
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
