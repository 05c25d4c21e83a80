"""The ROS-free core of pantomon, in layers (each imports only the ones before it):

- :mod:`pantomon_core.model`: the lumped 2-DOF pantograph (parameters, matrices, modes, faults, constants);
- :mod:`pantomon_core.rig`: the test rig (shaker, test plans, commands, plant, accelerometers, simulation);
- :mod:`pantomon_core.io`: topics, bags, messages on the wire and the checks on recorded data;
- :mod:`pantomon_core.method`: the detection method (reconstruction, phase plots, identification,
  baseline, judgement, the early decision) and the one judgement call for a recording;
- :mod:`pantomon_core.live`: what the live graph needs beyond that, ROS-free (cutting the streams into
  tests, the judging loop and its worker, watchdogs driven by a clock passed in);
- :mod:`pantomon_core.report`: the verdict's words, figures and the HTML report.

Nothing here imports rclpy or a ROS message package (``tests/project/test_core_isolation.py`` checks it).
"""

__version__ = "0.1.0"
"""The software version: the one place it is written (``pyproject.toml`` reads it from here)."""
