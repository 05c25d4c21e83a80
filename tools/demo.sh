#!/usr/bin/env bash
# Set up .venv/ and run the main job.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
mkdir -p out
rm -rf out/demo_test
.venv/bin/pantomon modal
.venv/bin/pantomon simulate --out out/demo_test
