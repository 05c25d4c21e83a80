"""Reconstruction error against the simulator's truth, by accelerometer noise and sample rate.

Prints a table: worst |x error| and |v error| relative to each DOF's amplitude (both DOFs), and the RMS
relative error of the first three pair distances, for a healthy release test (20 mm preload, 2 s hold,
30 s recording). Run: ``.venv/bin/python bench/reconstruction.py``
"""

from __future__ import annotations

import numpy as np

from pantomon_core.errors import AnalysisError
from pantomon_core.method.reconstruction import DofTrajectory, pair_distances, reconstruct, reference_points
from pantomon_core.model.faults import apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test

NOISES = (0.0, 0.001, 0.005, 0.02, 0.05)
RATES = (200.0, 1000.0, 5000.0)


def errors(noise: float, rate: float, seed: int = 1) -> tuple[float, float, float]:
    sensor = AccelerometerModel.with_noise_std(noise, rate)
    r = simulate_test(apply_faults(PantographParams()), Release(hold_s=2.0),
                      SimulationConfig(rate_hz=rate, duration_s=30.0, seed=seed, frame_sensor=sensor,
                                       head_sensor=sensor))
    rec = reconstruct(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2])
    i = rec.release_index
    ex = ev = 0.0
    dd = []
    for dof, traj, name in ((0, rec.frame, "frame"), (1, rec.head, "head")):
        m = traj.t_s.shape[0]
        x_true = r.true_states[i:i + m, dof]
        v_true = r.true_states[i:i + m, 2 + dof]
        ex = max(ex, float(np.max(np.abs(traj.x_m - x_true)) / np.max(np.abs(x_true))))
        ev = max(ev, float(np.max(np.abs(traj.v_mps - v_true)) / np.max(np.abs(v_true))))
        d = pair_distances(reference_points(traj, name))[:3]
        d_true = pair_distances(reference_points(DofTrajectory(traj.t_s, x_true, v_true, traj.a_mps2), name))[:3]
        k = min(len(d), len(d_true))
        dd += [(a - b) / b for a, b in zip(d[:k], d_true[:k], strict=True)] if k else [np.nan]
    return ex, ev, float(np.sqrt(np.mean(np.square(dd))))


def main() -> None:
    print(f"{'noise m/s^2':>11} {'rate Hz':>8} {'x err %':>8} {'v err %':>8} {'pair d err % (RMS)':>19}")
    for noise in NOISES:
        for rate in RATES:
            try:
                ex, ev, ed = errors(noise, rate)
                print(f"{noise:11.3f} {rate:8.0f} {100 * ex:8.3f} {100 * ev:8.3f} {100 * ed:19.3f}")
            except AnalysisError as exc:
                print(f"{noise:11.3f} {rate:8.0f}  UNKNOWN: {exc}")


if __name__ == "__main__":
    main()
