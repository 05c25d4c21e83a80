"""rosbag2's sqlite3 storage read with the standard library (pantomon_core.io.bag.storage_sqlite3), against rosbags'
reader; the databases it refuses."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pantomon_core.errors import BagError
from pantomon_core.io.bag import read_bag
from pantomon_core.io.bag.storage_sqlite3 import Sqlite3File
from pantomon_core.io.recording_bag import write_recording
from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC, TEST_EVENTS_TOPIC
from pantomon_core.model.faults import apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test

TOPICS = [FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC]


@pytest.fixture(scope="module")
def sqlite3_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    config = SimulationConfig(rate_hz=200.0, duration_s=8.0)
    r = simulate_test(apply_faults(PantographParams()), Release(0.02, 1.0), config)
    return write_recording(r, tmp_path_factory.mktemp("db") / "bag", storage="sqlite3", test_id="db-1")


def test_a_bare_db3_file_reads_as_its_bag_does(sqlite3_bag: Path) -> None:
    (db3,) = sqlite3_bag.glob("*.db3")
    bare, whole, generic = read_bag(db3, TOPICS), read_bag(sqlite3_bag, TOPICS), read_bag(db3, TOPICS, generic=True)
    assert bare.source == whole.source == "sqlite3" and generic.source == "rosbags"
    assert bare.topics == whole.topics == generic.topics
    assert bare.events == whole.events == generic.events and [e["event"] for e in bare.events] == [
        "start", "release", "end"]
    for topic in TOPICS:
        assert len(bare.imu[topic]) == 1600
        for x in (whole, generic):
            np.testing.assert_array_equal(bare.imu[topic].linear_acceleration, x.imu[topic].linear_acceleration)
            np.testing.assert_array_equal(bare.imu[topic].stamps_s, x.imu[topic].stamps_s)
            np.testing.assert_array_equal(bare.imu[topic].receive_stamps_ns, x.imu[topic].receive_stamps_ns)


def test_records_and_topics_as_the_database_holds_them(sqlite3_bag: Path) -> None:
    (db3,) = sqlite3_bag.glob("*.db3")
    f = Sqlite3File(db3)
    try:
        parts = f.read({TEST_EVENTS_TOPIC, "/not/there"}, lambda topic, records: records)
    finally:
        f.close()
    assert parts["/not/there"] == [] and f.topics[TEST_EVENTS_TOPIC].type == "std_msgs/msg/String"
    with sqlite3.connect(db3) as db:
        rows = db.execute("SELECT timestamp, data FROM messages WHERE topic_id = ? ORDER BY id",
                          (f.topics[TEST_EVENTS_TOPIC].id,)).fetchall()
    (records,) = parts[TEST_EVENTS_TOPIC]
    assert records.log_ns.tolist() == [t for t, _ in rows] and records.blobs() == [bytes(d) for _, d in rows]


def test_what_it_refuses(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.db3"
    garbage.write_bytes(bytes(range(256)) * 64)
    with pytest.raises(BagError, match=r"cannot read bag \(sqlite3: garbage.db3: not a readable rosbag2 database"):
        read_bag(garbage, TOPICS)
    other = tmp_path / "other.db3"
    with sqlite3.connect(other) as db:
        db.execute("CREATE TABLE readings (t INTEGER, x REAL)")
    with pytest.raises(BagError, match="not a readable rosbag2 database .*no such table: topics"):
        read_bag(other, TOPICS)
    empty = tmp_path / "empty.db3"
    empty.write_bytes(b"")
    with pytest.raises(BagError, match="empty.db3 is empty"):
        read_bag(empty, TOPICS)


def test_reading_a_sqlite3_bag_imports_no_rosbags(sqlite3_bag: Path) -> None:
    probe = ("import json, sys\n"
             "from pantomon_core.io.bag import read_bag\n"
             f"c = read_bag({str(sqlite3_bag)!r}, {TOPICS!r})\n"
             f"print(json.dumps([c.source, len(c.imu[{TOPICS[0]!r}]),"
             " sorted({m.split('.')[0] for m in sys.modules} & {'rosbags', 'apsw', 'ruamel'})]))\n")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout.strip().splitlines()[-1]) == ["sqlite3", 1600, []]
