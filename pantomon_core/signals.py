"""Properties of sampled signals that every layer needs: the sample rate of a series of stamps and the noise
of a reading."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import AnalysisError

FloatArray = npt.NDArray[np.float64]


def sample_rate(t_s: FloatArray) -> float:
    """The nominal sample rate of stamps ``t_s`` (s); refuses gaps, repeats and disorder."""
    if t_s.shape[0] < 3:
        raise AnalysisError("recording too short: fewer than 3 samples")
    dt = np.diff(t_s)
    if np.any(dt <= 0):
        bad = int(np.count_nonzero(dt <= 0))
        raise AnalysisError(f"stamps not strictly increasing ({bad} repeated or out-of-order samples)")
    nominal = float(np.median(dt))
    gaps = np.count_nonzero(dt > 1.5 * nominal)
    if gaps:
        raise AnalysisError(f"{gaps} gap(s) in the samples (dropped messages); the largest is "
                            f"{float(np.max(dt)) / nominal:.1f} sample periods")
    # 9 significant digits: float stamps make 1/dt come out as 499.99999999999955 or 500.0000000000551,
    # and sample counts derived from the rate must not flip with that
    return float(f"{1.0 / nominal:.9g}")


def robust_noise_std(a: FloatArray) -> float:
    """Per-sample white-noise standard deviation from the median absolute first difference."""
    if a.shape[0] < 4:
        return 0.0
    return float(np.median(np.abs(np.diff(a))) / (0.6744897501960817 * np.sqrt(2.0)))
