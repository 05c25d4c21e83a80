"""The simulated plant node: the lumped 2-DOF pantograph on the shaker, with its two accelerometers.

Subscribes to the shaker commands (``/shaker_controller/commands``, std_msgs/Float64MultiArray
``[mode, position, velocity, effort]``, :mod:`pantomon_core.rig.commands`), advances
``pantomon_core.rig.simulation.RigSimulator`` block by block and publishes each accelerometer sample as
``sensor_msgs/Imu`` on ``/pantograph/accel/frame`` and ``/pantograph/accel/head`` (sensor-data QoS) at
``rate_hz``; with ``accel_stream: batch`` (or ``both``) a block of samples per message on
``<topic>/batch`` instead (or as well, :mod:`pantomon_core.io.imu_codec`). The commands are taken raw at the start of
each tick (a subscription of a hidden helper node, as the accelerometer inputs of the other nodes): the node wakes
for its timer only, and the simulation, which moves on only in the ticks, sees them at the same point as a callback
would.

Time: with ``publish_clock`` the node is the rig's clock: it publishes ``/clock`` once a block (the other nodes
run with ``use_sim_time:=true``) and runs up to ``time_scale`` times faster than real time. Otherwise it follows
its node clock (system time, or ``/clock`` from elsewhere with ``use_sim_time:=true``).

Commands take effect at their stamps (see :mod:`pantomon_core.rig.commands`); with ``lockstep`` (and
``publish_clock``) the plant does not simulate past the commands it has while the shaker is engaged: it waits
for the exciter (at most ``lockstep_timeout_s`` of real time, then goes on as a real plant would), so a busy
machine slows the simulated rig down instead of changing its motion. No command for ``command_timeout_s``
(simulated time): the shaker is taken to be in its safe state (released). Commands beyond the shaker's limits
(``limits.*``) are refused and counted.

``faults`` may be changed while the node runs (``ros2 param set /plant_sim faults "['dashpot_leak=0.9']"``): the
plant goes on from its current state with the new parameters, so one running rig can be tested healthy and then
faulty. Nonlinear faults (hinge_friction, head_free_play) need the whole excitation up front
(``pantomon_core.rig.nonlinear``) and are refused: simulate them offline with ``pantomon simulate``.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from pantomon_core.errors import PantomonError, ParameterError
from pantomon_core.io.imu_codec import ImuEncoder, batch_topic, decode_float64_multi_array, encode_batch
from pantomon_core.io.topics import (
    DIAGNOSTICS_TOPIC,
    FRAME_ACCEL_FRAME_ID,
    FRAME_ACCEL_TOPIC,
    HEAD_ACCEL_FRAME_ID,
    HEAD_ACCEL_TOPIC,
    SHAKER_COMMAND_TOPIC,
)
from pantomon_core.model.faults import Fault, PlantModel, apply_faults
from pantomon_core.model.params import PantographParams, load_params
from pantomon_core.rig.accelerometer import STANDARD_GRAVITY_MPS2, AccelerometerModel
from pantomon_core.rig.commands import CommandSchedule, parse_command
from pantomon_core.rig.plant import LinearPlant
from pantomon_core.rig.shaker import ShakerLimits
from pantomon_core.rig.simulation import RigSimulator, SimulationConfig
from pantomon_ros import rosutil

NODE_NAME = "plant_sim"
ACCEL_STREAMS = ("imu", "batch", "both")


def to_time(t_ns: int) -> Time:
    return Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


def build_plant(params: PantographParams, faults: Sequence[str]) -> PlantModel:
    """The plant with its faults; nonlinear ones refused (see the module docstring)."""
    plant = apply_faults(params, [Fault.parse(f) for f in faults])
    if not plant.is_linear:
        raise PantomonError(
            f"faults {', '.join(str(f) for f in plant.faults)}: nonlinear faults (hinge_friction, "
            "head_free_play) are not simulated live (the nonlinear integrator needs the whole excitation "
            "up front); simulate them offline with `pantomon simulate`")
    return plant


def publish_records(pub: Any, records: list[bytes]) -> None:
    """Publish serialised messages: what ``Publisher.publish(bytes)`` does for each (take the handle, publish raw),
    with the handle taken once for them all."""
    handle = pub.handle
    publish_raw = getattr(handle, "publish_raw", None)
    if publish_raw is None:  # another rclpy: its own publish
        for record in records:
            pub.publish(record)
        return
    with handle:
        for record in records:
            publish_raw(record)


class PlantSim(Node):
    """The simulated rig; see the module docstring."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.log = self.get_logger()  # type: ignore[no-untyped-call]
        d = rosutil
        self.rate_hz = d.declare_float(self, "rate_hz", 1000.0, 10.0, 100_000.0, "accelerometer sample rate, Hz")
        oversample = d.declare_int(self, "oversample", 4, 1, 64, "plant steps per sample (anti-alias filter)")
        self.block_hz = d.declare_float(self, "block_hz", 100.0, 1.0, 2000.0,
                                        "blocks per (simulated) second: the /clock and publish period")
        self.publish_clock = d.declare_bool(self, "publish_clock", False,
                                            "publish /clock (simulated time) instead of following the node clock")
        self.time_scale = d.declare_float(self, "time_scale", 1.0, 0.01, 1000.0,
                                          "with publish_clock: simulated seconds per real second (at most)")
        self.lockstep = d.declare_bool(self, "lockstep", True,
                                       "with publish_clock: wait for the exciter's commands while engaged")
        self.lockstep_timeout_s = d.declare_float(self, "lockstep_timeout_s", 3.0, 0.001, 60.0,
                                                  "longest wait (real time) for commands before going on, s")
        command_timeout_s = d.declare_float(self, "command_timeout_s", 0.5, 0.001, 600.0,
                                            "no command for this long (simulated): shaker released, s")
        self.accel_stream = d.declare_str(self, "accel_stream", "imu",
                                          "imu: sensor_msgs/Imu per sample; batch: blocks on <topic>/batch; both",
                                          choices=ACCEL_STREAMS)
        params_file = d.declare_str(self, "params_file", "", "model parameter file (YAML/JSON); empty: paper")
        faults = d.declare_str_list(self, "faults", "faults KIND=SEVERITY, e.g. dashpot_leak=0.9 (settable at run "
                                    "time)", read_only=False)
        noise = d.declare_float(self, "sensor.noise_std_mps2", 0.0, 0.0, 100.0,
                                "white noise per sample and axis, m/s^2 (standard deviation)")
        bias = d.declare_float_list(self, "sensor.bias_mps2", [0.0, 0.0, 0.0], "sensor bias per axis, m/s^2")
        range_g = d.declare_float(self, "sensor.range_g", 16.0, 0.1, 1000.0, "sensor full scale, g")
        resolution = d.declare_float(self, "sensor.resolution_mps2", 0.0, 0.0, 10.0, "sensor LSB, m/s^2")
        seed = d.declare_int(self, "seed", 0, 0, 2**31 - 1, "noise seed")
        self.limits = ShakerLimits(
            stroke_m=d.declare_float(self, "limits.stroke_m", 0.05, 1e-6, 10.0, "shaker stroke, m"),
            force_n=d.declare_float(self, "limits.force_n", 200.0, 1e-3, 1e6, "shaker force limit, N"),
            velocity_mps=d.declare_float(self, "limits.velocity_mps", 1.0, 1e-6, 100.0, "shaker velocity, m/s"),
            frequency_hz=d.declare_float(self, "limits.frequency_hz", 50.0, 0.01, 10000.0, "shaker bandwidth, Hz"),
        )
        depth = d.declare_int(self, "sensor_qos_depth", 1000, 1, 100_000, "Imu publisher queue depth")

        self.params = load_params(params_file) if params_file else PantographParams()
        plant = build_plant(self.params, faults)
        if len(bias) != 3:
            raise ParameterError(f"sensor.bias_mps2 must have 3 values, got {len(bias)}")
        sensor = AccelerometerModel.with_noise_std(noise, self.rate_hz, bias_mps2=(bias[0], bias[1], bias[2]),
                                                   range_mps2=range_g * STANDARD_GRAVITY_MPS2,
                                                   resolution_mps2=resolution)
        self.config = SimulationConfig(rate_hz=self.rate_hz, duration_s=3600.0, oversample=oversample, seed=seed,
                                       frame_sensor=sensor, head_sensor=sensor)
        self.rig = RigSimulator(plant, self.config)
        self.internal_hz = self.rate_hz * oversample
        self.block_inputs = max(1, round(self.internal_hz / self.block_hz))
        variance = float(np.max(sensor.noise_std(self.rate_hz)) ** 2)
        self.encoders = {"frame": ImuEncoder(FRAME_ACCEL_FRAME_ID, variance),
                         "head": ImuEncoder(HEAD_ACCEL_FRAME_ID, variance)}

        qos = rosutil.sensor_qos(depth)
        self.imu_pubs: dict[str, Any] = {}
        self.batch_pubs: dict[str, Any] = {}
        for channel, topic in (("frame", FRAME_ACCEL_TOPIC), ("head", HEAD_ACCEL_TOPIC)):
            if self.accel_stream in ("imu", "both"):
                self.imu_pubs[channel] = self.create_publisher(Imu, topic, qos)
            if self.accel_stream in ("batch", "both"):
                self.batch_pubs[channel] = self.create_publisher(Float64MultiArray, batch_topic(topic), qos)
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", 10) if self.publish_clock else None
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        # the commands: a raw subscription of a hidden helper node that no executor spins, taken before each tick's
        # blocks (and by the diagnostics timer, should the ticks stop): the node wakes for its timer only, not for
        # each of the exciter's commands as well (200 a second)
        self._command_helper = rosutil.polled_helper(self, "commands")
        self._command_sub = self._command_helper.create_subscription(
            Float64MultiArray, self.resolve_topic_name(SHAKER_COMMAND_TOPIC), lambda _raw: None, rosutil.COMMAND_QOS,
            raw=True)

        self.schedule = CommandSchedule(round(command_timeout_s * 1e9))
        self.invalid_commands = 0
        self.commands_received = 0
        self.inputs_done = 0    # internal samples simulated
        self.samples_out = 0    # accelerometer samples published
        self.lockstep_waits = 0
        self.lockstep_giveups = 0
        self.longest_wait_s = 0.0
        self._waiting_since: float | None = None
        self._lagging = False
        self.origin_ns: int | None = None
        self._sched_t0 = time.monotonic()
        self._sched_blocks = 0
        self.blocks_done = 0
        self.add_on_set_parameters_callback(self._on_set_parameters)
        if self.publish_clock:
            self.origin_ns = int(time.time()) * 1_000_000_000
            self._publish_clock()
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            period = max(5e-4, 1.0 / (self.block_hz * self.time_scale))
            self.timer = self.create_timer(period, self._on_tick, clock=steady)
        else:
            self.timer = self.create_timer(1.0 / self.block_hz, self._on_tick)
        self.create_timer(1.0, self._publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.log.info(
            f"ready: {self.rate_hz:g} Hz ({self.accel_stream}), faults: "
            f"{', '.join(str(f) for f in plant.faults) or 'none'}, "
            + (f"publishing /clock at up to {self.time_scale:g}x real time" if self.publish_clock else "node clock"))

    def destroy_node(self) -> None:
        self._command_helper.destroy_node()  # type: ignore[no-untyped-call]
        super().destroy_node()  # type: ignore[no-untyped-call]

    # --- parameters ----------------------------------------------------------------------------------
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name != "faults":
                continue
            specs = [str(v) for v in (p.value or []) if str(v).strip()]
            try:
                plant = build_plant(self.params, specs)
            except PantomonError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self._swap_plant(plant)
            self.log.info(f"faults now: {', '.join(str(f) for f in plant.faults) or 'none'}")
        return SetParametersResult(successful=True)

    def _swap_plant(self, plant: PlantModel) -> None:
        """The new parameters from the current state on (the accelerometers' filters keep their history)."""
        old = self.rig.linear
        assert old is not None
        self.rig.plant = plant
        self.rig.linear = LinearPlant(plant.params, self.rig.dt_internal_s, self.config.coupling, old.state)

    # --- time ----------------------------------------------------------------------------------------
    def sim_now_ns(self) -> int:
        """Simulated time reached (the end of the last block)."""
        assert self.origin_ns is not None
        return self.origin_ns + round(self.inputs_done * 1e9 / self.internal_hz)

    def _publish_clock(self) -> None:
        if self.clock_pub is not None:
            self.clock_pub.publish(ClockMsg(clock=to_time(self.sim_now_ns())))

    # --- commands ------------------------------------------------------------------------------------
    def _now_for_commands(self) -> int:
        if self.origin_ns is None:
            return int(self.get_clock().now().nanoseconds)
        return self.sim_now_ns()

    def _take_commands(self) -> None:
        """Take and apply every command waiting (in the order received)."""
        for raw in rosutil.take_all_raw(self._command_sub, Float64MultiArray):
            self._on_command(raw)

    def _on_command(self, raw: bytes) -> None:
        self.commands_received += 1
        try:
            decoded = decode_float64_multi_array(raw)
            if decoded is None:
                msg: Any = deserialize_message(raw, Float64MultiArray)
                decoded = [(dim.label, int(dim.size), int(dim.stride)) for dim in msg.layout.dim], list(msg.data)
            dims, data = decoded
            cmd, stamp = parse_command(data, dims, self.limits)
            was_timed_out = self.schedule.timed_out
            self.schedule.receive(cmd, stamp, self._now_for_commands())
        except (ParameterError, ValueError, TypeError) as exc:
            self.invalid_commands += 1
            self.log.warning(f"refused shaker command ({self.invalid_commands} so far): {exc}")
            return
        self._lagging = False
        if was_timed_out:
            self.log.info("receiving shaker commands")

    # --- the simulation ------------------------------------------------------------------------------
    def _blocks_due(self) -> int:
        if self.publish_clock:
            due = self._sched_blocks + math.floor((time.monotonic() - self._sched_t0) * self.time_scale
                                                  * self.block_hz)
            # at most two blocks between looking at the commands received: a burst of catching up would run past
            # commands on their way (the exciter's lead is a few blocks)
            return min(due - self.blocks_done, 2)
        now = self.get_clock().now().nanoseconds
        if self.origin_ns is None:
            self.origin_ns = now
        target = math.floor((now - self.origin_ns) * 1e-9 * self.internal_hz)
        n = target - self.inputs_done
        return min(n // self.block_inputs, 10) if n >= self.block_inputs else 0

    def _must_wait(self) -> bool:
        """Lockstep: the shaker is engaged and the commands received do not cover the next block."""
        if not (self.publish_clock and self.lockstep) or self._lagging or not self.schedule.engaged():
            self._waiting_since = None
            return False
        latest = self.schedule.latest_stamp_ns
        block_end = self.sim_now_ns() + round(self.block_inputs * 1e9 / self.internal_hz)
        if latest is not None and latest >= block_end:
            if self._waiting_since is not None and time.monotonic() - self._waiting_since > 0.25:
                self.log.info(f"waited {time.monotonic() - self._waiting_since:.2f} s for the exciter's commands")
            self._waiting_since = None
            return False
        now = time.monotonic()
        if self._waiting_since is None:
            self._waiting_since = now
            self.lockstep_waits += 1
        waited = now - self._waiting_since
        self.longest_wait_s = max(self.longest_wait_s, waited)
        if waited < self.lockstep_timeout_s:
            return True
        self._lagging = True
        self._waiting_since = None
        self.lockstep_giveups += 1
        self.log.warning(f"no shaker command covering the next block for {self.lockstep_timeout_s:g} s of real "
                         "time: going on without (the command timeout releases the shaker)")
        return False

    def _on_tick(self) -> None:
        self._take_commands()
        n_blocks = self._blocks_due()
        for _ in range(max(0, n_blocks)):
            if self._must_wait():
                # re-base the schedule: the time spent waiting is not caught up afterwards
                self._sched_t0 = time.monotonic()
                self._sched_blocks = self.blocks_done
                return
            self._advance_block()

    def _advance_block(self) -> None:
        assert self.origin_ns is not None
        n = self.block_inputs
        t0 = self.sim_now_ns()
        block = self.schedule.block(t0, 1e9 / self.internal_hz, n)
        if block.timed_out:
            self.log.warning(f"no shaker command for {self.schedule.timeout_ns * 1e-9:g} s: shaker released "
                             "(safe state)")
        _, _, frame, head = self.rig.advance(block.modes, block.inputs)
        self.inputs_done += n
        self.blocks_done += 1
        self._publish_samples(frame, head)
        self._publish_clock()

    def _publish_samples(self, frame: np.ndarray, head: np.ndarray) -> None:
        assert self.origin_ns is not None
        k = frame.shape[0]
        if k == 0:
            return
        stamps = self.origin_ns + np.round((self.samples_out + np.arange(k)) * (1e9 / self.rate_hz)).astype(np.int64)
        for channel, data in (("frame", frame), ("head", head)):
            if channel in self.imu_pubs:
                publish_records(self.imu_pubs[channel], self.encoders[channel].encode(stamps, data))
            if channel in self.batch_pubs:
                dims, flat = encode_batch(stamps, data)
                msg = Float64MultiArray()
                msg.layout.dim = [MultiArrayDimension(label=lb, size=s, stride=st) for lb, s, st in dims]
                msg.data = flat
                self.batch_pubs[channel].publish(msg)
        self.samples_out += k

    def _publish_diagnostics(self) -> None:
        self._take_commands()
        st = DiagnosticStatus(name=f"{self.get_name()}: simulated rig", hardware_id="pantograph_sim",
                              level=DiagnosticStatus.OK)
        engaged = self.schedule.engaged()
        st.message = ("shaker engaged" if engaged else "shaker released") + (
            f", {self.invalid_commands} command(s) refused" if self.invalid_commands else "")
        values = {"pid": os.getpid(), "samples_published": self.samples_out, "sim_time_s": (self.sim_now_ns() * 1e-9
                                                                        if self.origin_ns is not None else 0.0),
                  "commands_received": self.commands_received, "commands_refused": self.invalid_commands,
                  "commands_late": self.schedule.late, "lockstep_waits": self.lockstep_waits,
                  "lockstep_giveups": self.lockstep_giveups, "lockstep_longest_wait_s": f"{self.longest_wait_s:.3f}",
                  "faults": ", ".join(str(f) for f in self.rig.plant.faults) or "none"}
        st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(arr)


def main(args: Sequence[str] | None = None) -> int:
    return rosutil.run_node(PlantSim, args, "plant_sim", "pantomon simulated plant node: the 2-DOF pantograph on the "
                                 "shaker, publishing the two accelerometers as sensor_msgs/Imu.", on_exit=None)


if __name__ == "__main__":
    sys.exit(main())
