"""The live graph's JSON message builders against their schemas in msgs_json/ (read and checked here with
jsonschema directly), for every status, from real analyses."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from pantomon_core.live.judging import Judged, judge_segment, look_at_segment
from pantomon_core.live.message_builders import final_verdict, firm_verdict, phase_message
from pantomon_core.live.phase import reconstruct_segment
from pantomon_core.live.segmenter import Segment
from pantomon_core.method.baseline import model_baseline
from pantomon_core.method.decision import Look
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test

SCHEMAS = Path(__file__).resolve().parents[3] / "msgs_json"


def check(name: str, message: dict[str, Any]) -> None:
    schema = json.loads((SCHEMAS / f"{name}.schema.json").read_text())
    jsonschema.validators.validator_for(schema)(schema).validate(json.loads(json.dumps(message, allow_nan=False)))


@pytest.fixture(scope="module")
def segments() -> dict[str, Segment]:
    out = {}
    for label, faults in (("healthy", []), ("leak", [Fault.parse("dashpot_leak=0.9")])):
        rec = simulate_test(apply_faults(PantographParams(), faults), Release(0.02, 2.0),
                            SimulationConfig(rate_hz=200.0, duration_s=30.0, seed=3))
        events = ({"schema": "pantomon/test_event/1", "test_id": label, "event": "release", "stamp_s": 2.0},)
        out[label] = Segment(label, rec.t_s, rec.frame_specific_force, rec.t_s, rec.head_specific_force,
                             release_s=2.0, start_s=0.0, end_s=float(rec.t_s[-1]), events=events)
    return out


def test_phase_messages_of_every_status_follow_the_schema(segments: dict[str, Segment]) -> None:
    body = reconstruct_segment(segments["leak"], PantographParams(), "+z", 500)
    final = phase_message(test_id="leak", stamp_s=3.0, status="final", samples=6000, session="s1", body=body)
    check("phase", final)
    assert list(final)[:3] == ["test_id", "status", "samples"]
    check("phase", phase_message(test_id="t", stamp_s=1.0, status="recording", samples=10, session="s1"))
    check("phase", phase_message(test_id="t", stamp_s=1.0, status="failed", samples=0, session="s1",
                                 reason="test aborted:\n  watchdog"))


@pytest.mark.parametrize("label", ["healthy", "leak"])
def test_verdict_messages_follow_the_schema(segments: dict[str, Segment], label: str) -> None:
    baseline = model_baseline(PantographParams())
    judged = judge_segment(segments[label], baseline, PantographParams())
    msg = final_verdict(label, 40.0, "model baseline", judged, 6000, 0.12)
    check("verdict", msg)
    assert list(msg)[:4] == ["verdict", "unit_id", "test_id", "fault"]
    seen = look_at_segment(segments[label], baseline, PantographParams(), window_s=5.0)
    assert isinstance(seen, Look)
    check("verdict", firm_verdict(label, 9.0, "model baseline", seen))
    check("verdict", final_verdict(label, 40.0, "model baseline", Judged.unknown("test aborted: watchdog"), 0, 0.0))


def test_numeric_arrays_are_still_checked_element_by_element(segments: dict[str, Segment]) -> None:
    """The validator's one-pass check of number arrays refuses what the schema refuses."""
    from pantomon_core.errors import MessageError
    from pantomon_core.io import messages

    body = reconstruct_segment(segments["healthy"], PantographParams(), "+z", 200)
    msg = phase_message(test_id="h", stamp_s=3.0, status="final", samples=6000, session="s1", body=body)
    messages.validate("phase", msg)
    for bad in ("1.5", True, None, [1.0]):
        broken = json.loads(json.dumps(msg))
        broken["dofs"]["head"]["trajectory"]["v_mps"][3] = bad
        with pytest.raises(MessageError, match="v_mps/3"):
            messages.validate("phase", broken)
        schema = json.loads((SCHEMAS / "phase.schema.json").read_text())
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validators.validator_for(schema)(schema).validate(broken)


@pytest.mark.parametrize("label", ["healthy", "leak"])
def test_the_first_128_characters_say_what_happened(segments: dict[str, Segment], label: str) -> None:
    """``ros2 topic echo`` cuts strings at 128 characters: the verdict, the unit, the test id and the fault's type
    and severity come first, as the node encodes the message."""
    from pantomon_core.io import messages
    from pantomon_core.io.events import run_event
    from pantomon_core.rig.plan import TestPlan, TestRun
    from pantomon_core.rig.shaker import make_excitation

    test_id = "test-20261215T094743-0001"  # the exciter's test ids
    judged = judge_segment(segments[label], model_baseline(PantographParams()), PantographParams())
    head = messages.encode("verdict", final_verdict(test_id, 40.0, "model baseline", judged, 6000, 0.12)
                           | {"unit_id": "PX-1042"})[:128]
    assert head.startswith(f'{{"verdict":"{judged.verdict}","unit_id":"PX-1042","test_id":"{test_id}","fault":')
    if judged.fault is not None:
        assert judged.fault.severity is not None
        assert f'"type":"{judged.fault.type}","severity":{round(judged.fault.severity, 4)}' in head
    plan = TestPlan(make_excitation("release", amplitude_m=0.02, hold_s=1.0), 3.0, 10.0, PantographParams())
    run = TestRun(test_id, plan, 0, 200.0, unit_id="PX-1042")
    event = messages.encode("test_event", run_event(run, "start", 1_000_000_000, plan.describe()))[:128]
    assert event.startswith(f'{{"event":"start","test_id":"{test_id}","unit_id":"PX-1042","stamp_s":1.0')


def test_prepare_schemas_builds_each_validator_from_a_valid_message() -> None:
    from pantomon_core.live.message_builders import prepare_schemas

    prepare_schemas("test_event", "phase", "verdict")  # raises MessageError if a sample no longer fits its schema
    with pytest.raises(KeyError):
        prepare_schemas("baseline")
