"""What the bad-input tests share (tests/core/io/test_bad_signals.py, test_bad_events.py, bag/test_bad_bags.py,
tests/core/method/test_bad_recordings.py, test_bad_baselines.py, tests/core/model/test_bad_params.py,
tests/cli/test_bad_input_cli.py): one test per row of docs/bad-input.md's table "Bad input: what pantomon does".

Every case goes through ``pantomon analyse`` (in process, ``--json``; a few in a subprocess to see that no
traceback escapes) and so through ``analyse_bag``; where the case can be put to ``analyse_signals`` (vertical
readings only) it is put there too. Each ends in ``UNKNOWN`` with a reason naming the problem, or in exit code
2 with a one-line message, never in a traceback, and never in ``HEALTHY``; cleaned input (sorted, de-duplicated,
short gaps filled) is judged as the clean recording is, with a note.

Here: the simulated recordings, the bags written from them, and ``pantomon analyse`` run on them.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pantomon_cli.main import main
from pantomon_core.io import messages
from pantomon_core.io.bag import BagWriter
from pantomon_core.io.cdr import IMU_TYPE
from pantomon_core.io.imu_codec import ImuEncoder
from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC, TEST_EVENTS_TOPIC
from pantomon_core.method.analysis import analyse_signals
from pantomon_core.model.constants import STANDARD_GRAVITY_MPS2
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import Release, ShakerLimits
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


@pytest.fixture(scope="module")
def small_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    r = _simulate(duration_s=6.0)
    return _write(tmp_path_factory.mktemp("small") / "bag", Rec.of(r))


def _copy(bag: Path, to: Path) -> Path:
    import shutil

    shutil.copytree(bag, to)
    return to
