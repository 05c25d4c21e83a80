"""pantomon_core is ROS-free: no module imports rclpy or a ROS message package, and importing all of them
leaves rclpy out of sys.modules (so the core is unit-tested, and used offline, without ROS)."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

CORE = Path(__file__).resolve().parent.parent / "pantomon_core"
ROS_PACKAGES = {
    "rclpy", "rcl_interfaces", "rclpy_message_converter", "rosidl_runtime_py", "rosidl_parser", "rosgraph_msgs",
    "builtin_interfaces", "std_msgs", "sensor_msgs", "geometry_msgs", "diagnostic_msgs", "trajectory_msgs",
    "std_srvs", "action_msgs", "unique_identifier_msgs", "lifecycle_msgs", "ament_index_python", "launch",
    "launch_ros", "rosbag2_py", "message_filters", "tf2_ros", "tf2_msgs", "control_msgs",
}


def _core_modules() -> list[Path]:
    files = sorted(CORE.rglob("*.py"))
    assert len(files) >= 10
    return files


def _module_name(path: Path) -> str:
    parts = path.relative_to(CORE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imported_roots(tree: ast.AST) -> set[str]:
    roots: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            roots.add(node.module.split(".")[0])
        elif isinstance(node, ast.Call):
            # importlib.import_module("rclpy") / __import__("rclpy")
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            if name in ("import_module", "__import__") and node.args:
                arg = node.args[0]
                if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                    roots.add(arg.value.split(".")[0])
    return roots


def test_the_scan_sees_ros_imports() -> None:
    tree = ast.parse("import rclpy.node\nfrom sensor_msgs.msg import Imu\nimportlib.import_module('std_msgs.msg')\n")
    assert _imported_roots(tree) & ROS_PACKAGES == {"rclpy", "sensor_msgs", "std_msgs"}


def test_no_core_file_imports_ros() -> None:
    offenders = {}
    for path in _core_modules():
        found = _imported_roots(ast.parse(path.read_text(encoding="utf-8"), str(path))) & ROS_PACKAGES
        if found:
            offenders[str(path.relative_to(CORE))] = sorted(found)
    assert offenders == {}


def test_importing_every_core_module_leaves_rclpy_out() -> None:
    names = [_module_name(p) for p in _core_modules()]
    code = (
        "import importlib, json, sys\n"
        f"for name in {names!r}:\n"
        "    importlib.import_module(name)\n"
        f"ros = sorted(m for m in sys.modules if m.split('.')[0] in {sorted(ROS_PACKAGES)!r})\n"
        "print(json.dumps({'ros': ros, 'core': sorted(m for m in sys.modules if m.startswith('pantomon_core'))}))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["ros"] == []
    assert set(names) <= set(result["core"])


def _loaded_after(code: str) -> set[str]:
    probe = code + "\nimport json, sys\nprint(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))\n"
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    return set(json.loads(proc.stdout.strip().splitlines()[-1]))


def test_judging_a_recording_imports_no_scipy() -> None:
    """The analysis of a bag (``pantomon analyse``, the judge's worker) runs on numpy alone: scipy's import costs
    more time and memory than the whole analysis may take."""
    loaded = _loaded_after(
        "from pantomon_core.method.pipeline import analyse_bag\n"
        "from pantomon_core.live.judging import judge_segment, look_at_segment\n"
        "from pantomon_core.live.phase import reconstruct_segment\n"
        "from pantomon_core.live.worker import JudgeWorker\n"
        f"r = analyse_bag({str(CORE.parent / 'bags' / 'dashpot_leak_90')!r})\n"
        "assert r.verdict == 'FAULTY', r.reason\n")
    assert "scipy" not in loaded
    # the bag's events are checked against their schema without jsonschema (it is imported for a message the
    # quick check refuses), and a bag directory of mcap files is read without rosbags' reader
    assert "jsonschema" not in loaded
    assert "rosbags" not in loaded and "ruamel" not in loaded


def test_judging_a_recording_imports_no_masked_arrays() -> None:
    """``numpy.median`` imports numpy.ma on its first call (a seventieth of a second of every new ``pantomon
    analyse``); the project's medians are :func:`pantomon_core.signals.median`."""
    probe = ("import sys\n"
             "from pantomon_core.method.pipeline import analyse_bag\n"
             f"r = analyse_bag({str(CORE.parent / 'bags' / 'dashpot_leak_90')!r})\n"
             "assert r.verdict == 'FAULTY', r.reason\n"
             "print('numpy.ma' in sys.modules)\n")
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[-1] == "False"
    calls = [f"{path.relative_to(CORE.parent)}:{n}"
             for package in ("pantomon_core", "pantomon_cli", "pantomon_ros")
             for path in sorted((CORE.parent / package).rglob("*.py"))
             for n, line in enumerate(path.read_text().splitlines(), 1) if "np.median(" in line]
    assert calls == ["pantomon_core/signals.py:25"]  # the fallback for no values


@pytest.mark.parametrize("verb", ["", "modal", "analyse", "report", "history", "demo", "store"])
def test_a_verbs_help_imports_no_numpy(verb: str) -> None:
    """Building a verb's parser imports only what its options need: ``pantomon VERB --help`` starts without numpy
    (bench/startup.py measures the time), so the options' checks import the core's rules when a value is given.
    (``simulate``, ``baseline`` and ``record`` import it with their modules.)"""
    argv = ["pantomon", *([verb] if verb else []), "--help"]
    loaded = _loaded_after("import contextlib, io, sys\n"
                           "from pantomon_cli.main import main\n"
                           f"sys.argv = {argv!r}\n"
                           "with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n"
                           "    main()\n")
    assert "pantomon_cli" in loaded
    assert "numpy" not in loaded
