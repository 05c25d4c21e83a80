"""``pantomon record``: record the rig's topics into a rosbag2 bag (or one bag per test).

rclpy raw subscriptions (of a helper node no executor spins) queue each message's serialised bytes; every
``POLL_S`` the loop takes all that wait, in the order received, and ``pantomon_core.io.recorder.Recorder``
writes them as they came (rosbags; metadata version 9, mcap with zstd chunk compression by default). SIGINT
(Ctrl-C) and SIGTERM only set a flag: the loop ends, the messages already delivered are taken, and every bag
is closed properly (readable, holding every message received). It says ``receiving TOPIC`` at a topic's first
message and ``connected to TOPIC (N publishers)`` when the number of publishers matched on a topic changes.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path
from types import FrameType
from typing import Any

from pantomon_core.errors import PantomonError
from pantomon_core.io.recorder import DEFAULT_LINGER_S, RECORDED_TOPICS

EXIT_OK = 0
POLL_S = 0.01
"""How often the waiting messages are taken (s); the subscriptions' queues hold what arrives between."""
PUBLISHERS_CHECK_S = 0.25
"""How often the matched publishers are counted (a ``connected to TOPIC (N publishers)`` line when it changes)."""

_MESSAGE_CLASSES = {
    "sensor_msgs/msg/Imu": ("sensor_msgs.msg", "Imu"),
    "std_msgs/msg/Float64MultiArray": ("std_msgs.msg", "Float64MultiArray"),
    "std_msgs/msg/String": ("std_msgs.msg", "String"),
    "diagnostic_msgs/msg/DiagnosticArray": ("diagnostic_msgs.msg", "DiagnosticArray"),
}


def _message_class(msgtype: str) -> Any:
    import importlib

    module, name = _MESSAGE_CLASSES[msgtype]
    return getattr(importlib.import_module(module), name)


def _default_out() -> str:
    return time.strftime("pantomon_%Y%m%d-%H%M%S")


def cmd_record(args: argparse.Namespace) -> int:
    try:
        import rclpy
    except ImportError as exc:
        raise PantomonError(f"pantomon record needs rclpy (the `ros` extra or a sourced ROS 2 Jazzy): {exc}") \
            from None
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions

    from pantomon_core.io.recorder import Recorder

    out = Path(args.out or _default_out())
    stop = {"signal": None}

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        stop["signal"] = signum  # type: ignore[assignment]

    def on_event(event: dict[str, Any]) -> None:
        print(f"test {event.get('test_id')}: {event.get('event')}", flush=True)

    recorder = Recorder(out, args.storage, split_per_test=args.split_per_test, linger_s=args.linger,
                        on_event=on_event)
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    context = rclpy.Context()  # type: ignore[attr-defined]
    node = None
    helper = None
    executor = None
    try:
        rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("pantomon_record", context=context,
                                 parameter_overrides=[Parameter("use_sim_time", Parameter.Type.BOOL,  # type: ignore[no-untyped-call]
                                                                bool(args.use_sim_time))])
        clock = node.get_clock()
        # the subscriptions belong to a helper node that no executor spins: the loop below takes every waiting
        # message of every topic in one go (a Python callback per message would cost most of a core at 1 kHz),
        # and writes them in the order they were received
        helper = rclpy.create_node("_pantomon_record_inputs", context=context, start_parameter_services=False,
                                   enable_rosout=False)
        subs = []
        for spec in RECORDED_TOPICS:
            qos = QoSProfile(  # type: ignore[no-untyped-call]
                depth=spec.depth, history=HistoryPolicy.KEEP_LAST,
                reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local else DurabilityPolicy.VOLATILE)
            cls = _message_class(spec.msgtype)
            sub = helper.create_subscription(cls, spec.topic, lambda _m: None, qos, raw=True)
            subs.append((sub, cls, spec.topic, spec.msgtype))
        sim_time = bool(args.use_sim_time)
        seen: set[str] = set()

        def drain() -> int:
            """Write every message waiting; how many."""
            taken: list[tuple[int, int, str, str, bytes]] = []
            now_ns = int(clock.now().nanoseconds)
            for k, (sub, cls, topic, msgtype) in enumerate(subs):
                with sub.handle:
                    while (got := sub.handle.take_message(cls, True)) is not None:
                        data, info = got
                        received = int(info.get("received_timestamp", 0)) if isinstance(info, dict) else 0
                        taken.append((received or now_ns, k, topic, msgtype, bytes(data)))
            taken.sort(key=lambda x: (x[0], x[1]))
            for received, _, topic, msgtype, data in taken:
                if topic not in seen:
                    seen.add(topic)
                    print(f"receiving {topic}", flush=True)
                recorder.write(topic, msgtype, now_ns if sim_time else received, data)
            return len(taken)

        publishers = [0] * len(subs)
        next_check = 0.0

        def check_publishers() -> None:
            """Say when a topic's publishers are matched (a test started before the exciter's events are would
            be heard late: its first samples would be outside its bag)."""
            for k, (sub, _, topic, _) in enumerate(subs):
                n = sub.get_publisher_count()
                if n != publishers[k]:
                    publishers[k] = n
                    print(f"connected to {topic} ({n} publisher{'s' if n != 1 else ''})", flush=True)

        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)  # /clock (use_sim_time) and the parameter services
        where = f"one bag per test under {out}/" if args.split_per_test else str(out)
        print(f"recording {len(RECORDED_TOPICS)} topics to {where} ({args.storage}); Ctrl-C to stop", flush=True)
        deadline = time.monotonic() + args.duration if args.duration else None
        while stop["signal"] is None and (deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=POLL_S)
            drain()
            if time.monotonic() >= next_check:
                next_check = time.monotonic() + PUBLISHERS_CHECK_S
                check_publishers()
        # take what the middleware has already delivered, then stop
        drain_end = time.monotonic() + 1.0
        while time.monotonic() < drain_end:
            time.sleep(POLL_S)
            if drain() == 0:
                break
    finally:
        bags = recorder.close()
        if executor is not None:
            executor.shutdown()
        for n in (helper, node):
            if n is not None:
                n.destroy_node()  # type: ignore[no-untyped-call]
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
    return EXIT_OK


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    topics = ", ".join(t.topic for t in RECORDED_TOPICS)
    p = sub.add_parser(
        "record", help="record the rig's topics into a rosbag2 bag (Ctrl-C or SIGTERM to stop)",
        description=f"Record {topics} (sensor-data QoS for the accelerometers, transient-local for the test "
                    "events, phase and verdict) into a rosbag2 bag (metadata version 9; mcap with zstd chunk "
                    "compression, or sqlite3) readable by `ros2 bag`, Foxglove and PlotJuggler. Messages are "
                    "written as received (raw subscriptions, no deserialisation), stamped with the receive "
                    "time. Ctrl-C or SIGTERM closes the bag properly. The ROS domain is the environment's "
                    "(ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE).")
    p.add_argument("--out", metavar="DIR",
                   help="the bag directory to create (default pantomon_YYYYmmdd-HHMMSS); with --split-per-test "
                        "the directory receiving one bag per test")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="bag storage (default mcap)")
    p.add_argument("--split-per-test", action="store_true",
                   help="one bag per test, named after its test id, cut by the test events (start .. end or "
                        "abort, then until the final verdict or --linger s); messages outside tests are not "
                        "recorded")
    p.add_argument("--linger", type=float, default=DEFAULT_LINGER_S, metavar="S",
                   help=f"with --split-per-test: how long after a test's end its bag waits for the final verdict "
                        f"(default {DEFAULT_LINGER_S:g} s)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop by itself after S seconds (wall clock); default: until Ctrl-C or SIGTERM")
    p.add_argument("--use-sim-time", action="store_true",
                   help="stamp messages with /clock (simulated rig) instead of the system clock")
    p.set_defaults(func=cmd_record)


if __name__ == "__main__":  # pragma: no cover
    from pantomon_cli.main import main

    sys.exit(main(["record", *sys.argv[1:]]))
