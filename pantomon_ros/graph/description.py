"""The rig's node graph, described once: which nodes, the parameter file they share (``config/rig.yaml``), and
what the graph's arguments set on each. ``launch/rig.launch.py`` builds its launch description from this module,
and :class:`pantomon_ros.graph.processes.Rig` (``pantomon demo``, the integration tests, the benchmarks) starts the
same nodes with the same file and the same argument values, plus their own overrides: what a user launches is what
the tests exercised.

Parameter defaults live in :mod:`pantomon_ros.parameters` (one table per node); ``rig.yaml`` holds only what the
rig's graph sets differently; the graph's arguments below set what depends on them. ROS-free (no rclpy, no launch).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

PACKAGE = "pantomon_ros"
CONFIG_FILE = "rig.yaml"
SIM_COMMAND_LEAD_S = 0.3
"""The simulated plant honours the commands' stamps: the exciter sends them this far ahead, s."""
SIM_START_MARGIN_S = 1.0
"""... and starts the motion this much later again: room for its view of the plant's clock to lag, s."""
BLOCKS_PER_REAL_S = 25.0
"""The simulated plant advances in blocks of 40 ms of real time (between 10 and 100 blocks per simulated second):
faster than real time, fewer and longer blocks, since the plant's cost is mostly per block (a timer wake-up, a
simulation step, a burst of samples to each reader; at 1 kHz 40 ms blocks cost it about two thirds of the CPU of
20 ms blocks). A sample reaches the nodes at most one block after its stamp."""


def block_hz(time_scale: float) -> float:
    """The simulated plant's blocks per simulated second at ``time_scale``."""
    return float(min(100.0, max(10.0, BLOCKS_PER_REAL_S / time_scale)))


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph: its name, its executable (``lib/pantomon_ros/<executable>``, module
    ``pantomon_ros.<executable>``), whether it runs only on the simulated rig, and whether it is a managed
    (lifecycle) node, which starts unconfigured and which whatever starts the graph arms (:data:`ARMING`)."""

    name: str
    executable: str
    simulated_only: bool = False
    enclave_name: str = ""
    managed: bool = False

    @property
    def enclave(self) -> str:
        """Its SROS2 enclave (used when security is enabled): ``/pantomon/<enclave_name or name>``."""
        return f"/pantomon/{self.enclave_name or self.name}"


NODES = (NodeSpec("plant_sim", "plant_sim", simulated_only=True), NodeSpec("exciter", "exciter", managed=True),
         NodeSpec("phase_space", "phase_space"), NodeSpec("health_judge", "health_judge"))
CONSOLE = NodeSpec("console", "console", enclave_name="operator")
"""The operator's console (its live page): it acts as the operator, so it runs in the operator's enclave. Started
by the launch file with the ``console`` argument; ``Rig`` starts it only when asked."""

ARMING = ("configure", "activate")
"""The lifecycle transitions that arm a managed node, in order, each requested once the one before it has
succeeded: what an operator does with ``ros2 lifecycle set /exciter configure``, then ``activate``. With
``arm_exciter`` the launch file requests them through launch_ros's lifecycle events, and
:class:`pantomon_ros.graph.processes.Rig` through the node's lifecycle services
(:mod:`pantomon_ros.graph.lifecycle`); the node itself never arms itself in the graph."""


@dataclass(frozen=True)
class GraphArgs:
    """The graph's arguments (the launch file's, with these defaults).

    Attributes:
        simulated: the simulated plant (plant_sim) stands in for the pantograph; false: a real rig, the shaker
            driver and the accelerometer drivers elsewhere.
        sim_clock: with the simulated plant: it is the graph's clock (``/clock``, the others ``use_sim_time``),
            running up to ``time_scale`` times real time; false: everything on the system clock, in real time.
        time_scale: simulated seconds per real second, at most.
        faults: the simulated plant's faults, ``KIND=SEVERITY``.
        arm_exciter: the exciter (a managed node) is armed as it starts (:data:`ARMING`: configured, then
            activated, by whatever starts the graph); false: it stays unconfigured until an operator arms it
            (``ros2 lifecycle set /exciter configure``, then ``activate``).
        fleet_db: the health judge's fleet store (an SQLite file or a ``postgresql://`` URL): each final verdict
            recorded, a unit with enough healthy tests judged against its own history; empty: none.
        unit_id: the exciter's unit under test (the pantograph's serial), named in every test event; empty: none.
        console: the operator's console (its page on http://127.0.0.1:8080/); None: on with the simulated rig.
    """

    simulated: bool = True
    sim_clock: bool = True
    time_scale: float = 1.0
    faults: tuple[str, ...] = ()
    arm_exciter: bool = True
    fleet_db: str = ""
    unit_id: str = ""
    console: bool | None = None

    @property
    def sim_time(self) -> bool:
        return self.simulated and self.sim_clock

    @property
    def with_console(self) -> bool:
        return self.simulated if self.console is None else self.console


LAUNCH_ARGUMENTS: dict[str, tuple[str, str]] = {
    "simulated": ("true", "true: the simulated plant (plant_sim) stands in for the pantograph; false: a real rig"),
    "sim_clock": ("true", "with the simulated plant: it is the graph's clock (/clock, time_scale x real time); "
                          "false: real time on the system clock"),
    "time_scale": ("1.0", "simulated seconds per real second, at most"),
    "fault": ("", "the simulated plant's fault, KIND=SEVERITY (e.g. dashpot_leak=0.9)"),
    "arm_exciter": ("true", "the exciter (a lifecycle node) is configured, then activated, as it starts; false: it "
                            "waits unconfigured for an operator (ros2 lifecycle set /exciter configure, then "
                            "activate)"),
    "fleet_db": ("", "the health judge's fleet store, an SQLite file or a postgresql:// URL: each final verdict "
                     "recorded, a unit with enough healthy tests judged against its own history; empty: none"),
    "unit_id": ("", "the pantograph under test (its serial: letters, digits, _ . -), named in every test event; "
                    "empty: none"),
    "console": ("", "true: the operator's console, a live page on http://127.0.0.1:8080/ (ros2 run pantomon_ros "
                    "console for another address or port); empty: on with the simulated rig"),
}
"""The launch file's arguments: name -> (default, description)."""


def graph_args(values: dict[str, str]) -> GraphArgs:
    """The arguments from the launch file's strings (``true``/``false``, numbers, a fault)."""
    def flag(name: str) -> bool:
        text = values.get(name, LAUNCH_ARGUMENTS[name][0]).strip().lower()
        if text not in ("true", "false"):
            raise ValueError(f"launch argument {name}: expected true or false, got {text!r}")
        return text == "true"

    fault = values.get("fault", "").strip()
    console = flag("console") if values.get("console", "").strip() else None
    return GraphArgs(flag("simulated"), flag("sim_clock"), float(values.get("time_scale", "1.0")),
                     (fault,) if fault else (), flag("arm_exciter"), values.get("fleet_db", "").strip(),
                     values.get("unit_id", "").strip(), console)


def nodes(args: GraphArgs) -> list[NodeSpec]:
    """The nodes the graph runs with these arguments."""
    return [n for n in NODES if args.simulated or not n.simulated_only] + ([CONSOLE] if args.with_console else [])


def argument_parameters(node: str, args: GraphArgs) -> dict[str, Any]:
    """What the graph's arguments set on a node, beyond ``rig.yaml``."""
    if node == "plant_sim":
        plant: dict[str, Any] = {"publish_clock": args.sim_time, "time_scale": args.time_scale,
                                 "block_hz": block_hz(args.time_scale) if args.sim_time else BLOCKS_PER_REAL_S}
        if args.faults:  # none: the table's default stands (launch_ros refuses an empty list as a value)
            plant["faults"] = list(args.faults)
        return plant
    out: dict[str, Any] = {"use_sim_time": args.sim_time}
    if args.simulated:
        out["sensor_reliable"] = True  # the simulated plant offers reliable delivery: no sample lost on a busy host
    if node == "exciter" and args.unit_id:
        out["unit_id"] = args.unit_id
    if node in ("health_judge", "console") and args.fleet_db:
        out["fleet_db"] = args.fleet_db
    if node == "console" and args.simulated:
        out["nodes"] = ["plant_sim", "exciter", "phase_space", "health_judge"]
        out["sensor_reliable"] = False  # a sample lost on the screen costs nothing; none of its acknowledgements
    if node == "exciter" and args.simulated:
        out |= {"command_lead_s": SIM_COMMAND_LEAD_S, "start_margin_s": SIM_START_MARGIN_S}
    return out


def arming(node: str, args: GraphArgs) -> tuple[str, ...]:
    """The lifecycle transitions to request of the node ``node`` (a kind) once it is up: :data:`ARMING` for the
    exciter with ``arm_exciter``, else none."""
    spec = next((n for n in NODES if n.name == node), None)
    return ARMING if spec is not None and spec.managed and args.arm_exciter else ()


def config_file(name: str = CONFIG_FILE) -> Path:
    """A file of the package's ``config/`` (``rig.yaml`` by default): beside this package in a source tree, else
    in the install's ``share/pantomon_ros/config``."""
    here = Path(__file__).resolve().parents[1] / "config" / name
    if here.is_file():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE)) / "config" / name
    except Exception:  # no ament index (a plain pip install): the environment's prefix
        return Path(sys.prefix) / "share" / PACKAGE / "config" / name


@dataclass(frozen=True)
class NodeLaunch:
    """How one node of the graph starts: its spec, the parameter file, the parameters set on top of it, and the
    lifecycle transitions requested once it is up (:func:`arming`)."""

    spec: NodeSpec
    params_file: Path
    parameters: dict[str, Any] = field(default_factory=dict)
    transitions: tuple[str, ...] = ()


def describe(args: GraphArgs, overrides: dict[str, dict[str, Any]] | None = None) -> list[NodeLaunch]:
    """The graph: each node with ``rig.yaml``, what the arguments set, ``overrides`` (by node name) last, and the
    transitions that arm it."""
    extra = overrides or {}
    path = config_file()
    return [NodeLaunch(n, path, {**argument_parameters(n.name, args), **extra.get(n.name, {})}, arming(n.name, args))
            for n in nodes(args)]


__all__ = ["ARMING", "CONSOLE", "LAUNCH_ARGUMENTS", "NODES", "GraphArgs", "NodeLaunch", "NodeSpec",
           "argument_parameters", "arming", "block_hz", "config_file", "describe", "graph_args", "nodes"]
