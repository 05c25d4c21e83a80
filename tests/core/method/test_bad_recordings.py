"""Bad recordings refused by the judgement of a bag (pantomon_core.method.pipeline, .reconstruction): a topic
missing or misnamed, a bag without messages, a response that never settles, a preload beyond the linear range read
from the data. Rows of docs/bad-input.md's table, through ``pantomon analyse`` (tests/bad_input.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
from bad_input import Rec, _signals, _simulate, _unknown, _write, short

from pantomon_core.io.bag import BagWriter
from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC
from pantomon_core.method.pipeline import analyse_bag
from pantomon_core.rig.simulation import Recording

__all__ = ["short"]  # the fixtures of tests/bad_input.py, used here


# --- topics -----------------------------------------------------------------------------------------------

def test_head_topic_missing(tmp_path: Path, short: Recording) -> None:
    bag = _write(tmp_path / "b", Rec.of(short), topics=(FRAME_ACCEL_TOPIC,))
    _unknown(bag, f"no messages on {HEAD_ACCEL_TOPIC}", FRAME_ACCEL_TOPIC)
    assert analyse_bag(bag, early=False).verdict == "UNKNOWN"


def test_frame_topic_misnamed(tmp_path: Path, short: Recording) -> None:
    bag = _write(tmp_path / "b", Rec.of(short))
    _unknown(bag, "no messages on /rig/frame", extra=("--frame-topic", "/rig/frame"))


# --- length, release, settling ----------------------------------------------------------------------------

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


# --- bag files --------------------------------------------------------------------------------------------

def test_bag_without_messages(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "b", "mcap"):
        pass
    _unknown(tmp_path / "b", "no messages on", "topics in the bag: none")
