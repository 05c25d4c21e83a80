"""The test rig: the shaker and its limits, test plans, shaker commands, the simulated plant and
accelerometers, and whole simulated tests."""
