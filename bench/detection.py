"""Monte Carlo of detection: phase-plot index, frequency shift and model-based identification side by side.

Seeded and parallel (both cores). Healthy units differ from the nominal parameters by a relative spread
(default 2 % on c_p, k_p, k_s, m_s); each test is a 20 mm release, 40 s at 1 kHz, with white accelerometer
noise, from the rig's initial state (pan head at the frame's offset) and, at 0.02 m/s^2, from the paper's (head at
its equilibrium). Each detector's statistic: the phase-plot index's largest |z| (a defined pair's discrepancy over
its healthy spread, :func:`pantomon_core.method.phase_plot.index_test`), the frequency shift's largest |shift| over
its healthy spread (the baseline's parameter spread carried through the model's modes), the model fit's largest
|z|. Side by side: the detection probability at the healthy runs' 1 % quantile of each statistic (1 % false
alarms), the area under each ROC curve (healthy against faulty runs), and the stated-rate rules' own false alarms
(the index test's and the model fit's verdicts, model baseline, same unit spread, alpha = 1 %).

Prints: detection probability and ROC area against dashpot-leak severity and noise; false-alarm rates; fault-type
accuracy for severities >= 20 %; severity error (RMS, with and without unit spread); the spread of the
c_p estimate beside the Cramer-Rao bound; decided_after_s. Writes bench/detection.png.

Then the baseline rows (``bench/baseline_rows.py``): baselines from 5 and 3 healthy recordings with the model's
prior, each fault of 20 % against them, their measured false-alarm rates; a unit judged against 8 (and 5) of its own
healthy tests, 1-5 % dashpot leaks; the test-to-test variation it tolerates; the drift test.

Run: ``.venv/bin/python bench/detection.py [--quick] [--skip-baselines | --only-baselines]`` (``--quick``: a few
tests of each kind, in seconds: that it runs, not its figures)
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np
from progress import Progress, expect

from pantomon_core.method.analysis import analyse_signals
from pantomon_core.method.baseline import Baseline, model_baseline
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.lumped import modal_analysis
from pantomon_core.model.params import FITTED, PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import PAPER_HEAD_OFFSET, RIG_HEAD_OFFSET, Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test

ALPHA = 0.01
RATE = 1000.0
DURATION = 40.0
NOMINAL = PantographParams()
CRB_C_P = 0.0054  # the figure for this test (noise alone)
SECONDS_PER_TEST = 0.55
"""About the CPU time one simulated test takes on this project's machine, s (the expected run time)."""


@dataclass(frozen=True)
class Job:
    """One simulated test: the fault (``healthy`` for none), the noise, the units' spread, the seed, whether its
    early decision is found, and where the pan head is held at the release."""

    kind: str
    severity: float
    noise: float
    spread: float
    seed: int
    early: bool = False
    head_offset: float = RIG_HEAD_OFFSET


@dataclass(frozen=True)
class Trial:
    """What one test gave: the verdicts, the fault type and severity found, each detector's statistic, the c_p
    estimate relative to the nominal and the decided time."""

    kind: str
    severity: float
    noise: float
    spread: float
    head_offset: float
    verdict: str
    phase_verdict: str | None
    type: str | None
    est: float
    phase: float
    shift: float
    model: float
    c_p: float
    decided: float | None


def shift_spread_percent(baseline: Baseline, params: PantographParams = NOMINAL) -> np.ndarray:
    """The healthy 1-sigma of each mode's damped-frequency shift, %: the baseline's parameter covariance carried
    through the modes' sensitivities (central differences of the model's modes)."""
    rows = []
    for k in FITTED:
        f = [np.array([m.damped_frequency_hz for m in modal_analysis(params.replace(
            **{k: getattr(params, k) * np.exp(s)})).modes]) for s in (1e-4, -1e-4)]
        rows.append((np.log(f[0]) - np.log(f[1])) / 2e-4)
    sens = np.array(rows).T  # (modes, 4)
    return np.asarray(100 * np.sqrt(np.einsum("ij,jk,ik->i", sens, baseline.predictive_covariance, sens)))


def run_one(job: Job) -> Trial:
    kind, severity, noise, spread, seed, early, head_offset = (job.kind, job.severity, job.noise, job.spread, job.seed,
                                                               job.early, job.head_offset)
    rng = np.random.default_rng(10_000 + seed)
    unit = NOMINAL.replace(**{k: getattr(NOMINAL, k) * (1 + spread * rng.standard_normal()) for k in FITTED})
    faults = [Fault.parse(f"{kind}={severity}")] if kind != "healthy" and severity != 0 else []
    sensor = AccelerometerModel.with_noise_std(noise, RATE)
    r = simulate_test(apply_faults(unit, faults), Release(hold_s=1.0, head_offset=head_offset),
                      SimulationConfig(rate_hz=RATE, duration_s=DURATION, seed=seed, frame_sensor=sensor,
                                       head_sensor=sensor))
    baseline = model_baseline(unit_spread=max(spread, 1e-3), false_alarm_rate=ALPHA)
    res = analyse_signals(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2],
                          baseline=baseline, early=early)
    index = res.index_test
    phase = index.statistic if index is not None and index.statistic is not None else 0.0
    spread_f = shift_spread_percent(baseline)
    shifts = [abs(m.shift_percent) / s for m, s in zip(res.frequency_shift, spread_f, strict=False)]
    shift = max(shifts, default=0.0)
    model = max((abs(z) for z in res.decision.z.values()), default=0.0) if res.decision else 0.0
    if res.identification is not None and res.identification.fit_ratio > 1.5:
        model = np.inf  # the model fit's nonlinear finding
    c_p = res.identification.params.c_p / NOMINAL.c_p if res.identification else np.nan
    return Trial(kind=kind, severity=severity, noise=noise, spread=spread, head_offset=head_offset,
                 verdict=res.verdict, phase_verdict=res.phase_plot_verdict,
                 type=res.fault.type if res.fault else None,
                 est=res.fault.severity if res.fault and res.fault.severity is not None else 0.0,
                 phase=float(phase), shift=float(shift), model=float(model), c_p=float(c_p),
                 decided=res.decided_after_s)


def roc_area(healthy: list[float], faulty: list[float]) -> float:
    """The area under the ROC curve: the probability that a faulty run's statistic exceeds a healthy one's (ties
    count half; Mann-Whitney)."""
    h = np.asarray(healthy, float)
    f = np.asarray(faulty, float)
    greater = np.mean(f[:, None] > h[None, :])
    ties = np.mean(f[:, None] == h[None, :])
    return float(greater + 0.5 * ties)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="a few trials of each kind, in seconds: that it runs, not its figures")
    ap.add_argument("--skip-baselines", action="store_true",
                    help="leave out the baseline rows (bench/baseline_rows.py)")
    ap.add_argument("--only-baselines", action="store_true", help="only the baseline rows")
    ap.add_argument("--figure", metavar="PNG", help="where the figure goes (default bench/detection.png; with "
                    "--quick, the temporary directory)")
    args = ap.parse_args()
    if args.only_baselines:
        import baseline_rows

        baseline_rows.main(args.quick)
        return
    n_healthy, n_fault = (4, 2) if args.quick else (150, 30)
    noises = (0.005, 0.02, 0.05)
    severities = (0.05, 0.1, 0.2, 0.5, 0.9)
    spread = 0.02
    jobs: list[Job] = []
    seed = 0
    for noise in noises:
        for _ in range(n_healthy):
            jobs.append(Job("healthy", 0.0, noise, spread, seed))
            seed += 1
        for sev in severities:
            for _ in range(n_fault):
                jobs.append(Job("dashpot_leak", sev, noise, spread, seed, sev == 0.5 and noise == 0.02))
                seed += 1
    type_cases = [("dashpot_leak", s) for s in (0.2, 0.5, 0.9)] + [("principal_spring_loss", s) for s in (0.2, 0.5)] \
        + [("head_spring_loss", s) for s in (0.2, 0.5)] + [("head_mass_change", s) for s in (-0.2, 0.3)]
    for kind, sev in type_cases:
        for _ in range(n_fault // 2):
            jobs.append(Job(kind, sev, 0.02, spread, seed))
            seed += 1
    for sev in (0.05, 0.1, 0.2, 0.5):  # severity error without unit spread
        for _ in range(n_fault // 2):
            jobs.append(Job("dashpot_leak", sev, 0.02, 0.0, seed))
            seed += 1
    for _ in range(n_fault):
        jobs.append(Job("healthy", 0.0, 0.02, 0.0, seed))
        seed += 1
    for _ in range(n_healthy):  # the paper's test, at 0.02 m/s^2
        jobs.append(Job("healthy", 0.0, 0.02, spread, seed, head_offset=PAPER_HEAD_OFFSET))
        seed += 1
    for sev in severities:
        for _ in range(n_fault):
            jobs.append(Job("dashpot_leak", sev, 0.02, spread, seed, head_offset=PAPER_HEAD_OFFSET))
            seed += 1
    workers = os.cpu_count() or 2
    expect("bench/detection.py", SECONDS_PER_TEST * len(jobs) / workers,
           f"{len(jobs)} simulated tests on {workers} processes"
           + ("" if args.skip_baselines else ", then the baseline rows (bench/baseline_rows.py, which states its own)"))
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as pool:
        rows = list(Progress("simulated tests", len(jobs)).iterate(pool.map(run_one, jobs, chunksize=4)))
    elapsed = time.perf_counter() - t0
    print(f"{len(rows)} simulated tests (40 s at 1 kHz, 20 mm) in {elapsed:.0f} s; unit spread {100 * spread:g} %, "
          f"alpha {100 * ALPHA:g} %")

    def sel(**kw: object) -> list[Trial]:
        kw.setdefault("head_offset", RIG_HEAD_OFFSET)
        return [r for r in rows if all(getattr(r, k) == v for k, v in kw.items())]

    detectors = (("phase", "phase-plot index"), ("shift", "frequency shift"), ("model", "model fit"))
    settings = [(noise, RIG_HEAD_OFFSET) for noise in noises] + [(0.02, PAPER_HEAD_OFFSET)]
    table: dict[tuple[float, float], dict[str, list[float]]] = {}
    print("\ndashpot leak: probability of detection at 1 % false alarms (each statistic's healthy 99 % quantile) | "
          "area under the ROC curve")
    print(f"{'test':>11} {'noise':>6} {'severity':>8} | " + " ".join(f"{label:>16}" for _, label in detectors)
          + " | " + " ".join(f"{label:>16}" for _, label in detectors))
    for noise, offset in settings:
        state = "paper's" if offset == PAPER_HEAD_OFFSET else "rig's"
        healthy = sel(kind="healthy", noise=noise, spread=spread, head_offset=offset)
        limits = {key: float(np.quantile([getattr(r, key) for r in healthy], 1 - ALPHA)) for key, _ in detectors}
        table[(noise, offset)] = {f"{key}_{what}": [] for key, _ in detectors for what in ("pd", "auc")}
        for sev in severities:
            f = sel(kind="dashpot_leak", severity=sev, noise=noise, spread=spread, head_offset=offset)
            cells_pd, cells_auc = [], []
            for key, _ in detectors:
                pd = float(np.mean([getattr(r, key) > limits[key] for r in f]))
                auc = roc_area([getattr(r, key) for r in healthy], [getattr(r, key) for r in f])
                table[(noise, offset)][f"{key}_pd"].append(pd)
                table[(noise, offset)][f"{key}_auc"].append(auc)
                cells_pd.append(f"{pd:16.2f}")
                cells_auc.append(f"{auc:16.3f}")
            print(f"{state:>11} {noise:6.3f} {100 * sev:7.0f}% | " + " ".join(cells_pd) + " | " + " ".join(cells_auc))
        fa_model = np.mean([r.verdict != "HEALTHY" for r in healthy])
        fa_phase = np.mean([r.phase_verdict == "FAULTY" for r in healthy])
        unknown_phase = np.mean([r.phase_verdict == "UNKNOWN" for r in healthy])
        print(f"{state:>11} {noise:6.3f} healthy  | stated 1 % rules' false alarms: index test {100 * fa_phase:.1f} % "
              f"(UNKNOWN {100 * unknown_phase:.1f} %), model fit {100 * fa_model:.1f} % ({len(healthy)} units); "
              f"99 % quantiles: index |z| {limits['phase']:.2f}, shift/spread {limits['shift']:.2f}, "
              f"model |z| {limits['model']:.2f}")

    typed = [r for r in rows if r.kind != "healthy" and r.spread == spread and r.noise == 0.02
             and abs(r.severity) >= 0.2 and r.head_offset == RIG_HEAD_OFFSET]
    acc = np.mean([r.type == r.kind for r in typed])
    print(f"\nfault type right for severities >= 20 % (4 kinds, noise 0.02): {100 * acc:.1f} % of {len(typed)}")
    for label, spr in (("with 2 % unit spread", spread), ("without unit spread", 0.0)):
        f = [r for r in rows if r.kind == "dashpot_leak" and r.noise == 0.02 and r.spread == spr
             and r.head_offset == RIG_HEAD_OFFSET]
        err = [r.est - r.severity for r in f if r.type == "dashpot_leak"]
        if err:
            print(f"severity error of dashpot leaks ({label}): RMS {100 * np.sqrt(np.mean(np.square(err))):.2f} "
                  f"percentage points over {len(err)}")
    c_p = [r.c_p for r in sel(kind="healthy", noise=0.02, spread=0.0)]
    print(f"spread of the c_p estimate (noise only, 0.02 m/s^2): {100 * np.std(c_p, ddof=1):.3f} % "
          f"(Cramer-Rao bound about {100 * CRB_C_P:.2f} %)")
    dec = [r.decided for r in rows if r.decided is not None and r.severity == 0.5
           and r.kind == "dashpot_leak" and r.noise == 0.02 and r.spread == spread]
    if dec:
        print(f"decided_after_s, 50 % leak: median {np.median(dec):.1f} s, max {np.max(dec):.1f} s over {len(dec)}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(settings), figsize=(4.2 * len(settings), 7.6), sharex=True, sharey="row")
    for col, (noise, offset) in enumerate(settings):
        state = "paper's test" if offset == PAPER_HEAD_OFFSET else "rig's test"
        for key, label in detectors:
            axes[0, col].plot([100 * s for s in severities], table[(noise, offset)][f"{key}_pd"], "o-", label=label)
            axes[1, col].plot([100 * s for s in severities], table[(noise, offset)][f"{key}_auc"], "o-", label=label)
        axes[0, col].set_title(f"{state}, noise {noise} m/s² per sample", fontsize=10)
        axes[1, col].set_xlabel("dashpot leak severity (%)")
        for ax in axes[:, col]:
            ax.set_xscale("log")
            ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("probability of detection at 1 % false alarms")
    axes[1, 0].set_ylabel("area under the ROC curve")
    axes[1, 0].set_ylim(0.45, 1.02)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("pantomon detection: phase-plot index, frequency shift and model fit; 40 s release tests at 1 kHz, "
                 "2 % unit spread")
    fig.tight_layout()
    out = args.figure or os.path.join(tempfile.gettempdir() if args.quick else os.path.dirname(os.path.abspath(
        __file__)), "detection.png")
    fig.savefig(out, dpi=90)
    print(f"\nwrote {out}")
    if not args.skip_baselines:
        import baseline_rows

        baseline_rows.main(args.quick)


if __name__ == "__main__":
    main()
