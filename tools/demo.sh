#!/usr/bin/env bash
# Set up .venv/ and run the main job: `pantomon demo`, the live ROS 2 graph with the simulated plant (a healthy
# test and a faulty one; bags, figures and logs in out/demo/).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
.venv/bin/pantomon demo --out out/demo "$@"
