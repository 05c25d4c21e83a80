"""Physical constants and the limits of the model's validity (SI units), each written once."""

STANDARD_GRAVITY_MPS2 = 9.80665
"""Standard gravity, m/s^2: what an upright accelerometer at rest reads on its vertical axis (REP 103, z up)."""

REFERENCE_DISPLACEMENT_M = 0.02
"""The paper's preload of the frame, m: inside the linear range; nonlinear fault severities are scaled by it."""

LINEAR_RANGE_M = 0.05
"""Largest initial displacement of either DOF the linear model is trusted for, m (the shaker's stroke)."""
