"""The lock's bookkeeping (standard library only: it runs before anything is installed).

The lock is two compiled requirements files (``uv pip compile --universal``, written by ``bash tools/lock.sh``):
every version ``tools/setup.sh`` installs, for every platform. Each records a digest of what it was compiled from
(pyproject.toml's ``requires-python``, dependencies and the extras it holds), so that a change of pyproject.toml's
dependencies without a renewed lock is found:

    python tools/lock.py stamp     # after uv has written the files (tools/lock.sh does it)
    python tools/lock.py check     # exit 1, with what to do, when a lock no longer matches pyproject.toml
"""

from __future__ import annotations

import hashlib
import json
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PYPROJECT = REPO / "pyproject.toml"
DIGEST_PREFIX = "# pyproject.toml's dependencies: sha256:"


@dataclass(frozen=True)
class Lock:
    """One lock file: the extras it holds, when the set-up uses it, the platforms it must install on (checked by
    tools/lock.sh: uv's platform names, Python versions)."""

    path: Path
    extras: tuple[str, ...]
    used: str
    platforms: tuple[str, ...]
    pythons: tuple[str, ...] = ("3.11", "3.12")


LOCKS = (
    # the Jazzy wheels on the index exist for Linux x86_64 only
    Lock(REPO / "requirements" / "lock.txt", ("ros", "test", "fleet"), "the Jazzy wheels (the default)",
         ("x86_64-unknown-linux-gnu",)),
    Lock(REPO / "requirements" / "lock-system-ros.txt", ("test", "fleet"),
         "PANTOMON_SYSTEM_ROS=1 (rclpy from a ROS 2 install)",
         ("x86_64-unknown-linux-gnu", "aarch64-unknown-linux-gnu")),
)


def digest(extras: tuple[str, ...], pyproject: Path = PYPROJECT) -> str:
    """SHA-256 of what a lock of ``extras`` is compiled from: pyproject.toml's requires-python, its dependencies and
    those extras (as parsed: comments and layout do not count)."""
    with open(pyproject, "rb") as f:
        project = tomllib.load(f)["project"]
    inputs = {"requires-python": project.get("requires-python", ""), "dependencies": project.get("dependencies", []),
              "extras": {name: project.get("optional-dependencies", {}).get(name, []) for name in extras}}
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


def recorded(lock: Lock) -> str | None:
    """The digest a lock file records, None if none."""
    if not lock.path.is_file():
        return None
    for line in lock.path.read_text().splitlines():
        if line.startswith(DIGEST_PREFIX):
            return line.removeprefix(DIGEST_PREFIX).split()[0]
    return None


def stamp(lock: Lock) -> None:
    """Record the digest of pyproject.toml in the lock file, after uv's header."""
    lines = [line for line in lock.path.read_text().splitlines() if not line.startswith(DIGEST_PREFIX)]
    at = next((i for i, line in enumerate(lines) if not line.startswith("#")), len(lines))
    lines.insert(at, f"{DIGEST_PREFIX}{digest(lock.extras)} (extras: {', '.join(lock.extras)}; "
                     "tools/lock.sh writes it)")
    lock.path.write_text("\n".join(lines) + "\n")


def stale() -> list[str]:
    """What no longer matches pyproject.toml, one line per lock file."""
    out = []
    for lock in LOCKS:
        name = lock.path.relative_to(REPO)
        found = recorded(lock)
        if found is None:
            out.append(f"{name}: missing, or without the digest of pyproject.toml")
        elif found != digest(lock.extras):
            out.append(f"{name}: compiled from other dependencies than pyproject.toml's")
    return out


def main(argv: list[str]) -> int:
    if argv[1:] == ["stamp"]:
        for lock in LOCKS:
            stamp(lock)
        return 0
    if argv[1:] == ["check"]:
        problems = stale()
        for problem in problems:
            print(f"lock: {problem}; `bash tools/lock.sh` renews the lock", file=sys.stderr)
        return 1 if problems else 0
    print("usage: python tools/lock.py stamp|check", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv))
