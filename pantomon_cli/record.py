"""``pantomon record``: record the rig's topics into a rosbag2 bag (or one bag per test).

The recorder node (:class:`pantomon_ros.recorder_node.RecorderNode`: raw subscriptions of a helper node no executor
spins) queues each message's serialised bytes; every ``POLL_S`` the loop takes all that wait, in the order
received, and ``pantomon_core.io.recorder.Recorder`` writes them as they came (rosbags; metadata version 9, mcap
with zstd chunk compression by default). SIGINT (Ctrl-C) and SIGTERM only set a flag: the loop ends, the messages
already delivered are taken, and every bag is closed properly (readable, holding every message received). It says
``receiving TOPIC`` at a topic's first message and ``connected to TOPIC (N publishers)`` when the number of
publishers matched on a topic changes.
"""

from __future__ import annotations

import argparse
import os
import signal
import time
from pathlib import Path
from types import FrameType
from typing import Any

from pantomon_cli import options
from pantomon_core.errors import EXIT_OK
from pantomon_core.io.recorder import DEFAULT_LINGER_S, RECORDED_TOPICS

POLL_S = 0.01
"""How often the waiting messages are taken (s); the subscriptions' queues hold what arrives between."""
PUBLISHERS_CHECK_S = 0.25
"""How often the matched publishers are counted (a ``connected to TOPIC (N publishers)`` line when it changes)."""
DISCOVERY_S = 3.0
"""``--reliability auto`` waits this long (s) for the accelerometers' publishers, to ask for what they offer."""
FINAL_DRAIN_S = 1.0
"""After the stop, what the middleware has already delivered is taken for at most this long (s)."""


def _default_out() -> str:
    return time.strftime("pantomon_%Y%m%d-%H%M%S")


def cmd_record(args: argparse.Namespace) -> int:
    options.require_ros("record")
    from pantomon_ros.graph.dds import fastdds_env

    # read when this process's DDS participant is made: pantomon's Fast DDS profile (a deep shared-memory port
    # queue, so that a burst of samples waits for the recorder instead of being dropped), unless one is configured
    os.environ.update(fastdds_env(dict(os.environ), os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"))
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from pantomon_core.io.cdr import IMU_TYPE
    from pantomon_core.io.recorder import Recorder
    from pantomon_ros.recorder_node import RecorderNode

    out = Path(args.out or _default_out())
    stop: dict[str, int | None] = {"signal": None}

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        stop["signal"] = signum

    def on_event(event: dict[str, Any]) -> None:
        print(f"test {event.get('test_id')}: {event.get('event')}", flush=True)

    recorder = Recorder(out, args.storage, split_per_test=args.split_per_test, linger_s=args.linger,
                        on_event=on_event)
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    context = rclpy.Context()  # type: ignore[attr-defined]
    node: RecorderNode | None = None
    executor = None
    try:
        rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
        reliable = args.reliability == "reliable"
        if args.reliability == "auto":
            reliable = _accelerometers_reliable(rclpy, context, [t.topic for t in RECORDED_TOPICS
                                                                 if t.msgtype == IMU_TYPE])
        node = RecorderNode(recorder, "imu", bool(args.use_sim_time), context=context,
                            on_topic=lambda topic: print(f"receiving {topic}", flush=True), accel_reliable=reliable)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)  # /clock (use_sim_time) and the parameter services
        where = f"one bag per test under {out}/" if args.split_per_test else str(out)
        print(f"recording {len(RECORDED_TOPICS)} topics to {where} ({args.storage}); Ctrl-C to stop", flush=True)
        deadline = time.monotonic() + args.duration if args.duration else None
        next_check = 0.0
        while stop["signal"] is None and (deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=POLL_S)
            node.drain()
            if time.monotonic() >= next_check:
                next_check = time.monotonic() + PUBLISHERS_CHECK_S
                # a test started before the exciter's events are matched would be heard late: say when they are
                for topic, n in node.publisher_changes():
                    print(f"connected to {topic} ({n} publisher{'s' if n != 1 else ''})", flush=True)
        drain_end = time.monotonic() + FINAL_DRAIN_S
        while time.monotonic() < drain_end:
            time.sleep(POLL_S)
            if node.drain() == 0:
                break
    finally:
        bags = recorder.close()
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)  # type: ignore[attr-defined]
        for s, handler in previous.items():
            signal.signal(s, handler)
    received = sum(recorder.received.values())
    why = f"signal {signal.Signals(stop['signal']).name}" if stop["signal"] is not None else "--duration"
    print(f"stopped ({why}): received {received} messages", flush=True)
    for bag in bags:
        per_topic = ", ".join(f"{t} {n}" for t, n in sorted(bag.counts.items())) or "no messages"
        print(f"wrote {bag.path}: {bag.total} messages ({per_topic})", flush=True)
    if args.split_per_test:
        print(f"{len(bags)} test bag(s); {recorder.dropped} message(s) outside any test not recorded", flush=True)
    for note in recorder.notes():
        print(f"note: {note}", flush=True)
    return EXIT_OK


def _accelerometers_reliable(rclpy: Any, context: Any, topics: list[str]) -> bool:
    """``--reliability auto``: reliable when every accelerometer publisher seen within ``DISCOVERY_S`` offers it."""
    from rclpy.executors import SingleThreadedExecutor

    from pantomon_ros.recorder_node import offered_reliable

    probe = rclpy.create_node("pantomon_record_probe", context=context, start_parameter_services=False)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    try:
        offered = offered_reliable(probe, topics, DISCOVERY_S, lambda t: executor.spin_once(timeout_sec=t))
    finally:
        executor.shutdown()
        probe.destroy_node()
    if offered is None:
        print(f"no accelerometer publisher within {DISCOVERY_S:g} s: best-effort subscriptions (they match any "
              "publisher; --reliability reliable for a rig that offers it)", flush=True)
        return False
    print(f"accelerometers: {'reliable' if offered else 'best-effort'} subscriptions (what their publishers offer)",
          flush=True)
    return offered


def add_parser(sub: argparse._SubParsersAction, help: str) -> None:  # type: ignore[type-arg]
    topics = ", ".join(t.topic for t in RECORDED_TOPICS)
    p = sub.add_parser(
        "record", help=help,
        description=f"Record {topics} (sensor-data QoS for the accelerometers, transient-local for the test "
                    "events, phase and verdict) into a rosbag2 bag (metadata version 9; mcap with zstd chunk "
                    "compression, or sqlite3) readable by `ros2 bag`, Foxglove and PlotJuggler. Messages are "
                    "written as received (raw subscriptions, no deserialisation), stamped with the receive "
                    "time. Ctrl-C or SIGTERM closes the bag properly. The ROS domain is the environment's "
                    "(ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE).")
    p.add_argument("--out", metavar="DIR", type=options.output_dir(create_parents=True),
                   help="the bag directory to create (default pantomon_YYYYmmdd-HHMMSS); with --split-per-test "
                        "the directory receiving one bag per test")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="bag storage (default mcap)")
    p.add_argument("--split-per-test", action="store_true",
                   help="one bag per test, named after its test id, cut by the test events (start .. end or "
                        "abort, then until the final verdict or --linger s); messages outside tests are not "
                        "recorded")
    p.add_argument("--linger", type=options.number(0), default=DEFAULT_LINGER_S, metavar="S",
                   help=f"with --split-per-test: how long after a test's end its bag waits for the final verdict "
                        f"(default {DEFAULT_LINGER_S:g} s)")
    p.add_argument("--duration", type=options.number(0, above=True), default=None, metavar="S",
                   help="stop by itself after S seconds (wall clock); default: until Ctrl-C or SIGTERM")
    p.add_argument("--reliability", choices=("auto", "reliable", "best-effort"), default="auto",
                   help="the accelerometer subscriptions: reliable (nothing the middleware dropped is lost, e.g. "
                        "with the simulated plant), best-effort (matches any driver), or auto (default: what "
                        f"every accelerometer publisher found within {DISCOVERY_S:g} s offers; best effort if "
                        "none is found)")
    p.add_argument("--use-sim-time", action="store_true",
                   help="stamp messages with /clock (simulated rig) instead of the system clock")
    p.set_defaults(func=cmd_record)


