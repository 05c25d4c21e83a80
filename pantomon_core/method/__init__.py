"""The detection method, from a test's accelerations to its verdict.

The reconstruction of the phase trajectories, the paper's phase-plot indices and the frequency shift, model
identification, baselines, the judgement, the early (firm) decision, and the one judgement call for a recorded or
live test.
"""
