"""The lock (``requirements/*.txt``, written by ``bash tools/lock.sh``): compiled from pyproject.toml's dependencies
as they are, its pins satisfying them on every supported platform, and this environment the one it pins (what
``tools/setup.sh`` installed: what a fresh clone gets is what CI tested)."""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import re
import sys
import tomllib
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
from packaging.markers import Marker, default_environment
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

REPO = Path(__file__).resolve().parents[2]
PIN = re.compile(r"^([A-Za-z0-9_.\-]+)==([^\s;]+)\s*(?:;\s*(.+))?$")
PLATFORMS = {"x86_64-unknown-linux-gnu": "x86_64", "aarch64-unknown-linux-gnu": "aarch64"}


def _lock_module() -> ModuleType:
    spec = importlib.util.spec_from_file_location("pantomon_tools_lock", REPO / "tools" / "lock.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass looks its module up
    spec.loader.exec_module(module)
    return module


lock = _lock_module()


def _pins(path: Path) -> list[tuple[str, str, Marker | None]]:
    out = []
    for line in path.read_text().splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        found = PIN.match(line.strip())
        assert found, f"{path.name}: not a pin: {line!r}"
        name, version, marker = found.groups()
        out.append((canonicalize_name(name), version, Marker(marker) if marker else None))
    return out


def _environment(platform: str, python: str) -> dict[str, str]:
    return {"python_version": python, "python_full_version": f"{python}.0", "sys_platform": "linux",
            "platform_system": "Linux", "platform_machine": PLATFORMS[platform], "os_name": "posix",
            "implementation_name": "cpython", "platform_python_implementation": "CPython", "platform_release": "",
            "platform_version": "", "implementation_version": f"{python}.0", "extra": ""}


def _pinned(path: Path, environment: dict[str, str]) -> dict[str, str]:
    """The lock's versions that apply in ``environment``, by canonical name (one each)."""
    out: dict[str, str] = {}
    for name, version, marker in _pins(path):
        if marker is None or marker.evaluate(environment):
            assert name not in out, f"{path.name}: {name} pinned twice for {environment['platform_machine']}"
            out[name] = version
    return out


def test_each_lock_is_compiled_from_pyproject_as_it_is() -> None:
    assert lock.stale() == [], "the lock no longer matches pyproject.toml: `bash tools/lock.sh` renews it"


@pytest.mark.parametrize("entry", lock.LOCKS, ids=lambda entry: entry.path.name)
def test_the_pins_satisfy_pyproject_on_each_supported_platform(entry: Any) -> None:
    with open(REPO / "pyproject.toml", "rb") as f:
        project = tomllib.load(f)["project"]
    wanted = [(Requirement(r), "") for r in project["dependencies"]]
    wanted += [(Requirement(r), extra) for extra in entry.extras
               for r in project["optional-dependencies"][extra]]
    for platform in entry.platforms:
        for python in entry.pythons:
            environment = _environment(platform, python)
            pinned = _pinned(entry.path, environment)
            for requirement, extra in wanted:
                if requirement.marker is not None and not requirement.marker.evaluate({**environment, "extra": extra}):
                    continue
                name = canonicalize_name(requirement.name)
                assert name in pinned, f"{entry.path.name}: {requirement} not pinned for {platform}, {python}"
                assert requirement.specifier.contains(pinned[name], prereleases=True), \
                    f"{entry.path.name}: {name}=={pinned[name]} does not satisfy {requirement} ({platform}, {python})"
    if "ros" not in entry.extras:
        full = _pins(lock.LOCKS[0].path)
        assert set(_pins(entry.path)) <= set(full), "the system-ROS lock pins versions the full lock does not"


def test_this_environment_is_what_the_lock_pins() -> None:
    entry = lock.LOCKS[1] if os.environ.get("PANTOMON_SYSTEM_ROS", "0") == "1" else lock.LOCKS[0]
    environment = {**default_environment(), "extra": ""}
    differ = {}
    for name, version in _pinned(entry.path, environment).items():
        try:
            installed = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            installed = "not installed"
        if installed != version:
            differ[name] = f"{installed} installed, {version} locked"
    assert differ == {}, f"this environment is not {entry.path.name}'s (bash tools/setup.sh installs it): {differ}"


def test_pylock_holds_the_same_pins_as_the_lock() -> None:
    """pylock.toml (PEP 751, written by tools/lock.sh from requirements/lock.txt) pins each package at lock.txt's
    version, and no other package."""
    pylock = tomllib.loads((REPO / "pylock.toml").read_text())
    assert pylock["lock-version"] == "1.0"
    standard = {(canonicalize_name(p["name"]), p["version"]) for p in pylock["packages"]}
    ours = {(name, version) for name, version, _ in _pins(REPO / "requirements" / "lock.txt")}
    assert standard == ours
