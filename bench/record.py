"""`pantomon record` beside the live rig: does the recorder keep every sample the plant published?

The simulated rig as `ros2 launch pantomon_ros rig.launch.py` starts it (the plant's /clock at real time, the
nodes on sensor_msgs/Imu per sample, 1 kHz by default), and `pantomon record --split-per-test` as a user runs it, a
process of its own (its default `--reliability auto`). Ten release tests run one after the other; then the recorder
gets SIGINT (Ctrl-C). Every test's bag is read back: the plant publishes one sample per period on each
accelerometer, so between the test's start and end events the bag must hold every sample of that grid, with no gap.
The plant's own count of samples published while the tests ran (its /diagnostics) is printed beside the bags'.

    .venv/bin/python bench/record.py                 # ten tests at 1 kHz
    .venv/bin/python bench/record.py --tests 3 --load 1
    .venv/bin/python bench/record.py --quick         # one 3 s test: that it runs, not its figures

Target: no sample missing in any test.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from progress import Ticker, expect

REPO = Path(__file__).resolve().parent.parent
NODES = ("plant_sim", "exciter", "phase_space", "health_judge")
if TYPE_CHECKING:
    from pantomon_ros.graph.client import RigClient

START_S = 25.0
"""About the time the graph and the recorder take to start, and the recorder to close its bags, s."""
TEST_MARGIN_S = 3.0
"""About the time a test takes beyond its approach, hold and response (its start, the verdict), s."""


def _busy() -> None:  # pragma: no cover - runs in the competing processes
    while True:
        pass


def _published(client: RigClient) -> int:
    sts = client.statuses("plant_sim:")
    return int({kv.key: kv.value for kv in sts[-1].values}.get("samples_published", "0")) if sts else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tests", type=int, default=10)
    ap.add_argument("--rate", type=float, default=1000.0, help="accelerometer rate, Hz (default 1000)")
    ap.add_argument("--duration", type=float, default=8.0, help="response recorded after each release, s")
    ap.add_argument("--load", type=int, default=0, help="competing CPU-bound processes")
    ap.add_argument("--quick", action="store_true", help="one 3 s test: that it runs, not its figures")
    args = ap.parse_args()
    if args.quick:
        args.tests, args.duration = 1, 3.0
    per_test = 2.0 + 1.0 + args.duration + TEST_MARGIN_S
    expected = START_S + args.tests * per_test
    expect("bench/record.py", expected, f"{args.tests} test(s) of {args.duration:g} s at {args.rate:g} Hz recorded "
           "in real time")

    from pantomon_core.io.bag import read_bag
    from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC
    from pantomon_ros.graph.client import RigClient
    from pantomon_ros.graph.processes import Rig, RigConfig

    busy = [multiprocessing.Process(target=_busy, daemon=True) for _ in range(args.load)]
    for p in busy:
        p.start()
    tmp = Path(tempfile.mkdtemp(prefix="pantomon_bench_record_"))
    config = RigConfig(rate_hz=args.rate, time_scale=1.0, stream="imu", approach_s=2.0, hold_s=1.0,
                       duration_s=args.duration)
    rig = Rig(config, log_dir=tmp / "logs")
    client = None
    recorder = None
    try:
        rig.start_all()
        client = RigClient(rig.domain_id, keep_commands=False)
        client.wait_ready(NODES, timeout_s=60.0)
        recorder = subprocess.Popen([sys.executable, "-m", "pantomon_cli", "record", "--split-per-test",
                                     "--out", str(tmp / "bags"), "--linger", "5"],
                                    env=rig.env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    text=True)
        lines: list[str] = []
        output = recorder.stdout
        assert output is not None
        reader = threading.Thread(target=lambda: lines.extend(iter(output.readline, "")), daemon=True)
        reader.start()
        started = time.monotonic()
        client.wait_for(lambda: sum(1 for line in lines if line.startswith("connected to /pantograph/accel")) >= 2,
                        60.0, "the recorder to connect to both accelerometers")
        print(f"recorder connected to both accelerometers {time.monotonic() - started:.1f} s after its start")
        published0 = _published(client)
        tests: list[str] = []
        ticker = Ticker("tests recorded", args.tests * per_test)
        for _ in range(args.tests):
            test_id = client.start_test()
            ended = partial(_ended, client, test_id)
            client.wait_for(ticker.watching(ended, f"{len(tests)} of {args.tests} done"), args.duration + 60.0,
                            f"the end of {test_id}")
            client.wait_verdict(test_id, 120.0)
            tests.append(test_id)
        client.spin_for(6.0)
        published1 = _published(client)
        recorder.send_signal(signal.SIGINT)
        recorder.wait(timeout=60)
        reader.join(timeout=5)
        print("".join(line for line in lines if line.startswith(("accelerometers", "no accelerometer"))).strip())
        period = 1.0 / args.rate
        total_missing, total_expected = 0, 0
        print(f"{'test':28} {'topic':26} {'samples':>8} {'expected':>8} {'missing':>7} {'gaps':>4}")
        for test_id in tests:
            bag = next((tmp / "bags").glob(f"{test_id}*"), None)
            if bag is None:
                print(f"{test_id:28} no bag written")
                total_missing += 1
                continue
            contents = read_bag(bag, [FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC])
            ev = {e["event"]: float(e["stamp_s"]) for e in contents.events if e.get("test_id") == test_id}
            for topic in (FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC):
                stamps = contents.imu[topic].stamps_s
                inside = stamps[(stamps >= ev["start"]) & (stamps <= ev["end"])]
                grid = np.diff(np.concatenate([[ev["start"]], inside, [ev["end"]]])) / period
                expected = len(inside) + int(np.sum(np.maximum(np.round(grid) - 1, 0)))
                gaps = int(np.count_nonzero(grid[1:-1] > 1.5))
                missing = expected - len(inside)
                total_missing += missing
                total_expected += expected
                print(f"{test_id:28} {topic:26} {len(inside):8d} {expected:8d} {missing:7d} {gaps:4d}")
        span_s = (published1 - published0) / args.rate
        print(f"the plant published {published1 - published0} samples per accelerometer while the tests ran (its "
              f"diagnostics: {span_s:.1f} s of its clock); {total_expected // 2} per accelerometer were due inside "
              f"the tests' windows and {(total_expected - total_missing) // 2} of them are in the bags")
        load = os.getloadavg()
        print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; competing processes: {args.load}")
        print(f"target: no sample missing in any test: {'met' if total_missing == 0 else 'NOT met'} "
              f"({total_missing} missing)")
        return 0 if total_missing == 0 else 1
    finally:
        if recorder is not None and recorder.poll() is None:
            recorder.kill()
        if client is not None:
            client.close()
        rig.close()
        for p in busy:
            p.terminate()


def _ended(client: RigClient, test_id: str) -> set[str]:
    return {"end", "abort"} & set(client.events_of(test_id))


if __name__ == "__main__":
    sys.exit(main())
