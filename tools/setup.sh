#!/usr/bin/env bash
# Create .venv/ in the repo root and install pantomon into it (editable) with the versions the lock pins
# (requirements/lock.txt: the ROS 2 Jazzy wheels, the `ros` extra, with the `test` and `fleet` extras; with
# PANTOMON_SYSTEM_ROS=1, where rclpy comes from a ROS 2 install, requirements/lock-system-ros.txt without them),
# link the package's ROS files into .venv/, and install PostgreSQL and Chromium (Debian packages) when missing.
# One line per step, with its usual duration. `bash tools/lock.sh` renews the lock.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-python3}"
UV_VERSION=0.13.15  # the installer (resolution and downloads in parallel); the lock fixes what it installs
started=$SECONDS
step_started=$SECONDS
step() {  # step N "what" "usual duration"
    step_started=$SECONDS
    echo "setup: [$1/6] $2 (usually $3) ..."
}
took() {
    echo "setup:       done in $((SECONDS - step_started)) s"
}

lock=requirements/lock.txt
extras="ros,test,fleet"
if [ "${PANTOMON_SYSTEM_ROS:-0}" = "1" ]; then
    lock=requirements/lock-system-ros.txt
    extras="test,fleet"
fi

step 1 "the environment .venv/ ($("$PY" --version 2>&1))" "a few seconds; nothing when it exists"
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
took

step 2 "uv $UV_VERSION, the installer" "5-15 s; nothing when it is there"
if [ "$(.venv/bin/uv --version 2>/dev/null | cut -d' ' -f2)" != "$UV_VERSION" ]; then
    .venv/bin/python -m pip install --quiet --disable-pip-version-check "uv==$UV_VERSION" 2>/dev/null \
        || echo "setup:       could not install uv: installing with pip instead (about 3 min instead of 30 s)" >&2
fi
took

step 3 "the packages $lock pins, and pantomon editable with the extras $extras" \
    "up to 2 min on a fresh clone, longer with pip; seconds when up to date"
if ! .venv/bin/python tools/lock.py check; then
    echo "setup:       installing the lock anyway, with what pyproject.toml adds resolved on top" >&2
fi
if [ -x .venv/bin/uv ]; then
    # --compile-bytecode: the installed packages' .pyc, as pip writes them (uv does not by default)
    .venv/bin/uv pip install --quiet --compile-bytecode --python .venv/bin/python -r "$lock" -e ".[${extras}]"
else
    .venv/bin/python -m pip install --quiet --disable-pip-version-check --upgrade pip
    .venv/bin/python -m pip install --quiet --disable-pip-version-check -r "$lock" -e ".[${extras}]"
fi
took

# An editable install copies none of pyproject.toml's data files (the ament index marker, package.xml, launch and
# config files, lib/pantomon_ros/<node>, the schemas): link each into .venv/ from that list, so `ros2 run` and
# `ros2 launch` find the package with .venv on AMENT_PREFIX_PATH, and edits in the tree take effect at once.
step 4 "the package's ROS files linked into .venv/ (share/, lib/pantomon_ros/)" "under 1 s"
.venv/bin/python -c '
import glob, sys, tomllib
from pathlib import Path
with open("pyproject.toml", "rb") as f:
    data_files = tomllib.load(f)["tool"]["setuptools"]["data-files"]
for dest, patterns in data_files.items():
    for source in sorted(p for pattern in patterns for p in glob.glob(pattern)):
        target = Path(sys.prefix, dest, Path(source).name)
        target.parent.mkdir(parents=True, exist_ok=True)
        if target.is_symlink() or target.exists():
            target.unlink()
        target.symlink_to(Path(source).resolve())
'
took

# The project's own bytecode, written now: where PYTHONDONTWRITEBYTECODE is set (as on this project's machine) every
# process would compile the sources it imports again, about 0.2 s for `pantomon analyse` and for each node.
step 5 "pantomon's bytecode" "2 s"
.venv/bin/python -m compileall -q pantomon_core pantomon_cli pantomon_ros
took

step 6 "PostgreSQL 15 and Chromium (Debian packages), when missing" "nothing when they are installed; else as long as apt-get takes"
# PostgreSQL for the fleet store's tests against a real server
bash tools/postgres.sh
# Headless Chromium (Debian's package) for the report's and the console's browser tests, when it is missing and
# apt-get exists (CI containers run as root; elsewhere they skip without a browser; the console's fail under CI=true).
if ! command -v chromium >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = "0" ]; then
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
        || echo "setup: could not install chromium; the browser tests will skip (the console's fail under CI=true)" >&2
fi
took
echo "setup: .venv/ ready in $((SECONDS - started)) s (.venv/bin/pantomon; $lock)"
