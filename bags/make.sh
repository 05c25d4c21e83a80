#!/usr/bin/env bash
# Remake every sample recording in bags/ and the baseline built from the healthy ones (bags/README.md says
# what each holds). Deterministic: the same seeds give the same samples.
#   bash bags/make.sh            (uses .venv/bin/pantomon; PANTOMON=... to use another)
set -euo pipefail
cd "$(dirname "$0")"
P="${PANTOMON:-../.venv/bin/pantomon}"
# 100 Hz, a little white noise (5 mm/s^2 per axis) and the LSB of a 16-bit +-16 g accelerometer
# (4.8 mm/s^2): realistic, and small once compressed (mcap, zstd chunks)
COMMON=(--rate 100 --noise 0.005 --resolution 0.0048)

rm -rf healthy dashpot_leak_90 head_spring_loss_50 principal_spring_loss_30 hinge_friction_10 \
    paper_healthy paper_dashpot_leak_90 baseline_healthy baseline.json
"$P" simulate --out healthy "${COMMON[@]}" --duration 30 --seed 100 --test-id healthy
"$P" simulate --out dashpot_leak_90 "${COMMON[@]}" --duration 75 --seed 101 --fault dashpot_leak=0.9 \
    --test-id dashpot_leak_90
"$P" simulate --out head_spring_loss_50 "${COMMON[@]}" --duration 30 --seed 102 --fault head_spring_loss=0.5 \
    --test-id head_spring_loss_50
"$P" simulate --out principal_spring_loss_30 "${COMMON[@]}" --duration 30 --seed 103 \
    --fault principal_spring_loss=0.3 --test-id principal_spring_loss_30
"$P" simulate --out hinge_friction_10 "${COMMON[@]}" --duration 30 --seed 104 --fault hinge_friction=0.1 \
    --test-id hinge_friction_10
# the paper's test: the pan head at its equilibrium, recorded from the release itself
"$P" simulate --out paper_healthy "${COMMON[@]}" --duration 30 --seed 105 --head-offset paper --hold 0 \
    --test-id paper_healthy
"$P" simulate --out paper_dashpot_leak_90 "${COMMON[@]}" --duration 75 --seed 106 --head-offset paper --hold 0 \
    --fault dashpot_leak=0.9 --test-id paper_dashpot_leak_90
mkdir -p baseline_healthy
for seed in 1 2 3 4 5; do
    "$P" simulate --out "baseline_healthy/healthy_seed$seed" "${COMMON[@]}" --duration 30 --seed "$seed" \
        --test-id "baseline-$seed"
done
"$P" baseline baseline_healthy/healthy_seed1 baseline_healthy/healthy_seed2 baseline_healthy/healthy_seed3 \
    baseline_healthy/healthy_seed4 baseline_healthy/healthy_seed5 --out baseline.json
du -sh .
