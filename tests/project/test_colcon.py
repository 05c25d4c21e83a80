"""The checkout as a colcon package, the way a ROS 2 team builds it.

A workspace whose ``src/pantomon`` is a copy of the checkout (its tracked files and new ones not ignored) is built
with this environment's colcon, ``colcon build`` and ``colcon build --symlink-install``. The install tree must hold
what ``ros2 run`` and ``ros2 launch`` look for under ``install/pantomon_ros/``; after ``. install/setup.bash`` the
ament index finds the package, its files are the workspace's, and the nodes start from ``lib/pantomon_ros/``.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGE = "pantomon_ros"
NODES = ("exciter", "plant_sim", "phase_space", "health_judge", "console")
INSTALLED = [
    f"share/ament_index/resource_index/packages/{PACKAGE}",
    f"share/{PACKAGE}/package.xml",
    f"share/{PACKAGE}/launch/rig.launch.py",
    f"share/{PACKAGE}/config/rig.yaml",
    f"share/{PACKAGE}/config/fastdds_localhost.xml",
    f"share/{PACKAGE}/config/fastdds.xml",
    *[f"share/pantomon/msgs_json/{n}.schema.json" for n in ("test_event", "phase", "verdict", "baseline")],
    *[f"lib/{PACKAGE}/{n}" for n in NODES],
]
BUILDS = {"build": (), "symlink-install": ("--symlink-install",)}


def _copy_checkout(into: Path) -> None:
    """The checkout's files (tracked, and new ones not ignored), symlinks kept as symlinks."""
    try:
        listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                                capture_output=True, check=True, timeout=60).stdout.decode()
    except (OSError, subprocess.CalledProcessError):  # not a git checkout: the tree less what is never a source
        shutil.copytree(REPO, into, symlinks=True, ignore=shutil.ignore_patterns(
            ".venv", ".git", "build", "install", "log", "*.egg-info", "out", "__pycache__", ".*_cache", "dist"))
        return
    for name in listed.split("\0"):
        source = REPO / name
        if not name or not (source.is_file() or source.is_symlink()):
            continue
        target = into / name
        target.parent.mkdir(parents=True, exist_ok=True)
        if source.is_symlink():
            target.symlink_to(os.readlink(source))
        else:
            shutil.copy2(source, target)


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def _environment(ws: Path) -> dict[str, str]:
    """This environment without a colcon workspace of the caller's, nor its colcon defaults."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("COLCON_")}
    env["COLCON_HOME"] = str(ws / ".colcon")
    return env


@pytest.fixture(scope="module", params=list(BUILDS))
def workspace(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    ws = tmp_path_factory.mktemp(f"colcon-{request.param}")
    source = ws / "src" / "pantomon"
    _copy_checkout(source)
    before = _files(source)
    colcon = Path(sys.executable).with_name("colcon")
    assert colcon.is_file(), f"no colcon beside {sys.executable}: the test extra installs it"
    done = subprocess.run([str(colcon), "build", *BUILDS[request.param]], cwd=ws, env=_environment(ws),
                          capture_output=True, text=True, timeout=300)
    stderr_log = ws / "log" / "latest_build" / PACKAGE / "stderr.log"
    log = stderr_log.read_text()[-4000:] if stderr_log.is_file() else ""
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-4000:] + log
    assert _files(source) == before, "the build wrote into the source directory"
    return ws


def _sourced(ws: Path, command: str, **env: str) -> subprocess.CompletedProcess[str]:
    """``command`` in bash after ``. install/setup.bash``, as a user runs it."""
    return subprocess.run(["bash", "-c", f". install/setup.bash && {command}"], cwd=ws, capture_output=True,
                          text=True, timeout=120, env=_environment(ws) | env)


def test_install_tree_holds_what_ros2_looks_for(workspace: Path) -> None:
    prefix = workspace / "install" / PACKAGE
    files = sorted(str(p.relative_to(prefix)) for p in prefix.rglob("*") if "site-packages" not in str(p))
    for rel in INSTALLED:
        assert (prefix / rel).is_file(), f"{rel} not installed; installed: {files}"
    assert (prefix / INSTALLED[0]).stat().st_size == 0
    assert (prefix / f"share/{PACKAGE}/package.xml").read_bytes() == (REPO / "package.xml").read_bytes()
    for n in NODES:
        assert os.access(prefix / "lib" / PACKAGE / n, os.X_OK), f"lib/{PACKAGE}/{n} is not executable"
    assert (workspace / "install" / "setup.bash").is_file()


def _python(ws: Path, code: str) -> list[str]:
    """What ``code`` prints, run by this environment's Python in the sourced workspace."""
    done = _sourced(ws, f"{shlex.quote(sys.executable)} -c {shlex.quote(code)}")
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout.split()


def _symlinked(ws: Path) -> bool:
    return (ws / "install" / PACKAGE / "lib" / PACKAGE / "exciter").is_symlink()


_LOOKUPS = """
from pathlib import Path
from ament_index_python.packages import get_package_prefix, get_package_share_directory
import pantomon_ros.exciter
from pantomon_ros.graph import description
for value in (get_package_prefix("pantomon_ros"), get_package_share_directory("pantomon_ros"),
              Path(pantomon_ros.exciter.__file__).resolve(), description.config_file().resolve()):
    print(value)
"""


@pytest.mark.ros
def test_sourced_workspace_finds_the_package_and_its_files(workspace: Path) -> None:
    prefix, share, module, config = _python(workspace, _LOOKUPS)
    install = workspace / "install" / PACKAGE
    assert Path(prefix) == install and Path(share) == install / "share" / PACKAGE
    if _symlinked(workspace):  # the workspace's sources, through the links
        source = (workspace / "src" / "pantomon").resolve()
        assert Path(module).is_relative_to(source) and Path(config) == source / PACKAGE / "config" / "rig.yaml"
    else:
        assert Path(module).is_relative_to(install.resolve())
        assert Path(config) == (install / "share" / PACKAGE / "config" / "rig.yaml").resolve()


def test_sourced_workspace_reads_its_own_schemas(workspace: Path) -> None:
    code = "from pantomon_core.io import messages as m; print(m.schema_dir().resolve(), m.schema('phase')['$id'])"
    schemas, phase_id = _python(workspace, code)
    assert phase_id == "pantomon/phase/1"
    if _symlinked(workspace):
        assert Path(schemas) == (workspace / "src" / "pantomon" / "msgs_json").resolve()
    else:  # not the interpreter's prefix: the share/ installed beside the packages
        assert Path(schemas) == (workspace / "install" / PACKAGE / "share" / "pantomon" / "msgs_json").resolve()


@pytest.mark.ros
def test_nodes_start_from_the_package_prefix(workspace: Path) -> None:
    # where `ros2 run` looks: lib/pantomon_ros/<node> under the package's prefix in the ament index; the links of
    # --symlink-install all point into one libexec/, so one node stands for them there
    nodes = NODES[:1] if _symlinked(workspace) else NODES
    lookup = "from ament_index_python.packages import get_package_prefix; print(get_package_prefix('pantomon_ros'))"
    versions = _sourced(workspace, f"prefix=$({shlex.quote(sys.executable)} -c {shlex.quote(lookup)}) && for n in "
                        f'{" ".join(nodes)}; do "$prefix/lib/{PACKAGE}/$n" --version || exit; done')
    assert versions.returncode == 0, versions.stdout + versions.stderr
    assert versions.stdout.splitlines() == [f"{n} 0.1.0" for n in nodes]
    if _symlinked(workspace):
        return
    # rclpy started from the workspace: the node refuses a parameter out of its range
    refused = _sourced(workspace, "install/pantomon_ros/lib/pantomon_ros/plant_sim --ros-args -p rate_hz:=5.0",
                       ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(201 + os.getpid() % 30))
    assert refused.returncode == 2, refused.stdout + refused.stderr
    assert "rate_hz" in refused.stderr and "out of range" in refused.stderr


@pytest.mark.ros
def test_ros2_pkg_and_ros2_run_find_the_workspaces_package(workspace: Path) -> None:
    # the real command line in the sourced workspace; this environment's own links of the package (tools/setup.sh)
    # off the ament prefix path, so that only the workspace's install can be found
    from ros2_tools import ros2_script

    ros2 = " ".join(shlex.quote(part) for part in (sys.executable, str(ros2_script())))
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p and p != sys.prefix]
    found = _sourced(workspace, f"{ros2} pkg prefix {PACKAGE} && {ros2} pkg executables {PACKAGE} && "
                     f"{ros2} run {PACKAGE} exciter --version", AMENT_PREFIX_PATH=os.pathsep.join(prefixes))
    assert found.returncode == 0, found.stdout + found.stderr
    assert found.stdout.splitlines() == [str(workspace / "install" / PACKAGE),
                                         *[f"{PACKAGE} {n}" for n in sorted(NODES)], "exciter 0.1.0"]
    if _symlinked(workspace):  # the same nodes, through links: their start is the other build's test
        return
    refused = _sourced(workspace, f"{ros2} run {PACKAGE} plant_sim --ros-args -p rate_hz:=5.0",
                       AMENT_PREFIX_PATH=os.pathsep.join(prefixes), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                       ROS_DOMAIN_ID=str(201 + os.getpid() % 30))
    assert refused.returncode == 2, refused.stdout + refused.stderr
    assert "rate_hz" in refused.stderr and "out of range" in refused.stderr
