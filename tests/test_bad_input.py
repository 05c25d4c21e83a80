"""Bad input, offline: one test per row of the README's table "Bad input: what pantomon does".

Every case goes through ``pantomon analyse`` (in process, ``--json``; a few in a subprocess to see that no
traceback escapes) and so through ``analyse_bag``; where the case can be put to ``analyse_signals`` (vertical
readings only) it is put there too. Each ends in ``UNKNOWN`` with a reason naming the problem, or in exit code
2 with a one-line message, never in a traceback, and never in ``HEALTHY``; cleaned input (sorted, de-duplicated,
short gaps filled) is judged as the clean recording is, with a note.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from pantomon_cli.main import main
from pantomon_core.errors import MessageError
from pantomon_core.io import messages
from pantomon_core.io.bag import BagWriter
from pantomon_core.io.cdr import IMU_TYPE
from pantomon_core.io.imu_codec import ImuEncoder
from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC, TEST_EVENTS_TOPIC
from pantomon_core.method.analysis import analyse_signals
from pantomon_core.method.pipeline import analyse_bag
from pantomon_core.model.constants import STANDARD_GRAVITY_MPS2
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import Impulse, Release, ShakerLimits
from pantomon_core.rig.simulation import Recording, SimulationConfig, simulate_test

PANTOMON = [sys.executable, "-m", "pantomon_cli.main"]
START_NS = 1_765_000_000 * 1_000_000_000
RATE = 1000.0
NOISE = 0.003


def _simulate(amplitude_m: float = 0.02, duration_s: float = 20.0, faults: Sequence[str] = (),
              range_mps2: float = 16 * STANDARD_GRAVITY_MPS2, hold_s: float = 2.0, excitation: Any = None
              ) -> Recording:
    sensor = AccelerometerModel.with_noise_std(NOISE, RATE, range_mps2=range_mps2)
    config = SimulationConfig(rate_hz=RATE, duration_s=duration_s, seed=3, frame_sensor=sensor, head_sensor=sensor,
                              limits=ShakerLimits(stroke_m=1.0, force_n=1e4))
    plant = apply_faults(PantographParams(), [Fault.parse(f) for f in faults])
    return simulate_test(plant, excitation or Release(amplitude_m=amplitude_m, hold_s=hold_s), config)


@dataclass
class Rec:
    """Two accelerometers as a bag holds them: stamps (s from the first sample) and readings (n, 3)."""

    t: np.ndarray
    frame: np.ndarray
    head: np.ndarray
    frame_t: np.ndarray | None = None  # when the topics' stamps differ
    head_t: np.ndarray | None = None

    @classmethod
    def of(cls, r: Recording) -> Rec:
        return cls(r.t_s.copy(), r.frame_specific_force.copy(), r.head_specific_force.copy())


@pytest.fixture(scope="module")
def healthy() -> Recording:
    """A healthy release test (2 s hold, 18 s free response) for the cases that are cleaned and judged."""
    return _simulate()


@pytest.fixture(scope="module")
def short() -> Recording:
    """6 s of the same test, for the cases refused before the reconstruction (faster bags)."""
    return _simulate(duration_s=6.0)


@pytest.fixture(scope="module")
def healthy_json(healthy: Recording, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    bag = _write(tmp_path_factory.mktemp("clean") / "bag", Rec.of(healthy))
    code, d, err = _analyse_cli(bag)
    assert code == 0, err
    assert d["verdict"] == "HEALTHY"
    return d


def _ns(t: np.ndarray) -> np.ndarray:
    return START_NS + np.round(np.asarray(t) * 1e9).astype(np.int64)


def _write_imu(w: BagWriter, topic: str, t: np.ndarray, xyz: np.ndarray) -> None:
    """Header stamps as given, in the given order; receive (log) times increasing, as a recorder writes them."""
    stamps = _ns(t)
    records = ImuEncoder("imu").encode(stamps, np.asarray(xyz, float))
    log = np.sort(stamps)
    for k in range(stamps.shape[0]):
        w.write_raw(topic, IMU_TYPE, int(log[k]), records[k])


def _write(path: Path, rec: Rec, events: Sequence[dict[str, Any] | str] = (), storage: str = "mcap",
           topics: Sequence[str] = (FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC)) -> Path:
    with BagWriter(path, storage) as w:
        if FRAME_ACCEL_TOPIC in topics:
            _write_imu(w, FRAME_ACCEL_TOPIC, rec.t if rec.frame_t is None else rec.frame_t, rec.frame)
        if HEAD_ACCEL_TOPIC in topics:
            _write_imu(w, HEAD_ACCEL_TOPIC, rec.t if rec.head_t is None else rec.head_t, rec.head)
        for e in events:
            text = e if isinstance(e, str) else json.dumps(e)
            stamp = e.get("stamp_s", 0.0) if isinstance(e, dict) else 0.0
            w.write_string(TEST_EVENTS_TOPIC, max(START_NS, round(float(stamp) * 1e9)), text)
    return path


def _event(name: str, t_s: float, **extra: Any) -> dict[str, Any]:
    e = messages.test_event("t-1", name, START_NS * 1e-9 + t_s, **extra)
    return e


def _analyse_cli(bag: Path, *extra: str) -> tuple[int, dict[str, Any] | None, str]:
    """``pantomon analyse BAG --json`` in this process: exit code, the JSON result (None on error), stderr."""
    import contextlib
    import io

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["analyse", str(bag), "--json", "--jobs", "1", *extra])
    lines = [ln for ln in out.getvalue().splitlines() if ln.strip()]
    return code, (json.loads(lines[0]) if lines else None), err.getvalue()


def _unknown(bag: Path, *words: str, extra: Sequence[str] = ()) -> dict[str, Any]:
    code, d, err = _analyse_cli(bag, *extra)
    assert code == 0, err
    assert d is not None
    assert d["verdict"] == "UNKNOWN", d["reason"]
    for w in words:
        assert w in d["reason"], d["reason"]
    assert "\n" not in d["reason"]
    return d


def _fails(bag: Path | str, *words: str, extra: Sequence[str] = ()) -> str:
    code, d, err = _analyse_cli(Path(bag), *extra)
    assert code == 2
    assert d is None
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def _same_judgement(d: dict[str, Any], clean: dict[str, Any]) -> None:
    assert d["verdict"] == clean["verdict"]
    for k, v in clean["identification"]["params"].items():
        assert d["identification"]["params"][k] == pytest.approx(v, rel=2e-3), k


def _signals(rec: Rec) -> Any:
    return analyse_signals(rec.t, rec.frame[:, 2], rec.head[:, 2], early=False)


# --- NaN, inf ---------------------------------------------------------------------------------------------

def test_nan_sample(tmp_path: Path, short: Recording) -> None:
    rec = Rec.of(short)
    rec.frame[5000, 2] = np.nan
    _unknown(_write(tmp_path / "b", rec), "frame accelerometer", "NaN", "5.000 s")
    assert _signals(rec).verdict == "UNKNOWN" and "NaN" in _signals(rec).reason


def test_inf_sample_on_another_axis(tmp_path: Path, short: Recording) -> None:
    rec = Rec.of(short)
    rec.head[100:103, 0] = np.inf
    _unknown(_write(tmp_path / "b", rec), "head accelerometer", "3 NaN or infinite", "axis x")


# --- saturation -------------------------------------------------------------------------------------------

def test_saturated_accelerometer(tmp_path: Path) -> None:
    rec = Rec.of(_simulate(range_mps2=9.9, duration_s=25.0))  # flat-topped at 9.9 m/s^2 after the release
    assert np.count_nonzero(rec.frame[:, 2] == 9.9) > 100
    _unknown(_write(tmp_path / "b", rec), "frame accelerometer", "saturated", "9.9")


def test_range_below_gravity(tmp_path: Path) -> None:
    rec = Rec.of(_simulate(range_mps2=9.6, duration_s=25.0))  # reads 9.6 whenever not going down
    _unknown(_write(tmp_path / "b", rec), "saturated", "9.6")


def test_range_far_below_gravity(tmp_path: Path, short: Recording) -> None:
    rec = Rec.of(short)
    np.clip(rec.frame, -2.0, 2.0, out=rec.frame)  # a 0.2 g sensor reads its range throughout
    _unknown(_write(tmp_path / "b", rec), "frame accelerometer", "constant 2", "dead or saturated")


# --- gaps -------------------------------------------------------------------------------------------------

def test_short_gaps_filled_with_a_note(tmp_path: Path, healthy: Recording, healthy_json: dict[str, Any]) -> None:
    keep = np.delete(np.arange(healthy.t_s.shape[0]), [3001, 3002, 3003, 9000, 15000, 15001])
    rec = Rec(healthy.t_s[keep], healthy.frame_specific_force[keep], healthy.head_specific_force[keep])
    code, d, err = _analyse_cli(_write(tmp_path / "b", rec))
    assert code == 0, err
    assert d is not None
    assert "6 dropped sample(s) in 3 gap(s) filled" in d["reason"]
    _same_judgement(d, healthy_json)
    # analyse_signals alone refuses the gaps
    s = _signals(rec)
    assert s.verdict == "UNKNOWN" and "gap" in s.reason


def test_sample_dropped_on_one_topic_only(tmp_path: Path, healthy: Recording, healthy_json: dict[str, Any]) -> None:
    rec = Rec.of(healthy)
    keep = np.delete(np.arange(rec.t.shape[0]), [4000])
    rec.frame_t, rec.frame = rec.t[keep], rec.frame[keep]
    code, d, _ = _analyse_cli(_write(tmp_path / "b", rec))
    assert code == 0 and d is not None
    assert "without a partner" in d["reason"] and "1 dropped sample(s) in 1 gap(s) filled" in d["reason"]
    _same_judgement(d, healthy_json)


def test_gap_at_the_release_refused(tmp_path: Path, short: Recording) -> None:
    keep = np.delete(np.arange(short.t_s.shape[0]), [2001, 2002])  # the release is at 2.000 s
    rec = Rec(short.t_s[keep], short.frame_specific_force[keep], short.head_specific_force[keep])
    _unknown(_write(tmp_path / "b", rec), "2 sample(s) dropped at the release (2.000 s", "cannot be interpolated")


def test_long_gap_refused(tmp_path: Path, short: Recording) -> None:
    keep = np.delete(np.arange(short.t_s.shape[0]), np.arange(3000, 3050))  # 50 ms lost
    rec = Rec(short.t_s[keep], short.frame_specific_force[keep], short.head_specific_force[keep])
    _unknown(_write(tmp_path / "b", rec), "gap", "50 sample(s)", "dropped messages")


def test_many_short_gaps_refused(tmp_path: Path, short: Recording) -> None:
    keep = np.delete(np.arange(short.t_s.shape[0]), np.arange(1000, 5000, 50))  # 80 single gaps, 1.3 %
    rec = Rec(short.t_s[keep], short.frame_specific_force[keep], short.head_specific_force[keep])
    _unknown(_write(tmp_path / "b", rec), "gap", "80 sample(s) missing")


# --- order and duplicates ---------------------------------------------------------------------------------

def test_out_of_order_stamps_sorted_with_a_note(tmp_path: Path, healthy: Recording,
                                                healthy_json: dict[str, Any]) -> None:
    rng = np.random.default_rng(0)
    order = np.arange(healthy.t_s.shape[0])
    for k in rng.choice(order.shape[0] - 1, 40, replace=False):  # 40 swapped neighbours, in the bag's order
        order[k], order[k + 1] = order[k + 1], order[k]
    rec = Rec(healthy.t_s[order], healthy.frame_specific_force[order], healthy.head_specific_force[order])
    code, d, _ = _analyse_cli(_write(tmp_path / "b", rec))
    assert code == 0 and d is not None
    assert "out of stamp order; sorted by stamp" in d["reason"]
    _same_judgement(d, healthy_json)
    s = _signals(rec)  # analyse_signals alone refuses them
    assert s.verdict == "UNKNOWN" and "out-of-order" in s.reason


def test_duplicate_samples_dropped_with_a_note(tmp_path: Path, healthy: Recording,
                                              healthy_json: dict[str, Any]) -> None:
    idx = np.sort(np.concatenate([np.arange(healthy.t_s.shape[0]), [10, 5000, 5000, 15000]]))
    rec = Rec(healthy.t_s[idx], healthy.frame_specific_force[idx], healthy.head_specific_force[idx])
    code, d, _ = _analyse_cli(_write(tmp_path / "b", rec))
    assert code == 0 and d is not None
    assert "4 duplicate sample(s) (same stamp, same reading) dropped" in d["reason"]
    _same_judgement(d, healthy_json)
    s = _signals(rec)
    assert s.verdict == "UNKNOWN" and "repeated" in s.reason


def test_repeated_stamp_with_other_reading_refused(tmp_path: Path, short: Recording) -> None:
    rec = Rec.of(short)
    rec.t[3001] = rec.t[3000]  # two different readings on one stamp
    _unknown(_write(tmp_path / "b", rec), "repeated with different readings", "cannot be trusted")


def test_unstamped_messages_refused(tmp_path: Path, short: Recording) -> None:
    rec = Rec.of(short)
    rec.t = np.zeros_like(rec.t)
    _unknown(_write(tmp_path / "b", rec), "same stamp", "does not stamp")


# --- topics -----------------------------------------------------------------------------------------------

def test_head_topic_missing(tmp_path: Path, short: Recording) -> None:
    bag = _write(tmp_path / "b", Rec.of(short), topics=(FRAME_ACCEL_TOPIC,))
    _unknown(bag, f"no messages on {HEAD_ACCEL_TOPIC}", FRAME_ACCEL_TOPIC)
    assert analyse_bag(bag, early=False).verdict == "UNKNOWN"


def test_frame_topic_misnamed(tmp_path: Path, short: Recording) -> None:
    bag = _write(tmp_path / "b", Rec.of(short))
    _unknown(bag, "no messages on /rig/frame", extra=("--frame-topic", "/rig/frame"))


# --- mounting and units -----------------------------------------------------------------------------------

@pytest.mark.parametrize(("axes", "sign", "found"), [((2, 1, 0), 1.0, "+x"), ((0, 2, 1), 1.0, "+y"),
                                                      ((0, 1, 2), -1.0, "-z"), ((2, 1, 0), -1.0, "-x")])
def test_gravity_on_another_axis(tmp_path: Path, short: Recording, axes: tuple[int, int, int], sign: float,
                                 found: str) -> None:
    rec = Rec.of(short)
    rec.frame = sign * rec.frame[:, list(axes)]
    rec.head = sign * rec.head[:, list(axes)]
    _unknown(_write(tmp_path / "b", rec), f"gravity is on {found}", "expected on +z", "mounted otherwise")


def test_tilted_sensor(tmp_path: Path, short: Recording) -> None:
    rec = Rec.of(short)
    a = np.radians(20.0)
    rot = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    rec.head = rec.head @ rot.T
    _unknown(_write(tmp_path / "b", rec), "head accelerometer", "tilted 20.0 deg")


@pytest.mark.parametrize(("scale", "unit"), [(1 / STANDARD_GRAVITY_MPS2, "look like g, not m/s^2"),
                                             (1000 / STANDARD_GRAVITY_MPS2, "look like milli-g"),
                                             (0.5, "gravity reads 4.9")])
def test_wrong_units(tmp_path: Path, short: Recording, scale: float, unit: str) -> None:
    rec = Rec.of(short)
    rec.frame *= scale
    rec.head *= scale
    _unknown(_write(tmp_path / "b", rec), "frame accelerometer", unit)


def test_gravity_removed_by_the_driver(tmp_path: Path, short: Recording) -> None:
    rec = Rec.of(short)
    rec.frame[:, 2] -= STANDARD_GRAVITY_MPS2
    rec.head[:, 2] -= STANDARD_GRAVITY_MPS2
    _unknown(_write(tmp_path / "b", rec), "no gravity")


def test_g_units_not_judged_healthy_by_analyse_signals_either(healthy: Recording) -> None:
    """analyse_signals sees vertical readings only and cannot tell units; through the bag it is refused."""
    from pantomon_core.errors import AnalysisError
    from pantomon_core.io.validation import validate_signals

    with pytest.raises(AnalysisError, match="look like g"):
        validate_signals(healthy.t_s, healthy.frame_specific_force / 9.80665, healthy.head_specific_force / 9.80665)


# --- length, release, settling ----------------------------------------------------------------------------

def test_recording_too_short(tmp_path: Path) -> None:
    rec = Rec.of(_simulate(duration_s=4.0))  # 2 s after the release
    _unknown(_write(tmp_path / "b", rec), "too short")
    assert "too short" in _signals(rec).reason


def test_two_samples(tmp_path: Path, short: Recording) -> None:
    rec = Rec(short.t_s[:2], short.frame_specific_force[:2], short.head_specific_force[:2])
    _unknown(_write(tmp_path / "b", rec), "too short")


def test_recording_without_a_release(tmp_path: Path, healthy: Recording) -> None:
    rec = Rec(healthy.t_s[:1900], healthy.frame_specific_force[:1900], healthy.head_specific_force[:1900])
    _unknown(_write(tmp_path / "b", rec), "no release")
    assert _signals(rec).verdict == "UNKNOWN"


def test_recording_at_rest_throughout(tmp_path: Path, healthy: Recording) -> None:
    rec = Rec.of(healthy)
    rng = np.random.default_rng(1)
    rec.frame = np.tile([0.0, 0.0, STANDARD_GRAVITY_MPS2], (rec.t.shape[0], 1)) + NOISE * rng.standard_normal(
        (rec.t.shape[0], 3))
    rec.head = rec.frame[::-1].copy()
    _unknown(_write(tmp_path / "b", rec), "no release")


def test_recording_that_never_settles(tmp_path: Path) -> None:
    rec = Rec.of(_simulate(duration_s=8.0, faults=("dashpot_leak=0.9",)))
    d = _unknown(_write(tmp_path / "b", rec), "never settles")
    assert "record longer" in d["reason"]
    assert _signals(rec).verdict == "UNKNOWN"


# --- linear range -----------------------------------------------------------------------------------------

def test_preload_beyond_linear_range_from_the_data(tmp_path: Path) -> None:
    r = _simulate(amplitude_m=0.08)
    d = _unknown(_write(tmp_path / "b", Rec.of(r)), "preloaded the pantograph by 0.08", "linear range", "0.05 m")
    assert d["test"]["initial_displacement_m"][0] == pytest.approx(0.08, rel=0.01)


def test_preload_beyond_linear_range_from_the_event(tmp_path: Path) -> None:
    r = _simulate(amplitude_m=0.08)
    events = [_event("start", 0.0, excitation=Release(amplitude_m=0.08).describe()), _event("release", 2.0)]
    _unknown(_write(tmp_path / "b", Rec.of(r), events), "preloaded the frame by 0.08 m", "linear range")


def test_accelerations_implying_a_huge_preload(tmp_path: Path) -> None:
    r = _simulate(amplitude_m=0.3, duration_s=25.0)
    _unknown(_write(tmp_path / "b", Rec.of(r)), "for a release test that is a preload", "linear range")


def test_not_a_release_test(tmp_path: Path) -> None:
    r = _simulate(excitation=Impulse(), duration_s=25.0)
    events = [_event("start", 0.0, excitation=Impulse().describe())]
    _unknown(_write(tmp_path / "b", Rec.of(r), events), "impulse excitation", "release tests only")


def test_aborted_test(tmp_path: Path, short: Recording) -> None:
    events = [_event("start", 0.0, excitation=Release().describe()), _event("abort", 1.0, reason="plant silent")]
    _unknown(_write(tmp_path / "b", Rec.of(short), events), "aborted", "plant silent")


# --- test events failing their schema ---------------------------------------------------------------------

def test_invalid_events_ignored_with_a_note(tmp_path: Path, healthy: Recording,
                                           healthy_json: dict[str, Any]) -> None:
    bad_release = {"schema": "pantomon/test_event/1", "test_id": "t-1", "event": "release", "stamp_s": "2.0"}
    events: list[dict[str, Any] | str] = [bad_release, "{not json", json.dumps([1, 2])]
    code, d, _ = _analyse_cli(_write(tmp_path / "b", Rec.of(healthy), events))
    assert code == 0 and d is not None
    assert "test event(s) ignored" in d["reason"] and "stamp_s" in d["reason"]
    assert d["test"]["release_detected"] is True  # the invalid release event was not used
    _same_judgement(d, healthy_json)


@pytest.mark.parametrize("text", ["", "{", "[]", "null", '{"schema": "pantomon/test_event/1"}',
                                  '{"schema": "pantomon/test_event/1", "test_id": "a b", "event": "start", '
                                  '"stamp_s": 1}',
                                  '{"schema": "pantomon/test_event/1", "test_id": "a", "event": "start", '
                                  '"stamp_s": -1}',
                                  '{"schema": "pantomon/test_event/1", "test_id": "a", "event": "go", "stamp_s": 1}',
                                  '{"schema": "pantomon/test_event/1", "test_id": "a", "event": "start", '
                                  '"stamp_s": NaN}'])
def test_json_messages_failing_their_schema(text: str) -> None:
    with pytest.raises(MessageError):
        messages.decode("test_event", text)


def test_event_with_nan_stamp_ignored(tmp_path: Path, short: Recording) -> None:
    from pantomon_core.io.events import check_events

    nan_release = {"schema": "pantomon/test_event/1", "test_id": "t-1", "event": "release", "stamp_s": float("nan")}
    valid, notes = check_events([nan_release])
    assert valid == [] and "nan is not a JSON number" in notes[0]


# --- bag files --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def small_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    r = _simulate(duration_s=6.0)
    return _write(tmp_path_factory.mktemp("small") / "bag", Rec.of(r))


def _copy(bag: Path, to: Path) -> Path:
    import shutil

    shutil.copytree(bag, to)
    return to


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


def test_bag_without_messages(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "b", "mcap"):
        pass
    _unknown(tmp_path / "b", "no messages on", "topics in the bag: none")


def test_empty_directory(tmp_path: Path) -> None:
    (tmp_path / "b").mkdir()
    _fails(tmp_path / "b", "no rosbag2 bags")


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


def test_no_traceback_from_the_command(tmp_path: Path, small_bag: Path) -> None:
    bag = _copy(small_bag, tmp_path / "b")
    (storage,) = bag.glob("*.mcap")
    storage.write_bytes(storage.read_bytes()[:1000])
    out = subprocess.run([*PANTOMON, "analyse", str(bag), "--jobs", "1"], capture_output=True, text=True,
                         check=False)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert out.stderr.strip().count("\n") == 0 and "cannot read bag" in out.stderr


# --- baseline files ---------------------------------------------------------------------------------------

def _baseline_file(path: Path, **changes: Any) -> Path:
    from pantomon_core.method.baseline import model_baseline

    data = model_baseline().as_dict()
    data.update(changes)
    path.write_text(json.dumps(data))
    return path


def test_baseline_missing(tmp_path: Path, small_bag: Path) -> None:
    _fails(small_bag, "argument --baseline: no such file", extra=("--baseline", str(tmp_path / "none.json")))


@pytest.mark.parametrize("text", ["", "{not json", "[]", '{"schema": "pantomon/baseline/1"}'])
def test_baseline_corrupt(tmp_path: Path, small_bag: Path, text: str) -> None:
    (tmp_path / "b.json").write_text(text)
    _fails(small_bag, "baseline", "corrupt", extra=("--baseline", str(tmp_path / "b.json")))


def test_baseline_tampered(tmp_path: Path, small_bag: Path) -> None:
    from pantomon_core.method.baseline import model_baseline

    data = model_baseline().as_dict()
    data["params"]["k_p"] = 300.0  # edited without its digest
    (tmp_path / "b.json").write_text(json.dumps(data))
    _fails(small_bag, "do not match their digest", extra=("--baseline", str(tmp_path / "b.json")))


def test_baseline_for_another_rate(tmp_path: Path, healthy: Recording) -> None:
    bag = _write(tmp_path / "bag", Rec.of(healthy))
    base = _baseline_file(tmp_path / "b.json", rate_hz=500.0)
    _fails(bag, "baseline made from 500 Hz recordings", "1000 Hz", extra=("--baseline", str(base)))


def test_baseline_for_other_topics(tmp_path: Path, small_bag: Path) -> None:
    base = _baseline_file(tmp_path / "b.json", topics=["/rig2/frame", "/rig2/head"])
    _fails(small_bag, "baseline made from topics /rig2/frame", extra=("--baseline", str(base)))


def test_baseline_for_other_params(tmp_path: Path, small_bag: Path) -> None:
    base = _baseline_file(tmp_path / "b.json")
    params = tmp_path / "p.yaml"
    params.write_text("k_p: 300.0\n")
    _fails(small_bag, "another parameter set", extra=("--baseline", str(base), "--params", str(params)))


# --- parameter files --------------------------------------------------------------------------------------

@pytest.mark.parametrize(("text", "words"), [("m_p: -1\n", "m_p (frame equivalent mass, kg) must be positive"),
                                             ("k_p: stiff\n", "must be a number"),
                                             ("m_q: 1\n", "unknown parameter(s) m_q"),
                                             ("m_p: [1\n", "is not valid yaml")])
def test_bad_parameter_file(tmp_path: Path, small_bag: Path, text: str, words: str) -> None:
    (tmp_path / "p.yaml").write_text(text)
    _fails(small_bag, words, extra=("--params", str(tmp_path / "p.yaml")))


def test_missing_parameter_file(tmp_path: Path, small_bag: Path) -> None:
    _fails(small_bag, "argument --params: no such file", extra=("--params", str(tmp_path / "none.yaml")))


def test_parameter_file_with_an_impossible_date(tmp_path: Path, small_bag: Path) -> None:
    (tmp_path / "p.yaml").write_text("m_p: 2001-02-30\n")
    _fails(small_bag, "is not valid yaml", extra=("--params", str(tmp_path / "p.yaml")))
