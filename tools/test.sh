#!/usr/bin/env bash
# Set up .venv/ and run the whole check: lint (ruff), types (mypy strict on every package), tests (pytest).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
.venv/bin/ruff check pantomon_core pantomon_cli pantomon_ros tests bench
.venv/bin/mypy pantomon_core pantomon_cli pantomon_ros bench
# Two workers (pytest-xdist): the tests that start ROS 2 nodes run one after another on one of them
# (tests/conftest.py groups them), the numerical tests on the other; the 15 slowest are listed at the end.
.venv/bin/python -m pytest -q -n 2 --dist loadgroup --durations=15 "$@"
