"""The rows of ``bench/detection.py`` on baselines: few-recording fleet baselines with a prior, a unit's own history,
the tolerated test-to-test variation, and the drift test.

Every test is simulated (1 kHz, 40 s, 20 mm release, 0.02 m/s^2 white accelerometer noise) and identified directly on
the simulated arrays (reconstruction, identification: what ``analyse_signals`` does, without the paper's features),
with the test plan's initial state fused as ``pantomon analyse`` and the live judge fuse it from the test events the
rig's tests carry (``InitialStatePrior``), and, for comparison, without it (a recording with no events); the
judgement is ``decide`` against each baseline. Healthy units differ from the nominal set by 2 % on each physical
parameter, m_p included (which moves all four identified ones together). The simulations are the cost, so they are
reused: baselines are drawn many times from one pool of healthy tests, and judged on the tests they were not made of.

Run through ``bench/detection.py`` (``--only-baselines``), or alone: ``.venv/bin/python bench/baseline_rows.py
[fleet] [history] [--quick]`` (the parts named, both by default; ``--quick``: a few short tests of each kind, in
seconds: that it runs, not its figures).
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from typing import Any, TypeVar

import numpy as np
from progress import Progress, expect

from pantomon_core.errors import PantomonError
from pantomon_core.io.events import release_spans
from pantomon_core.method.baseline import Baseline, PooledScatter, baseline_from_identifications, model_baseline
from pantomon_core.method.history import fleet_scatter, trend, unit_history_baseline
from pantomon_core.method.identification import Identification, fit_data, identify
from pantomon_core.method.judgement import (
    CHECKS,
    FAULT_OF_PARAMETER,
    SIGNATURES,
    decide,
    joint_test,
    signature_thresholds,
)
from pantomon_core.method.reconstruction import InitialStatePrior, reconstruct
from pantomon_core.method.releases import fit_release, identify_releases
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import FITTED, PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.plan import TestPlan
from pantomon_core.rig.shaker import PAPER_HEAD_OFFSET, RIG_HEAD_OFFSET, Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test
from pantomon_core.rig.variation import vary_params
from pantomon_core.stats import normal_isf
from pantomon_core.typing import FloatArray

RATE = 1000.0
DURATION = 40.0
NOISE = 0.02
PRELOAD = 0.02
UNIT_SPREAD = 0.02
ALPHA = 0.01
NOMINAL = PantographParams()
WORKERS = 2
FLEET_FAULTS = (("dashpot_leak", 0.2), ("principal_spring_loss", 0.2), ("head_spring_loss", 0.2),
                ("head_mass_change", 0.2), ("head_mass_change", -0.2))
LEAKS = (0.01, 0.02, 0.03, 0.04, 0.05)
DAY_S = 86400.0
SECONDS_PER_TEST = 0.13
"""About the CPU time one simulated and identified 40 s test takes on this project's machine, s (the expected run
time: 700 in 46 s on 2 processes, ``fleet`` at load 5-7)."""
SECONDS_PER_JUDGEMENT = 0.0013
"""About the CPU time of judging one test against a drawn baseline, s (the fleet rows' 601 baselines judged on 700
tests each took 274 s on 2 processes)."""
STARTUP_S = 5.0
"""The imports and the worker processes' start, s."""
FLEET_ROWS = 7
HISTORY_TABLES = 10
"""The history tables against the 0.3 % variation (each: every unit's draws judged on its tests)."""
SWEPT_TABLES = 10
"""The tables of the tolerated variation (over the four swept variations)."""
CHECKS_PER_TEST = 4
"""The judgements of each test against each history (the joint test, the leak signature alone, the equal split, z)."""
WHITE_FACTOR = 1.0 / 1.2
"""The covariance the fits reported while they took the decimated low-passed noise as independent (``H^-1`` alone,
without the sandwich of :func:`pantomon_core.method.identification.parameter_covariance`): about this much of the
estimates' actual variance."""


@dataclass(frozen=True)
class Job:
    """One simulated test: the unit (its seed), the test-to-test variation and its seed, faults, a drift of c_p."""

    unit_seed: int
    test_seed: int
    variation: float = 0.0
    faults: tuple[str, ...] = ()
    c_p_factor: float = 1.0
    duration_s: float = DURATION


def unit_params(seed: int) -> PantographParams:
    """A healthy unit: each physical parameter (m_p, m_s, k_p, k_s, c_p) off the nominal by 2 % (1-sigma)."""
    rng = np.random.default_rng([seed, 0xB45E])
    return NOMINAL.replace(**{k: getattr(NOMINAL, k) * (1 + UNIT_SPREAD * float(rng.standard_normal()))
                              for k in ("m_p", "m_s", "k_p", "k_s", "c_p")})


Pair = tuple[Identification | None, Identification | None]
"""One test identified with the test plan's initial state fused (as ``pantomon analyse`` does it from the test's
events) and without it (None: the identification failed)."""


def run(job: Job) -> Pair:
    """Simulate and identify one test, with the plan's initial state and without it."""
    params = vary_params(unit_params(job.unit_seed), job.variation, job.test_seed)
    if job.c_p_factor != 1.0:
        params = params.replace(c_p=params.c_p * job.c_p_factor)
    plant = apply_faults(params, [Fault.parse(f) for f in job.faults])
    sensor = AccelerometerModel.with_noise_std(NOISE, RATE)
    release = Release(amplitude_m=PRELOAD, hold_s=1.0)
    r = simulate_test(plant, release, SimulationConfig(rate_hz=RATE, duration_s=job.duration_s, seed=job.test_seed,
                                                       frame_sensor=sensor, head_sensor=sensor))
    # the start event's excitation, as the rig records it and ``pantomon analyse`` reads it
    plan = InitialStatePrior.from_events([{"event": "start", "excitation": release.describe()}])
    try:
        rec = reconstruct(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2], None)
        data = fit_data(rec)
    except (PantomonError, np.linalg.LinAlgError, ValueError):
        return None, None
    out: list[Identification | None] = []
    for prior in (plan, None):
        try:
            out.append(identify(data, NOMINAL, rec.initial_displacement_m, prior=prior))
        except (PantomonError, np.linalg.LinAlgError, ValueError):
            out.append(None)
    return out[0], out[1]


def simulate(pool: ProcessPoolExecutor, jobs: Sequence[Job], planned: bool = True) -> list[Identification | None]:
    """The tests identified with the plan's initial state (``planned``), else without it."""
    return [p[0 if planned else 1] for p in simulate_pairs(pool, jobs)]


def simulate_pairs(pool: ProcessPoolExecutor, jobs: Sequence[Job]) -> list[Pair]:
    jobs = [replace(j, duration_s=SIZES.duration_s) for j in jobs]
    return list(Progress("tests simulated and identified", len(jobs)).iterate(pool.map(run, jobs, chunksize=8)))


@dataclass(frozen=True)
class Sizes:
    """How much each part simulates: the fleet rows' healthy and faulty units (per fault) and baselines drawn per
    row; the history rows' units, healthy and leaky (per severity) tests per unit, units per tolerated variation,
    histories drawn per unit, units of the drift test; and each test's length, s."""

    fleet_healthy: int
    fleet_faulty: int
    fleet_draws: int
    units: int
    unit_healthy: int
    per_leak: int
    sweep_units: int
    draws: int
    drift_units: int
    duration_s: float = DURATION

    def judgements(self, parts: Sequence[str]) -> int:
        """About how many times a test is judged against a drawn baseline."""
        fleet = (FLEET_ROWS - 1) * self.fleet_draws * (self.fleet_healthy + len(FLEET_FAULTS) * self.fleet_faulty)
        per_unit = CHECKS_PER_TEST * self.draws
        history = (HISTORY_TABLES * self.units * per_unit * (self.unit_healthy + len(LEAKS) * self.per_leak)
                   + SWEPT_TABLES * self.sweep_units * per_unit * (self.unit_healthy + self.per_leak))
        return ("fleet" in parts) * fleet + ("history" in parts) * history

    def tests(self, parts: Sequence[str]) -> int:
        fleet = self.fleet_healthy + len(FLEET_FAULTS) * self.fleet_faulty
        history = (self.units * (self.unit_healthy + len(LEAKS) * self.per_leak)
                   + len(SWEPT_VARIATIONS) * self.sweep_units * (self.unit_healthy + self.per_leak)
                   + DRIFT_TESTS * self.drift_units)
        return ("fleet" in parts) * fleet + ("history" in parts) * history


FULL = Sizes(fleet_healthy=400, fleet_faulty=60, fleet_draws=100, units=120, unit_healthy=12, per_leak=3,
             sweep_units=30, draws=10, drift_units=60)
QUICK = Sizes(fleet_healthy=12, fleet_faulty=3, fleet_draws=3, units=2, unit_healthy=10, per_leak=1, sweep_units=1,
              draws=2, drift_units=1, duration_s=20.0)
SIZES = FULL
"""The sizes of this run (:func:`main` sets them)."""
SWEPT_VARIATIONS = (0.001, 0.004, 0.005, 0.01)
DRIFT_TESTS = 20


def _flag(ident: Identification | None, baseline: Baseline) -> tuple[bool, str | None]:
    """(abnormal, fault type) of a test against a baseline; a failed identification counts as abnormal (it would be
    UNKNOWN: repeat the test, never HEALTHY)."""
    if ident is None:
        return True, None
    d = decide(ident, baseline)
    return d.verdict in ("DEGRADED", "FAULTY", "UNKNOWN"), d.fault.type if d.fault else None


def _rate(hits: Sequence[float]) -> str:
    return f"{100 * float(np.mean(hits)):5.1f} %" if hits else "   -   "


# --- fleet baselines from few recordings --------------------------------------------------------------------------

def _fleet_draw(args: tuple[list[Identification | None], list[list[Identification | None]], int, int, float]
                ) -> tuple[list[bool], list[list[tuple[bool, bool]]]]:
    """One drawn baseline: (false alarms on the healthy tests it was not made of, per fault (detected, type
    right))."""
    healthy, faulty, size, seed, strength = args
    rng = np.random.default_rng([seed, size])
    ok = [i for i, x in enumerate(healthy) if x is not None]
    chosen = set(rng.choice(ok, size=size, replace=False).tolist())
    idents = [x for x in (healthy[i] for i in sorted(chosen)) if x is not None]
    if size == 0:  # the model alone, its tolerance known
        b = model_baseline(NOMINAL, UNIT_SPREAD, ALPHA)
    elif strength < 0:  # as a version-1 file: each parameter's sample spread, no covariance, no prior
        values = np.array([[getattr(x.params, k) for k in FITTED] for x in idents])
        b = Baseline(kind="recordings", params=NOMINAL,
                     param_mean={k: float(v) for k, v in zip(FITTED, values.mean(axis=0), strict=True)},
                     param_spread={k: float(v) for k, v in zip(FITTED, values.std(axis=0, ddof=1) /
                                                               values.mean(axis=0), strict=True)},
                     n_recordings=size, false_alarm_rate=ALPHA)
    else:
        b = baseline_from_identifications(idents, NOMINAL, ["sim"] * size, RATE, ("/frame", "/head"),
                                          false_alarm_rate=ALPHA,
                                          prior=model_baseline(NOMINAL, UNIT_SPREAD) if strength > 0 else None,
                                          prior_strength=strength)
    alarms = [_flag(x, b)[0] for i, x in enumerate(healthy) if i not in chosen]
    per_fault = []
    for (kind, _), tests in zip(FLEET_FAULTS, faulty, strict=True):
        per_fault.append([(flag, t == kind) for flag, t in (_flag(x, b) for x in tests)])
    return alarms, per_fault


def fleet_rows(pool: ProcessPoolExecutor, n_healthy: int, n_fault: int, n_draws: int) -> None:
    t0 = time.perf_counter()
    jobs = [Job(unit_seed=1000 + i, test_seed=1000 + i) for i in range(n_healthy)]
    for f, (kind, sev) in enumerate(FLEET_FAULTS):
        jobs += [Job(unit_seed=5000 + 100 * f + i, test_seed=5000 + 100 * f + i, faults=(f"{kind}={sev}",))
                 for i in range(n_fault)]
    out = simulate(pool, jobs)
    healthy = out[:n_healthy]
    faulty = [out[n_healthy + f * n_fault: n_healthy + (f + 1) * n_fault] for f in range(len(FLEET_FAULTS))]
    sims = time.perf_counter() - t0
    print(f"\nfleet baselines from few healthy recordings ({n_healthy} healthy and {len(FLEET_FAULTS)} x {n_fault} "
          f"faulty units simulated in {sims:.0f} s; {n_draws} baselines drawn per row, each judged on the healthy "
          "units it was not made of)")
    print("prior: the model with a 2 % tolerance on each parameter (m_p included), counting as N recordings; "
          "N 0: the recordings alone; v1: each parameter's sample spread alone (a version-1 file)")
    head = " ".join(f"{k.replace('_', ' ')[:14]:>14} {100 * s:+.0f}%" for k, s in FLEET_FAULTS)
    print(f"{'recordings':>10} {'prior N':>7} {'false alarms':>14} | detected (type right): {head}")
    for size, strength in ((0, 0.0), (5, 10.0), (5, 0.0), (5, -1.0), (3, 10.0), (3, 0.0), (3, -1.0)):
        draws = list(pool.map(_fleet_draw, [(healthy, faulty, size, d, strength)
                                            for d in range(1 if size == 0 else n_draws)]))
        alarms = [a for d in draws for a in d[0]]
        cells = []
        for f in range(len(FLEET_FAULTS)):
            hits = [h for d in draws for h in d[1][f]]
            cells.append(f"{_rate([h[0] for h in hits])} ({_rate([h[0] and h[1] for h in hits]).strip()})")
        label = "model" if size == 0 else "v1" if strength < 0 else f"{strength:g}"
        print(f"{size:>10} {label:>7} {100 * np.mean(alarms):8.2f} % {int(np.sum(alarms)):>4}/{len(alarms)} | "
              + " ".join(f"{c:>19}" for c in cells))
    failed = sum(x is None for x in out)
    print(f"(failed identifications, counted as alarms/detections: {failed} of {len(out)}; "
          f"{time.perf_counter() - t0:.0f} s)")


# --- a unit's own history ----------------------------------------------------------------------------------------

def scaled(ident: Identification | None, factor: float) -> Identification | None:
    """``ident`` with its identification covariance scaled by ``factor``."""
    if ident is None or factor == 1.0:
        return ident
    return replace(ident, relative_cov=ident.relative_cov * factor,
                   relative_std=ident.relative_std * float(np.sqrt(factor)))


def _history_case(args: tuple[list[Identification | None], dict[float, list[Identification | None]], int, int,
                              float, float, int, float, PooledScatter | None, float | None]) -> dict[str, list[float]]:
    """One unit: ``draws`` histories of ``size`` tests drawn from its healthy tests, each judged on its other
    healthy tests and its leaks; the leaks also against the fleet (the model baseline). The tests' identification
    covariances are scaled by ``factor`` (1: as the fits give them); ``pooled``: the variation measured on the
    other units' histories (None: the stated one alone); ``alpha``: the stated false-alarm rate (None: 1 %)."""
    healthy, leaks, size, seed, variation_prior, strength, draws, factor, pooled, alpha = args
    healthy = [scaled(x, factor) for x in healthy]
    leaks = {sev: [scaled(x, factor) for x in tests] for sev, tests in leaks.items()}
    rng = np.random.default_rng([seed, size])
    fleet = model_baseline(NOMINAL, UNIT_SPREAD)
    ok = [i for i, x in enumerate(healthy) if x is not None]
    out: dict[str, list[float]] = {"fa": [], "fa_cp": [], "fa_split": [], "z_cp": [],
                                   "fa_fleet": [_flag(x, fleet)[0] for x in healthy]}
    for sev in leaks:
        out[f"leak{sev}"] = []
        out[f"cp{sev}"] = []
        out[f"split{sev}"] = []
        out[f"fleet{sev}"] = [(_flag(x, fleet)[0]) for x in leaks[sev]]
    if len(ok) <= size:
        return out
    for _ in range(draws):
        chosen = sorted(rng.choice(ok, size=size, replace=False).tolist())
        hist = [healthy[i] for i in chosen]
        b = unit_history_baseline(
            [{k: getattr(h.params, k) for k in FITTED} for h in hist if h is not None],
            [{k: float(s) for k, s in zip(FITTED, h.relative_std, strict=True)} for h in hist if h is not None],
            [DAY_S * i for i in range(size)], fleet,
            covariances=[h.relative_cov.tolist() for h in hist if h is not None], test_variation=variation_prior,
            prior_tests=strength, fleet_scatter=pooled, false_alarm_rate=alpha)
        out["fa"] += [_flag(x, b)[0] for i, x in enumerate(healthy) if i not in chosen]
        out["fa_cp"] += [_cp_alone(x, b) for i, x in enumerate(healthy) if i not in chosen]
        out["fa_split"] += [_equal_split(x, b)[0] for i, x in enumerate(healthy) if i not in chosen]
        out["z_cp"] += [_z(x, b)[0] for i, x in enumerate(healthy) if i not in chosen and x is not None]
        for sev in leaks:
            out[f"leak{sev}"] += [(lambda r: r[0] and r[1] == "dashpot_leak")(_flag(x, b)) for x in leaks[sev]]
            out[f"cp{sev}"] += [_cp_alone(x, b) for x in leaks[sev]]
            out[f"split{sev}"] += [(lambda r: r[0] and r[1] == "dashpot_leak")(_equal_split(x, b))
                                   for x in leaks[sev]]
    return out


def _z(ident: Identification, baseline: Baseline) -> list[float]:
    """The normal-equivalent z of each signature against ``baseline``."""
    jt = joint_test(np.log(np.array([getattr(ident.params, k) for k in FITTED])), ident.relative_cov, baseline)
    return [float(v) for v in jt.z]


def _equal_split(ident: Identification | None, baseline: Baseline) -> tuple[bool, str | None]:
    """(abnormal, fault) by the checks each at ``alpha / 6`` (the conservative split the calibrated threshold
    replaced), for comparison."""
    if ident is None:
        return True, None
    jt = joint_test(np.log(np.array([getattr(ident.params, k) for k in FITTED])), ident.relative_cov, baseline)
    share = baseline.false_alarm_rate / CHECKS
    c = float(normal_isf(share))
    fired = [(k, sign) for k, sign in SIGNATURES if sign * jt.z[FITTED.index(k)] > c]
    if fired:
        return True, FAULT_OF_PARAMETER[max(fired, key=lambda f: abs(jt.z[FITTED.index(f[0])]))[0]]
    return (jt.t2_p < share), None


def _cp_alone(ident: Identification | None, baseline: Baseline) -> bool:
    """The dashpot-leak signature alone at the whole false-alarm rate (one-sided): the most a test could find of a
    leak at that rate, were no other fault looked for."""
    if ident is None:
        return True
    jt = joint_test(np.log(np.array([getattr(ident.params, k) for k in FITTED])), ident.relative_cov, baseline)
    return bool(jt.z[0] < -float(normal_isf(baseline.false_alarm_rate)))


def _unit_jobs(unit: int, variation: float, n_healthy: int, leaks: Sequence[float], per_leak: int) -> list[Job]:
    jobs = [Job(unit, 100_000 + 100 * unit + t, variation) for t in range(n_healthy)]
    for j, sev in enumerate(leaks):
        jobs += [Job(unit, 200_000 + 1000 * unit + 10 * j + k, variation, (f"dashpot_leak={sev}",))
                 for k in range(per_leak)]
    return jobs


Case = tuple[list[Identification | None], dict[float, list[Identification | None]]]
"""One unit's healthy tests and its leaky ones (per severity)."""


def _history_sims(pool: ProcessPoolExecutor, units: Sequence[int], variation: float, n_healthy: int,
                  leaks: Sequence[float], per_leak: int) -> tuple[list[Case], list[Case]]:
    """The units' cases identified with the plan's initial state, and without it."""
    jobs = [j for u in units for j in _unit_jobs(u, variation, n_healthy, leaks, per_leak)]
    pairs = simulate_pairs(pool, jobs)
    per_unit = n_healthy + len(leaks) * per_leak
    both: tuple[list[Case], list[Case]] = ([], [])
    for which, cases in enumerate(both):
        out = [p[which] for p in pairs]
        for i, _ in enumerate(units):
            block = out[i * per_unit:(i + 1) * per_unit]
            leak_block = block[n_healthy:]
            cases.append((block[:n_healthy],
                          {sev: leak_block[j * per_leak:(j + 1) * per_leak] for j, sev in enumerate(leaks)}))
    return both


def _series(tests: Sequence[Identification]) -> tuple[list[dict[str, float]], list[dict[str, float]],
                                                    list[list[list[float]]]]:
    """A unit's tests as the history functions take them: their parameters, relative 1-sigmas and covariances."""
    return ([{k: getattr(x.params, k) for k in FITTED} for x in tests],
            [{k: float(v) for k, v in zip(FITTED, x.relative_std, strict=True)} for x in tests],
            [x.relative_cov.tolist() for x in tests])


def _others_scatter(healthy: Sequence[Sequence[Identification | None]], size: int = 8) -> list[PooledScatter | None]:
    """For each unit, the variation measured on the other units' histories (each one's first ``size`` healthy
    tests), as a fleet store of those units gives it (:func:`pantomon_core.method.history.fleet_scatter`)."""
    series = [_series([x for x in h if x is not None][:size]) for h in healthy]
    return [fleet_scatter([s for j, s in enumerate(series) if j != i]) for i in range(len(series))]


def _history_table(pool: ProcessPoolExecutor, cases: Sequence[Case], size: int, variation_prior: float, strength: float,
                   draws: int, label: str, fleet: bool, factor: float = 1.0, pooled: bool = False,
                   alpha: float | None = None) -> None:
    scatters = _others_scatter([h for h, _ in cases], size) if pooled else [None] * len(cases)
    res = list(pool.map(_history_case, [(h, lk, size, 7 * i + size, variation_prior, strength, draws, factor,
                                         scatters[i], alpha) for i, (h, lk) in enumerate(cases)]))
    fa = [a for r in res for a in r["fa"]]
    leaks = sorted(cases[0][1])
    cells = " ".join(f"{_rate([a for r in res for a in r[f'leak{s}']]):>8}" for s in leaks)
    print(f"{label} {size:>6} {100 * np.mean(fa):7.2f} % {int(np.sum(fa)):>4}/{len(fa):<5} | {cells}")
    if fleet:
        cells = " ".join(f"{_rate([a for r in res for a in r[f'fleet{s}']]):>8}" for s in leaks)
        fa_fleet = [a for r in res for a in r["fa_fleet"]]
        print(f"{'  (the same against the fleet model baseline)':<33} {100 * np.mean(fa_fleet):7.2f} % "
              f"{int(np.sum(fa_fleet)):>4}/{len(fa_fleet):<5} | {cells}")
        fa_cp = [a for r in res for a in r["fa_cp"]]
        cells = " ".join(f"{_rate([a for r in res for a in r[f'cp{s}']]):>8}" for s in leaks)
        print(f"{'  (leak signature alone at 1 %: the ceiling)':<33} {100 * np.mean(fa_cp):7.2f} % "
              f"{int(np.sum(fa_cp)):>4}/{len(fa_cp):<5} | {cells}")
        fa_split = [a for r in res for a in r["fa_split"]]
        cells = " ".join(f"{_rate([a for r in res for a in r[f'split{s}']]):>8}" for s in leaks)
        print(f"{'  (six checks each at 1 %/6: before)':<33} {100 * np.mean(fa_split):7.2f} % "
              f"{int(np.sum(fa_split)):>4}/{len(fa_split):<5} | {cells}")
        z_cp = np.array([z for r in res for z in r["z_cp"]])
        print(f"  (healthy tests' c_p z against their history: mean {np.mean(z_cp):+.3f}, std {np.std(z_cp):.3f}; "
              "1 if the stated spread were exact)")


def history_rows(pool: ProcessPoolExecutor, n_units: int, n_healthy: int, per_leak: int, sweep_units: int,
                 draws: int, drift_units: int) -> None:
    t0 = time.perf_counter()
    cases, unplanned = _history_sims(pool, range(n_units), 0.003, n_healthy, LEAKS, per_leak)
    print(f"\na unit against its own history ({n_units} units x ({n_healthy} healthy + {len(LEAKS)} x {per_leak} "
          f"leaky) tests simulated in {time.perf_counter() - t0:.0f} s; test-to-test variation 0.3 % per parameter; "
          f"{draws} histories drawn per unit from its healthy tests, judged on its other ones)")
    print("prior: the unit's mean about the fleet's (model, 2 %), a stated test-to-test variation counting as N tests; "
          "the tests identified with the plan's initial state (as `pantomon analyse` does), and without it")
    head = " ".join(f"{100 * s:>7.0f}%" for s in LEAKS)
    print(f"{'true variation, stated (N)':<26} {'tests':>6} {'false alarms':>18} | dashpot leak found: {head}")
    for size in (8, 5):
        _history_table(pool, cases, size, 0.003, 5.0, draws, f"{'0.3 %, 0.3 % (5)':<26}", size == 8)
    # the variation also measured on the other units' histories, as `pantomon analyse --db` and the judge do it
    for size in (8, 5):
        _history_table(pool, cases, size, 0.003, 5.0, draws, f"{'  + other units, 1 %':<26}", False, pooled=True)
    _history_table(pool, cases, 8, 0.003, 5.0, draws, f"{'  + other units, 0.5 %':<26}", False, pooled=True,
                   alpha=0.005)
    for size in (8, 5):
        _history_table(pool, unplanned, size, 0.003, 5.0, draws, f"{'  without the plan':<26}", size == 8)
    # the cost of a prior too confident, or too vague
    _history_table(pool, cases, 8, 0.003, 20.0, draws, f"{'0.3 %, 0.3 % (20)':<26}", False)
    _history_table(pool, cases, 8, 0.003, 1.0, draws, f"{'0.3 %, 0.3 % (1)':<26}", False)
    # the covariance the fits reported while they took the decimated low-passed noise as independent (too small)
    _history_table(pool, cases, 8, 0.003, 5.0, draws, f"{'  fits cov / 1.2, (5)':<26}", False, WHITE_FACTOR)
    # the tolerated variation: the truth swept, the stated prior kept; and the prior stated right
    print(f"(tolerated test-to-test variation: {sweep_units} units each, 3 % leaks)")
    for variation in SWEPT_VARIATIONS:
        sweep = _history_sims(pool, range(10_000, 10_000 + sweep_units), variation, n_healthy, (0.03,), per_leak)[0]
        _history_table(pool, sweep, 8, 0.003, 5.0, draws, f"{f'{100 * variation:g} %, 0.3 % (5)':<26}", False)
        if variation > 0.003:
            _history_table(pool, sweep, 8, variation, 5.0, draws,
                           f"{f'{100 * variation:g} %, {100 * variation:g} % (5)':<26}", False)
        _history_table(pool, sweep, 8, 0.003, 5.0, draws, f"{f'{100 * variation:g} %, 0.3 % + others':<26}", False,
                       pooled=True)
    print(f"({time.perf_counter() - t0:.0f} s)")
    trend_rows(pool, cases, drift_units)


# --- drift ------------------------------------------------------------------------------------------------------

def _trend_of(tests: Sequence[Identification | None], interval_days: float) -> tuple[bool, str | None, float | None]:
    kept = [(i, x) for i, x in enumerate(tests) if x is not None]
    found = trend([{k: getattr(x.params, k) for k in FITTED} for _, x in kept],
                  [{k: float(s) for k, s in zip(FITTED, x.relative_std, strict=True)} for _, x in kept],
                  [DAY_S * interval_days * i for i, _ in kept],
                  covariances=[x.relative_cov.tolist() for _, x in kept])
    if found is None:
        return False, None, None
    return True, found.parameter, found.rate_per_day


def trend_rows(pool: ProcessPoolExecutor, healthy_cases: Sequence[tuple[list[Identification | None], object]],
               n_units: int) -> None:  # n_units: the drifting units
    """A c_p drift of -0.25 % per weekly test (each test alone inside its history) over 12 and 20 tests, and the drift
    test's false alarms on the units without drift (their healthy tests in random orders)."""
    t0 = time.perf_counter()
    per_test, interval = -0.0025, 7.0
    units = range(20_000, 20_000 + n_units)
    longest = DRIFT_TESTS
    jobs = [Job(u, 300_000 + 100 * u + t, 0.003, (), 1.0 + per_test * t) for u in units for t in range(longest)]
    out = simulate(pool, jobs)
    drifting = [out[i * longest:(i + 1) * longest] for i in range(len(units))]
    print(f"\ndrift: c_p {100 * per_test:+.2f} % per weekly test ({100 * per_test / interval:+.3f} %/day), "
          "test-to-test variation 0.3 %; weighted regression on time, 1 % false alarms over the four parameters")
    for n_tests in (12, longest):
        found = [_trend_of(tests[:n_tests], interval) for tests in drifting]
        rates = [r for ok, k, r in found if ok and k == "c_p" and r is not None]
        print(f"  {n_tests} tests ({100 * per_test * (n_tests - 1):+.2g} % in all): caught "
              f"{_rate([ok and k == 'c_p' for ok, k, _ in found])} of {len(found)} units; rate found "
              + (f"{100 * float(np.median(rates)):+.3f} %/day (median; 10-90 %: {100 * np.quantile(rates, 0.1):+.3f} "
                 f"to {100 * np.quantile(rates, 0.9):+.3f})" if rates else "-"))
    rng = np.random.default_rng(77)
    quiet = [_trend_of([h[i] for i in rng.permutation(len(h))], interval) for h, _ in healthy_cases
             for _ in range(10)]
    print(f"  units without drift (their healthy tests, 10 random orders each): false alarms "
          f"{_rate([ok for ok, _, _ in quiet])} of {len(quiet)} ({time.perf_counter() - t0:.0f} s)")


# --- tests of several releases (issue 27): additions; the rows above are unchanged -------------------------------

RELEASE_COUNTS = (1, 2, 3, 5)
RELEASE_APPROACH_S = 5.0
RELEASE_SETTLE_S = 15.0
RELEASE_RESPONSE_S = 15.0
RELEASE_HOLD_S = 1.0
FLEET_PRIOR = model_baseline(NOMINAL, UNIT_SPREAD)
"""The fleet's model baseline, the prior of a unit's history."""
KINDS = (("dashpot_leak", "c_p", -1), ("principal_spring_loss", "k_p", -1), ("head_spring_loss", "k_s", -1),
         ("head_mass_change", "m_s", +1))
"""The four linear faults: the parameter each changes and the sign of its log change (the mass: an increase)."""
HEADLINE_LEAKS = (0.01, 0.015, 0.02, 0.025, 0.03)
"""The dashpot leaks of the headline tests (3 releases) judged against 8 own tests (the issue's target: 2 % in
95 %)."""


@dataclass(frozen=True)
class ReleaseJob:
    """One simulated test of ``releases`` releases: the unit (its seed), the test (its seed: noise and the
    test-to-test variation, shared by the test's releases), faults."""

    unit_seed: int
    test_seed: int
    releases: int
    variation: float = 0.0
    faults: tuple[str, ...] = ()
    head_offset: float = RIG_HEAD_OFFSET
    """Where the pan head is held at the release, a fraction of the preload (1: the rig's test, the head following
    the frame; anything else needs a head holder, which only the simulated plant has)."""


def release_plan(releases: int, head_offset: float = RIG_HEAD_OFFSET) -> TestPlan:
    """The test of ``releases`` releases: one release is today's bench test (a 1 s hold, 40 s recorded, no
    approach); several: each approached in 5 s from rest, held 1 s, released, left 15 s (the last too); the pan head
    held at ``head_offset`` times the preload."""
    release = Release(amplitude_m=PRELOAD, hold_s=RELEASE_HOLD_S, head_offset=head_offset)
    if releases == 1:
        return TestPlan(release, 0.0, DURATION - RELEASE_HOLD_S, NOMINAL)
    return TestPlan(release, RELEASE_APPROACH_S, RELEASE_RESPONSE_S, NOMINAL, releases=releases,
                    settle_s=RELEASE_SETTLE_S)


ReleaseOutcome = tuple[Identification | None, FloatArray]
"""A test identified jointly over its releases with the plan's initial state fused (None: failed), and the unit's
true log-parameters as the identification sees them (ratios to m_p: relative to the nominal set)."""


def run_releases(job: ReleaseJob) -> ReleaseOutcome:
    """Simulate one test of several releases and identify it as ``pantomon analyse`` does: each release on its
    span (the events' plan), alone, then jointly (:mod:`pantomon_core.method.releases`)."""
    params = vary_params(unit_params(job.unit_seed), job.variation, job.test_seed)
    plant = apply_faults(params, [Fault.parse(f) for f in job.faults])
    truth = np.log(np.array([getattr(plant.params, k) / getattr(NOMINAL, k) for k in FITTED]))
    truth += math.log(NOMINAL.m_p / plant.params.m_p)  # a free response fixes the parameters' ratios to m_p
    plan = release_plan(job.releases, job.head_offset)
    sensor = AccelerometerModel.with_noise_std(NOISE, RATE)
    r = simulate_test(plant, plan, SimulationConfig(rate_hz=RATE, duration_s=plan.duration_s, seed=job.test_seed,
                                                    frame_sensor=sensor, head_sensor=sensor))
    events = [{"event": "start", "test_id": "b", "stamp_s": 0.0, "excitation": plan.describe()},
              *({"event": "release", "test_id": "b", "stamp_s": t, "release": j}
                for j, t in enumerate(r.release_times_s, 1)),
              {"event": "end", "test_id": "b", "stamp_s": float(r.t_s[-1])}]
    prior = InitialStatePrior.from_events(events)
    try:
        spans = release_spans(events, float(r.t_s[0]), float(r.t_s[-1]))
        fitted = [fit_release(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2], span, NOMINAL,
                              prior) for span in spans]
        return identify_releases(fitted, NOMINAL, prior), truth
    except (PantomonError, np.linalg.LinAlgError, ValueError):
        return None, truth


def simulate_releases(pool: ProcessPoolExecutor, jobs: Sequence[ReleaseJob], label: str) -> list[ReleaseOutcome]:
    """The jobs on the pool's processes, in order, with a line of progress about every 10 % (and the time left)."""
    t0 = time.perf_counter()
    out: list[ReleaseOutcome] = []
    step = max(16, len(jobs) // 10)
    for start in range(0, len(jobs), step):
        out += pool.map(run_releases, jobs[start:start + step], chunksize=4)
        done = len(out)
        spent = time.perf_counter() - t0
        print(f"  {label}: {done}/{len(jobs)} tests simulated and identified ({spent:.0f} s, about "
              f"{spent / done * (len(jobs) - done):.0f} s left)", flush=True)
    return out


@dataclass(frozen=True)
class ReleaseSizes:
    """How many units and tests the rows of several releases simulate."""

    units: dict[int, int]
    healthy: int
    per_severity: int
    headline_per_leak: int
    draws: int
    fleet_healthy: int
    fleet_faulty: int
    counts: tuple[int, ...] = RELEASE_COUNTS
    headline: int = 3
    """The number of releases of the headline rows (the leaks against 8 own tests, the fleet beside one release)."""


FULL_SIZES = ReleaseSizes({1: 30, 2: 30, 3: 60, 5: 30}, 12, 2, 3, 10, 120, 30)
QUICK_SIZES = ReleaseSizes({1: 2, 2: 2}, 9, 1, 1, 2, 6, 2, (1, 2), 2)
SECONDS_PER_RELEASES_TEST = {1: 0.15, 2: 0.35, 3: 0.55, 5: 0.9}
"""Measured on the project's machine (quiet) per test on one core: what the expected duration is made of."""


def _history(tests: Sequence[Identification], fleet: Baseline, pooled: PooledScatter | None) -> Baseline:
    params, sigmas, covariances = _series(tests)
    return unit_history_baseline(params, sigmas, [DAY_S * i for i in range(len(tests))], fleet,
                                 covariances=covariances, test_variation=0.003, prior_tests=5.0, fleet_scatter=pooled)


def _releases_unit(args: tuple[list[Identification | None], dict[tuple[str, float], list[Identification | None]],
                               int, int, PooledScatter | None]) -> dict[str, list[bool]]:
    """One unit: ``draws`` histories of 8 of its healthy tests, each judged on its other healthy tests (false
    alarms) and on its faulty tests (found: flagged with the right fault), against the stated variation and, with
    ``pooled``, the variation also measured on the other units."""
    healthy, faulty, seed, draws, pooled = args
    rng = np.random.default_rng([seed, 27])
    fleet = FLEET_PRIOR
    ok = [i for i, x in enumerate(healthy) if x is not None]
    out: dict[str, list[bool]] = {}
    if len(ok) <= 8:
        return out
    for _ in range(draws):
        chosen = sorted(rng.choice(ok, size=8, replace=False).tolist())
        tests = [x for x in (healthy[i] for i in chosen) if x is not None]
        for which, b in (("stated", _history(tests, fleet, None)), ("others", _history(tests, fleet, pooled))):
            if which == "others" and pooled is None:
                continue
            out.setdefault(f"fa {which}", []).extend(_flag(x, b)[0] for i, x in enumerate(healthy) if i not in chosen)
            for (kind, sev), idents in faulty.items():
                out.setdefault(f"{kind} {sev} {which}", []).extend(
                    (lambda r: r[0] and r[1] == kind)(_flag(x, b)) for x in idents)
    return out


T = TypeVar("T")
"""A unit's judged outcome (found or not; a number)."""


def _merge(results: Sequence[dict[str, list[T]]]) -> dict[str, list[list[T]]]:
    """Per key, each unit's list (so that the statistical uncertainty is taken over units)."""
    out: dict[str, list[list[T]]] = {}
    for r in results:
        for k, v in r.items():
            out.setdefault(k, []).append(v)
    return out


def _pct(per_unit: Sequence[Sequence[bool]]) -> str:
    hits = [h for u in per_unit for h in u]
    if not hits:
        return "  -  "
    return f"{100 * float(np.mean(hits)):5.1f} %"


def _interval(per_unit: Sequence[Sequence[bool]], rng: np.random.Generator) -> tuple[float, float]:
    """A 95 % interval of the rate, by bootstrap over the units (their tests and histories are not independent)."""
    rates = np.array([np.mean(u) if u else np.nan for u in per_unit], float)
    counts = np.array([len(u) for u in per_unit], float)
    ok = np.isfinite(rates)
    rates, counts = rates[ok], counts[ok]
    if rates.size == 0:
        return math.nan, math.nan
    boot = []
    for _ in range(400):
        pick = rng.integers(0, rates.size, rates.size)
        boot.append(float(np.sum(rates[pick] * counts[pick]) / np.sum(counts[pick])))
    lo, hi = np.quantile(boot, [0.025, 0.975])
    return float(lo), float(hi)


def _s95(severities: Sequence[float], per_sev: Sequence[Sequence[Sequence[bool]]]) -> float:
    """The severity found in 95 %: the found rate's probit, linear in the severity through the two simulated ones
    (nan: no slope, or the 95 % point more than half the bracket beyond it)."""
    rates = [float(np.mean([h for u in p for h in u])) if any(p) else math.nan for p in per_sev]
    if len(rates) != 2 or not all(math.isfinite(r) for r in rates):
        return math.nan
    (s1, s2), (q1, q2) = severities, [float(normal_isf(1.0 - min(max(r, 1e-3), 1 - 1e-3))) for r in rates]
    if q2 <= q1:
        return math.nan
    found = s1 + (float(normal_isf(0.05)) - q1) * (s2 - s1) / (q2 - q1)
    return found if s1 - 0.5 * (s2 - s1) <= found <= s2 + 0.5 * (s2 - s1) else math.nan


def _s95_interval(severities: Sequence[float], per_sev: Sequence[Sequence[Sequence[bool]]], rng: np.random.Generator
                  ) -> tuple[float, float]:
    """A 95 % interval of :func:`_s95` by bootstrap over the units."""
    n = min(len(p) for p in per_sev)
    if n == 0:
        return math.nan, math.nan
    boot = []
    for _ in range(400):
        pick = rng.integers(0, n, n)
        boot.append(_s95(severities, [[p[i] for i in pick] for p in per_sev]))
    finite = [b for b in boot if math.isfinite(b)]
    if len(finite) < 0.9 * len(boot):
        return math.nan, math.nan
    lo, hi = np.quantile(finite, [0.025, 0.975])
    return float(lo), float(hi)


def _severity(kind: str, log_change: float) -> float:
    """The fault's severity of a log change of its parameter (a loss; the mass: its rise)."""
    return math.expm1(log_change) if kind == "head_mass_change" else -math.expm1(-log_change)


def _limits(per_unit: Sequence[Sequence[Identification | None]], pooled: Sequence[PooledScatter | None],
            fleet: Baseline) -> tuple[FloatArray, float, float, FloatArray, dict[str, float]]:
    """The detectable changes the statistics set, computed as the judgements meet them (the thresholds of
    :func:`decide`, with the signatures' degrees of freedom): a test with the units' mean test covariance (their
    Cramer-Rao bound, which the fit reaches) against each unit's history of its first 8 tests with the variation
    measured on the other units: (the CRB's 1-sigma per parameter, the 95 % detectable log change
    of every fault kind at 1 % (the median over the units), the same were the test noise-free (the variation's floor),
    the median history's predictive 1-sigma per parameter, the signatures' thresholds there)."""
    tests = [x for h in per_unit for x in h if x is not None]
    mean_cov = np.mean([x.relative_cov for x in tests], axis=0)
    rows = []
    for h, p in zip(per_unit, pooled, strict=True):
        own = [x for x in h if x is not None][:8]
        if len(own) < 8:
            continue
        b = _history(own, fleet, p)
        predictive = b.predictive_covariance
        # as the judgement meets it: the signatures' spreads with their degrees of freedom (the deviation plays no part)
        jt = joint_test(b.mean_log, mean_cov, b)
        at = signature_thresholds(b, jt.covariance, jt.change_std, jt.dof)
        noise_free = joint_test(b.mean_log, 1e-12 * np.eye(len(FITTED)), b)
        floor = signature_thresholds(b, noise_free.covariance, noise_free.change_std,
                                     noise_free.dof).detectable_log_change
        if at.detectable_log_change is not None and floor is not None:
            rows.append((at.detectable_log_change, floor, np.sqrt(np.diag(predictive)), at.signature))
    if not rows:
        return np.sqrt(np.diag(mean_cov)), math.nan, math.nan, np.full(len(FITTED), math.nan), {}
    rows.sort(key=lambda r: r[0])
    median = rows[len(rows) // 2]
    return (np.sqrt(np.diag(mean_cov)), float(median[0]), float(np.median([r[1] for r in rows])), median[2],
            median[3])


def releases_rows(pool: ProcessPoolExecutor, sizes: ReleaseSizes) -> None:
    """The rows of tests of several releases: against 8 own tests, each fault kind's severity found in 95 % at 1 %
    false alarms for each number of releases, beside the limit the Cramer-Rao bound and the test-to-test variation
    set (computed) and the test's duration; the 3-release leaks; against a fleet baseline of 3 and 5 healthy
    recordings with the prior, 10 % faults."""
    t0 = time.perf_counter()
    total = sum(sizes.units[k] * (sizes.healthy + 2 * len(KINDS) * sizes.per_severity +
                                  (len(HEADLINE_LEAKS) * sizes.headline_per_leak if k == sizes.headline else 0))
                * SECONDS_PER_RELEASES_TEST[k] for k in sizes.counts)
    total += sum((sizes.fleet_healthy + (10 if k == 1 else 5) * sizes.fleet_faulty) * SECONDS_PER_RELEASES_TEST[k]
                 for k in (1, sizes.headline) if k in sizes.counts)
    print(f"\ntests of several releases (1 kHz, {NOISE} m/s^2, 20 mm, 1 s hold; one release: 40 s recorded; several: "
          f"each approached in {RELEASE_APPROACH_S:g} s, held, released and left {RELEASE_SETTLE_S:g} s; test-to-test "
          f"variation 0.3 % per test, shared by its releases; units 2 % apart; the plan's initial state fused; 1 % "
          f"false alarms stated): expected about {total / WORKERS / 60:.0f} min on {WORKERS} quiet cores", flush=True)
    fleet = FLEET_PRIOR
    rng = np.random.default_rng(2027)
    summary = []
    for k in sizes.counts:
        units = range(40_000 + 1000 * k, 40_000 + 1000 * k + sizes.units[k])
        healthy_jobs = [ReleaseJob(u, 500_000 + 100 * u + t, k, 0.003) for u in units for t in range(sizes.healthy)]
        healthy_out = simulate_releases(pool, healthy_jobs, f"{k} release(s), healthy")
        per_unit = [[x for x, _ in healthy_out[i * sizes.healthy:(i + 1) * sizes.healthy]] for i in range(len(units))]
        good = [(x, truth) for x, truth in healthy_out if x is not None]
        errors = np.array([np.log([getattr(x.params, n) / getattr(NOMINAL, n) for n in FITTED]) - truth
                           for x, truth in good])
        pooled = _others_scatter(per_unit)
        crb, limit, floor, predictive, thresholds = _limits(per_unit, pooled, fleet)
        severities: dict[str, tuple[float, ...]] = {}
        faulty_jobs: list[ReleaseJob] = []
        for kind, _, _ in KINDS:
            predicted = _severity(kind, limit)
            severities[kind] = (round(0.85 * predicted, 4), round(1.2 * predicted, 4))
        for u in units:
            for f, (kind, _, _) in enumerate(KINDS):
                for high, sev in enumerate(severities[kind]):
                    faulty_jobs += [ReleaseJob(u, 600_000 + 100 * u + 10 * f + 5 * high + j, k, 0.003,
                                               (f"{kind}={sev}",)) for j in range(sizes.per_severity)]
            if k == sizes.headline:
                faulty_jobs += [ReleaseJob(u, 700_000 + 100 * u + 10 * i + j, k, 0.003, (f"dashpot_leak={sev}",))
                                for i, sev in enumerate(HEADLINE_LEAKS) for j in range(sizes.headline_per_leak)]
        faulty_out = simulate_releases(pool, faulty_jobs, f"{k} release(s), faulty")
        per_unit_faulty = len(faulty_jobs) // len(units)
        cases = []
        for i, _ in enumerate(units):
            block = faulty_jobs[i * per_unit_faulty:(i + 1) * per_unit_faulty]
            outs = faulty_out[i * per_unit_faulty:(i + 1) * per_unit_faulty]
            faulty: dict[tuple[str, float], list[Identification | None]] = {}
            for job, (x, _) in zip(block, outs, strict=True):
                kind, _, value = job.faults[0].partition("=")
                faulty.setdefault((kind, float(value)), []).append(x)
            cases.append((per_unit[i], faulty))
        results = _merge(list(pool.map(_releases_unit, [(h, f, 31 * i + k, sizes.draws, pooled[i])
                                                       for i, (h, f) in enumerate(cases)])))
        plan = release_plan(k)
        summary.append((k, plan.duration_s, crb, errors, limit, floor, predictive, severities, results, thresholds))
        failed = sum(x is None for x, _ in healthy_out) + sum(x is None for x, _ in faulty_out)
        print(f"  {k} release(s): {len(units)} units, {failed} failed identifications (counted as alarms) "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
    _print_release_tables(summary, rng, sizes.headline)
    fleet_release_rows(pool, sizes)
    print(f"(tests of several releases: {time.perf_counter() - t0:.0f} s)")


def _print_release_tables(summary: Sequence[Any], rng: np.random.Generator, headline: int) -> None:
    print("\na unit against its own 8 tests (0.3 % variation, stated 0.3 % as 5 tests; 'others': also measured on the "
          "other units' first 8 tests): each fault kind's severity found (flagged, the fault named right) in 95 % of "
          "judgements at 1 % stated false alarms, probit-interpolated between two simulated severities (95 % interval: "
          "bootstrap over units); the limit its statistics set (computed: the tests' mean covariance, their Cramer-Rao "
          "bound, and a history of 8 of them; 'floor': the same with the test noise-free, the variation alone)")
    print(f"{'releases':>8} {'test (s)':>8} {'CRB 1-sigma c_p k_p k_s m_s (%)':>32} {'scatter (%)':>24} "
          f"{'history 1-sigma (%)':>24} {'limit':>6} {'floor':>6}  thresholds c_p k_p k_s m_s")
    for k, duration, crb, errors, limit, floor, predictive, _, _, thresholds in summary:
        scatter = np.std(errors, axis=0, ddof=1) if len(errors) > 1 else np.full(len(FITTED), math.nan)
        cells = [" ".join(f"{100 * x:5.2f}" for x in v) for v in (crb, scatter, predictive)]
        print(f"{k:>8} {duration:>8.0f} {cells[0]:>32} {cells[1]:>24} {cells[2]:>24}"
              f" {100 * _severity('dashpot_leak', limit):5.2f}% {100 * _severity('dashpot_leak', floor):5.2f}%  "
              + " ".join(f"{thresholds[n]:.2f}" for n in FITTED))
    print("\nthe severity found in 95 % at 1 % false alarms (95 % interval), each fault kind; below it the found rates "
          "at the two severities simulated")
    head = " ".join(f"{kind.replace('_', ' '):>22}" for kind, _, _ in KINDS)
    print(f"{'releases':>8} {'test':>6} {'baseline':>8} {'false alarms':>22} | {head} | {'limit':>6} {'floor':>6}")
    for k, duration, _, _, limit, floor, _, severities, results, _ in summary:
        for which in ("stated", "others"):
            fa = results.get(f"fa {which}", [])
            if not fa:
                continue
            lo, hi = _interval(fa, rng)
            found_cells, rate_cells = [], []
            for kind, _, _ in KINDS:
                sevs = severities[kind]
                per_sev = [results.get(f"{kind} {s} {which}", []) for s in sevs]
                found = _s95(sevs, per_sev)
                a, b = _s95_interval(sevs, per_sev, rng)
                found_cells.append(f"{100 * found:5.2f} % ({100 * a:.2f}-{100 * b:.2f})")
                rate_cells.append(", ".join(f"{100 * sv:.2f}: {_pct(p).strip()}" for sv, p in zip(sevs, per_sev,
                                                                                               strict=True)))
            print(f"{k:>8} {duration:>4.0f} s {which:>8} {_pct(fa):>8} ({100 * lo:.2f}-{100 * hi:.2f}) | "
                  + " ".join(f"{c:>22}" for c in found_cells)
                  + f" | {100 * _severity('dashpot_leak', limit):5.2f}% {100 * _severity('dashpot_leak', floor):5.2f}%")
            print(f"{'':>36}   " + " ".join(f"{c:>22}" for c in rate_cells))
    for k, _, _, _, _, _, _, _, results, _ in summary:
        if k != headline:
            continue
        print(f"\n{k}-release tests against 8 own tests: the dashpot leak found (flagged as a leak) at "
              + ", ".join(f"{100 * s:g} %" for s in HEADLINE_LEAKS))
        for which in ("stated", "others"):
            fa = results.get(f"fa {which}", [])
            if not fa:
                continue
            lo, hi = _interval(fa, rng)
            cells = []
            for sev in HEADLINE_LEAKS:
                per = results.get(f"dashpot_leak {sev} {which}", [])
                a, b = _interval(per, rng)
                cells.append(f"{_pct(per)} ({100 * a:.1f}-{100 * b:.1f})")
            n_tests = sum(len(u) for u in results.get(f"dashpot_leak {HEADLINE_LEAKS[0]} {which}", []))
            print(f"  {which:>8}: false alarms {_pct(fa)} ({100 * lo:.2f}-{100 * hi:.2f}) | " + " ".join(cells)
                  + f"  ({n_tests} judgements per leak)")


def fleet_release_rows(pool: ProcessPoolExecutor, sizes: ReleaseSizes) -> None:
    """Against fleet baselines of 5 and 3 healthy recordings with the model's prior (10 pseudo-recordings): each
    fault of 10 % (and, for one release, of 20 %) found (and named), and the false alarms, for tests of one and of
    three releases."""
    for k in (1, sizes.headline):
        if k not in sizes.counts:
            continue
        faults = tuple((kind, sign * sev) for sev in ((0.1, 0.2) if k == 1 else (0.1,))
                       for kind, sign in (*((kind, 1.0) for kind, _, _ in KINDS), ("head_mass_change", -1.0)))
        jobs = [ReleaseJob(80_000 + 1000 * k + i, 80_000 + 1000 * k + i, k) for i in range(sizes.fleet_healthy)]
        for f, (kind, sev) in enumerate(faults):
            jobs += [ReleaseJob(90_000 + 1000 * k + 100 * f + i, 90_000 + 1000 * k + 100 * f + i, k, 0.0,
                                (f"{kind}={sev}",)) for i in range(sizes.fleet_faulty)]
        out = [x for x, _ in simulate_releases(pool, jobs, f"fleet, {k} release(s)")]
        healthy = out[:sizes.fleet_healthy]
        faulty = [out[sizes.fleet_healthy + f * sizes.fleet_faulty: sizes.fleet_healthy + (f + 1) * sizes.fleet_faulty]
                  for f in range(len(faults))]
        print(f"\nfleet baselines ({k} release(s)): {sizes.fleet_healthy} healthy units, {sizes.fleet_faulty} per "
              f"fault; {sizes.draws * 5} baselines drawn per row, each judged on the healthy units it was not made "
              "of; prior: the model's 2 % tolerance as 10 recordings")
        head = " ".join(f"{kind.replace('_', ' ')[:14]:>14} {100 * s:+.0f}%" for kind, s in faults)
        print(f"{'recordings':>10} {'false alarms':>14} | found (type right): {head}")
        for size in (5, 3):
            draws = list(pool.map(_fleet_draw_faults, [(healthy, faulty, size, d, 10.0, faults)
                                                       for d in range(sizes.draws * 5)]))
            alarms = [a for dr in draws for a in dr[0]]
            cells = []
            for f in range(len(faults)):
                hits = [h for dr in draws for h in dr[1][f]]
                cells.append(f"{_rate([h[0] for h in hits])} ({_rate([h[0] and h[1] for h in hits]).strip()})")
            limits = [c for dr in draws for c in dr[2]]
            loss = [100 * _severity("dashpot_leak", float(np.quantile(limits, q))) for q in (0.5, 0.1, 0.9)] \
                if limits else []
            limit = (f"; the limit the thresholds set (median; 10-90 %): loss {loss[0]:.1f} % ({loss[1]:.1f}-"
                     f"{loss[2]:.1f})") if loss else ""
            print(f"{size:>10} {100 * np.mean(alarms):8.2f} % {int(np.sum(alarms)):>4}/{len(alarms)} | "
                  + " ".join(f"{c:>19}" for c in cells) + limit)
        model = model_baseline(NOMINAL, UNIT_SPREAD, ALPHA)
        changes = []
        for x in healthy:
            if x is not None:
                jt = joint_test(np.log(np.array([getattr(x.params, n) for n in FITTED])), x.relative_cov, model)
                change = signature_thresholds(model, jt.covariance, jt.change_std, jt.dof).detectable_log_change
                if change is not None:
                    changes.append(change)
        alarms = [_flag(x, model)[0] for x in healthy]
        cells = [f"{_rate([h[0] for h in hits])} ({_rate([h[0] and h[1] for h in hits]).strip()})"
                 for hits in ([(flag, t == kind) for flag, t in (_flag(x, model) for x in tests)]
                              for (kind, _), tests in zip(faults, faulty, strict=True))]
        limit = (f"; its 2 % spread known: the limit the thresholds set, loss "
                 f"{100 * _severity('dashpot_leak', float(np.median(changes))):.1f} %") if changes else ""
        print(f"{'model':>10} {100 * np.mean(alarms):8.2f} % {int(np.sum(alarms)):>4}/{len(alarms)} | "
              + " ".join(f"{c:>19}" for c in cells) + limit)


def _fleet_draw_faults(args: tuple[list[Identification | None], list[list[Identification | None]], int, int, float,
                                   Sequence[tuple[str, float]]]
                       ) -> tuple[list[bool], list[list[tuple[bool, bool]]], list[float]]:
    """:func:`_fleet_draw` for the given faults (a baseline of ``size`` of the healthy tests with the prior)."""
    healthy, faulty, size, seed, strength, faults = args
    rng = np.random.default_rng([seed, size, 10])
    ok = [i for i, x in enumerate(healthy) if x is not None]
    chosen = set(rng.choice(ok, size=size, replace=False).tolist())
    idents = [x for x in (healthy[i] for i in sorted(chosen)) if x is not None]
    b = baseline_from_identifications(idents, NOMINAL, ["sim"] * size, RATE, ("/frame", "/head"),
                                      false_alarm_rate=ALPHA, prior=FLEET_PRIOR,
                                      prior_strength=strength)
    alarms = [_flag(x, b)[0] for i, x in enumerate(healthy) if i not in chosen]
    per_fault = [[(flag, t == kind) for flag, t in (_flag(x, b) for x in tests)]
                 for (kind, _), tests in zip(faults, faulty, strict=True)]
    limits = []  # the 95 % detectable change the thresholds set for each healthy test judged (computed)
    for i, x in enumerate(healthy):
        if x is not None and i not in chosen:
            jt = joint_test(np.log(np.array([getattr(x.params, k) for k in FITTED])), x.relative_cov, b)
            change = signature_thresholds(b, jt.covariance, jt.change_std, jt.dof).detectable_log_change
            if change is not None:
                limits.append(change)
    return alarms, per_fault, limits


# --- the headline alone, at a larger size, and what a release tells by where the pan head is held -----------

@dataclass(frozen=True)
class LeakSizes:
    """How many units and tests the rows of :func:`leak_rows` and :func:`head_offset_rows` simulate."""

    units: int
    healthy: int
    per_leak: int
    draws: int
    leaks: tuple[float, ...]
    releases: int
    offsets: tuple[float, ...] = (RIG_HEAD_OFFSET,)


FULL_LEAK = LeakSizes(120, 12, 3, 10, (0.015, 0.02, 0.025), 3)
QUICK_LEAK = LeakSizes(3, 10, 1, 2, (0.02,), 2)
FULL_OFFSET = LeakSizes(40, 12, 3, 10, (0.01, 0.015, 0.02), 1, (RIG_HEAD_OFFSET, 0.5, PAPER_HEAD_OFFSET))
QUICK_OFFSET = LeakSizes(3, 10, 1, 2, (0.01,), 1, (RIG_HEAD_OFFSET, PAPER_HEAD_OFFSET))


KindCase = tuple[list[Identification | None], dict[tuple[str, float], list[Identification | None]]]
"""A unit's healthy tests and its faulty ones by (kind, severity) (None: a failed identification)."""


def _leak_cases(pool: ProcessPoolExecutor, sizes: LeakSizes, head_offset: float, seed: int) -> list[KindCase]:
    """Each unit's healthy tests and its leaky tests (``sizes.leaks``), simulated and identified (None: failed,
    counted as an alarm)."""
    k = sizes.releases
    units = range(seed, seed + sizes.units)
    healthy_jobs = [ReleaseJob(u, 10 * (100 * u + t), k, 0.003, (), head_offset) for u in units
                    for t in range(sizes.healthy)]
    leak_jobs = [ReleaseJob(u, 10 * (100 * u + 50 + 10 * i + j) + 1, k, 0.003, (f"dashpot_leak={sev}",), head_offset)
                 for u in units for i, sev in enumerate(sizes.leaks) for j in range(sizes.per_leak)]
    label = f"{k} release(s), head at {head_offset:g} x the preload"
    healthy_out = [x for x, _ in simulate_releases(pool, healthy_jobs, f"{label}, healthy")]
    leak_out = [x for x, _ in simulate_releases(pool, leak_jobs, f"{label}, leaky")]
    per_unit = len(sizes.leaks) * sizes.per_leak
    cases = []
    for i in range(sizes.units):
        faulty: dict[tuple[str, float], list[Identification | None]] = {}
        for job, x in zip(leak_jobs[i * per_unit:(i + 1) * per_unit], leak_out[i * per_unit:(i + 1) * per_unit],
                          strict=True):
            faulty.setdefault(("dashpot_leak", float(job.faults[0].partition("=")[2])), []).append(x)
        cases.append((healthy_out[i * sizes.healthy:(i + 1) * sizes.healthy], faulty))
    return cases


def _judged(pool: ProcessPoolExecutor, cases: Sequence[KindCase], pooled: Sequence[PooledScatter | None], draws: int,
            seed: int) -> dict[str, list[list[bool]]]:
    """Every unit judged against ``draws`` histories of 8 of its healthy tests, with the variation stated and also
    measured on the other units' first 8 tests (``pooled``, :func:`_releases_unit`), per unit."""
    return _merge(list(pool.map(_releases_unit, [(h, f, 31 * i + seed, draws, pooled[i])
                                                 for i, (h, f) in enumerate(cases)])))


def _leak_cells(results: dict[str, list[list[bool]]], which: str, leaks: Sequence[float], rng: np.random.Generator
                ) -> tuple[str, list[str], str]:
    """The false alarms and each leak's found rate with their 95 % intervals (bootstrap over units), and the leak
    found in 95 % (probit through the two simulated leaks about it)."""
    fa = results.get(f"fa {which}", [])
    lo, hi = _interval(fa, rng)
    n_fa = sum(len(u) for u in fa)
    alarms = f"{_pct(fa)} ({100 * lo:.2f}-{100 * hi:.2f}; {sum(sum(u) for u in fa)} of {n_fa})"
    cells, rates = [], []
    for sev in leaks:
        per = results.get(f"dashpot_leak {sev} {which}", [])
        a, b = _interval(per, rng)
        hits = [h for u in per for h in u]
        rates.append(float(np.mean(hits)) if hits else math.nan)
        cells.append(f"{100 * sev:g} %: {_pct(per).strip()} ({100 * a:.1f}-{100 * b:.1f}; {len(hits)})")
    found = "-"
    if len(leaks) >= 2:
        j = next((i for i in range(len(leaks) - 1) if rates[i + 1] >= 0.95), len(leaks) - 2)
        pair = (leaks[j], leaks[j + 1])
        per_sev = [results.get(f"dashpot_leak {s} {which}", []) for s in pair]
        s95 = _s95(pair, per_sev)
        a, b = _s95_interval(pair, per_sev, rng)
        found = f"{100 * s95:.2f} % ({100 * a:.2f}-{100 * b:.2f})" if math.isfinite(s95) else "-"
    return alarms, cells, found


def leak_rows(pool: ProcessPoolExecutor, sizes: LeakSizes) -> None:
    """The issue's headline at a larger size: tests of ``sizes.releases`` releases, each unit against 8 of its own
    tests, the false alarms and the dashpot leaks found (flagged, named a leak), with their 95 % intervals."""
    t0 = time.perf_counter()
    k = sizes.releases
    n = sizes.units * (sizes.healthy + len(sizes.leaks) * sizes.per_leak)
    print(f"\n{k}-release tests against 8 own tests, {sizes.units} units, {sizes.healthy} healthy tests and "
          f"{sizes.per_leak} per leak each, {sizes.draws} histories of 8 drawn per unit (1 kHz, {NOISE} m/s^2, 20 mm; "
          f"test-to-test variation 0.3 %; 1 % false alarms stated): expected about "
          f"{n * SECONDS_PER_RELEASES_TEST.get(k, 0.2 * k) / WORKERS / 60:.0f} min on {WORKERS} quiet cores",
          flush=True)
    cases = _leak_cases(pool, sizes, RIG_HEAD_OFFSET, 60_000)
    pooled = _others_scatter([h for h, _ in cases])
    _, limit, floor, _, _ = _limits([h for h, _ in cases], pooled, FLEET_PRIOR)
    results = _judged(pool, cases, pooled, sizes.draws, 270)
    rng = np.random.default_rng(2028)
    print(f"\n{k}-release tests against 8 own tests: false alarms; the dashpot leak found (flagged, named a leak), "
          "95 % intervals by bootstrap over units (judgements in brackets); the leak found in 95 % of judgements")
    for which in ("others", "stated"):
        alarms, cells, found = _leak_cells(results, which, sizes.leaks, rng)
        print(f"  {which:>6}: false alarms {alarms} | " + " | ".join(cells) + f" | found in 95 %: {found}")
    print("  the limit the statistics set (computed: the units' mean test covariance against each one's history of 8 "
          "with the variation measured on the others, the median): a leak of "
          f"{100 * _severity('dashpot_leak', limit):.2f} %; the floor (the test noise-free) "
          f"{100 * _severity('dashpot_leak', floor):.2f} %")
    print(f"(the {k}-release leaks: {time.perf_counter() - t0:.0f} s)", flush=True)


def head_offset_rows(pool: ProcessPoolExecutor, sizes: LeakSizes) -> None:
    """What one release tells by where the pan head is held at the release: the rig's test (the head following the
    frame), a head held at half the preload, the paper's test (the head at its equilibrium; both need a head holder,
    which the rig lacks and the simulated plant has). For each: the fits' 1-sigma, the leak the statistics can see
    in 95 % (computed, against 8 own tests), and the measured false alarms and leaks found."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(2029)
    rows = []
    for offset in sizes.offsets:
        cases = _leak_cases(pool, sizes, offset, 70_000)
        pooled = _others_scatter([h for h, _ in cases])
        crb, limit, floor, _, _ = _limits([h for h, _ in cases], pooled, FLEET_PRIOR)
        results = _judged(pool, cases, pooled, sizes.draws, 290)
        rows.append((offset, crb, limit, floor, _leak_cells(results, "others", sizes.leaks, rng)))
    print(f"\nwhere the pan head is held at a release ({sizes.releases} release(s), 40 s; head offset: a fraction of "
          "the preload, 1 the rig's test, 0 the paper's; other than 1 only with a head holder): the fits' 1-sigma, the "
          "leak found in 95 % by the statistics (computed; 'floor': the test noise-free), and against 8 own tests "
          "(the variation also measured on the other units) the false alarms and leaks found")
    print(f"{'head offset':>11} {'1-sigma c_p k_p k_s m_s (%)':>28} {'limit':>7} {'floor':>7} | false alarms | "
          "leaks found")
    for offset, crb, limit, floor, (alarms, cells, found) in rows:
        print(f"{offset:>11g} {' '.join(f'{100 * x:6.3f}' for x in crb):>28} "
              f"{100 * _severity('dashpot_leak', limit):6.2f}% {100 * _severity('dashpot_leak', floor):6.2f}% | "
              f"{alarms} | " + " | ".join(cells) + f" | found in 95 %: {found}")
    print(f"(where the head is held: {time.perf_counter() - t0:.0f} s)", flush=True)


@dataclass(frozen=True)
class DecisionSizes:
    """How many synthetic units :func:`decision_rows` judges, and how many simulated tests give their covariances."""

    covariance_tests: int
    chunks: int
    units_per_chunk: int
    releases: int = 3
    leaks: tuple[float, ...] = (0.015, 0.02, 0.025)


FULL_DECISION = DecisionSizes(40, 120, 100)
QUICK_DECISION = DecisionSizes(4, 2, 10, 2, (0.02,))
OTHER_UNITS = 59
"""The other units whose first 8 tests measure the variation (as in :func:`releases_rows`' 60 units of 3 releases)."""


def _synthetic_test(rng: np.random.Generator, truth: FloatArray, covariances: Sequence[FloatArray],
                    leak: float = 0.0) -> Identification:
    """A test identified as the simulated ones are: the unit's log-parameters, a test-to-test variation as
    :func:`vary_params` draws it (0.3 %), the fit's noise drawn from one simulated test's covariance, a leak."""
    cov = covariances[int(rng.integers(len(covariances)))]
    log_params = (truth + np.log1p(0.003 * np.clip(rng.standard_normal(len(FITTED)), -5.0, 5.0))
                  + rng.multivariate_normal(np.zeros(len(FITTED)), cov))
    log_params[0] += math.log1p(-leak)
    params = NOMINAL.replace(**{n: float(math.exp(v)) for n, v in zip(FITTED, log_params, strict=True)})
    return Identification(params, np.sqrt(np.diag(cov)), cov, (PRELOAD, PRELOAD), 1.0, DURATION, 1)


def _decision_chunk(args: tuple[int, int, Sequence[FloatArray], tuple[float, ...]]) -> dict[str, list[float]]:
    """``units`` synthetic units sharing one measured variation (of :data:`OTHER_UNITS` other synthetic units):
    each against a history of 8 of its tests, one healthy test and one of each leak judged (found: 1.0, else 0.0),
    and the leak the thresholds find in 95 % for the healthy test (``limit``, computed)."""
    seed, units, covariances, leaks = args
    rng = np.random.default_rng([seed, 27, 2])
    nominal = np.log([getattr(NOMINAL, n) for n in FITTED])

    def unit_truth() -> FloatArray:
        spread = UNIT_SPREAD * rng.standard_normal(len(FITTED) + 1)  # c_p, k_p, k_s, m_s and m_p
        truth: FloatArray = nominal + np.log1p(spread[:-1]) - math.log1p(float(spread[-1]))
        return truth

    others = [_series([_synthetic_test(rng, truth, covariances) for _ in range(8)])
              for truth in (unit_truth() for _ in range(OTHER_UNITS))]
    pooled = fleet_scatter(others)
    out: dict[str, list[float]] = {}
    for _ in range(units):
        truth = unit_truth()
        history = _history([_synthetic_test(rng, truth, covariances) for _ in range(8)], FLEET_PRIOR, pooled)
        healthy = _synthetic_test(rng, truth, covariances)
        out.setdefault("fa", []).append(float(_flag(healthy, history)[0]))
        jt = joint_test(np.log([getattr(healthy.params, n) for n in FITTED]), healthy.relative_cov, history)
        change = signature_thresholds(history, jt.covariance, jt.change_std, jt.dof).detectable_log_change
        out.setdefault("limit", []).append(math.nan if change is None else _severity("dashpot_leak", change))
        for leak in leaks:
            flagged, kind = _flag(_synthetic_test(rng, truth, covariances, leak), history)
            out.setdefault(f"leak {leak}", []).append(float(flagged and kind == "dashpot_leak"))
    return out


def decision_rows(pool: ProcessPoolExecutor, sizes: DecisionSizes) -> None:
    """The judgement alone at a size no simulation reaches: synthetic tests whose fit noise is drawn from simulated
    tests' covariances (which the simulated fits' errors follow), each synthetic unit against 8 of its own tests with
    the variation measured on other synthetic units; the false alarms and leaks found, every judgement independent."""
    t0 = time.perf_counter()
    k = sizes.releases
    jobs = [ReleaseJob(50_000 + u, 50_000 + u, k, 0.003) for u in range(sizes.covariance_tests)]
    covariances = [x.relative_cov for x, _ in simulate_releases(pool, jobs, f"{k} release(s), covariances")
                   if x is not None]
    merged = _merge(list(pool.map(_decision_chunk, [(c, sizes.units_per_chunk, covariances, sizes.leaks)
                                                    for c in range(sizes.chunks)])))
    n = sizes.chunks * sizes.units_per_chunk

    def cell(name: str) -> str:
        hits = [h for chunk in merged.get(name, []) for h in chunk]
        p = float(np.mean(hits)) if hits else math.nan
        return f"{100 * p:.2f} % (+-{196 * math.sqrt(p * (1 - p) / max(len(hits), 1)):.2f})"

    print(f"\nthe judgement alone, {k}-release tests against 8 own tests (synthetic: the fits' noise drawn from "
          f"{len(covariances)} simulated tests' covariances; {n} units, {sizes.chunks} measured variations of "
          f"{OTHER_UNITS} other units; 95 % binomial half-widths): false alarms {cell('fa')} | "
          + " | ".join(f"leak {100 * leak:g} %: {cell(f'leak {leak}')}" for leak in sizes.leaks)
          + f" ({time.perf_counter() - t0:.0f} s)", flush=True)
    limits = np.array([v for chunk in merged.get("limit", []) for v in chunk], float)
    limits = limits[np.isfinite(limits)]
    if limits.size:
        low, median, high = (100 * float(np.quantile(limits, q)) for q in (0.1, 0.5, 0.9))
        print(f"  the leak the thresholds find in 95 % (computed for each healthy judgement): median {median:.2f} % "
              f"(10-90 %: {low:.2f}-{high:.2f})", flush=True)


def main(quick: bool, workers: int = WORKERS, parts: Sequence[str] = ("fleet", "history"),
         log: Callable[[str], None] = print) -> None:
    global SIZES
    SIZES = size = QUICK if quick else FULL
    one_release = [p for p in parts if p in ("fleet", "history")]  # the rows of several releases state their own
    if one_release:
        n = size.tests(one_release)
        cpu = SECONDS_PER_TEST * size.duration_s / DURATION * n + SECONDS_PER_JUDGEMENT * size.judgements(one_release)
        expect("bench/baseline_rows.py", STARTUP_S + cpu / workers, f"the {' and '.join(one_release)} rows: {n} "
               f"simulated {size.duration_s:g} s tests and baselines drawn from them, on {workers} processes")
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as pool:
        if "releases" in parts:
            releases_rows(pool, QUICK_SIZES if quick else FULL_SIZES)
        elif "releases-fleet" in parts:  # the fleet rows of several releases alone
            fleet_release_rows(pool, QUICK_SIZES if quick else FULL_SIZES)
        if "releases-leak" in parts:
            leak_rows(pool, QUICK_LEAK if quick else FULL_LEAK)
        if "head-offset" in parts:
            head_offset_rows(pool, QUICK_OFFSET if quick else FULL_OFFSET)
        if "releases-decision" in parts:
            decision_rows(pool, QUICK_DECISION if quick else FULL_DECISION)
        if "fleet" in parts:
            fleet_rows(pool, n_healthy=size.fleet_healthy, n_fault=size.fleet_faulty, n_draws=size.fleet_draws)
        if "history" in parts:
            history_rows(pool, n_units=size.units, n_healthy=size.unit_healthy, per_leak=size.per_leak,
                         sweep_units=size.sweep_units, draws=size.draws, drift_units=size.drift_units)
    log(f"\nbaseline rows: {time.perf_counter() - t0:.0f} s on {workers} processes")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("parts", nargs="*", metavar="PART",
                    help="fleet, history, releases, releases-fleet, releases-leak (the 3-release leaks against 8 own "
                         "tests at a larger size), head-offset (what a release tells by where the pan head is held) or "
                         "releases-decision (the judgement alone, on synthetic tests) "
                         "(default: fleet and history)")
    ap.add_argument("--quick", action="store_true",
                    help="a few short tests of each kind, in seconds: that it runs, not its figures")
    args = ap.parse_args()
    known = ("fleet", "history", "releases", "releases-fleet", "releases-leak", "head-offset", "releases-decision")
    unknown = set(args.parts) - set(known)
    if unknown:
        ap.error(f"unknown part(s): {', '.join(sorted(unknown))} ({', '.join(known)})")
    main(args.quick, parts=args.parts or ("fleet", "history"))
