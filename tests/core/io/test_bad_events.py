"""Bad test events, refused or left out with a note by pantomon_core.io.events and .messages: events failing
their schema, a NaN stamp, a preload beyond the linear range, an excitation that is not a release, an aborted test.
Rows of docs/bad-input.md's table, through ``pantomon analyse`` where a bag holds them (tests/bad_input.py)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from bad_input import (
    Rec,
    _analyse_cli,
    _event,
    _same_judgement,
    _simulate,
    _unknown,
    _write,
    healthy,
    healthy_json,
    short,
)

from pantomon_core.errors import MessageError
from pantomon_core.io import messages
from pantomon_core.rig.shaker import Impulse, Release
from pantomon_core.rig.simulation import Recording

__all__ = ["healthy", "healthy_json", "short"]  # the fixtures of tests/bad_input.py, used here


# --- linear range -----------------------------------------------------------------------------------------

def test_preload_beyond_linear_range_from_the_event(tmp_path: Path) -> None:
    r = _simulate(amplitude_m=0.08)
    events = [_event("start", 0.0, excitation=Release(amplitude_m=0.08).describe()), _event("release", 2.0)]
    _unknown(_write(tmp_path / "b", Rec.of(r), events), "preloaded the frame by 0.08 m", "linear range")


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
