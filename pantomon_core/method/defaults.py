"""The method's counts that the command line's help states, in a module that imports nothing.

Building the parser reads them here without importing numpy (the modules of the method import them from here too).
"""

PAIR_COUNT = 4
"""How many of the first pairs (A-B, C-D, E-F, G-H) of each DOF the index test looks at."""
MIN_HISTORY_TESTS = 5
"""Healthy tests of a unit from which it is judged against its own history (fewer: against the fleet)."""
