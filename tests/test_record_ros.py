"""`pantomon record` against the live graph: plant_sim, exciter, phase_space and health_judge in their own
processes, the recorder in another, all on a domain of their own kept on this host.

Every wait is a condition polled against a monotonic deadline; every process started is ended by signalling
its process group (start_new_session) in ``finally``.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from rosbags.rosbag2 import Reader  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from pantomon_core.analysis import analyse_signals  # noqa: E402
from pantomon_core.bag_analysis import analyse_bag  # noqa: E402
from pantomon_core.bagio import read_bag, typestore  # noqa: E402
from pantomon_core.topics import (  # noqa: E402
    DIAGNOSTICS_TOPIC,
    FRAME_ACCEL_TOPIC,
    HEAD_ACCEL_TOPIC,
    PHASE_TOPIC,
    SHAKER_COMMAND_TOPIC,
    TEST_EVENTS_TOPIC,
    VERDICT_TOPIC,
)

pytestmark = pytest.mark.ros

DISCOVERY_S = 25.0
RATE_HZ = 200.0


def _domain_id(offset: int) -> int:
    return 201 + (os.getpid() % 8) * 4 + offset  # 201..232, four per run, apart from test_ros_graph's


def _env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env


class Proc:
    """A child process in its own session, its output collected by a thread (so it can be waited on)."""

    def __init__(self, cmd: list[str], domain: int) -> None:
        self.popen = subprocess.Popen(cmd, env=_env(domain), start_new_session=True, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        assert self.popen.stdout is not None
        for line in self.popen.stdout:
            self.lines.append(line.rstrip("\n"))

    @property
    def output(self) -> str:
        return "\n".join(self.lines)

    def signal(self, sig: int) -> None:
        if self.popen.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.popen.pid, sig)

    def wait(self, timeout_s: float) -> int | None:
        try:
            return self.popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def stop(self) -> None:
        self.signal(signal.SIGINT)
        if self.wait(5.0) is None:
            self.signal(signal.SIGKILL)
            self.wait(5.0)
        self._thread.join(timeout=5.0)


def _node(module: str, domain: int, *ros_args: str) -> Proc:
    return Proc([sys.executable, "-m", f"pantomon_ros.{module}", "--ros-args", *ros_args], domain)


def _record(domain: int, *args: str) -> Proc:
    return Proc([sys.executable, "-m", "pantomon_ros.cli", "record", *args], domain)


def _wait(condition: Callable[[], bool], timeout_s: float, what: str, procs: list[Proc]) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            dump = "\n".join(f"--- {p.popen.args} ---\n{p.output}" for p in procs)
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}\n{dump}")
        time.sleep(0.05)


@contextlib.contextmanager
def _graph(domain: int, *, with_exciter: bool = True) -> Iterator[list[Proc]]:
    procs: list[Proc] = []
    try:
        # the simulated rig at twice real time on /clock, with a little accelerometer noise
        procs.append(_node("plant_sim", domain, "-p", "publish_clock:=true", "-p", "time_scale:=2.0",
                           "-p", f"rate_hz:={RATE_HZ}", "-p", "sensor.noise_std_mps2:=0.005", "-p", "seed:=7"))
        if with_exciter:
            sim = ["-p", "use_sim_time:=true"]
            procs.append(_node("exciter", domain, *sim, "-p", "excitation.approach_s:=1.0",
                               "-p", "excitation.hold_s:=2.0", "-p", "duration_s:=20.0"))
            procs.append(_node("phase_space", domain, *sim, "-p", "auto_detect:=false"))
            procs.append(_node("health_judge", domain, *sim, "-p", "auto_detect:=false"))
        yield procs
    finally:
        for p in procs:
            p.signal(signal.SIGINT)
        for p in procs:
            p.stop()


def _call_start(domain: int, timeout_s: float) -> str:
    """Call /exciter/start until it accepts (the exciter must first hear the accelerometers); the test id."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("record_test_client", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        client = node.create_client(Trigger, "/exciter/start")
        deadline = time.monotonic() + timeout_s
        while True:
            if time.monotonic() > deadline:
                raise AssertionError("the exciter did not accept a start")
            if not client.service_is_ready():
                executor.spin_once(timeout_sec=0.1)
                continue
            future = client.call_async(Trigger.Request())
            while not future.done() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.1)
            resp = future.result()
            if resp is not None and resp.success:
                return str(resp.message.split()[-1])
            end = time.monotonic() + 0.3
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def _reported(out: str) -> tuple[int, dict[str, dict[str, int]]]:
    """The recorder's closing lines: messages received, and per bag the messages written per topic."""
    m = re.search(r"received (\d+) messages", out)
    assert m, out
    bags = {}
    for path, body in re.findall(r"wrote (\S+): \d+ messages \((.*)\)", out):
        bags[path] = {t: int(n) for t, n in re.findall(r"(/\S+) (\d+)", body)}
    return int(m.group(1)), bags


def _bag_counts(path: Path) -> dict[str, int]:
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    return {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}


def test_record_then_analyse_a_live_test_one_bag_per_test(tmp_path: Path) -> None:
    domain = _domain_id(0)
    out = tmp_path / "tests"
    with _graph(domain) as procs:
        rec = _record(domain, "--out", str(out), "--split-per-test", "--use-sim-time", "--linger", "600")
        procs.append(rec)
        _wait(lambda: "recording 7 topics" in rec.output, DISCOVERY_S, "the recorder", procs)
        # on a loaded host the exciter's watchdog may abort a test (accelerometers late): start another
        for _attempt in range(3):
            test_id = _call_start(domain, DISCOVERY_S)
            _wait(lambda tid=test_id: f"test {tid}: end" in rec.output or f"test {tid}: abort" in rec.output,
                  60.0, "the end of the test", procs)
            if f"test {test_id}: end" in rec.output:
                break
        else:
            raise AssertionError(f"every test aborted\n{procs[1].output}")
        # the bag of the test closes with the judge's final verdict (or, failing that, at the stop)
        judge = procs[3]
        deadline = time.monotonic() + 90.0
        while not (out / test_id / "metadata.yaml").exists() and time.monotonic() < deadline \
                and judge.popen.poll() is None:
            time.sleep(0.1)
        closed_by_verdict = (out / test_id / "metadata.yaml").exists()
        judge_crashed = judge.popen.poll() is not None
        rec.signal(signal.SIGINT)
        assert rec.wait(15.0) == 0, rec.output
    received, bags = _reported(rec.output)
    bag = out / test_id
    assert str(bag) in bags, rec.output  # (with the bags of aborted attempts, if any)
    counts = _bag_counts(bag)
    assert counts == bags[str(bag)]
    assert {FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC, SHAKER_COMMAND_TOPIC, TEST_EVENTS_TOPIC} <= set(counts)
    assert set(counts) <= {FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC, SHAKER_COMMAND_TOPIC, TEST_EVENTS_TOPIC, PHASE_TOPIC,
                           VERDICT_TOPIC, DIAGNOSTICS_TOPIC}
    contents = read_bag(bag, [FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC])
    assert [e["event"] for e in contents.events if e["test_id"] == test_id] == ["start", "release", "end"]
    # 1 s approach + 2 s hold + 20 s test at 200 Hz, without a sample lost
    for topic in (FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC):
        dt = np.diff(contents.imu[topic].stamps_s)
        assert contents.imu[topic].stamps_s.shape[0] >= 20 * RATE_HZ
        np.testing.assert_allclose(dt, 1 / RATE_HZ, atol=1e-6)
    # judged offline, the whole recording and the test from its hold on (release found in the data): each
    # gives a verdict with its reason. (Which verdict depends on the live graph's timing: on a loaded host
    # the exciter's commands reach the plant late and in bursts, so the approach jerks the frame and the
    # plant releases up to a few tenths of a second after the release event's stamp.)
    result = analyse_bag(bag)
    assert result.verdict in ("HEALTHY", "FAULTY", "UNKNOWN") and result.reason
    release = next(e["stamp_s"] for e in contents.events if e["test_id"] == test_id and e["event"] == "release")
    f, h = contents.imu[FRAME_ACCEL_TOPIC], contents.imu[HEAD_ACCEL_TOPIC]
    # the two topics' streams start and stop a few samples apart (the bag opens and closes between them):
    # paired by stamp, they cover the overlap without a hole
    stamps, fi, hi = np.intersect1d(f.stamps_s, h.stamps_s, return_indices=True)
    assert stamps[0] == max(f.stamps_s[0], h.stamps_s[0]) and stamps[-1] == min(f.stamps_s[-1], h.stamps_s[-1])
    np.testing.assert_allclose(np.diff(stamps), 1 / RATE_HZ, atol=1e-6)
    keep = stamps >= release - 1.5
    t0 = stamps[keep][0]
    judged = analyse_signals(stamps[keep] - t0, f.linear_acceleration[fi[keep], 2],
                             h.linear_acceleration[hi[keep], 2], early=False)
    assert judged.verdict in ("HEALTHY", "FAULTY", "UNKNOWN") and judged.reason
    assert judged.reconstruction is not None  # a release test was recorded: it reconstructs
    assert 0.0 <= judged.reconstruction.release_time_s - (release - t0) < 1.0
    print(f"offline: whole bag {result.verdict} ({result.reason}); from the hold {judged.verdict} "
          f"({judged.reason}); release {judged.reconstruction.release_time_s - (release - t0):.3f} s after the event")
    # the judge's own verdict for the test is in the bag
    store = typestore()
    verdicts = []
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == VERDICT_TOPIC]
        for _, _, raw in reader.messages(connections=conns):
            verdicts.append(json.loads(store.deserialize_cdr(raw, "std_msgs/msg/String").data))
    # a working judge's final verdict closed the bag, and is in it
    assert closed_by_verdict or judge_crashed, judge.output
    if closed_by_verdict:
        assert any(v["test_id"] == test_id and v["status"] == "final" for v in verdicts)
    assert received >= sum(counts.values())


@pytest.mark.parametrize(("storage", "sig"), [("mcap", signal.SIGINT), ("sqlite3", signal.SIGTERM)])
def test_a_signal_leaves_a_readable_bag_with_every_message_received(tmp_path: Path, storage: str, sig: int) -> None:
    domain = _domain_id(1 if storage == "mcap" else 2)
    out = tmp_path / "bag"
    with _graph(domain, with_exciter=False) as procs:
        rec = _record(domain, "--out", str(out), "--storage", storage)
        procs.append(rec)
        _wait(lambda: "recording 7 topics" in rec.output, DISCOVERY_S, "the recorder", procs)
        time.sleep(4.0)  # discovery, then a few seconds of samples
        rec.signal(sig)
        code = rec.wait(15.0)
    assert code == 0, rec.output
    received, bags = _reported(rec.output)
    counts = _bag_counts(out)
    assert counts == bags[str(out)]
    assert sum(counts.values()) == received  # every message received is in the bag
    assert counts[FRAME_ACCEL_TOPIC] > 100 and counts[HEAD_ACCEL_TOPIC] > 100
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == storage
    # rosbags reads every message back, and the accelerometer stream has no hole
    with Reader(out) as reader:
        n = sum(1 for _ in reader.messages())
    assert n == received
    contents = read_bag(out, [FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC])
    for topic in (FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC):
        s = contents.imu[topic]
        assert s.stamps_s.shape[0] == counts[topic]
        np.testing.assert_allclose(np.diff(s.stamps_s), 1 / RATE_HZ, atol=1e-6)
        np.testing.assert_allclose(s.linear_acceleration[:, 2], 9.80665, atol=0.05)  # at rest
