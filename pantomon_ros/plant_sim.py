"""The simulated plant node: the lumped 2-DOF pantograph on the shaker, with its two accelerometers.

Takes the shaker commands (``/shaker_controller/commands``, std_msgs/Float64MultiArray ``[mode, position,
velocity, effort]``, :mod:`pantomon_core.rig.commands`) raw at the start of each tick (a subscription of a hidden
helper node: the node wakes for its timer only), advances the simulated rig
(:class:`pantomon_core.live.simulated_rig.SimulatedRig`: commands at their stamps, lockstep, the command timeout)
and publishes each accelerometer sample as ``sensor_msgs/Imu`` on ``/pantograph/accel/frame`` and
``/pantograph/accel/head`` (sensor-data QoS, but reliable: a subscriber that asks for it has what the middleware
could not deliver at once sent again, see :func:`pantomon_ros.qos.sensor`; ``<sensor>.best_effort``: best effort, as a
driver's) at ``rate_hz``, or each on a clock of its own as two drivers give them (``frame_sensor.rate_hz``,
``clock_ppm``, ``offset_s``, ``jitter_s``, ``delay_s``; ``mount``: how it is mounted); with
``accel_stream: batch`` (or ``both``) a block of samples per message on ``<topic>/batch`` instead (or as well,
:mod:`pantomon_core.io.imu_codec`). With
``publish_clock`` it is the rig's clock (``/clock``, up to ``time_scale`` times real time).

``faults``, ``test_variation`` and ``variation_seed`` may be changed while the node runs (``ros2 param set
/plant_sim faults "['dashpot_leak=0.9']"``; a new ``variation_seed`` per test draws the unit's test-to-test variation
anew, :func:`pantomon_core.rig.variation.vary_params`): the plant goes on from its current state with the new
parameters. Nonlinear faults (hinge_friction, head_free_play)
need the whole excitation up front and are refused: simulate them offline with ``pantomon simulate``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from pantomon_core.errors import PantomonError
from pantomon_core.io.imu_codec import ImuEncoder, batch_topic, decode_float64_multi_array, encode_batch
from pantomon_core.io.topics import (
    DIAGNOSTICS_TOPIC,
    FRAME_ACCEL_FRAME_ID,
    FRAME_ACCEL_TOPIC,
    HEAD_ACCEL_FRAME_ID,
    HEAD_ACCEL_TOPIC,
    SHAKER_COMMAND_TOPIC,
)
from pantomon_core.live.simulated_rig import Pacing, SampleBlock, SimulatedRig, own_clocks, plant_with_faults
from pantomon_core.live.watchdog import Notice
from pantomon_core.model.constants import STANDARD_GRAVITY_MPS2
from pantomon_core.model.faults import PlantModel
from pantomon_core.model.params import PantographParams, load_params
from pantomon_core.rig.accelerometer import AccelerometerModel, Mount, SensorClock
from pantomon_core.rig.shaker import ShakerLimits
from pantomon_core.rig.simulation import SimulationConfig
from pantomon_core.rig.variation import vary_params
from pantomon_ros import diagnostics, qos, raw, runtime
from pantomon_ros.parameters import PLANT_SIM, declare

NODE_NAME = "plant_sim"
LIVE_DURATION_S = 3600.0
PLANT_CHANGES = {"faults", "test_variation", "variation_seed"}
"""Parameters that make a new plant when changed while the node runs."""


def to_time(t_ns: int) -> Time:
    return Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


class PlantSim(Node):
    """The simulated rig; see the module docstring."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.log = self.get_logger()  # type: ignore[no-untyped-call]
        p = declare(self, PLANT_SIM, refuse=self._refuse, apply=self._apply)
        self.p = p
        self.params = load_params(p.text("params_file")) if p.text("params_file") else PantographParams()
        plant = self._plant()
        bias = p.numbers("sensor.bias_mps2")
        if len(bias) != 3:
            raise PantomonError(f"sensor.bias_mps2 must have 3 values, got {len(bias)}")
        rate = p.number("rate_hz")
        roles = ("frame", "head")
        sensors = [AccelerometerModel.with_noise_std(p.number("sensor.noise_std_mps2"), rate,
                                                     bias_mps2=(bias[0], bias[1], bias[2]),
                                                     range_mps2=p.number("sensor.range_g") * STANDARD_GRAVITY_MPS2,
                                                     resolution_mps2=p.number("sensor.resolution_mps2"),
                                                     mount=Mount.parse(p.text(f"{r}_sensor.mount"))) for r in roles]
        clocks = own_clocks(*(SensorClock(p.number(f"{r}_sensor.rate_hz") or None, p.number(f"{r}_sensor.clock_ppm"),
                                          p.number(f"{r}_sensor.offset_s"), p.number(f"{r}_sensor.jitter_s"),
                                          p.number(f"{r}_sensor.delay_s")) for r in roles))
        config = SimulationConfig(rate_hz=rate, duration_s=LIVE_DURATION_S, oversample=p.integer("oversample"),
                                  seed=p.integer("seed"), frame_sensor=sensors[0], head_sensor=sensors[1],
                                  frame_clock=clocks[0], head_clock=clocks[1])
        limits = ShakerLimits(p.number("limits.stroke_m"), p.number("limits.force_n"),
                              p.number("limits.velocity_mps"), p.number("limits.frequency_hz"))
        pacing = Pacing(p.number("block_hz"), p.flag("publish_clock"), p.number("time_scale"), p.flag("lockstep"),
                        p.number("lockstep_timeout_s"), p.number("command_timeout_s"))
        self.rig = SimulatedRig(plant, config, limits, pacing, origin_ns=int(time.time()) * 1_000_000_000,
                                head_offset=p.number("head_offset"))
        variance = float(np.max(sensors[0].noise_std(rate)) ** 2)
        self.encoders = {"frame": ImuEncoder(FRAME_ACCEL_FRAME_ID, variance),
                         "head": ImuEncoder(HEAD_ACCEL_FRAME_ID, variance)}
        stream = p.text("accel_stream")
        self.imu_pubs: dict[str, Any] = {}
        self.batch_pubs: dict[str, Any] = {}
        depth = p.integer("sensor_qos_depth")
        for channel, topic in (("frame", FRAME_ACCEL_TOPIC), ("head", HEAD_ACCEL_TOPIC)):
            if stream in ("imu", "both"):  # best effort as a driver's, if asked; the batched stream always reliable
                self.imu_pubs[channel] = self.create_publisher(
                    Imu, topic, qos.sensor(depth, reliable=not p.flag(f"{channel}_sensor.best_effort")))
            if stream in ("batch", "both"):
                self.batch_pubs[channel] = self.create_publisher(Float64MultiArray, batch_topic(topic),
                                                                 qos.sensor(depth, reliable=True))
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", 10) if pacing.publish_clock else None
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._helper = raw.polled_helper(self, "commands")
        self._command_sub = self._helper.create_subscription(
            Float64MultiArray, self.resolve_topic_name(SHAKER_COMMAND_TOPIC), lambda _raw: None, qos.COMMANDS,
            raw=True)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if pacing.publish_clock:
            self._publish_clock()
            self.create_timer(max(5e-4, 1.0 / (pacing.block_hz * pacing.time_scale)), self._on_tick, clock=steady)
        else:
            self.create_timer(1.0 / pacing.block_hz, self._on_tick)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.log.info(f"ready: {rate:g} Hz ({stream}), faults: {', '.join(map(str, plant.faults)) or 'none'}, "
                      + (f"publishing /clock at up to {pacing.time_scale:g}x real time" if pacing.publish_clock
                         else "node clock"))

    def destroy_node(self) -> None:
        self._helper.destroy_node()  # type: ignore[no-untyped-call]
        super().destroy_node()  # type: ignore[no-untyped-call]

    def _log(self, notice: Notice | None) -> None:
        if notice is not None:
            runtime.log(self.log, notice.level, notice.text)

    def _refuse(self, changes: dict[str, Any]) -> str | None:
        """A change of ``faults`` is checked before it is taken: known faults the running plant can take."""
        if PLANT_CHANGES & set(changes):
            try:
                self._plant(changes)
            except PantomonError as exc:
                return str(exc)
        return None

    def _apply(self, names: list[str]) -> None:
        if PLANT_CHANGES & set(names):
            plant = self._plant()
            self.rig.swap_plant(plant)
            self.log.info(f"faults now: {', '.join(map(str, plant.faults)) or 'none'}; test variation "
                          f"{self.p.number('test_variation'):g} (seed {self.p.integer('variation_seed')})")

    def _plant(self, changes: dict[str, Any] | None = None) -> PlantModel:
        """The unit with its test-to-test variation and its faults, from the parameters (``changes`` over them)."""
        c: dict[str, Any] = {k: self.p.values[k] for k in PLANT_CHANGES} | (changes or {})
        unit = vary_params(self.params, float(c["test_variation"]), int(c["variation_seed"]))
        return plant_with_faults(unit, [str(f) for f in c["faults"] if str(f).strip()])

    # --- the simulation ------------------------------------------------------------------------------
    def _take_commands(self) -> None:
        for data in raw.take_all(self._command_sub, Float64MultiArray):
            decoded = decode_float64_multi_array(data)
            if decoded is None:
                msg: Any = deserialize_message(data, Float64MultiArray)
                decoded = [(d.label, int(d.size), int(d.stride)) for d in msg.layout.dim], list(msg.data)
            self._log(self.rig.receive(decoded[1], decoded[0], runtime.now_ns(self)))

    def _on_tick(self) -> None:
        self._take_commands()
        blocks, notices = self.rig.step(runtime.now_ns(self))
        for notice in notices:
            self._log(notice)
        for block in blocks:
            self._publish_samples(block)
            self._publish_clock()

    def _publish_clock(self) -> None:
        if self.clock_pub is not None:
            self.clock_pub.publish(ClockMsg(clock=to_time(self.rig.sim_now_ns())))

    def _publish_samples(self, block: SampleBlock) -> None:
        for channel, data in (("frame", block.frame), ("head", block.head)):
            stamps = block.stamps_of(channel)
            if stamps.shape[0] == 0:
                continue
            if channel in self.imu_pubs:
                raw.publish_records(self.imu_pubs[channel], self.encoders[channel].encode(stamps, data))
            if channel in self.batch_pubs:
                dims, flat = encode_batch(stamps, data)
                msg = Float64MultiArray()
                msg.layout.dim = [MultiArrayDimension(label=lb, size=s, stride=st) for lb, s, st in dims]
                msg.data = flat
                self.batch_pubs[channel].publish(msg)

    def _publish_diagnostics(self) -> None:
        self._take_commands()
        r = self.rig
        message = ("shaker engaged" if r.schedule.engaged() else "shaker released") + (
            f", {r.commands_refused} command(s) refused" if r.commands_refused else "")
        st = diagnostics.status(self, "simulated rig", DiagnosticStatus.OK, message, {
            "samples_published": r.samples_out, "sim_time_s": r.sim_now_ns() * 1e-9,
            "commands_received": r.commands_received, "commands_refused": r.commands_refused,
            "commands_late": r.schedule.late, "commands_quarantined": r.schedule.quarantined,
            "lockstep_waits": r.lockstep_waits,
            "lockstep_giveups": r.lockstep_giveups, "lockstep_longest_wait_s": f"{r.longest_wait_s:.3f}",
            "safety_releases": r.safety_releases,
            "faults": ", ".join(map(str, r.plant.faults)) or "none"}, hardware_id="pantograph_sim")
        diagnostics.publish(self, self.diag_pub, st)


def main(args: Sequence[str] | None = None) -> int:
    return runtime.run_node(PlantSim, args, NODE_NAME, "pantomon simulated plant node: the 2-DOF pantograph on the "
                            "shaker, publishing the two accelerometers as sensor_msgs/Imu.")


if __name__ == "__main__":
    sys.exit(main())
