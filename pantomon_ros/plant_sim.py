"""The simulated plant node: the lumped 2-DOF pantograph on the shaker, with its two accelerometers.

Subscribes to the shaker commands (``/shaker_controller/commands``, std_msgs/Float64MultiArray
``[mode, position, velocity, effort]``), advances ``pantomon_core.simulation.RigSimulator`` block by block
on a timer and publishes each accelerometer sample as ``sensor_msgs/Imu`` on ``/pantograph/accel/frame``
and ``/pantograph/accel/head`` (sensor-data QoS) at ``rate_hz``.

Time: with ``publish_clock`` the node is the rig's clock: it publishes ``/clock`` (the other nodes run with
``use_sim_time:=true``) and runs ``time_scale`` times faster than real time. Otherwise it follows its
node clock (system time, or ``/clock`` from elsewhere with ``use_sim_time:=true``).

The last command is held over a block (zero-order hold at the block rate ``block_hz``). No command for
``command_timeout_s`` (simulated time): the shaker is taken to be in its safe state (released).

Nonlinear faults (hinge_friction, head_free_play) need the whole excitation up front
(``pantomon_core.nonlinear``) and are refused at start: simulate them offline with ``pantomon simulate``.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray

from pantomon_core.accelerometer import STANDARD_GRAVITY_MPS2, AccelerometerModel
from pantomon_core.errors import PantomonError, ParameterError
from pantomon_core.faults import Fault, apply_faults
from pantomon_core.params import PantographParams, load_params
from pantomon_core.shaker import SAFE_COMMAND, ShakerCommand, ShakerMode
from pantomon_core.simulation import RigSimulator, SimulationConfig
from pantomon_core.topics import (
    FRAME_ACCEL_FRAME_ID,
    FRAME_ACCEL_TOPIC,
    HEAD_ACCEL_FRAME_ID,
    HEAD_ACCEL_TOPIC,
    SHAKER_COMMAND_TOPIC,
)
from pantomon_ros import rosutil

NODE_NAME = "plant_sim"
_UNKNOWN_COVARIANCE = [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]


def parse_command(data: Sequence[float]) -> ShakerCommand:
    """A shaker command from ``[mode, position, velocity, effort]``; anything else is refused."""
    if len(data) != 4:
        raise ParameterError(f"shaker command must have 4 values [mode, position, velocity, effort], got {len(data)}")
    values = [float(x) for x in data]
    if not all(math.isfinite(v) for v in values):
        raise ParameterError(f"shaker command has a non-finite value: {values}")
    mode = values[0]
    if mode not in (0.0, 1.0, 2.0):
        raise ParameterError(f"shaker command mode must be 0 (released), 1 (position) or 2 (force), got {mode:g}")
    return ShakerCommand(ShakerMode(int(mode)), values[1], values[2], values[3])


def to_time(t_ns: int) -> Time:
    return Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


class PlantSim(Node):
    """The simulated rig; see the module docstring."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.log = self.get_logger()  # type: ignore[no-untyped-call]
        d = rosutil
        self.rate_hz = d.declare_float(self, "rate_hz", 1000.0, 10.0, 100_000.0, "accelerometer sample rate, Hz")
        oversample = d.declare_int(self, "oversample", 4, 1, 64, "plant steps per sample (anti-alias filter)")
        self.block_hz = d.declare_float(self, "block_hz", 100.0, 1.0, 2000.0,
                                        "blocks per (simulated) second: the command hold and publish period")
        self.publish_clock = d.declare_bool(self, "publish_clock", False,
                                            "publish /clock (simulated time) instead of following the node clock")
        self.time_scale = d.declare_float(self, "time_scale", 1.0, 0.01, 1000.0,
                                          "with publish_clock: simulated seconds per real second")
        self.command_timeout_s = d.declare_float(self, "command_timeout_s", 0.5, 0.001, 600.0,
                                                 "no command for this long (simulated): shaker released, s")
        params_file = d.declare_str(self, "params_file", "", "model parameter file (YAML/JSON); empty: paper")
        faults = d.declare_str_list(self, "faults", "faults KIND=SEVERITY, e.g. dashpot_leak=0.9")
        noise = d.declare_float(self, "sensor.noise_std_mps2", 0.0, 0.0, 100.0,
                                "white noise per sample and axis, m/s^2 (standard deviation)")
        bias = d.declare_float_list(self, "sensor.bias_mps2", [0.0, 0.0, 0.0], "sensor bias per axis, m/s^2")
        range_g = d.declare_float(self, "sensor.range_g", 16.0, 0.1, 1000.0, "sensor full scale, g")
        resolution = d.declare_float(self, "sensor.resolution_mps2", 0.0, 0.0, 10.0, "sensor LSB, m/s^2")
        seed = d.declare_int(self, "seed", 0, 0, 2**31 - 1, "noise seed")
        depth = d.declare_int(self, "sensor_qos_depth", 200, 1, 100_000, "Imu publisher queue depth")

        params = load_params(params_file) if params_file else PantographParams()
        plant = apply_faults(params, [Fault.parse(f) for f in faults])
        if not plant.is_linear:
            raise PantomonError(
                f"faults {', '.join(str(f) for f in plant.faults)}: nonlinear faults (hinge_friction, "
                "head_free_play) are not simulated live (the nonlinear integrator needs the whole excitation "
                "up front); simulate them offline with `pantomon simulate`")
        if len(bias) != 3:
            raise ParameterError(f"sensor.bias_mps2 must have 3 values, got {len(bias)}")
        sensor = AccelerometerModel.with_noise_std(noise, self.rate_hz, bias_mps2=tuple(bias),
                                                   range_mps2=range_g * STANDARD_GRAVITY_MPS2,
                                                   resolution_mps2=resolution)
        self.config = SimulationConfig(rate_hz=self.rate_hz, duration_s=3600.0, oversample=oversample, seed=seed,
                                       frame_sensor=sensor, head_sensor=sensor)
        self.rig = RigSimulator(plant, self.config)
        self.accel_variance = float(np.max(sensor.noise_std(self.rate_hz)) ** 2)

        qos = rosutil.sensor_qos(depth)
        self.frame_pub = self.create_publisher(Imu, FRAME_ACCEL_TOPIC, qos)
        self.head_pub = self.create_publisher(Imu, HEAD_ACCEL_TOPIC, qos)
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", 10) if self.publish_clock else None
        self.create_subscription(Float64MultiArray, SHAKER_COMMAND_TOPIC, self._on_command, rosutil.COMMAND_QOS)

        self.command: ShakerCommand = SAFE_COMMAND
        self.command_time_ns: int | None = None
        self.timed_out = True
        self.invalid_commands = 0
        self.inputs_done = 0    # internal samples simulated
        self.samples_out = 0    # accelerometer samples published
        self.origin_ns: int | None = None
        self.wall0 = time.monotonic()
        if self.publish_clock:
            self.origin_ns = int(time.time()) * 1_000_000_000
            self._publish_clock()
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.timer = self.create_timer(1.0 / (self.block_hz * self.time_scale), self._on_tick, clock=steady)
        else:
            self.timer = self.create_timer(1.0 / self.block_hz, self._on_tick)
        self.log.info(
            f"ready: {self.rate_hz:g} Hz, faults: {', '.join(str(f) for f in plant.faults) or 'none'}, "
            + (f"publishing /clock at {self.time_scale:g}x real time" if self.publish_clock else "node clock"))

    # --- time ----------------------------------------------------------------------------------------
    def sim_now_ns(self) -> int:
        """Simulated time reached (the end of the last block)."""
        assert self.origin_ns is not None
        return self.origin_ns + round(self.inputs_done * 1e9 / (self.rate_hz * self.config.oversample))

    def _publish_clock(self) -> None:
        if self.clock_pub is not None:
            self.clock_pub.publish(ClockMsg(clock=to_time(self.sim_now_ns())))

    # --- commands ------------------------------------------------------------------------------------
    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            self.command = parse_command(list(msg.data))
        except ParameterError as exc:
            self.invalid_commands += 1
            self.log.warning(f"ignored shaker command ({self.invalid_commands} so far): {exc}")
            return
        self.command_time_ns = self.sim_now_ns() if self.origin_ns is not None else None
        if self.timed_out:
            self.log.info("receiving shaker commands")
        self.timed_out = False

    def _current_command(self) -> ShakerCommand:
        if self.timed_out:
            return SAFE_COMMAND
        if self.command_time_ns is not None and \
                self.sim_now_ns() - self.command_time_ns > self.command_timeout_s * 1e9:
            self.timed_out = True
            self.log.warning(f"no shaker command for {self.command_timeout_s:g} s: shaker released")
            return SAFE_COMMAND
        return self.command

    # --- the simulation ------------------------------------------------------------------------------
    def _target_inputs(self) -> int:
        internal_hz = self.rate_hz * self.config.oversample
        if self.publish_clock:
            elapsed = (time.monotonic() - self.wall0) * self.time_scale
        else:
            now = self.get_clock().now().nanoseconds
            if self.origin_ns is None:
                self.origin_ns = now
                if self.command_time_ns is None and not self.timed_out:
                    self.command_time_ns = now
            elapsed = (now - self.origin_ns) * 1e-9
        target = math.floor(elapsed * internal_hz)
        cap = self.inputs_done + max(1, round(internal_hz / self.block_hz * 10))  # no catch-up storms
        return min(target, cap)

    def _on_tick(self) -> None:
        n = self._target_inputs() - self.inputs_done
        if n <= 0:
            return
        cmd = self._current_command()
        modes = np.full(n, int(cmd.mode), np.int8)
        inputs = np.tile([cmd.position_m, cmd.velocity_mps, cmd.force_n], (n, 1))
        _, _, frame, head = self.rig.advance(modes, inputs)
        self.inputs_done += n
        self._publish_samples(frame, head)
        self._publish_clock()

    def _publish_samples(self, frame: np.ndarray, head: np.ndarray) -> None:
        assert self.origin_ns is not None
        period_ns = 1e9 / self.rate_hz
        var = self.accel_variance
        cov = [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, var]
        for k in range(frame.shape[0]):
            stamp = to_time(self.origin_ns + round((self.samples_out + k) * period_ns))
            for pub, frame_id, row in ((self.frame_pub, FRAME_ACCEL_FRAME_ID, frame[k]),
                                       (self.head_pub, HEAD_ACCEL_FRAME_ID, head[k])):
                msg = Imu()
                msg.header.stamp = stamp
                msg.header.frame_id = frame_id
                msg.orientation_covariance = _UNKNOWN_COVARIANCE
                msg.angular_velocity_covariance = _UNKNOWN_COVARIANCE
                msg.linear_acceleration.x = float(row[0])
                msg.linear_acceleration.y = float(row[1])
                msg.linear_acceleration.z = float(row[2])
                msg.linear_acceleration_covariance = cov
                pub.publish(msg)
        self.samples_out += frame.shape[0]


def main(args: Sequence[str] | None = None) -> int:
    ros_args = rosutil.parse_cli(args, "plant_sim", "pantomon simulated plant node: the 2-DOF pantograph on the "
                                 "shaker, publishing the two accelerometers as sensor_msgs/Imu.")
    rclpy.init(args=ros_args)
    node: PlantSim | None = None
    code = rosutil.EXIT_OK
    try:
        node = PlantSim()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (PantomonError, ValueError, ParameterException) as exc:
        print(f"plant_sim: error: {exc}", file=sys.stderr)
        code = rosutil.EXIT_ERROR
    except Exception:
        if rclpy.ok():  # type: ignore[attr-defined]
            raise  # a real failure; otherwise a signal shut the context down mid-callback
    finally:
        if node is not None:
            node.destroy_node()  # type: ignore[no-untyped-call]
        rclpy.try_shutdown()  # type: ignore[attr-defined]
    return code


if __name__ == "__main__":
    sys.exit(main())
