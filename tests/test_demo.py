"""`pantomon demo`, the README's main command: the live graph (a process per node), a healthy and a faulty
test, their verdicts (firm during the test, final at its end), bags, figures and the offline check."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parent.parent


def test_demo_judges_a_healthy_and_a_leaking_pantograph_live_and_offline(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    # every process the demo starts is its own and ended by it; the timeout is the test's bound
    run = subprocess.run([sys.executable, "-m", "pantomon_cli.main", "demo", "--out", str(out), "--duration", "40"],
                         capture_output=True, text=True, timeout=420, cwd=REPO)
    text = run.stdout + run.stderr
    assert run.returncode == 0, text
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
