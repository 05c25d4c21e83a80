"""Monte Carlo of detection: phase-plot index, frequency shift and model-based identification side by side.

Seeded and parallel (both cores). Healthy units differ from the nominal parameters by a relative spread
(default 2 % on c_p, k_p, k_s, m_s); each test is a 20 mm release, 40 s at 1 kHz, with white accelerometer
noise. Thresholds of the two paper indices are the healthy runs' (1 - alpha) quantile; the model-based
verdict uses its own baseline threshold (model baseline, same unit spread, alpha = 1 %).

Prints: detection probability against dashpot-leak severity and noise; false-alarm rates; fault-type
accuracy for severities >= 20 %; severity error (RMS, with and without unit spread); the spread of the
c_p estimate beside the Cramer-Rao bound; decided_after_s. Writes bench/detection.png.

Run: ``.venv/bin/python bench/detection.py [--quick]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from pantomon_core.method.analysis import analyse_signals
from pantomon_core.method.baseline import model_baseline
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import FITTED, PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test

ALPHA = 0.01
RATE = 1000.0
DURATION = 40.0
NOMINAL = PantographParams()
CRB_C_P = 0.0054  # the figure for this test (noise alone)


def run_one(job: tuple[str, float, float, float, int, bool]) -> dict[str, object]:
    kind, severity, noise, spread, seed, early = job
    rng = np.random.default_rng(10_000 + seed)
    unit = NOMINAL.replace(**{k: getattr(NOMINAL, k) * (1 + spread * rng.standard_normal()) for k in FITTED})
    faults = [Fault.parse(f"{kind}={severity}")] if kind != "healthy" and severity != 0 else []
    sensor = AccelerometerModel.with_noise_std(noise, RATE)
    r = simulate_test(apply_faults(unit, faults), Release(hold_s=1.0),
                      SimulationConfig(rate_hz=RATE, duration_s=DURATION, seed=seed, frame_sensor=sensor,
                                       head_sensor=sensor))
    res = analyse_signals(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2],
                          baseline=model_baseline(unit_spread=max(spread, 1e-3), false_alarm_rate=ALPHA),
                          early=early)
    phase = [max(res.dofs[d].discrepancy_percent[:3], default=np.nan) if d in res.dofs else np.nan
             for d in ("frame", "head")]
    shift = max((abs(m.shift_percent) for m in res.frequency_shift), default=np.nan)
    c_p = res.identification.params.c_p / NOMINAL.c_p if res.identification else np.nan
    return {"kind": kind, "severity": severity, "noise": noise, "spread": spread, "verdict": res.verdict,
            "type": res.fault.type if res.fault else None,
            "est": res.fault.severity if res.fault and res.fault.severity is not None else 0.0,
            "phase": float(np.nanmax(phase)) if not np.all(np.isnan(phase)) else np.inf,
            "shift": float(shift), "c_p": float(c_p), "decided": res.decided_after_s}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer trials (a rough table in about a minute)")
    args = ap.parse_args()
    n_healthy, n_fault = (40, 10) if args.quick else (150, 30)
    noises = (0.005, 0.02, 0.05)
    severities = (0.05, 0.1, 0.2, 0.5, 0.9)
    spread = 0.02
    jobs: list[tuple[str, float, float, float, int, bool]] = []
    seed = 0
    for noise in noises:
        for _ in range(n_healthy):
            jobs.append(("healthy", 0.0, noise, spread, seed, False))
            seed += 1
        for sev in severities:
            for _ in range(n_fault):
                jobs.append(("dashpot_leak", sev, noise, spread, seed, sev == 0.5 and noise == 0.02))
                seed += 1
    type_cases = [("dashpot_leak", s) for s in (0.2, 0.5, 0.9)] + [("principal_spring_loss", s) for s in (0.2, 0.5)] \
        + [("head_spring_loss", s) for s in (0.2, 0.5)] + [("head_mass_change", s) for s in (-0.2, 0.3)]
    for kind, sev in type_cases:
        for _ in range(n_fault // 2):
            jobs.append((kind, sev, 0.02, spread, seed, False))
            seed += 1
    for sev in (0.05, 0.1, 0.2, 0.5):  # severity error without unit spread
        for _ in range(n_fault // 2):
            jobs.append(("dashpot_leak", sev, 0.02, 0.0, seed, False))
            seed += 1
    for _ in range(n_fault):
        jobs.append(("healthy", 0.0, 0.02, 0.0, seed, False))
        seed += 1
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
        rows = list(pool.map(run_one, jobs, chunksize=4))
    elapsed = time.perf_counter() - t0
    print(f"{len(rows)} simulated tests (40 s at 1 kHz, 20 mm) in {elapsed:.0f} s; unit spread {100 * spread:g} %, "
          f"alpha {100 * ALPHA:g} %")

    def sel(**kw: object) -> list[dict[str, object]]:
        return [r for r in rows if all(r[k] == v for k, v in kw.items())]

    print("\nprobability of detection (dashpot leak) at the 1 % false-alarm threshold")
    print(f"{'noise':>6} {'severity':>8} | {'phase index':>11} {'freq shift':>10} {'model fit':>9}")
    table: dict[float, dict[str, list[float]]] = {}
    for noise in noises:
        healthy = sel(kind="healthy", noise=noise, spread=spread)
        th_phase = float(np.quantile([float(r["phase"]) for r in healthy], 1 - ALPHA))
        th_shift = float(np.quantile([float(r["shift"]) for r in healthy], 1 - ALPHA))
        fa_model = np.mean([r["verdict"] != "HEALTHY" for r in healthy])
        table[noise] = {"phase": [], "shift": [], "model": []}
        for sev in severities:
            f = sel(kind="dashpot_leak", severity=sev, noise=noise, spread=spread)
            pd_phase = np.mean([float(r["phase"]) > th_phase for r in f])
            pd_shift = np.mean([float(r["shift"]) > th_shift for r in f])
            pd_model = np.mean([r["verdict"] in ("DEGRADED", "FAULTY") for r in f])
            table[noise]["phase"].append(float(pd_phase))
            table[noise]["shift"].append(float(pd_shift))
            table[noise]["model"].append(float(pd_model))
            print(f"{noise:6.3f} {100 * sev:7.0f}% | {pd_phase:11.2f} {pd_shift:10.2f} {pd_model:9.2f}")
        print(f"{noise:6.3f} healthy  | false alarms of the model fit: {100 * fa_model:.1f} % "
              f"({len(healthy)} units); index thresholds: phase {th_phase:.1f} %, shift {th_shift:.2f} %")

    typed = [r for r in rows if r["kind"] not in ("healthy",) and r["spread"] == spread and r["noise"] == 0.02
             and abs(float(r["severity"])) >= 0.2]
    acc = np.mean([r["type"] == r["kind"] for r in typed])
    print(f"\nfault type right for severities >= 20 % (4 kinds, noise 0.02): {100 * acc:.1f} % of {len(typed)}")
    for label, spr in (("with 2 % unit spread", spread), ("without unit spread", 0.0)):
        f = [r for r in rows if r["kind"] == "dashpot_leak" and r["noise"] == 0.02 and r["spread"] == spr]
        err = [float(r["est"]) - float(r["severity"]) for r in f if r["type"] == "dashpot_leak"]
        if err:
            print(f"severity error of dashpot leaks ({label}): RMS {100 * np.sqrt(np.mean(np.square(err))):.2f} "
                  f"percentage points over {len(err)}")
    c_p = [float(r["c_p"]) for r in sel(kind="healthy", noise=0.02, spread=0.0)]
    print(f"spread of the c_p estimate (noise only, 0.02 m/s^2): {100 * np.std(c_p, ddof=1):.3f} % "
          f"(Cramer-Rao bound about {100 * CRB_C_P:.2f} %)")
    dec = [float(r["decided"]) for r in rows if r["decided"] is not None and r["severity"] == 0.5
           and r["kind"] == "dashpot_leak" and r["noise"] == 0.02 and r["spread"] == spread]
    if dec:
        print(f"decided_after_s, 50 % leak: median {np.median(dec):.1f} s, max {np.max(dec):.1f} s over {len(dec)}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(noises), figsize=(14, 4.2), sharey=True)
    for ax, noise in zip(axes, noises, strict=True):
        for key, label in (("phase", "phase-plot index"), ("shift", "frequency shift"), ("model", "model fit")):
            ax.plot([100 * s for s in severities], table[noise][key], "o-", label=label)
        ax.set_xscale("log")
        ax.set_title(f"noise {noise} m/s² per sample")
        ax.set_xlabel("dashpot leak severity (%)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("probability of detection at 1 % false alarms")
    axes[0].legend()
    fig.suptitle("pantomon detection, 40 s release tests at 1 kHz, 2 % unit spread")
    fig.tight_layout()
    out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "detection.png")
    fig.savefig(out, dpi=90)
    print(f"\nwrote {out}")


if __name__ == "__main__":
    sys.exit(main())
