"""The `ros2 run` / `ros2 launch` layout from a plain (non-editable) install of a built wheel.

Builds the wheel (``pip wheel --no-deps``, from a copy of the source tree), installs it with ``--no-deps``
into a fresh prefix (a venv) whose dependencies come from the project's environment through a ``.pth``
path entry, and checks the installed files and that the per-node wrappers run the prefix's own Python
even with another ``python3`` first on PATH.
"""

from __future__ import annotations

import os
import py_compile
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
NODES = ("exciter", "plant_sim", "phase_space", "health_judge", "console")
EXPECTED = [
    "share/ament_index/resource_index/packages/pantomon_ros",
    "share/pantomon_ros/package.xml",
    "share/pantomon_ros/launch/rig.launch.py",
    "share/pantomon_ros/config/rig.yaml",
    "share/pantomon_ros/config/fastdds_localhost.xml",
    "share/pantomon_ros/config/fastdds.xml",
    *[f"share/pantomon/msgs_json/{n}.schema.json" for n in ("test_event", "phase", "verdict")],
    *[f"lib/pantomon_ros/{n}" for n in NODES],
    *[f"bin/pantomon-{n.replace('_', '-')}" for n in NODES],
    "bin/pantomon",
]


@pytest.fixture(scope="module")
def prefix(tmp_path_factory: pytest.TempPathFactory, built_wheel: Path) -> Path:
    tmp = tmp_path_factory.mktemp("install")
    wheel = built_wheel
    venv = tmp / "prefix"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    inst = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--quiet",
                           "--disable-pip-version-check", str(wheel)], capture_output=True, text=True, timeout=300)
    assert inst.returncode == 0, inst.stdout + inst.stderr
    # dependencies (numpy, rclpy, ...) from the project's environment: a plain path entry (its .pth files,
    # e.g. an editable pantomon's finder, are not processed, so the installed pantomon is the one imported)
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    Path(site, "zz_project_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return venv


def test_installed_layout(prefix: Path) -> None:
    files = sorted(str(p.relative_to(prefix)) for p in prefix.rglob("*")
                   if p.is_file() and ("pantomon" in str(p)) and "site-packages" not in str(p))
    print("\n".join(files))
    for rel in EXPECTED:
        assert (prefix / rel).is_file(), f"{rel} not installed; installed: {files}"
    assert (prefix / EXPECTED[0]).stat().st_size == 0
    for n in NODES:
        assert os.access(prefix / "lib/pantomon_ros" / n, os.X_OK), f"lib/pantomon_ros/{n} is not executable"
    # the console's page: every file it loads is in the package (nothing fetched from elsewhere)
    page = {p.name for p in prefix.rglob("pantomon_core/console/static/*")}
    assert {"index.html", "console.js", "console.css", "favicon.svg"} <= page, page
    py_compile.compile(str(prefix / "share/pantomon_ros/launch/rig.launch.py"), doraise=True,
                       cfile=str(prefix.parent / "rig.launch.pyc"))


def _path_with_fake_python(tmp: Path) -> str:
    fake = tmp / "fakebin"
    fake.mkdir(exist_ok=True)
    for name in ("python3", "python"):
        f = fake / name
        f.write_text("#!/bin/sh\necho fake python used >&2\nexit 99\n")
        f.chmod(0o755)
    return f"{fake}{os.pathsep}{os.environ.get('PATH', '')}"


@pytest.mark.ros
@pytest.mark.parametrize("node", NODES)
def test_wrapper_runs_the_prefix_python(prefix: Path, node: str) -> None:
    env = dict(os.environ, PATH=_path_with_fake_python(prefix.parent))
    exe = prefix / "lib/pantomon_ros" / node
    r = subprocess.run([str(exe), "--help"], capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"usage: {node}" in r.stdout and "fake python" not in r.stderr
    r = subprocess.run([str(exe), "--version"], capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == f"{node} 0.1.0", r.stdout + r.stderr


@pytest.mark.ros
def test_installed_node_imports_the_installed_package(prefix: Path) -> None:
    py = prefix / "bin/python"
    # -P as in the wrappers: run from the source tree, the installed package is still the one imported
    r = subprocess.run([str(py), "-P", "-c", "import pantomon_ros.exciter as e, pantomon_core.io.messages as m; "
                        "print(e.__file__); print(m.schema_dir()); print(m.schema('phase')['$id'])"],
                       capture_output=True, text=True, timeout=60, cwd=REPO)
    assert r.returncode == 0, r.stderr
    module, schemas, phase_id = r.stdout.split()
    assert Path(module).is_relative_to(prefix)
    assert Path(schemas) == prefix / "share/pantomon/msgs_json"
    assert phase_id == "pantomon/phase/1"


@pytest.mark.ros
def test_installed_node_refuses_out_of_range_parameters(prefix: Path) -> None:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(201 + os.getpid() % 30))
    r = subprocess.run([str(prefix / "lib/pantomon_ros/plant_sim"), "--ros-args", "-p", "rate_hz:=5.0"],
                       capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "rate_hz" in r.stderr and "out of range" in r.stderr
