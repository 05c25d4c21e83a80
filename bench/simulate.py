"""Benchmark: real-time factor of the core simulator, 75 s of the paper's release response.

For each sample rate (1 kHz and 10 kHz) it times, in this process:

- ``LinearPlant.advance`` (batch: the whole response in one call; exact discretisation),
- ``LinearPlant.step`` (streaming: one sample per call, as the live plant-simulator node does),
- a ``scipy.integrate.solve_ivp`` reference (DOP853, rtol 1e-8, ``t_eval`` at the sample times),

and prints each one's real-time factor (simulated seconds per wall-clock second), the ratio
batch / solve_ivp (how many times faster the batch form is), and the largest difference between the batch
response and the reference (relative to the response's amplitude).

Targets: streaming >= 100x real time at 10 kHz; batch >= 10x faster than solve_ivp.

Usage: ``.venv/bin/python bench/simulate.py [--duration 75] [--repeat 3] [--quick]`` (``--quick``: 5 s, once: that
it runs, not its figures)
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray
from progress import expect
from scipy.integrate import solve_ivp

from pantomon_core.model.lumped import state_matrix
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.plant import LinearPlant
from pantomon_core.rig.shaker import Release, ShakerCoupling

STREAM_TARGET = 100.0
BATCH_VS_IVP_TARGET = 10.0
SECONDS_PER_SIMULATED_S = 0.016
"""About the wall time each simulated second takes, every timing of both rates together, once, s (the expected run
time)."""

T = TypeVar("T")


def _best(fn: Callable[[], T], repeat: int) -> tuple[float, T]:
    """Smallest wall time of ``repeat`` runs (the machine's other load only ever adds time), and the last result."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def run(rate_hz: float, duration_s: float, repeat: int) -> dict[str, float]:
    params = PantographParams()
    dt = 1.0 / rate_hz
    n = round(duration_s * rate_hz)
    excitation = Release(amplitude_m=0.02, hold_s=0.0)  # the response from the release on
    t: NDArray[np.float64] = np.arange(n, dtype=np.float64) * dt
    cmd = excitation.commands(t, ShakerCoupling(), params.k_p)
    modes, inputs = cmd.mode, cmd.inputs()
    z0 = excitation.initial_state()

    def batch() -> np.ndarray:
        plant = LinearPlant(params, dt, initial_state=z0)
        states, _ = plant.advance(modes, inputs)
        return states

    commands = list(zip(modes.tolist(), *inputs.T.tolist(), strict=True))

    def stream() -> float:
        plant = LinearPlant(params, dt, initial_state=z0)
        step = plant.step
        a = 0.0
        for mode, u, u_dot, f in commands:
            a = step(mode, u, u_dot, f)[0]
        return a

    a_matrix = state_matrix(params)

    def reference() -> np.ndarray:
        sol = solve_ivp(lambda _t, z: a_matrix @ z, (0.0, float(t[-1])), z0, method="DOP853", t_eval=t,
                        rtol=1e-8, atol=1e-12)
        if not sol.success:
            raise RuntimeError(sol.message)
        return np.asarray(sol.y.T)

    t_batch, states = _best(batch, repeat)
    t_stream, _ = _best(stream, max(1, repeat - 1))
    t_ivp, ref = _best(reference, max(1, repeat - 1))
    deviation = float(np.max(np.abs(states - ref) / np.max(np.abs(ref), axis=0)))
    return {
        "rate_hz": rate_hz, "samples": float(n),
        "batch_s": t_batch, "stream_s": t_stream, "ivp_s": t_ivp,
        "batch_rtf": duration_s / t_batch, "stream_rtf": duration_s / t_stream, "ivp_rtf": duration_s / t_ivp,
        "stream_us_per_step": 1e6 * t_stream / n, "batch_vs_ivp": t_ivp / t_batch, "deviation": deviation,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=75.0, help="simulated response, s (default 75)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per timing, best taken (default 3)")
    parser.add_argument("--quick", action="store_true", help="5 s, once: that it runs, not its figures")
    args = parser.parse_args(argv)
    if args.quick:
        args.duration, args.repeat = 5.0, 1
    expect("bench/simulate.py", SECONDS_PER_SIMULATED_S * args.duration * args.repeat,
           f"{args.duration:g} s simulated at 1 kHz and 10 kHz three ways, best of {args.repeat}")

    print(f"pantomon core simulator: {args.duration:g} s of the release response (0.02 m), healthy model, "
          f"Python {sys.version.split()[0]}, numpy {np.__version__}")
    print(f"{'rate':>7} {'samples':>8} | {'batch RTF':>10} {'stream RTF':>11} {'us/step':>8} | "
          f"{'solve_ivp RTF':>13} | {'batch/solve_ivp':>15} | {'max dev':>8}")
    results = []
    for rate in (1000.0, 10_000.0):
        results.append(run(rate, args.duration, args.repeat))
        print(f"  ... {rate / 1000:g} kHz timed", flush=True)
    for r in results:
        print(f"{r['rate_hz'] / 1000:>5g}kHz {int(r['samples']):>8d} | {r['batch_rtf']:>9.0f}x "
              f"{r['stream_rtf']:>10.0f}x {r['stream_us_per_step']:>8.3f} | {r['ivp_rtf']:>12.1f}x | "
              f"{r['batch_vs_ivp']:>14.1f}x | {r['deviation']:>8.1e}")
    at_10k = results[-1]
    stream_ok = at_10k["stream_rtf"] >= STREAM_TARGET
    batch_ok = all(r["batch_vs_ivp"] >= BATCH_VS_IVP_TARGET for r in results)
    print(f"target streaming >= {STREAM_TARGET:g}x real time at 10 kHz: {at_10k['stream_rtf']:.0f}x "
          f"{'PASS' if stream_ok else 'MISS'}")
    ratios = ", ".join(f"{r['batch_vs_ivp']:.0f}x" for r in results)
    print(f"target batch >= {BATCH_VS_IVP_TARGET:g}x faster than solve_ivp: {ratios} "
          f"{'PASS' if batch_ok else 'MISS'}")
    print("(RTF: simulated seconds per wall-clock second; max dev: largest |batch - solve_ivp| relative to the "
          "amplitude of each state; the machine's other load only slows the figures down)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
