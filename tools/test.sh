#!/usr/bin/env bash
# Set up .venv/ and run the whole check: lint (ruff), types (mypy strict on every package), tests (pytest).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
.venv/bin/ruff check pantomon_core pantomon_cli pantomon_ros tests bench
.venv/bin/mypy pantomon_core pantomon_cli pantomon_ros
.venv/bin/python -m pytest -q "$@"
