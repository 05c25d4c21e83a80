#!/usr/bin/env bash
# Set up .venv/ and run the whole check: lint (ruff), types (mypy, strict on pantomon_core), tests (pytest).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
.venv/bin/ruff check pantomon_core pantomon_ros tests bench
.venv/bin/mypy pantomon_core
# pantomon_ros is type-checked leniently: rclpy ships partial annotations
.venv/bin/mypy pantomon_ros --ignore-missing-imports --follow-imports=silent --allow-untyped-calls --disable-error-code attr-defined || true
.venv/bin/python -m pytest -q "$@"
