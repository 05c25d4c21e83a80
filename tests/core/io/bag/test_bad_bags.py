"""Bad bag files, refused by pantomon_core.io.bag with one line (exit code 2 from ``pantomon analyse``): corrupt,
truncated or empty storage files (mcap and sqlite3), a missing bag, an unknown storage format, corrupt metadata, a
topic of another message type. Rows of docs/bad-input.md's table (tests/bad_input.py)."""

from __future__ import annotations

from pathlib import Path

import yaml
from bad_input import START_NS, Rec, _copy, _fails, _write, _write_imu, healthy, short, small_bag

from pantomon_core.io.bag import BagWriter
from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC
from pantomon_core.rig.simulation import Recording

__all__ = ["healthy", "short", "small_bag"]  # the fixtures of tests/bad_input.py, used here


# --- bag files --------------------------------------------------------------------------------------------

def test_corrupt_bag(tmp_path: Path, small_bag: Path) -> None:
    bag = _copy(small_bag, tmp_path / "b")
    (storage,) = bag.glob("*.mcap")
    storage.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 40)
    _fails(bag, "cannot read bag")


def test_truncated_bag(tmp_path: Path, small_bag: Path) -> None:
    bag = _copy(small_bag, tmp_path / "b")
    (storage,) = bag.glob("*.mcap")
    data = storage.read_bytes()
    storage.write_bytes(data[: len(data) // 2])
    _fails(bag, "cannot read bag")


def test_truncated_sqlite3_bag(tmp_path: Path, healthy: Recording) -> None:
    bag = _write(tmp_path / "b", Rec(healthy.t_s[:6000], healthy.frame_specific_force[:6000],
                                     healthy.head_specific_force[:6000]), storage="sqlite3")
    (storage,) = bag.glob("*.db3")
    data = storage.read_bytes()
    storage.write_bytes(data[:2048])
    _fails(bag, "cannot read bag")


def test_empty_storage_file(tmp_path: Path, small_bag: Path) -> None:
    bag = _copy(small_bag, tmp_path / "b")
    (storage,) = bag.glob("*.mcap")
    storage.write_bytes(b"")
    _fails(bag, "cannot read bag")


def test_missing_bag(tmp_path: Path) -> None:
    _fails(tmp_path / "nothing", "no such bag")


def test_unknown_storage_format(tmp_path: Path, small_bag: Path) -> None:
    bag = _copy(small_bag, tmp_path / "b")
    meta = bag / "metadata.yaml"
    data = yaml.safe_load(meta.read_text())
    data["rosbag2_bagfile_information"]["storage_identifier"] = "zarr"
    meta.write_text(yaml.safe_dump(data))
    _fails(bag, "cannot read bag", "zarr")


def test_corrupt_metadata(tmp_path: Path, small_bag: Path) -> None:
    bag = _copy(small_bag, tmp_path / "b")
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [1, 2")
    _fails(bag, "cannot read bag")


def test_wrong_message_type_on_a_topic(tmp_path: Path, short: Recording) -> None:
    with BagWriter(tmp_path / "b", "mcap") as w:
        _write_imu(w, FRAME_ACCEL_TOPIC, short.t_s[:100], short.frame_specific_force[:100])
        w.write_string(HEAD_ACCEL_TOPIC, START_NS, "9.81")
    _fails(tmp_path / "b", HEAD_ACCEL_TOPIC, "holds std_msgs/msg/String, expected sensor_msgs/msg/Imu")
