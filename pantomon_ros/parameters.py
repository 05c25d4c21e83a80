"""Every node's ROS parameters, declared from one table per node: name, default, range or choices, unit and
description. A default is written here once (or taken from the core object it configures, such as
``ShakerLimits``); ``config/rig.yaml`` holds only what the rig's graph sets differently, and
``ros2 param describe`` shows the description, the unit and the range of each.

Importing this module does not import rclpy (the graph description and the tests read the tables without ROS);
:func:`declare` does, when a node declares its parameters.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import TYPE_CHECKING, Any

from pantomon_core.errors import ParameterError
from pantomon_core.io.validation import AXES
from pantomon_core.rig.plan import DEFAULT_SETTLE_S, MAX_RELEASES
from pantomon_core.rig.rest import REST_MOTION_MPS2, REST_START_MOTION_MPS2, REST_WINDOW_S
from pantomon_core.rig.shaker import EXCITATIONS, ShakerLimits

if TYPE_CHECKING:
    from rclpy.node import Node

Value = bool | int | float | str | list[str] | list[float]


@dataclass(frozen=True)
class Param:
    """One parameter: its default, what it means, its SI unit (empty: none), its range or choices."""

    name: str
    default: Value
    description: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = True

    @property
    def text(self) -> str:
        """The description as ``ros2 param describe`` shows it, with the unit."""
        return f"{self.description} [{self.unit}]" if self.unit else self.description


@dataclass(frozen=True)
class Values:
    """The declared values of a node's parameters, by name, with typed access."""

    values: Mapping[str, Value] = field(default_factory=dict)

    def _of_type(self, name: str, kind: type | tuple[type, ...], what: str) -> Any:
        """The value of ``name``, refused unless it is of ``kind`` (rclpy checks the declared type: this is the
        type checker's check, and a table whose default has another type than its use)."""
        value = self.values[name]
        if not isinstance(value, kind):
            raise ParameterError(f"parameter {name}: expected {what}, got {value!r}")
        return value

    def number(self, name: str) -> float:
        return float(self._of_type(name, (int, float), "a number"))

    def integer(self, name: str) -> int:
        return int(self._of_type(name, int, "an integer"))

    def flag(self, name: str) -> bool:
        return bool(self.values[name])

    def text(self, name: str) -> str:
        return str(self.values[name])

    def texts(self, name: str) -> list[str]:
        return [str(v) for v in self._of_type(name, list, "a list of strings") if str(v).strip()]

    def numbers(self, name: str) -> list[float]:
        return [float(v) for v in self._of_type(name, list, "a list of numbers")]


def declare(node: Node, table: Sequence[Param], refuse: Callable[[dict[str, Value]], str | None] | None = None,
            apply: Callable[[list[str]], None] | None = None) -> Values:
    """Declare the table's parameters on ``node`` (descriptors with description, unit and range); their values.

    Changes while the node runs (``ros2 param set``, the writable parameters only) are checked before rclpy takes
    them, in the node's set-parameters callback: the type and range (rclpy, from the descriptor), the choices and
    finiteness (:func:`check`), then ``refuse(changes)`` (the checked new values by name: a reason to refuse
    them, e.g. in the node's current state, or None); once taken, the returned :class:`Values` hold the new values
    and ``apply(names)`` runs (the post-set callback).

    Raises:
        ValueError: a value out of its choices or not finite (rclpy refuses one out of its range itself).
    """
    from rcl_interfaces.msg import (
        FloatingPointRange,
        IntegerRange,
        ParameterDescriptor,
        ParameterType,
        SetParametersResult,
    )

    out: dict[str, Value] = {}
    by_name = {p.name: p for p in table}
    for p in table:
        d = ParameterDescriptor(description=p.text, read_only=p.read_only)
        d.type = _ros_type(p.default, ParameterType)
        if isinstance(p.default, bool):
            pass
        elif isinstance(p.default, int) and p.low is not None and p.high is not None:
            d.integer_range = [IntegerRange(from_value=int(p.low), to_value=int(p.high), step=1)]
        elif isinstance(p.default, float) and p.low is not None and p.high is not None:
            d.floating_point_range = [FloatingPointRange(from_value=float(p.low), to_value=float(p.high), step=0.0)]
        if p.choices:
            d.additional_constraints = "one of: " + ", ".join(p.choices)
        default: Any = p.default if p.default != [] else [""]
        value = node.declare_parameter(p.name, default, d).value
        out[p.name] = check(p, value)

    def on_set(params: list[Any]) -> Any:
        try:
            changes = {q.name: check(by_name[q.name], q.value) for q in params if q.name in by_name}
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        reason = refuse(changes) if refuse is not None and changes else None
        return SetParametersResult(successful=reason is None, reason=reason or "")

    def post_set(params: list[Any]) -> None:
        names = [q.name for q in params if q.name in by_name]
        for q in params:
            if q.name in by_name:
                out[q.name] = check(by_name[q.name], q.value)
        if apply is not None and names:
            apply(names)

    if any(not p.read_only for p in table):
        node.add_on_set_parameters_callback(on_set)
        node.add_post_set_parameters_callback(post_set)
    return Values(out)


def check(p: Param, value: Any) -> Value:
    """``value`` as the parameter's type, refused (ValueError) when not one of its choices or not finite."""
    if isinstance(p.default, list):
        items = list(value or [])
        if p.default and isinstance(p.default[0], float):
            floats = [float(x) for x in items]
            if not all(math.isfinite(x) for x in floats):
                raise ValueError(f"parameter {p.name}: values must be finite, got {floats}")
            return floats
        return [str(x) for x in items if str(x).strip()]
    if p.choices and str(value) not in p.choices:
        raise ValueError(f"parameter {p.name}: {value!r} is not one of {', '.join(p.choices)}")
    return value  # type: ignore[no-any-return]


def _ros_type(default: Value, types: Any) -> int:
    if isinstance(default, bool):
        return int(types.PARAMETER_BOOL)
    if isinstance(default, int):
        return int(types.PARAMETER_INTEGER)
    if isinstance(default, float):
        return int(types.PARAMETER_DOUBLE)
    if isinstance(default, str):
        return int(types.PARAMETER_STRING)
    if default and isinstance(default[0], float):
        return int(types.PARAMETER_DOUBLE_ARRAY)
    return int(types.PARAMETER_STRING_ARRAY)


# --- shared by several nodes ----------------------------------------------------------------------------------
_LIMITS = ShakerLimits()
_LIMIT_TEXT = {"stroke_m": ("shaker stroke", "m", 1e-6, 10.0), "force_n": ("shaker force limit", "N", 1e-3, 1e6),
               "velocity_mps": ("shaker velocity limit", "m/s", 1e-6, 100.0),
               "frequency_hz": ("shaker bandwidth", "Hz", 0.01, 10000.0)}
SHAKER_LIMITS = tuple(Param(f"limits.{f.name}", float(getattr(_LIMITS, f.name)), _LIMIT_TEXT[f.name][0],
                            _LIMIT_TEXT[f.name][1], _LIMIT_TEXT[f.name][2], _LIMIT_TEXT[f.name][3])
                      for f in fields(ShakerLimits))
"""The shaker's limits (defaults: :class:`pantomon_core.rig.shaker.ShakerLimits`): commands beyond them are
refused, by the exciter before a test and by the plant for any sender."""

STREAMS = ("imu", "batch")
ACCEL_INPUT = (
    Param("accel_stream", "imu", "accelerometer input: imu (sensor_msgs/Imu per sample) or batch (<topic>/batch)",
          choices=STREAMS),
    Param("sensor_reliable", False, "request reliable delivery of the sensor_msgs/Imu samples (the simulated plant "
          "offers it; a best-effort driver then does not match); the batched stream is always reliable"),
)
SEGMENTER = (
    Param("auto_detect", True, "cut tests from the data when no test events arrive (a driver without exciter)"),
    Param("auto.threshold_mps2", 0.05, "auto-detection: deviation from rest that starts a test", "m/s^2", 1e-6,
          100.0),
    Param("auto.quiet_s", 10.0, "auto-detection: rest that ends a test", "s", 0.1, 600.0),
    Param("pre_s", 2.0, "rest kept before an auto-detected start", "s", 0.0, 60.0),
    Param("max_test_s", 900.0, "longest test buffered", "s", 1.0, 7200.0),
    Param("end_grace_s", 2.0, "wait this long (steady clock) for the last samples after an end event", "s", 0.0,
          60.0),
    Param("vertical_axis", "", "both accelerometers' up axis and sign (REP 103: +z), the former single mount; empty: "
          "each its own (frame_sensor.mount, head_sensor.mount), else the params_file's sensors section, else +z",
          choices=("", *AXES)),
    *(p for role in ("frame", "head") for p in (
        Param(f"{role}_sensor.mount", "", f"how the {role} accelerometer is mounted: its axis that points up (+x, -z, "
              "...) or the rotation from its frame to the pantograph's (z up) as a static transform gives it, "
              "rpy:ROLL,PITCH,YAW (radians) or quat:QX,QY,QZ,QW; empty: vertical_axis, else the params_file's "
              "sensors section, else +z"),
        Param(f"{role}_sensor.delay_s", 0.0, f"the {role} accelerometer's stamps are this late (a latency its driver "
              "leaves in them); 0: the params_file's sensors section, else none", "s", 0.0, 1.0))),
    Param("sensor_qos_depth", 5000, "accelerometer subscription queue depth", "messages", 1, 100_000),
    Param("input_poll_s", 0.05, "take the waiting accelerometer messages this often (steady clock); 0: on arrival",
          "s", 0.0, 1.0),
)

# --- per node -------------------------------------------------------------------------------------------------
EXCITER = (
    Param("autostart", False, "configure and activate (arm) itself at start-up; false: it waits for its lifecycle "
          "transitions (ros2 lifecycle set, or the launch file's arm_exciter)"),
    Param("excitation.kind", "release", "excitation profile", choices=tuple(EXCITATIONS), read_only=False),
    Param("excitation.amplitude_m", 0.02, "release test: preload of the frame", "m", -1.0, 1.0, read_only=False),
    Param("excitation.hold_s", 3.0, "release test: hold at the preload before the release", "s", 0.0, 600.0,
          read_only=False),
    Param("excitation.approach_s", 5.0, "release test: smooth approach from rest to the preload", "s", 0.1, 600.0,
          read_only=False),
    Param("excitation.releases", 1, "release test: releases in one test, each approached, held and released "
          "(judged together)", "", 1, MAX_RELEASES, read_only=False),
    Param("excitation.settle_s", DEFAULT_SETTLE_S, "release test of several releases: the frame left free after "
          "each release but the last (at least as long as the model's response takes to die out, and 2 s of rest)",
          "s", 0.1, 600.0, read_only=False),
    Param("excitation.options", [], "other profile options NAME=VALUE, e.g. peak_force_n=40 (impulse)",
          read_only=False),
    Param("duration_s", 75.0, "test length from the (last) release (release) or the start (others)", "s", 0.5,
          3600.0, read_only=False),
    *(replace(limit, read_only=False) for limit in SHAKER_LIMITS),
    Param("command_rate_hz", 200.0, "rate of the shaker commands during a test", "Hz", 1.0, 5000.0),
    Param("command_lead_s", 0.0, "send each command this long before it applies (its stamp): 0 for a controller "
          "that applies commands on receipt, > 0 for one that honours the stamps (the simulated plant)", "s", 0.0,
          10.0),
    Param("start_margin_s", 0.0, "the motion starts this long after the start request (beyond command_lead_s): "
          "room for this node's view of the plant's clock to lag on a busy machine", "s", 0.0, 60.0),
    Param("watchdog_timeout_s", 1.0, "abort a test if an accelerometer topic is silent this long (steady clock); "
          "0 disables", "s", 0.0, 600.0),
    Param("rest.window_s", REST_WINDOW_S, "start a test only when both accelerometers have been at rest this long "
          "(their stamps' time; pantomon_core.rig.rest); 0 disables the check", "s", 0.0, 600.0),
    Param("rest.motion_mps2", REST_START_MOTION_MPS2, "at rest: each axis's 20 ms means spread by at most this (or "
          "a noisy sensor's own spread, if larger); half the judgement's limit for the hold, "
          f"{REST_MOTION_MPS2:g}", "m/s^2", 1e-6, 100.0),
    *ACCEL_INPUT,
    Param("input_poll_s", 0.05, "take the waiting accelerometer messages this often (steady clock); 0: on arrival",
          "s", 0.0, 1.0),
    Param("params_file", "", "model parameter file (YAML/JSON) for predicting the motion against the limits; "
          "empty: the paper's operating point", read_only=False),
    Param("test_id_prefix", "test", "prefix of the test ids"),
    Param("unit_id", "", "the pantograph under test: its serial (letters, digits, _ . -), named in every test event; "
          "empty: none", read_only=False),
)

ACCEL_OUTPUTS = ("imu", "batch", "both")
PLANT_SIM = (
    Param("rate_hz", 1000.0, "accelerometer sample rate", "Hz", 10.0, 100_000.0),
    Param("oversample", 4, "plant steps per sample (the accelerometers' anti-alias filter runs at that rate)", "",
          1, 64),
    Param("block_hz", 100.0, "blocks per (simulated) second: the /clock and publish period", "Hz", 1.0, 2000.0),
    Param("publish_clock", False, "publish /clock (simulated time) instead of following the node clock"),
    Param("time_scale", 1.0, "with publish_clock: simulated seconds per real second (at most)", "", 0.01, 1000.0),
    Param("lockstep", True, "with publish_clock: wait for the exciter's commands while the shaker is engaged"),
    Param("lockstep_timeout_s", 3.0, "longest wait (steady clock) for commands before going on", "s", 0.001, 60.0),
    Param("command_timeout_s", 0.5, "no command for this long (simulated time): the shaker is released", "s",
          0.001, 600.0),
    Param("accel_stream", "imu", "imu: sensor_msgs/Imu per sample; batch: blocks on <topic>/batch; both",
          choices=ACCEL_OUTPUTS),
    Param("params_file", "", "model parameter file (YAML/JSON); empty: the paper's operating point"),
    Param("faults", [], "faults KIND=SEVERITY, e.g. dashpot_leak=0.9 (settable while the node runs)",
          read_only=False),
    Param("head_offset", 1.0, "where the simulated head holder keeps the pan head while the shaker holds the frame, "
          "as a fraction of the frame's offset: 1 none (the head follows the frame, as the rig's shaker leaves it), 0 "
          "the paper's test (head at its equilibrium); the exciter's excitation.options must name the same "
          "head_offset", "", -2.0, 2.0),
    Param("sensor.noise_std_mps2", 0.0, "white noise per sample and axis (standard deviation)", "m/s^2", 0.0, 100.0),
    Param("sensor.bias_mps2", [0.0, 0.0, 0.0], "sensor bias per axis (x, y, z)", "m/s^2"),
    Param("sensor.range_g", 16.0, "sensor full scale", "g", 0.1, 1000.0),
    Param("sensor.resolution_mps2", 0.0, "sensor resolution (one LSB); 0: none", "m/s^2", 0.0, 10.0),
    Param("seed", 0, "noise seed", "", 0, 2**31 - 1),
    *(p for role in ("frame", "head") for p in (
        Param(f"{role}_sensor.rate_hz", 0.0, f"the {role} accelerometer's own sample rate; 0: rate_hz (any of "
              f"{role}_sensor.rate_hz, clock_ppm, offset_s, jitter_s, delay_s set: each accelerometer samples on its "
              "own clock, as two drivers do)", "Hz", 0.0, 100_000.0),
        Param(f"{role}_sensor.clock_ppm", 0.0, f"the {role} accelerometer's clock runs this much fast (negative: slow)",
              "ppm", -10_000.0, 10_000.0),
        Param(f"{role}_sensor.offset_s", 0.0, f"the {role} accelerometer's first sample this long after the rig's "
              "start", "s", 0.0, 10.0),
        Param(f"{role}_sensor.jitter_s", 0.0, f"the {role} accelerometer's stamps off by up to this (uniformly)", "s",
              0.0, 0.01),
        Param(f"{role}_sensor.delay_s", 0.0, f"the {role} accelerometer's stamps this late (a latency its driver "
              "leaves in them)", "s", 0.0, 1.0),
        Param(f"{role}_sensor.mount", "+z", f"how the {role} accelerometer is mounted (its axis up, +x, -z, ..., or "
              "rpy:ROLL,PITCH,YAW radians, quat:QX,QY,QZ,QW: the rotation from its frame to the pantograph's)"),
        Param(f"{role}_sensor.best_effort", False, f"publish the {role} accelerometer's sensor_msgs/Imu best effort, "
              "as a driver's sensor-data QoS does (a subscriber then must not request reliable delivery: "
              "sensor_reliable false); false: reliable (nothing lost on a busy host); the batched stream stays "
              "reliable"))),
    Param("test_variation", 0.0, "test-to-test variation of the unit (relative 1-sigma): c_p, k_p, k_s and m_s each "
          "multiplied by 1 + test_variation * N(0, 1), drawn from variation_seed (settable while the node runs: a new "
          "seed per test draws the unit's next test); 0: none", "", 0.0, 0.2, read_only=False),
    Param("variation_seed", 0, "seed of the test-to-test variation (settable while the node runs)", "", 0, 2**31 - 1,
          read_only=False),
    *SHAKER_LIMITS,
    Param("sensor_qos_depth", 10_000, "accelerometer publisher queue depth (reliable: what may be sent again)",
          "messages", 1, 100_000),
)

PHASE_SPACE = (
    Param("params_file", "", "healthy model parameters and the accelerometers' mounts (YAML/JSON, its sensors "
          "section); empty: the paper's, upright"),
    *SEGMENTER,
    *ACCEL_INPUT,
    Param("max_points", 2000, "trajectory points per DOF in a phase message (decimation)", "", 10, 1_000_000),
    Param("heartbeat_s", 0.25, "period of the 'recording' heartbeat during a test (steady clock)", "s", 0.01,
          10.0),
)

HEALTH_JUDGE = (
    Param("baseline_file", "", "baseline file from `pantomon baseline`; empty: the model's", read_only=False),
    Param("params_file", "", "healthy model parameters and the accelerometers' mounts (YAML/JSON, its sensors "
          "section); empty: the paper's, upright"),
    *SEGMENTER,
    *ACCEL_INPUT,
    Param("stale_timeout_s", 1.0, "inputs silent this long (steady clock): /diagnostics STALE", "s", 0.05, 600.0),
    Param("phase_timeout_s", 1.5, "the phase-space node's heartbeat silent this long during a test: STALE, and the "
          "test UNKNOWN; 0: do not watch the phase-space node", "s", 0.0, 600.0),
    Param("phase_grace_s", 2.0, "after a test during which the phase-space node went silent: wait this long for its "
          "final message (a node that was only descheduled), else the test is UNKNOWN", "s", 0.0, 60.0),
    Param("diagnostics_period_s", 0.5, "period of /diagnostics (steady clock)", "s", 0.05, 60.0),
    Param("early_decision", True, "also find when the final verdict was decided (decided_after_s)"),
    Param("firm_verdicts", True, "publish a firm verdict during the test, as soon as it is firm"),
    Param("worker_process", True, "judge in a worker process (the node keeps receiving)"),
    Param("fleet_db", "", "fleet store: an SQLite file or a postgresql:// URL; each final verdict is recorded there "
          "(by the worker), and a unit with fleet_min_history healthy tests in it is judged against its own history; "
          "empty: none"),
    Param("fleet_min_history", 5, "healthy tests of a unit in the fleet store from which it is judged against its "
          "own history", "tests", 1, 10_000),
)

CONSOLE = (
    Param("address", "127.0.0.1", "address the page is served on: a loopback address (this computer only) unless "
          "allow_remote"),
    Param("port", 8080, "TCP port of the page; 0: any free port (the log and /diagnostics name it)", "", 0, 65535),
    Param("allow_remote", False, "serve the page to other computers too (address 0.0.0.0 or this computer's own), "
          "each request from another host with the token of token_file"),
    Param("token_file", "", "with allow_remote: a file whose first line is the access token (at least 16 "
          "characters); empty: a new token each start, printed in the log"),
    Param("frame_rate_hz", 12.5, "frames pushed to each page per second (more at once for events, verdicts, "
          "answers)", "Hz", 1.0, 60.0),
    Param("exciter", "exciter", "the exciter's node name (its services, parameters and lifecycle)"),
    Param("nodes", ["exciter", "phase_space", "health_judge"], "the nodes whose /diagnostics the page expects"),
    *ACCEL_INPUT,
    Param("input_poll_s", 0.08, "take the waiting accelerometer messages this often (steady clock)", "s", 0.01, 1.0),
    Param("sensor_qos_depth", 5000, "accelerometer subscription queue depth", "messages", 1, 100_000),
    Param("vertical_axis", "+z", "the accelerometers' up axis and sign (REP 103: +z)", choices=tuple(AXES)),
    Param("params_file", "", "healthy model parameters (YAML/JSON) for the model's curves and the history's "
          "baseline; empty: the paper's"),
    Param("baseline_file", "", "the fleet's baseline (from `pantomon baseline`) a unit's history is judged "
          "against before it has its own; empty: the model's"),
    Param("fleet_db", "", "the fleet store (an SQLite file or a postgresql:// URL) the unit's earlier tests are "
          "read from (never written); empty: none"),
    Param("fleet_min_history", 5, "healthy tests of a unit from which it is judged against its own history (as the "
          "health judge's)", "tests", 1, 10_000),
    Param("trace_points", 1200, "most buckets (min/max) drawn per accelerometer trace", "", 100, 20_000),
    Param("idle_window_s", 10.0, "between tests the traces show this long a window", "s", 1.0, 600.0),
    Param("stale_after_s", 3.0, "a node whose /diagnostics are older than this shows STALE (steady clock)", "s",
          0.5, 600.0),
)

TABLES: dict[str, tuple[Param, ...]] = {"exciter": EXCITER, "plant_sim": PLANT_SIM, "phase_space": PHASE_SPACE,
                                        "health_judge": HEALTH_JUDGE, "console": CONSOLE}
"""Each node's table, by executable name."""


def table(node: str) -> dict[str, Param]:
    """A node's parameters by name (the last of a repeated name wins, as when declaring)."""
    return {p.name: p for p in TABLES[node]}


__all__ = ["SHAKER_LIMITS", "TABLES", "Param", "Values", "check", "declare", "table"]
