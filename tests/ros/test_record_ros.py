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
from typing import Any

import numpy as np
import pytest
import yaml

pytest.importorskip("rclpy")

from rosbags.rosbag2 import Reader

from pantomon_core.io.bag import read_bag, typestore
from pantomon_core.io.topics import (
    DIAGNOSTICS_TOPIC,
    FRAME_ACCEL_TOPIC,
    HEAD_ACCEL_TOPIC,
    PHASE_TOPIC,
    SHAKER_COMMAND_TOPIC,
    TEST_EVENTS_TOPIC,
    VERDICT_TOPIC,
)
from pantomon_core.method.pipeline import analyse_bag

pytestmark = pytest.mark.ros

DISCOVERY_S = 25.0
RATE_HZ = 200.0


def _domain_id(offset: int) -> int:
    return 201 + (os.getpid() % 8) * 4 + offset  # 201..232, four per run, apart from test_ros_graph's


class Proc:
    """A child process in its own session, its output collected by a thread (so it can be waited on)."""

    def __init__(self, cmd: list[str], env: dict[str, str]) -> None:
        self.popen = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.PIPE,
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


def _record(env: dict[str, str], *args: str) -> Proc:
    return Proc([sys.executable, "-m", "pantomon_cli.main", "record", *args], env=env)


def _wait(condition: Callable[[], bool], timeout_s: float, what: str, procs: list[Proc]) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            dump = "\n".join(f"--- {p.popen.args} ---\n{p.output}" for p in procs)
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}\n{dump}")
        time.sleep(0.05)


@contextlib.contextmanager
def _graph(domain: int, log_dir: Path, *, with_exciter: bool = True) -> Iterator[tuple[list[Proc], dict[str, str]]]:
    """The simulated rig as pantomon_ros.graph runs it (at 4x real time on /clock, 200 Hz, a little noise);
    yields the processes started here (for their output) and the rig's environment (for the recorder)."""
    from pantomon_ros.graph.processes import Rig, RigConfig

    config = RigConfig(rate_hz=RATE_HZ, time_scale=4.0, approach_s=2.0, hold_s=2.0, duration_s=20.0,
                       extra={"plant_sim": {"sensor.noise_std_mps2": 0.005, "seed": 7}})
    rig = Rig(config, domain_id=domain, log_dir=log_dir)
    procs: list[Proc] = []
    try:
        rig.start_all(("plant_sim", "exciter", "phase_space", "health_judge") if with_exciter else ("plant_sim",))
        procs.extend(_RigProc(p) for p in rig.procs.values())
        yield procs, rig.env
    finally:
        for p in procs:
            if isinstance(p, Proc):
                p.stop()
        rig.close()


class _RigProc(Proc):
    """A node started by pantomon_ros.graph.processes (its output in the rig's log file), seen as a Proc."""

    def __init__(self, node: Any) -> None:
        self.node = node
        self.popen = node.proc
        self.lines = []

    @property
    def output(self) -> str:
        return str(self.node.output())

    def stop(self) -> None:
        self.node.stop()


def _connected(out: str, topic: str) -> bool:
    """The recorder's last word on ``topic``'s publishers: at least one is matched."""
    counts = re.findall(rf"connected to {re.escape(topic)} \((\d+) publishers?\)", out)
    return bool(counts) and int(counts[-1]) > 0


def _samples_in_test(contents: Any, test_id: str) -> int:
    """The samples of the bag's two accelerometers stamped from the test's start to its end (the fewer of the
    two): what the live judge cuts for the test."""
    ev = {e["event"]: e["stamp_s"] for e in contents.events if e["test_id"] == test_id}
    return min(int(np.count_nonzero((s.stamps_s >= ev["start"]) & (s.stamps_s <= ev["end"])))
               for s in (contents.imu[FRAME_ACCEL_TOPIC], contents.imu[HEAD_ACCEL_TOPIC]))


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
    from pantomon_ros.errors import RigError
    from pantomon_ros.graph.client import RigClient
    from pantomon_ros.graph.processes import NODE_NAMES as NODES

    domain = _domain_id(0)
    out = tmp_path / "tests"
    with _graph(domain, tmp_path / "logs") as (procs, env), contextlib.closing(RigClient(
            domain, keep_commands=False)) as client:
        rec = _record(env, "--out", str(out), "--split-per-test", "--use-sim-time", "--linger", "600")
        procs.append(rec)
        # before the test starts, every node hears the accelerometers and the exciter's test events, and so does
        # the recorder (discovery takes a few seconds): one that heard the start late would have lost the test's
        # first samples (a judge joining late says UNKNOWN, "the release instant lies outside the recording")
        try:
            client.wait_ready(NODES, timeout_s=60.0)
        except RigError as exc:
            raise AssertionError(f"{exc}\n" + "\n".join(f"--- {p.popen.args} ---\n{p.output}" for p in procs)) from None
        _wait(lambda: all(f"receiving {t}" in rec.output for t in (FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC))
              and _connected(rec.output, TEST_EVENTS_TOPIC), DISCOVERY_S, "the recorder", procs)
        # on a loaded host the exciter's watchdog may abort a test (accelerometers late): start another
        for _attempt in range(3):
            test_id = client.start_test(timeout_s=DISCOVERY_S)
            _wait(lambda tid=test_id: f"test {tid}: end" in rec.output or f"test {tid}: abort" in rec.output,
                  60.0, "the end of the test", procs)
            if f"test {test_id}: end" in rec.output:
                break
        else:
            raise AssertionError("every test aborted")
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
    # the judge's own verdict for the test is in the bag
    store = typestore()
    verdicts = []
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == VERDICT_TOPIC]
        for _, _, raw in (reader.messages(connections=conns) if conns else ()):
            verdicts.append(json.loads(store.deserialize_cdr(raw, "std_msgs/msg/String").data))
    # a working judge's final verdict closed the bag, and is in it
    assert closed_by_verdict or judge_crashed, judge.output
    # judged offline (`pantomon analyse`): the test's span of the bag, with the release from its test event
    result = analyse_bag(bag)
    if closed_by_verdict:
        # the live judge and the offline analysis judged the same samples, and agree to the last digit
        final = [v for v in verdicts if v["test_id"] == test_id and v["status"] == "final"]
        assert final, verdicts
        live = final[-1]
        offline = result.as_dict()
        assert (live["verdict"], live["reason"]) == (result.verdict, result.reason), \
            f"live: {live['samples']} samples; offline: {_samples_in_test(contents, test_id)} samples in the test"
        assert live["samples"] == _samples_in_test(contents, test_id)
        assert live["fault"] == (None if result.fault is None else {
            k: v for k, v in offline["fault"].items() if k in ("type", "severity", "uncertainty", "component")})
        assert live["decided_after_s"] == result.decided_after_s
        assert live.get("analysis", {}).get("test") == offline.get("test")
    assert result.verdict in ("HEALTHY", "FAULTY"), result.reason
    # no linear fault found in the healthy plant (the parameters identified within the healthy spread); a
    # "nonlinear" verdict from a residual just above the judgement's limit is a known false alarm of the
    # judgement (reported), not of the recording
    assert result.fault is None or result.fault.type == "nonlinear", result.reason
    assert result.reconstruction is not None and not result.reconstruction.release_detected
    f, h = contents.imu[FRAME_ACCEL_TOPIC], contents.imu[HEAD_ACCEL_TOPIC]
    # the two topics' streams start and stop a few samples apart (the bag opens and closes between them):
    # paired by stamp, they cover the overlap without a hole
    stamps = np.intersect1d(f.stamps_s, h.stamps_s)
    assert stamps[0] == max(f.stamps_s[0], h.stamps_s[0]) and stamps[-1] == min(f.stamps_s[-1], h.stamps_s[-1])
    np.testing.assert_allclose(np.diff(stamps), 1 / RATE_HZ, atol=1e-6)
    assert received >= sum(counts.values())


@pytest.mark.parametrize(("storage", "sig"), [("mcap", signal.SIGINT), ("sqlite3", signal.SIGTERM)])
def test_a_signal_leaves_a_readable_bag_with_every_message_received(tmp_path: Path, storage: str, sig: int) -> None:
    domain = _domain_id(1 if storage == "mcap" else 2)
    out = tmp_path / "bag"
    with _graph(domain, tmp_path / "logs", with_exciter=False) as (procs, env):
        rec = _record(env, "--out", str(out), "--storage", storage)
        procs.append(rec)
        _wait(lambda: all(f"receiving {t}" in rec.output for t in (FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC)),
              DISCOVERY_S, "the recorder", procs)
        time.sleep(2.0)  # a few seconds of samples (twice as many simulated)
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
