"""The sample recordings in bags/: small, documented in bags/README.md, and judged as documented."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

BAGS = Path(__file__).resolve().parents[2] / "bags"
PANTOMON = [sys.executable, "-m", "pantomon_cli.main"]

# bag -> (verdict, fault type, severity): the table of bags/README.md
EXPECTED: dict[str, tuple[str, str | None, float | None]] = {
    "healthy": ("HEALTHY", None, None),
    "dashpot_leak_90": ("FAULTY", "dashpot_leak", 0.9),
    "head_spring_loss_50": ("FAULTY", "head_spring_loss", 0.5),
    "principal_spring_loss_30": ("FAULTY", "principal_spring_loss", 0.3),
    "hinge_friction_10": ("FAULTY", "nonlinear", None),
    "paper_healthy": ("HEALTHY", None, None),
    "paper_dashpot_leak_90": ("FAULTY", "dashpot_leak", 0.9),
    **{f"baseline_healthy/healthy_seed{k}": ("HEALTHY", None, None) for k in range(1, 6)},
}
SEVERITY_TOLERANCE = 0.05


def test_every_bag_is_there_small_and_a_rosbag2_bag() -> None:
    found = sorted(p.parent.relative_to(BAGS).as_posix() for p in BAGS.rglob("metadata.yaml"))
    assert found == sorted(EXPECTED)
    total = sum(p.stat().st_size for p in BAGS.rglob("*") if p.is_file())
    assert total < 4_500_000, f"bags/ holds {total / 1e6:.1f} MB"
    for name in EXPECTED:
        meta = yaml.safe_load((BAGS / name / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
        topics = {t["topic_metadata"]["name"] for t in meta["topics_with_message_count"]}
        assert {"/pantograph/accel/frame", "/pantograph/accel/head", "/shaker_controller/commands",
                "/pantomon/test_events"} == topics
    assert (BAGS / "baseline.json").is_file() and (BAGS / "make.sh").is_file()


def test_readme_documents_each_bag_as_the_test_expects() -> None:
    text = (BAGS / "README.md").read_text(encoding="utf-8")
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and cells[0].startswith("`"):
            rows[cells[0]] = cells
    for name, (verdict, fault, severity) in EXPECTED.items():
        key = f"`{name}`" if not name.startswith("baseline_healthy/") else \
            "`baseline_healthy/healthy_seed1` … `healthy_seed5`"
        assert key in rows, f"bags/README.md has no row for {name}"
        assert rows[key][3] == verdict, name
        if fault is not None:
            assert f"`{fault}`" in rows[key][4], name
        if severity is not None:
            assert f"({severity:.2f})" in rows[key][4], name
    # and the exact command of each bag, the same as make.sh runs
    make = (BAGS / "make.sh").read_text()
    for name in ("healthy", "dashpot_leak_90", "head_spring_loss_50", "principal_spring_loss_30", "hinge_friction_10",
                 "paper_healthy", "paper_dashpot_leak_90"):
        readme_cmd = re.search(rf"pantomon simulate --out {name} \$COMMON (.*)", text)
        make_cmd = re.search(rf'"\$P" simulate --out {name} "\$\{{COMMON\[@\]\}}" (.*?)(\\\n\s+(.*))?\n', make)
        assert readme_cmd and make_cmd, name
        make_args = " ".join(x for x in (make_cmd.group(1), make_cmd.group(3)) if x).split()
        assert readme_cmd.group(1).split() == make_args, name


@pytest.mark.parametrize("baseline", [None, "baseline.json"])
def test_sample_bags_give_their_documented_verdicts(baseline: str | None) -> None:
    """`pantomon analyse bags/` as a newcomer runs it, from the repository root (both cores)."""
    cmd = [*PANTOMON, "analyse", "bags", "--json"]
    if baseline:
        cmd += ["--baseline", f"bags/{baseline}"]
    out = subprocess.run(cmd, cwd=BAGS.parent, capture_output=True, text=True, check=False, timeout=600)
    assert out.returncode == 0, out.stderr
    results = {Path(d["bag"]).relative_to("bags").as_posix(): d for d in map(json.loads, out.stdout.splitlines())}
    assert sorted(results) == sorted(EXPECTED)
    for name, (verdict, fault, severity) in EXPECTED.items():
        d = results[name]
        assert d["verdict"] == verdict, (name, d["reason"])
        got = d["fault"]
        assert (got["type"] if got else None) == fault, (name, d["reason"])
        if severity is not None:
            assert got["severity"] == pytest.approx(severity, abs=SEVERITY_TOLERANCE), name
        assert d["baseline"]["kind"] == ("recordings" if baseline else "model")


def test_the_papers_test_starts_with_the_head_at_its_equilibrium() -> None:
    out = subprocess.run([*PANTOMON, "analyse", "bags/paper_healthy", "bags/paper_dashpot_leak_90", "--json"],
                         cwd=BAGS.parent, capture_output=True, text=True, check=False, timeout=600)
    assert out.returncode == 0, out.stderr
    for d in map(json.loads, out.stdout.splitlines()):
        x_p, x_s = d["test"]["initial_displacement_m"]
        assert x_p == pytest.approx(0.02, rel=0.03) and abs(x_s) < 0.03 * 0.02
        assert d["test"]["hold_s"] == 0.0  # recorded from the release itself
        assert d["phase_plot_verdict"] == ("FAULTY" if "leak" in d["bag"] else "HEALTHY")


def test_baseline_was_made_from_the_healthy_bags() -> None:
    data = json.loads((BAGS / "baseline.json").read_text())
    assert data["kind"] == "recordings" and data["n_recordings"] == 5
    assert sorted(data["provenance"]["bags"]) == [f"baseline_healthy/healthy_seed{k}" for k in range(1, 6)]
    assert data["rate_hz"] == pytest.approx(100.0, rel=1e-3)
