"""The graph described once (ROS-free): the node tables, ``config/rig.yaml``, what the launch arguments set, the
launch file built from the description, and the version written once."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest
import yaml

import pantomon_core
from pantomon_ros import parameters
from pantomon_ros.graph import description
from pantomon_ros.graph.processes import RigConfig

REPO = Path(__file__).resolve().parents[2]
ROS_OWN = {"use_sim_time"}


def test_every_parameter_has_a_description_and_its_default_in_range() -> None:
    for node, table in parameters.TABLES.items():
        names = [p.name for p in table]
        assert len(names) == len(set(names)), f"{node} declares a parameter twice"
        for p in table:
            assert p.description.strip(), f"{node}.{p.name} has no description"
            if isinstance(p.default, (int, float)) and not isinstance(p.default, bool):
                assert p.low is not None and p.high is not None, f"{node}.{p.name} has no range"
                assert p.low <= p.default <= p.high, f"{node}.{p.name}: default {p.default} outside its range"
            if p.choices:
                assert p.default in p.choices


def test_shaker_limits_defaults_are_the_core_objects() -> None:
    from pantomon_core.rig.shaker import ShakerLimits

    for node in ("exciter", "plant_sim"):
        t = parameters.table(node)
        assert t["limits.stroke_m"].default == ShakerLimits().stroke_m
        assert t["limits.frequency_hz"].default == ShakerLimits().frequency_hz


def test_rig_yaml_sets_only_declared_parameters_and_only_other_values_than_their_defaults() -> None:
    config = yaml.safe_load(description.config_file().read_text())
    assert set(config) <= set(parameters.TABLES)
    for node, section in config.items():
        table = parameters.table(node)
        for name, value in section["ros__parameters"].items():
            assert name in table, f"rig.yaml sets {node}.{name}, which the node does not declare"
            assert value != table[name].default, f"rig.yaml repeats the default of {node}.{name}"


@pytest.mark.parametrize("args", [description.GraphArgs(), description.GraphArgs(simulated=False),
                                  description.GraphArgs(sim_clock=False, time_scale=1.0),
                                  description.GraphArgs(time_scale=10.0, faults=("dashpot_leak=0.9",)),
                                  description.GraphArgs(fleet_db="/var/lib/pantomon/fleet.db", unit_id="PX-7"),
                                  description.GraphArgs(simulated=False, arm_exciter=False)])
def test_what_the_arguments_set_is_declared(args: description.GraphArgs) -> None:
    launched = description.describe(args)
    assert [n.spec.name for n in launched] == (["plant_sim"] if args.simulated else []) + \
        ["exciter", "phase_space", "health_judge"] + (["console"] if args.simulated else [])
    for n in launched:
        assert n.params_file == description.config_file()
        assert set(n.parameters) <= set(parameters.table(n.spec.name)) | ROS_OWN
    plant = next((n for n in launched if n.spec.name == "plant_sim"), None)
    if plant is not None:
        assert plant.parameters["publish_clock"] is args.sim_time
        assert plant.parameters.get("faults", []) == list(args.faults)
        assert "faults" in plant.parameters or not args.faults  # an empty list is no launch_ros parameter value
    exciter = next(n for n in launched if n.spec.name == "exciter")
    assert exciter.parameters["use_sim_time"] is args.sim_time
    assert exciter.parameters.get("command_lead_s", 0.0) == (description.SIM_COMMAND_LEAD_S if args.simulated else 0.0)
    judge = next(n for n in launched if n.spec.name == "health_judge")
    # empty: the tables' defaults (none) stand
    assert exciter.parameters.get("unit_id", "") == args.unit_id
    assert judge.parameters.get("fleet_db", "") == args.fleet_db
    assert ("unit_id" in exciter.parameters) == bool(args.unit_id)
    # armed by whatever starts the graph, through its lifecycle, never by itself (its autostart stays false)
    assert "autostart" not in exciter.parameters and parameters.table("exciter")["autostart"].default is False
    assert exciter.transitions == (("configure", "activate") if args.arm_exciter else ())
    assert [n.spec.name for n in launched if n.spec.managed] == ["exciter"]
    assert all(n.transitions == () for n in launched if n.spec.name != "exciter")


def test_launch_arguments_parse_and_bad_ones_are_refused() -> None:
    args = description.graph_args({"simulated": "true", "sim_clock": "false", "time_scale": "5", "fault": "x=1"})
    assert args == description.GraphArgs(True, False, 5.0, ("x=1",))
    assert description.graph_args({}) == description.GraphArgs()
    fleet = description.graph_args({"fleet_db": " postgresql://rig@db/fleet ", "unit_id": "PX-7"})
    assert (fleet.fleet_db, fleet.unit_id) == ("postgresql://rig@db/fleet", "PX-7")
    assert {"fleet_db", "unit_id"} <= set(description.LAUNCH_ARGUMENTS)
    with pytest.raises(ValueError, match="expected true or false"):
        description.graph_args({"simulated": "yes"})


def test_the_console_is_on_with_the_simulated_rig_and_acts_in_the_operators_enclave() -> None:
    def names(values: dict[str, str]) -> list[str]:
        return [n.spec.name for n in description.describe(description.graph_args(values))]

    assert "console" in names({}) and "console" not in names({"simulated": "false"})
    assert "console" in names({"simulated": "false", "console": "true"})
    assert "console" not in names({"console": "false"})
    with pytest.raises(ValueError, match="console: expected true or false"):
        description.graph_args({"console": "on"})
    assert description.CONSOLE.enclave == "/pantomon/operator"
    assert {n.name: n.enclave for n in description.NODES}["exciter"] == "/pantomon/exciter"
    console = next(n for n in description.describe(description.GraphArgs(fleet_db="fleet.db"))
                   if n.spec.name == "console")
    # it reads the judge's store, expects every node of the simulated rig, and is on the plant's clock
    assert console.parameters["fleet_db"] == "fleet.db" and console.parameters["use_sim_time"] is True
    assert console.parameters["nodes"] == ["plant_sim", "exciter", "phase_space", "health_judge"]
    assert console.parameters["sensor_reliable"] is False  # best effort: the screen needs no sample sent again
    # the operator's enclave may call what the page does, the exciter's reply to it (the package's policy)
    import xml.etree.ElementTree as ET

    policy = ET.parse(REPO / "pantomon_ros" / "config" / "sros2_policy.xml").getroot()
    enclaves = {e.get("path"): e for e in policy.iter("enclave")}

    def services(enclave: str, how: str) -> set[str]:
        return {s.text or "" for group in enclaves[enclave].iter("services") if group.get(how) == "ALLOW"
                for s in group.iter("service")}

    asked = {"exciter/start", "exciter/abort", "exciter/change_state", "exciter/get_state", "exciter/get_parameters",
             "exciter/set_parameters"}
    assert asked <= services("/pantomon/operator", "request")
    assert asked <= services("/pantomon/exciter", "reply")


def test_a_run_of_the_simulated_rig_starts_the_described_graph_with_its_overrides() -> None:
    config = RigConfig(rate_hz=500.0, time_scale=10.0, stream="batch", extra={"plant_sim": {"seed": 3}})
    described = {n.spec.name: n.parameters for n in description.describe(config.args)}
    for node in description.NODES:
        params = config.node_params(node.name)
        for name, value in described[node.name].items():
            assert name in params, f"{node.name}: the run drops {name} of the description"
            if name not in config.overrides(node.name):
                assert params[name] == value
        assert set(params) <= set(parameters.table(node.name)) | ROS_OWN
    assert config.node_params("plant_sim")["seed"] == 3 and config.node_params("plant_sim")["rate_hz"] == 500.0
    assert description.arming("exciter", config.args) == description.ARMING
    assert description.arming("exciter", RigConfig(arm_exciter=False).args) == ()


def test_the_launch_file_is_built_from_the_description() -> None:
    source = (REPO / "pantomon_ros" / "launch" / "rig.launch.py").read_text()
    tree = ast.parse(source)
    imported = {a.name for n in ast.walk(tree)
                if isinstance(n, ast.ImportFrom) and n.module == "pantomon_ros.graph.description" for a in n.names}
    assert {"describe", "graph_args", "LAUNCH_ARGUMENTS"} <= imported
    assert not re.search(r"\.yaml['\"]", source), "the launch file names a parameter file of its own"


def test_the_version_is_written_once() -> None:
    xml = (REPO / "pantomon_ros" / "package.xml").read_text()
    assert re.search(r"<version>([^<]+)</version>", xml).group(1) == pantomon_core.__version__  # type: ignore[union-attr]
    pyproject = (REPO / "pyproject.toml").read_text()
    assert 'dynamic = ["version"]' in pyproject and 'attr = "pantomon_core.__version__"' in pyproject


def test_the_fast_dds_profiles_are_files_of_the_package_and_used_only_when_none_is_configured() -> None:
    import xml.etree.ElementTree as ET

    from pantomon_ros.graph import dds

    for localhost in (True, False):
        root = ET.parse(dds.fastdds_profile_file(localhost)).getroot()
        ns = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
        queues = [int(e.text or "0") for e in root.iterfind(".//p:port_queue_capacity", ns)]
        assert queues == [8192]
        whitelist = root.findall(".//p:interfaceWhiteList", ns)
        assert bool(whitelist) is localhost
    env = dds.graph_env(42, {"PATH": "/bin"})
    assert env["ROS_DOMAIN_ID"] == "42" and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(dds.fastdds_profile_file(True))
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in dds.fastdds_env({"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}, True)
    assert dds.fastdds_env({"FASTRTPS_DEFAULT_PROFILES_FILE": "mine.xml"}, True)["FASTRTPS_DEFAULT_PROFILES_FILE"] == \
        "mine.xml"
