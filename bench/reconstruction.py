"""Phase trajectories against the simulator's truth: four ways to reconstruct them, side by side.

Each case is a release test (20 mm preload, 2 s hold, 75 s recorded) of a healthy pantograph and one with a 90 %
dashpot leak, from the paper's initial state (pan head at its equilibrium) and the rig's (head at the frame's
offset), with white accelerometer noise and a bias, at 1 kHz and at the sample bags' 100 Hz (quantised to 0.0048
m/s^2), over several noise seeds. The methods:

- ``integration``: the accelerations integrated twice with the drift removed (``reconstruct`` alone);
- ``model fit``: the identified model's free response from the identified initial state (a constrained fit: no
  room for what the model does not explain);
- ``smoother, healthy model``: the Kalman/RTS smoother on the healthy model (wrong for a faulty unit);
- ``smoother, identified model``: the Kalman/RTS smoother on the identified model, from the accelerometers alone
  (what ``pantomon analyse`` does with a recording whose test events do not state the preload);
- ``smoother + the plan's x0``: the same with the initial displacements the test's plan states (the frame at the
  commanded preload, the head where the test's kind puts it; 0.1 % of the preload, at least 10 um) fused into the
  identification, what ``pantomon analyse`` does with a recording of the rig's or the simulator's test events.

Printed per method and case, the worst over the seeds (and the median in brackets): the largest displacement and
velocity errors over the first 10 s relative to each DOF's amplitude (the worse DOF), the largest relative error of
the first four pair distances of each DOF (those at least 1 % of the preload in the truth), and the error of the
initial displacement relative to the preload. Then, for the last two methods, each case against each target (the
worst over the seeds), and the Cramer-Rao bounds (what any estimator can reach with the model's parameters
unknown: from the two accelerometers alone, with the hold's known static state as well, with the plan's initial
displacements as well): of the initial displacement and of the first four pair distances. Also the trajectory
errors of a nonlinear fault (hinge friction), where only the smoother follows the data.

Run: ``.venv/bin/python bench/reconstruction.py [--seeds 5] [--jobs 2] [--quick]`` (``--quick``: one seed, 40 s
tests, in seconds: that it runs, not its figures)
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Any
from unittest import mock

import numpy as np
from progress import Progress, expect

from pantomon_core.errors import AnalysisError
from pantomon_core.method.analysis import _turning_displacements, phase_analysis, reference_response
from pantomon_core.method.lsq import LsqResult, levenberg_marquardt
from pantomon_core.method.phase_plot import pair_distances, reference_points
from pantomon_core.method.reconstruction import DofTrajectory, InitialStatePrior, Reconstruction, reconstruct
from pantomon_core.method.smoother import (
    N_STATES,
    SKIP_SMEAR_S,
    SKIP_SMEAR_SAMPLES,
    SmootherNoise,
    smooth,
)
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import PAPER_HEAD_OFFSET, RIG_HEAD_OFFSET, Release
from pantomon_core.rig.simulation import Recording, SimulationConfig, simulate_test

PRELOAD_M = 0.02
WINDOW_S = 10.0
PAIRS = 4
PAIR_FLOOR = 0.01
"""Pairs of at least this fraction of the preload in the truth are compared."""
BIAS_MPS2 = 0.05
METHODS = ("integration", "model fit", "smoother, healthy model", "smoother, identified model",
           "smoother + the plan's x0")
CHOSEN = ("smoother, identified model", "smoother + the plan's x0")
SETTINGS = {"1 kHz": (1000.0, 0.02, 0.0), "100 Hz": (100.0, 0.005, 0.0048)}
CASES = [(fault, offset) for fault in ("healthy", "dashpot_leak=0.9")
         for offset in (PAPER_HEAD_OFFSET, RIG_HEAD_OFFSET)]
TARGETS = {"1 kHz": (1.0, 2.0, 1.0), "100 Hz": (3.0, 3.0, 3.0)}
"""x and v (% of amplitude), pair distances (%), initial displacement (% of the preload)."""
DURATION_S = 75.0
SECONDS_PER_CASE = {"1 kHz": 6.0, "100 Hz": 1.5}
"""About the CPU time one case takes on this project's machine, s (its expected run time)."""
CRAMER_RAO_S = 4.0
"""About the CPU time of one case's Cramer-Rao bounds, s."""

Errors = tuple[float, float, float, float]
"""x, v, pairs, x0 (%)."""


@dataclass
class CaseResult:
    """One case and seed: each method's errors, whether the plan's initial state was fused, the analysis' time."""

    setting: str
    fault: str
    offset: float
    seed: int
    errors: dict[str, Errors] = field(default_factory=dict)
    prior: str = ""
    seconds: float | None = None
    error: str | None = None


@dataclass
class FrictionResult:
    errors: dict[str, Errors] = field(default_factory=dict)
    fit_ratio: float | None = None


def _simulate(fault: str, offset: float, rate: float, noise: float, resolution: float, seed: int,
              duration_s: float = DURATION_S) -> Recording:
    sensor = AccelerometerModel.with_noise_std(noise, rate, bias_mps2=(0.0, 0.0, BIAS_MPS2),
                                               resolution_mps2=resolution)
    faults = [] if fault == "healthy" else [Fault.parse(fault)]
    return simulate_test(apply_faults(PantographParams(), faults), Release(hold_s=2.0, head_offset=offset),
                         SimulationConfig(rate_hz=rate, duration_s=duration_s, seed=seed, frame_sensor=sensor,
                                          head_sensor=sensor))


def _errors(rec: Reconstruction, truth: np.ndarray, x0_true: np.ndarray) -> Errors:
    i = rec.release_index
    m = rec.frame.t_s.shape[0]
    w = rec.frame.t_s <= WINDOW_S
    ex = ev = ed = 0.0
    for dof, (name, traj) in enumerate((("frame", rec.frame), ("head", rec.head))):
        xt, vt = truth[i:i + m, dof], truth[i:i + m, 2 + dof]
        ex = max(ex, float(np.max(np.abs(traj.x_m[w] - xt[w])) / np.max(np.abs(xt))))
        ev = max(ev, float(np.max(np.abs(traj.v_mps[w] - vt[w])) / np.max(np.abs(vt))))
        true_pairs = pair_distances(reference_points(DofTrajectory(traj.t_s, xt, vt, xt), name))[:PAIRS]
        true_pairs = [d for d in true_pairs if d >= PAIR_FLOOR * PRELOAD_M]
        got = pair_distances(reference_points(traj, name, noise_std_mps=rec.velocity_std_mps[dof]))
        for j, d in enumerate(true_pairs):
            ed = max(ed, abs(got[j] / d - 1.0) if j < len(got) else np.inf)
    e0 = float(np.max(np.abs(np.asarray(rec.initial_displacement_m) - x0_true)) / PRELOAD_M)
    return 100 * ex, 100 * ev, 100 * ed, 100 * e0


def _with(rec: Reconstruction, states: np.ndarray, x0: tuple[float, float], method: str) -> Reconstruction:
    frame = DofTrajectory(rec.frame.t_s, states[:, 0], states[:, 2], rec.frame.a_mps2)
    head = DofTrajectory(rec.head.t_s, states[:, 1], states[:, 3], rec.head.a_mps2)
    return replace(rec, frame=frame, head=head, method=method, initial_state_m=x0)


def run_case(job: tuple[str, str, float, int, float]) -> CaseResult:
    setting, fault, offset, seed, duration_s = job
    rate, noise, resolution = SETTINGS[setting]
    r = _simulate(fault, offset, rate, noise, resolution, seed, duration_s)
    t, f, h = r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2]
    out = CaseResult(setting, fault, offset, seed)
    try:
        integrated = reconstruct(t, f, h)
        t0 = time.perf_counter()
        phase = phase_analysis(t, f, h, PantographParams())
        out.seconds = time.perf_counter() - t0
        planned = phase_analysis(t, f, h, PantographParams(), prior=InitialStatePrior.from_plan(PRELOAD_M, offset))
    except AnalysisError as exc:
        out.error = str(exc)
        return out
    rec = phase.reconstruction
    ident = phase.identification
    i = rec.release_index
    x0_true = r.true_states[i - 1, :2]
    results = {"integration": integrated, "smoother, identified model": rec,
               "smoother + the plan's x0": planned.reconstruction}
    out.prior = planned.identification.initial_prior if planned.identification else "not identified"
    if ident is not None:
        shift = float(ident.solution[8]) * 1e-3
        fit = reference_response(ident.params, ident.initial_displacement_m, rec.frame.t_s - shift)
        states = np.column_stack([fit[0].x_m, fit[1].x_m, fit[0].v_mps, fit[1].v_mps])
        results["model fit"] = _with(rec, states, ident.initial_displacement_m, "model fit")
        start = np.zeros(N_STATES)
        start[:2] = ident.initial_displacement_m
        y = np.column_stack([rec.frame.a_mps2, rec.head.a_mps2])
        sm = smooth(rec.frame.t_s - shift, y, PantographParams(), start,
                    SmootherNoise(rec.noise_std_mps2, (0.025 * noise + 1e-4, 0.025 * noise + 1e-4)),
                    skip_s=max(SKIP_SMEAR_S, SKIP_SMEAR_SAMPLES / rate))
        results["smoother, healthy model"] = _with(rec, sm.states, (float(sm.initial_state[0]),
                                                                    float(sm.initial_state[1])), "smoother")
    for name, result in results.items():
        out.errors[name] = _errors(result, r.true_states, x0_true)
    return out


def run_friction(job: tuple[int, float]) -> FrictionResult:
    seed, duration_s = job
    r = _simulate("hinge_friction=0.1", RIG_HEAD_OFFSET, 1000.0, 0.02, 0.0, seed, duration_s=duration_s)
    phase = phase_analysis(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2], PantographParams())
    rec, ident = phase.reconstruction, phase.identification
    out = FrictionResult({"smoother, identified model": _errors(rec, r.true_states, r.true_states[
        rec.release_index - 1, :2])})
    if ident is not None:
        shift = float(ident.solution[8]) * 1e-3
        fit = reference_response(ident.params, ident.initial_displacement_m, rec.frame.t_s - shift)
        states = np.column_stack([fit[0].x_m, fit[1].x_m, fit[0].v_mps, fit[1].v_mps])
        out.errors["model fit"] = _errors(_with(rec, states, ident.initial_displacement_m, "model fit"),
                                          r.true_states, r.true_states[rec.release_index - 1, :2])
        out.fit_ratio = ident.fit_ratio
    return out


def cramer_rao(fault: str, offset: float, seed: int = 0, duration_s: float = DURATION_S
               ) -> dict[str, tuple[float, float]]:
    """The Cramer-Rao bounds at 1 kHz, 0.02 m/s^2, the model's parameters unknown, 1-sigma in %: of the initial
    displacement (the worse DOF, of the preload) and of the first four pair distances of each DOF (the worst,
    relative), from the identification's information ``J' J`` (its unknowns: four log-parameters, the initial
    displacements, the biases and the release instant; the samples' noise as the fit weights it) alone, with the
    hold's static state (the rest level over the 2 s hold: a prior on the biases), and with the plan's initial
    displacements too (:class:`InitialStatePrior`). Returned as ``{information: (x0, pairs)}``."""
    import pantomon_core.method.identification as idm

    fits: list[LsqResult] = []

    def keep(*args: Any, **kwargs: Any) -> LsqResult:  # the identification's fit, kept for its Jacobian
        fits.append(levenberg_marquardt(*args, **kwargs))
        return fits[-1]

    with mock.patch.object(idm, "levenberg_marquardt", keep):
        r = _simulate(fault, offset, 1000.0, 0.02, 0.0, seed, duration_s)
        rec = reconstruct(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2])
        data = idm.fit_data(rec)
        ident = idm.identify(data, PantographParams(), rec.initial_displacement_m)
    jac = fits[-1].jac
    info = jac.T @ jac
    x_scale = max(abs(x) for x in (*rec.initial_displacement_m, 1e-4))
    # the pair distances' derivatives in the fit's unknowns (log-parameters and scaled displacements)
    x0 = ident.initial_displacement_m
    params = ident.params
    truth = [DofTrajectory(rec.frame.t_s, r.true_states[rec.release_index:, dof][:rec.frame.t_s.shape[0]],
                           r.true_states[rec.release_index:, 2 + dof][:rec.frame.t_s.shape[0]],
                           rec.frame.a_mps2) for dof in (0, 1)]

    def pairs(p: PantographParams, z0: tuple[float, float]) -> np.ndarray:
        out: list[float] = []
        for dof, name in enumerate(("frame", "head")):
            points = reference_points(truth[dof], name)[:2 * PAIRS]
            times = np.array([q.t_s for q in points[:2 * (len(points) // 2)]])
            x = _turning_displacements(p, z0, dof, times)
            d = np.abs(x[1::2] - x[0::2])
            out.extend(d[d >= PAIR_FLOOR * PRELOAD_M])
        return np.array(out)

    base = pairs(params, x0)
    step = 1e-4
    sens = np.zeros((base.size, jac.shape[1]))
    for k, name in enumerate(("c_p", "k_p", "k_s", "m_s")):
        moved = params.replace(**{name: getattr(params, name) * np.exp(step)})
        sens[:, k] = (pairs(moved, x0) / base - 1.0) / step
    for k in (0, 1):
        z = list(x0)
        z[k] += step * x_scale
        sens[:, 4 + k] = (pairs(params, (z[0], z[1])) / base - 1.0) / step
    hold_n = 2.0 * 1000.0 - 10
    bias = info.copy()
    for k in (0, 1):  # the rest level over the hold: the bias known to sigma / sqrt(n) (the fit's bias unit)
        bias[6 + k, 6 + k] += (float(data.noise_std_mps2[k]) / (0.02 / np.sqrt(hold_n))) ** 2
    planned = bias.copy()
    prior = InitialStatePrior.from_plan(PRELOAD_M, offset)
    for k in (0, 1):
        planned[4 + k, 4 + k] += (x_scale / prior.std_m[k]) ** 2
    out: dict[str, tuple[float, float]] = {}
    for label, fisher in (("accelerometers", info), ("+ the hold", bias), ("+ the plan's x0", planned)):
        cov = np.linalg.inv(fisher)
        sx = float(np.max(np.sqrt(np.diag(cov)[4:6]))) * x_scale / PRELOAD_M
        sp = float(np.max(np.sqrt(np.einsum("ia,ab,ib->i", sens, cov, sens))))
        out[label] = (100 * sx, 100 * sp)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5, help="noise seeds per case (default 5)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--quick", action="store_true", help="one seed, 40 s tests: that it runs, not its figures")
    args = ap.parse_args()
    seeds, duration_s = (1, 40.0) if args.quick else (args.seeds, DURATION_S)
    jobs = [(setting, fault, offset, seed, duration_s) for setting in SETTINGS for fault, offset in CASES
            for seed in range(seeds)]
    friction_jobs = [(s, min(30.0, duration_s)) for s in range(min(seeds, 3))]
    scale = duration_s / DURATION_S
    expected = scale * (sum(SECONDS_PER_CASE[job[0]] for job in jobs) + 3 * len(friction_jobs)) / args.jobs \
        + scale * CRAMER_RAO_S * len(CASES)
    expect("bench/reconstruction.py", expected, f"{len(jobs)} simulated {duration_s:g} s tests and "
           f"{len(friction_jobs)} with hinge friction on {args.jobs} processes, then the Cramer-Rao bounds")
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        progress = Progress("tests reconstructed", len(jobs) + len(friction_jobs))
        rows = list(progress.iterate(pool.map(run_case, jobs)))
        friction = list(progress.iterate(pool.map(run_friction, friction_jobs)))
    elapsed = time.perf_counter() - t0
    print(f"{len(rows)} simulated {duration_s:g} s tests ({seeds} seeds per case; 1 kHz: 0.02 m/s^2, 100 Hz: "
          f"0.005 m/s^2 quantised to 0.0048; bias {BIAS_MPS2} m/s^2) in {elapsed:.0f} s")
    print("errors in %: worst over the seeds [median]; x, v over the first 10 s relative to the amplitude (worse DOF); "
          "pairs: first four of each DOF (>= 1 % of the preload); x0: relative to the preload\n")
    header = f"{'rate':>6} {'case':<22} {'method':<27} {'x':>13} {'v':>13} {'pairs':>13} {'x0':>13}"
    print(header)
    print("-" * len(header))
    for setting in SETTINGS:
        for fault, offset in CASES:
            case = f"{'healthy' if fault == 'healthy' else '90 % leak'}, {'paper' if offset == 0 else 'rig'}"
            sel = [r for r in rows if r.setting == setting and r.fault == fault and r.offset == offset]
            failed = [r for r in sel if r.error is not None]
            for method in METHODS:
                vals = np.array([r.errors[method] for r in sel if method in r.errors], float)
                if vals.size == 0:
                    print(f"{setting:>6} {case:<22} {method:<27} {'-':>13}")
                    continue
                cells = " ".join(f"{np.max(vals[:, k]):6.2f} [{np.median(vals[:, k]):4.2f}]" for k in range(4))
                print(f"{setting:>6} {case:<22} {method:<27} {cells}")
            if failed:
                print(f"{'':>6} {case:<22} UNKNOWN in {len(failed)} seed(s): {failed[0].error}")
        print()
    print("the targets, per case: the worst over the seeds (x, v <= 1 %, pairs <= 2 %, x0 <= 1 % at 1 kHz; all <= 3 % "
          "at 100 Hz); ok: met in every seed")
    for method in CHOSEN:
        print(f"  {method}:")
        for setting, (tx, tp, t0_) in TARGETS.items():
            limits = np.array([tx, tx, tp, t0_])
            every = []
            for fault, offset in CASES:
                case = f"{'healthy' if fault == 'healthy' else '90 % leak'}, {'paper' if offset == 0 else 'rig'}"
                vals = np.array([r.errors[method] for r in rows if r.setting == setting and r.fault == fault
                                 and r.offset == offset and method in r.errors], float)
                if vals.size == 0:
                    print(f"    {setting:>6} {case:<20} no result")
                    continue
                worst = np.max(vals, axis=0)
                every.append(np.all(vals <= limits, axis=1))
                cells = "  ".join(f"{label} {w:5.2f} {'ok' if w <= lim else 'NO'}"
                                  for label, w, lim in zip(("x", "v", "pairs", "x0"), worst, limits, strict=True))
                print(f"    {setting:>6} {case:<20} {cells}")
            met = np.concatenate(every) if every else np.zeros(0, bool)
            print(f"    {setting:>6} all four targets met in {100 * np.mean(met):.0f} % of the {met.size} tests")
    priors = [r.prior for r in rows if r.prior]
    print(f"  the plan's x0 fused in {sum(p == 'fused' for p in priors)} of {len(priors)} tests"
          + ("" if all(p == "fused" for p in priors) else f" (else: {next(p for p in priors if p != 'fused')})"))
    times = [r.seconds for r in rows if r.seconds is not None and r.setting == "1 kHz"]
    print(f"phase_analysis of a {duration_s:g} s 1 kHz test: median {np.median(times):.2f} s (identification and "
          "smoother included, under the benchmark's own load)")
    print("\nCramer-Rao bounds (1 kHz, 0.02 m/s^2, the model's parameters unknown), 1-sigma in %: initial displacement "
          "(of the preload) / the worst of the first four pair distances")
    print(f"  {'case':<20} {'accelerometers':>16} {'+ the hold':>16} {'+ the plan x0':>16}")
    for fault, offset in CASES:
        bounds = cramer_rao(fault, offset, duration_s=duration_s)
        case = f"{'healthy' if fault == 'healthy' else '90 % leak'}, {'paper' if offset == 0 else 'rig'}"
        print(f"  {case:<20} " + " ".join(f"{a:7.3f} / {b:6.3f}" for a, b in bounds.values()))
    print("\nnonlinear fault (hinge friction 10 %, rig's state, 1 kHz, 0.02 m/s^2), errors in % (x, v, pairs, x0):")
    for method in ("model fit", "smoother, identified model"):
        vals = np.array([r.errors[method] for r in friction if method in r.errors], float)
        print(f"  {method:<27} " + " ".join(f"{np.max(vals[:, k]):6.2f}" for k in range(4)))
    print(f"  (fit ratio {np.median([r.fit_ratio for r in friction if r.fit_ratio is not None]):.2f}: the "
          "smoother allows the unexplained acceleration the fit's residual shows; the frame's rest position under "
          "dry friction is not observable from accelerations)")


if __name__ == "__main__":
    main()
