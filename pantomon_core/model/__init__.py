"""The lumped 2-DOF pantograph model: parameters (SI), matrices and modes, faults, physical constants."""
