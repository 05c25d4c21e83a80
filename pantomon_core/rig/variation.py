"""Test-to-test variation of a simulated unit: the same pantograph is never quite the same twice.

Between two tests of one pantograph its dashpot's oil temperature, its springs' mounting and the head's seating
change a little. :func:`vary_params` draws that: each parameter the identification sees (c_p, k_p, k_s, m_s) is
multiplied by ``1 + fraction * N(0, 1)``, independently, from a seeded generator of its own (the same seed gives
the same unit state; independent of the sensor noise drawn from the simulation's seed). m_p, a property of the
arms' geometry, and c_s are kept. ``pantomon simulate --test-variation`` applies it before the faults.
"""

from __future__ import annotations

import math

import numpy as np

from pantomon_core.errors import ParameterError
from pantomon_core.model.params import FITTED, PantographParams

TYPICAL_TEST_VARIATION = 0.003
"""A typical test-to-test variation of one unit's parameters (relative 1-sigma each): the unit-history scenario."""
MAX_TEST_VARIATION = 0.2
_STREAM = 0x7E57  # keeps the variation's random stream apart from the sensor noise's


def vary_params(params: PantographParams, fraction: float, seed: int) -> PantographParams:
    """``params`` with c_p, k_p, k_s and m_s each multiplied by ``1 + fraction * N(0, 1)`` (seeded).

    Raises:
        ParameterError: ``fraction`` outside ``[0, 0.2]`` or a negative seed.
    """
    if not (math.isfinite(fraction) and 0.0 <= fraction <= MAX_TEST_VARIATION):
        raise ParameterError(f"test-to-test variation must be a fraction from 0 to {MAX_TEST_VARIATION:g}, got "
                             f"{fraction!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError(f"variation seed must be a non-negative integer, got {seed!r}")
    if fraction == 0.0:
        return params
    draw = np.random.default_rng([seed, _STREAM]).standard_normal(len(FITTED))
    # a draw beyond 5 sigma would be a different pantograph (and at 20 % could turn a parameter negative)
    factors = 1.0 + fraction * np.clip(draw, -5.0, 5.0)
    return params.replace(**{k: getattr(params, k) * float(f) for k, f in zip(FITTED, factors, strict=True)})


__all__ = ["MAX_TEST_VARIATION", "TYPICAL_TEST_VARIATION", "vary_params"]
