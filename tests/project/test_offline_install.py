"""The offline verbs where ROS is not installed: a fresh prefix (a venv) holding the built wheel and only what the
project itself requires (without the ``ros`` extra): no rclpy, no message packages. ``pantomon analyse`` judges a
sample bag there; the verbs that need ROS say so in one line."""

from __future__ import annotations

import importlib.metadata
import json
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
from packaging.markers import default_environment
from packaging.requirements import Requirement

REPO = Path(__file__).resolve().parents[2]


def _requirement_closure(root: str) -> set[str]:
    """The distributions ``root`` needs (its requirements without extras, and theirs), by canonical name."""
    env = default_environment() | {"extra": ""}
    seen: set[str] = set()
    todo = [root]
    while todo:
        name = todo.pop().lower().replace("_", "-")
        if name in seen:
            continue
        seen.add(name)
        try:
            dist = importlib.metadata.distribution(name)
        except importlib.metadata.PackageNotFoundError:
            continue
        for spec in dist.requires or ():
            req = Requirement(spec)
            if req.marker is None or req.marker.evaluate(env):
                todo.append(req.name)
    return seen


def _link_distributions(names: set[str], into: Path) -> None:
    """Symlink the installed files' top-level entries of these distributions into ``into``."""
    site = Path(sysconfig.get_paths()["purelib"])
    for name in sorted(names - {"pantomon"}):
        try:
            dist = importlib.metadata.distribution(name)
        except importlib.metadata.PackageNotFoundError:
            continue
        tops = {f.parts[0] for f in dist.files or () if f.parts and f.parts[0] not in ("..", "__pycache__")}
        for top in tops:
            source = site / top
            target = into / top
            if source.exists() and not target.exists():
                target.symlink_to(source)


@pytest.fixture(scope="module")
def offline_prefix(tmp_path_factory: pytest.TempPathFactory, built_wheel: Path) -> Path:
    tmp = tmp_path_factory.mktemp("offline")
    venv = tmp / "prefix"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    inst = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--quiet",
                           "--disable-pip-version-check", str(built_wheel)], capture_output=True, text=True,
                          timeout=300)
    assert inst.returncode == 0, inst.stdout + inst.stderr
    deps = tmp / "deps"
    deps.mkdir()
    needed = _requirement_closure("pantomon")
    assert "numpy" in needed and "rosbags" in needed and not any(n.startswith("ros-") for n in needed)
    _link_distributions(needed, deps)
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    Path(site, "zz_offline_deps.pth").write_text(f"{deps}\n")
    return venv


def _run(prefix: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("ROS_", "AMENT_", "PYTHONPATH"))}
    return subprocess.run([str(prefix / "bin" / "pantomon"), *args], capture_output=True, text=True, timeout=300,
                          env=env, cwd=prefix)


def test_no_ros_in_the_offline_prefix(offline_prefix: Path) -> None:
    probe = subprocess.run([str(offline_prefix / "bin" / "python"), "-c", "import rclpy"], capture_output=True,
                           text=True, timeout=60)
    assert probe.returncode != 0 and "No module named 'rclpy'" in probe.stderr


def test_offline_verbs_run_without_rclpy(offline_prefix: Path, tmp_path: Path) -> None:
    assert _run(offline_prefix, "--help").returncode == 0
    done = _run(offline_prefix, "analyse", str(REPO / "bags" / "dashpot_leak_90"), "--json")
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.splitlines()[0])
    assert result["verdict"] == "FAULTY" and result["fault"]["type"] == "dashpot_leak"
    modal = _run(offline_prefix, "modal", "--json")
    assert modal.returncode == 0 and len(json.loads(modal.stdout)["modes"]) == 2
    bag = tmp_path / "sim"
    sim = _run(offline_prefix, "simulate", "--out", str(bag), "--duration", "20", "--rate", "200")
    assert sim.returncode == 0, sim.stderr
    again = _run(offline_prefix, "analyse", str(bag), "--json")
    assert again.returncode == 0 and json.loads(again.stdout.splitlines()[0])["verdict"] == "HEALTHY", again.stderr


@pytest.mark.parametrize("verb", [("record", "--duration", "1"), ("demo", "--out", "demo")])
def test_live_verbs_say_they_need_rclpy(offline_prefix: Path, verb: tuple[str, ...]) -> None:
    done = _run(offline_prefix, *verb)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert f"pantomon {verb[0]} needs rclpy" in done.stderr and len(done.stderr.strip().splitlines()) == 1
