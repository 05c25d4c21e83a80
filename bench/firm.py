"""When the live judge's verdict becomes firm (``pantomon_core.method.early``), by fault and noise.

Looks are taken as the judge takes them (the samples received so far, every 0.5 s of response from 1 s after
the release); prints per case the median and worst response (s after the release) at which the verdict became
firm, how often the firm verdict equals the end-of-test verdict (``analyse_signals`` of the whole recording),
and the time per look. ``unit-spread``: healthy units whose parameters are 2 % (1 sigma) off the nominal
ones (the model baseline's assumed spread): the false alarms of the firm verdict. 1 kHz, 20 mm release,
2 s hold, 45 s recorded. Run:
``.venv/bin/python bench/firm.py [--seeds N] [--quick]`` (``--quick``: one seed of a healthy unit and a 50 % leak at
0.02 m/s^2: that it runs, not its figures)
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from progress import Progress, expect

from pantomon_core.errors import AnalysisError
from pantomon_core.method.analysis import analyse_signals
from pantomon_core.method.baseline import model_baseline
from pantomon_core.method.decision import FirmVerdict, Look
from pantomon_core.method.early import look
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import FITTED, PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test

CASES = ("", "unit-spread", "dashpot_leak=0.1", "dashpot_leak=0.5", "dashpot_leak=0.9", "principal_spring_loss=0.3",
         "head_spring_loss=0.3")
NOISES = (0.005, 0.02)
QUICK_CASES = ("", "dashpot_leak=0.5")
SECONDS_PER_TEST = 0.8
"""About the wall time of one test (simulated, its looks and its end-of-test judgement) on this project's machine, s
(the expected run time)."""


def run(fault: str, noise: float, seed: int) -> tuple[Look | None, tuple[str, str | None], float]:
    params = PantographParams()
    baseline = model_baseline(params)
    unit = params
    if fault == "unit-spread":  # a healthy unit: its parameters 2 % (1 sigma) off the nominal ones
        rng = np.random.default_rng(seed)
        unit = params.replace(**{k: getattr(params, k) * (1 + 0.02 * rng.standard_normal()) for k in FITTED})
        fault = ""
    sensor = AccelerometerModel.with_noise_std(noise, 1000.0)
    r = simulate_test(apply_faults(unit, [Fault.parse(fault)] if fault else []), Release(hold_s=2.0),
                      SimulationConfig(rate_hz=1000.0, duration_s=45.0, seed=seed, frame_sensor=sensor,
                                       head_sensor=sensor))
    assert r.release_s is not None
    t, f, h = r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2]
    tracker = FirmVerdict()
    spent = 0.0
    for now in np.arange(r.release_s, t[-1], 0.05):
        if not tracker.due(now - r.release_s):
            continue
        k = int(np.searchsorted(t, now, side="right"))
        t0 = time.perf_counter()
        try:
            new: Look | None = look(t[:k], f[:k], h[:k], r.release_s, params, baseline, tracker.start)
        except AnalysisError:
            new = None
        spent += time.perf_counter() - t0
        if tracker.add(new) is not None:
            break
    full = analyse_signals(t, f, h, params, r.release_s, baseline=baseline, early=False)
    final = (full.verdict, full.fault.type if full.fault else None)
    return tracker.firm, final, spent / max(1, len(tracker.looks))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=5, help="tests per case (default 5)")
    ap.add_argument("--quick", action="store_true", help="one seed of two cases: that it runs, not its figures")
    args = ap.parse_args()
    cases, noises = (QUICK_CASES, (0.02,)) if args.quick else (CASES, NOISES)
    seeds = 1 if args.quick else args.seeds
    total = len(cases) * len(noises) * seeds
    expect("bench/firm.py", SECONDS_PER_TEST * total, f"{total} simulated tests, one process")
    progress = Progress("tests", total)
    print(f"{'case':<28}{'noise':>7}  {'firm after (median / max), s':<30}{'= final':>8}  {'ms / look':>9}  "
          "firm verdicts")
    for noise in noises:
        for fault in cases:
            times, same, costs, keys = [], 0, [], set()
            for seed in range(1, seeds + 1):
                firm, final, cost = run(fault, noise, seed)
                progress.advance()
                costs.append(cost)
                if firm is not None:
                    times.append(firm.after_release_s)
                    same += firm.key == final
                    keys.add(f"{firm.verdict}{'/' + firm.key[1] if firm.key[1] else ''}")
            when = f"{np.median(times):.1f} / {max(times):.1f}" if times else "never"
            print(f"{fault or 'healthy':<28}{noise:>7g}  {when:<30}{same:>4}/{seeds:<3}  "
                  f"{1000 * np.mean(costs):>9.0f}  {', '.join(sorted(keys))}  ({len(times)} firm)", flush=True)


if __name__ == "__main__":
    main()
