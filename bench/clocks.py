"""Two accelerometers on clocks of their own judged as with one clock: the same seeds and tests recorded with shared
stamps and with independent clocks, side by side.

Each test is a release test of the rig (20 mm preload, the head at the frame's offset, 2 s hold, 40 s recorded;
white noise 0.02 m/s^2 per sample at 1 kHz, the same density at every rate, a 0.05 m/s^2 bias; the test events
with the plan's initial state) of a healthy pantograph, a 90 % dashpot leak and a broken head spring (50 %),
simulated by the rig's simulator with each accelerometer on a clock of its own
(:class:`pantomon_core.rig.accelerometer.SensorClock`):

- ``1 kHz / 1 kHz +-200 ppm``: the frame's clock 200 ppm fast and 0.3 ms late, the head's 200 ppm slow;
- ``1 kHz / 800 Hz``: the head at 800 Hz, 0.7 ms after the frame;
- ``500 Hz / 2 kHz``: the frame at 500 Hz, the head at 2 kHz;

each with stamp jitter 0 and 50 us (uniform, peak). Beside each, the same seed and test with both accelerometers on
the time base's clock (the lower rate), sharing its stamps: the noise in the signal's band is the same realisation
(one white process in true time, :class:`pantomon_core.rig.simulation.BoxNoise`), so the differences are the
pairing's. Printed per case, test and seed: the verdicts and faults (shared, own clocks), the largest difference of
the four identified parameters in units of the shared-clock result's 1-sigma, the largest relative difference of
the first four pair distances of each DOF, and the decided time; then the worst per case against the targets:
parameters within 0.3 sigma, verdicts identical, pair distances within 1 % (at 1 kHz).

Run: ``.venv/bin/python bench/clocks.py [--quick] [--seeds 3] [--jobs 2]``
"""

from __future__ import annotations

import argparse
import math
import os
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from progress import Progress, expect

from pantomon_core.io import messages
from pantomon_core.method.pipeline import judge_recording
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import FITTED, PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel, SensorClock
from pantomon_core.rig.plan import TestPlan
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test

NOISE_MPS2 = 0.02
BIAS_MPS2 = 0.05
DURATION_S = 40.0
TESTS = ("healthy", "dashpot_leak=0.9", "head_spring_loss=0.5")
CASES: dict[str, tuple[SensorClock, SensorClock]] = {
    "1 kHz / 1 kHz +-200 ppm": (SensorClock(clock_ppm=200.0, offset_s=3e-4), SensorClock(clock_ppm=-200.0)),
    "1 kHz / 800 Hz": (SensorClock(), SensorClock(rate_hz=800.0, offset_s=7e-4)),
    "500 Hz / 2 kHz": (SensorClock(rate_hz=500.0), SensorClock(rate_hz=2000.0, offset_s=1e-4)),
}
JITTERS_S = (0.0, 50e-6)
PAIRS = 4
TARGET_SIGMA = 0.3
TARGET_PAIRS = 0.01


@dataclass(frozen=True)
class Job:
    """One recording to judge: its case (None: the shared-clock reference), clocks, test and seed."""

    case: str | None
    frame: SensorClock
    head: SensorClock
    test: str
    seed: int


def judge(job: Job) -> dict[str, Any]:
    """Simulate and judge one recording (in a worker process): its verdict, fault, identified parameters and their
    1-sigma, pair distances and decided time."""
    sensor = AccelerometerModel.with_noise_std(NOISE_MPS2, 1000.0, bias_mps2=(0.0, 0.0, BIAS_MPS2))
    faults = [] if job.test == "healthy" else [Fault.parse(job.test)]
    plant = apply_faults(PantographParams(), faults)
    config = SimulationConfig(rate_hz=1000.0, duration_s=DURATION_S, seed=job.seed, frame_sensor=sensor,
                              head_sensor=sensor, frame_clock=job.frame, head_clock=job.head)
    plan = TestPlan(Release(0.02, 2.0), 0.0, DURATION_S - 2.0, plant.params, config.coupling, config.limits)
    t0 = time.perf_counter()
    rec = simulate_test(plant, plan, config)
    assert plan.release_s is not None
    events = [messages.test_event("bench", "start", 0.0, plan.excitation.describe()),
              messages.test_event("bench", "release", plan.release_s),
              messages.test_event("bench", "end", DURATION_S)]
    simulated = time.perf_counter() - t0
    result = judge_recording(rec.stamps("frame"), rec.frame_specific_force, rec.stamps("head"),
                             rec.head_specific_force, events).as_dict()
    ident = result.get("identification") or {}
    return {"job": job, "verdict": result["verdict"], "fault": (result.get("fault") or {}).get("type"),
            "severity": (result.get("fault") or {}).get("severity"), "params": ident.get("params"),
            "sigma": ident.get("relative_std"), "decided": result.get("decided_after_s"),
            "pairs": {dof: d["pair_distances_m"][:PAIRS] for dof, d in result.get("dofs", {}).items()},
            "pairing": (result.get("sensors") or {}).get("pairing"), "rate": (result.get("test") or {}).get("rate_hz"),
            "analysis_s": time.perf_counter() - t0 - simulated, "simulation_s": simulated}


SECONDS_PER_RECORDING = 1.0
"""About how long one recording takes to simulate and judge on one quiet core (for the expected run time)."""


def reference_clock(frame: SensorClock, head: SensorClock) -> SensorClock:
    """The time base's clock (the lower rate's, the frame's on a tie), without jitter: both sensors on it share
    their stamps."""
    base = frame if frame.true_rate_hz(1000.0) <= head.true_rate_hz(1000.0) else head
    return replace(base, jitter_s=0.0, delay_s=0.0)


def compare(shared: dict[str, Any], own: dict[str, Any]) -> dict[str, Any]:
    """The differences of ``own`` from ``shared``: parameters in units of the shared result's 1-sigma, pair
    distances relative."""
    out: dict[str, Any] = {"verdicts": (shared["verdict"], own["verdict"]), "faults": (shared["fault"], own["fault"]),
                           "same": (shared["verdict"], shared["fault"]) == (own["verdict"], own["fault"]),
                           "decided": (shared["decided"], own["decided"])}
    if shared["params"] and own["params"]:
        out["sigmas"] = {k: abs(math.log(own["params"][k] / shared["params"][k])) / shared["sigma"][k] for k in FITTED}
    worst = 0.0
    for dof, pairs in shared["pairs"].items():
        for a, b in zip(pairs, own["pairs"].get(dof, []), strict=False):
            worst = max(worst, abs(b / a - 1.0))
    out["pairs"] = worst
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="one seed, two tests, 50 us of jitter only (about a minute)")
    ap.add_argument("--seeds", type=int, default=3, help="seeds per test (default 3)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes")
    args = ap.parse_args(argv)
    seeds = range(1 if args.quick else args.seeds)
    tests = TESTS[:2] if args.quick else TESTS
    jitters = JITTERS_S[1:] if args.quick else JITTERS_S
    jobs: list[Job] = []
    references: dict[tuple[str, str, int], Job] = {}
    for case, (frame, head) in CASES.items():
        base = reference_clock(frame, head)
        for test in tests:
            for seed in seeds:
                references[(case, test, 100 + seed)] = Job(None, base, base, test, 100 + seed)
                for jitter in jitters:
                    jobs.append(Job(case, replace(frame, jitter_s=jitter), replace(head, jitter_s=jitter), test,
                                    100 + seed))
    all_jobs = list(references.values()) + jobs
    expect("bench/clocks.py", len(all_jobs) * SECONDS_PER_RECORDING / max(1, min(args.jobs, 2)),
           f"{len(all_jobs)} recordings simulated and judged on {args.jobs} worker(s)")
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max(1, args.jobs)) as pool:
        results = list(Progress("recordings", len(all_jobs)).iterate(pool.map(judge, all_jobs)))
    wall = time.perf_counter() - t0
    by_job = {id(j): r for j, r in zip(all_jobs, results, strict=True)}
    print(f"{len(all_jobs)} recordings ({len(references)} with shared stamps) simulated and judged in {wall:.0f} s "
          f"on {args.jobs} worker(s); load average {os.getloadavg()[0]:.1f} at the end")
    header = (f"{'case':<24} {'jitter':>6} {'test':<21} {'seed':>4}  {'verdict shared -> own clocks':<36} "
              f"{'max |d|/sigma':>13} {'c_p k_p k_s m_s (sigma)':<24} {'pairs':>6} {'decided (s)':>12}")
    print(header)
    print("-" * len(header))
    worst: dict[str, dict[str, Any]] = {}
    for job in jobs:
        assert job.case is not None
        ref = references[(job.case, job.test, job.seed)]
        shared, own = by_job[id(ref)], by_job[id(job)]
        c = compare(shared, own)
        sig = c.get("sigmas") or {}
        cells = " ".join(f"{sig[k]:.2f}" for k in FITTED) if sig else "-"
        largest = max(sig.values()) if sig else math.nan
        verdict = f"{shared['verdict']}/{shared['fault'] or '-'} -> {own['verdict']}/{own['fault'] or '-'}"
        decided = "/".join("-" if d is None else f"{d:.1f}" for d in c["decided"])
        print(f"{job.case:<24} {1e6 * job.frame.jitter_s:>4.0f}us {job.test:<21} {job.seed:>4}  {verdict:<36} "
              f"{largest:>13.3f} {cells:<24} {100 * c['pairs']:>5.2f}% {decided:>12}")
        w = worst.setdefault(job.case, {"sigma": 0.0, "pairs": 0.0, "same": True, "n": 0, "rate": own["rate"],
                                        "shared_rate": shared["rate"], "analysis_s": 0.0})
        w["sigma"] = max(w["sigma"], largest if sig else 0.0)
        w["pairs"] = max(w["pairs"], c["pairs"])
        w["same"] = w["same"] and c["same"] and own["pairing"] == "resampled" and shared["pairing"] == "shared stamps"
        w["n"] += 1
        w["analysis_s"] = max(w["analysis_s"], own["analysis_s"])
    print()
    print(f"{'case':<24} {'tests':>5} {'time base':>10} {'verdicts':>9} {'max |d|/sigma':>14} {'max pairs':>10}  "
          f"{'slowest analysis':>16}  targets")
    failed = 0
    for case, w in worst.items():
        met = w["same"] and w["sigma"] <= TARGET_SIGMA and (w["pairs"] <= TARGET_PAIRS or w["rate"] < 999.0)
        failed += not met
        print(f"{case:<24} {w['n']:>5} {w['rate']:>8.6g} Hz {'same' if w['same'] else 'DIFFER':>9} "
              f"{w['sigma']:>14.3f} {100 * w['pairs']:>9.2f}%  {w['analysis_s']:>15.2f}s  "
              f"{'met' if met else 'NOT MET'} (sigma <= {TARGET_SIGMA}, verdicts identical, pairs <= "
              f"{100 * TARGET_PAIRS:g} % at 1 kHz)")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
