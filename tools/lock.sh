#!/usr/bin/env bash
# Renew the lock: every version tools/setup.sh installs, in two compiled requirements files resolved for every
# platform (uv pip compile --universal, from Python 3.11 on):
#   requirements/lock.txt             the ros, test and fleet extras (the Jazzy wheels: the default set-up)
#   requirements/lock-system-ros.txt  the test and fleet extras, at the same versions (PANTOMON_SYSTEM_ROS=1)
#
#   bash tools/lock.sh             # after a change of pyproject.toml's dependencies: the other pins are kept
#   bash tools/lock.sh --upgrade   # every package at the newest version pyproject.toml allows
#
# Then each file is checked to install on its supported platforms (Linux x86_64, and aarch64 without the Jazzy
# wheels, which exist for x86_64 only; Python 3.11 and 3.12), and records a digest of what it was compiled from
# (tools/lock.py): tests/project/test_lock.py fails while pyproject.toml's dependencies differ from the lock's.
# pylock.toml (the repository's root) holds lock.txt's pins in the standard lock format (PEP 751). Needs the
# package index, and .venv/ (bash tools/setup.sh) for uv. Commit the two files with the change that needed them.
set -euo pipefail
cd "$(dirname "$0")/.."
uv=.venv/bin/uv
if [ ! -x "$uv" ]; then
    echo "lock.sh: no $uv: run bash tools/setup.sh first" >&2
    exit 2
fi
compile=("$uv" pip compile --quiet --universal --python-version 3.11 --custom-compile-command "bash tools/lock.sh")
echo "lock.sh: resolving requirements/lock.txt (about 10 s) ..."
"${compile[@]}" "$@" pyproject.toml --extra ros --extra test --extra fleet -o requirements/lock.txt
echo "lock.sh: resolving requirements/lock-system-ros.txt at the same versions ..."
"${compile[@]}" "$@" pyproject.toml --extra test --extra fleet -c requirements/lock.txt \
    -o requirements/lock-system-ros.txt
.venv/bin/python tools/lock.py stamp
# the same pins in the standard lock format (PEP 751), for the tools that read it; requirements/lock.txt stays
# what tools/setup.sh installs (tests/project/test_lock.py checks that the two pin the same versions)
echo "lock.sh: writing pylock.toml from requirements/lock.txt ..."
"${compile[@]}" requirements/lock.txt --format pylock.toml -o pylock.toml
# every pin installable on each supported platform (a wheel for it, or a source distribution)
.venv/bin/python -c '
import subprocess, sys
sys.path.insert(0, "tools")
from lock import LOCKS
for lock in LOCKS:
    for platform in lock.platforms:
        for python in lock.pythons:
            print(f"lock.sh: {lock.path.name} on {platform}, Python {python} ...", flush=True)
            subprocess.run([sys.argv[1], "pip", "compile", "--quiet", "--no-header", str(lock.path),
                            "--python-platform", platform, "--python-version", python, "-o", "/dev/null"], check=True)
' "$uv"
echo "lock.sh: done; commit requirements/lock.txt, requirements/lock-system-ros.txt and pylock.toml"
