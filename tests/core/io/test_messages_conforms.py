"""The import-free schema check (:func:`pantomon_core.io.messages.conforms`) against ``jsonschema`` itself, the
reference: on every message kind, on messages broken one field at a time, on arbitrary JSON values, and on
schemas written to probe each keyword. It must decide exactly as ``jsonschema`` does, or say it cannot."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pantomon_core.errors import MessageError
from pantomon_core.io import messages
from pantomon_core.io.messages import Undecided, conforms

SCHEMAS = Path(__file__).resolve().parents[3] / "msgs_json"
NAMES = ("test_event", "phase", "verdict", "baseline")


def reference(schema: dict[str, Any], instance: Any) -> bool:
    return bool(jsonschema.validators.validator_for(schema)(schema).is_valid(instance))


def schema_of(name: str) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((SCHEMAS / f"{name}.schema.json").read_text())
    return data


def agree(schema: dict[str, Any], instance: Any) -> bool | None:
    """conforms' answer (None: undecided), asserted equal to jsonschema's when it gives one."""
    try:
        got = conforms(schema, instance)
    except Undecided:
        return None
    assert got == reference(schema, instance), instance
    return got


def samples() -> dict[str, dict[str, Any]]:
    from pantomon_core.live.judging import Judged
    from pantomon_core.live.message_builders import final_verdict, phase_message
    from pantomon_core.method.baseline import model_baseline
    from pantomon_core.model.params import PantographParams

    dof = {"trajectory": {"t_s": [0.0, 0.01, 0.02], "x_m": [0.02, 0.019, 0.017], "v_mps": [0.0, -0.1, -0.2]},
           "reference_points": [{"label": "A", "t_s": 0.0, "x_m": 0.02, "v_mps": 0.0}],
           "pair_distances_m": [0.01, 0.002]}
    baseline = model_baseline(PantographParams()).as_dict()
    return {
        "test_event": messages.test_event("t-1", "start", 1.5, {"kind": "release", "amplitude_m": 0.02,
                                                                "hold_s": 2.0}, unit_id="PX-1"),
        "phase": phase_message(test_id="t-1", stamp_s=3.0, status="final", samples=3, session="s",
                               body={"rate_hz": 100.0, "release_s": 1.0, "decimation": 1,
                                     "dofs": {"frame": dof, "head": dof}}),
        "verdict": final_verdict("t-1", 40.0, "model baseline", Judged.unknown("test aborted"), 0, 0.0),
        "baseline": json.loads(json.dumps(baseline)),
    }


SAMPLES = samples()


def paths(value: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(value, dict):
        for k, v in value.items():
            out += paths(v, (*prefix, k))
    elif isinstance(value, list):
        for i, v in enumerate(value[:3]):
            out += paths(v, (*prefix, i))
    return out


REPLACEMENTS: list[Any] = [None, True, False, 0, -1, 1, 1.0, 2.5, -0.5, math.nan, math.inf, "", "x", "final",
                           "failed", "start", "abort", "a b", "x" * 200, [], [1.0], ["a"], {}, {"kind": "release"}]


def replaced(message: Any, path: tuple[Any, ...], value: Any) -> Any:
    if not path:
        return value
    out = json.loads(json.dumps(message))
    node = out
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    return out


@pytest.mark.parametrize("name", NAMES)
def test_every_sample_conforms_as_jsonschema_says(name: str) -> None:
    assert agree(schema_of(name), SAMPLES[name]) is True


@pytest.mark.parametrize("name", NAMES)
def test_each_field_replaced_or_removed_is_decided_as_jsonschema_decides(name: str) -> None:
    schema = schema_of(name)
    sample = SAMPLES[name]
    decided = refused = 0
    for path in paths(sample):
        for value in REPLACEMENTS:
            got = agree(schema, replaced(sample, path, value))
            decided += got is not None
            refused += got is False
        if path:
            removed = json.loads(json.dumps(sample))
            node = removed
            for p in path[:-1]:
                node = node[p]
            del node[path[-1]]
            agree(schema, removed)
    extra = {**sample, "unexpected": 1}
    assert agree(schema, extra) is False
    assert decided > 0.99 * len(paths(sample)) * len(REPLACEMENTS)  # nearly all decided here, not handed on
    assert refused > 0


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-3, 3) | st.floats(-3, 3) | st.sampled_from(["", "a", "start", "A-1"]),
    lambda children: st.lists(children, max_size=3) | st.dictionaries(
        st.sampled_from(["event", "test_id", "stamp_s", "schema", "kind", "status", "x"]), children, max_size=4),
    max_leaves=8)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st.sampled_from(NAMES), value=json_values)
def test_arbitrary_json_values_are_decided_as_jsonschema_decides(name: str, value: Any) -> None:
    agree(schema_of(name), value)


@settings(max_examples=300, deadline=None)
@given(value=json_values)
def test_each_keyword_is_read_as_jsonschema_reads_it(value: Any) -> None:
    probes: list[dict[str, Any]] = [
        {"type": "integer"}, {"type": ["number", "null"]}, {"type": "boolean"}, {"type": "array"},
        {"enum": [1, "a", None, [1], {"x": 1}]}, {"const": 1}, {"const": True}, {"const": [0]},
        {"minLength": 1, "maxLength": 1}, {"pattern": "^[A-Z]"}, {"minimum": 0}, {"maximum": 0},
        {"exclusiveMinimum": 0}, {"exclusiveMaximum": 1}, {"minItems": 1, "maxItems": 2},
        {"items": {"type": "number"}}, {"items": {"type": "string"}}, {"required": ["x"]},
        {"properties": {"x": {"type": "string"}}, "additionalProperties": False},
        {"additionalProperties": {"type": "integer"}}, {"allOf": [{"type": "object"}, {"required": ["x"]}]},
        {"anyOf": [{"type": "string"}, {"type": "integer"}]}, {"oneOf": [{"type": "number"}, {"type": "integer"}]},
        {"not": {"type": "null"}}, {"if": {"type": "object"}, "then": {"required": ["status"]},
                                     "else": {"type": "number"}},
        {"$defs": {"n": {"type": "number", "minimum": 0}}, "items": {"$ref": "#/$defs/n"}}, True, False,
    ]
    for probe in probes:
        schema = {"$schema": "https://json-schema.org/draft/2020-12/schema", **probe} if isinstance(probe, dict) \
            else probe
        if isinstance(schema, dict):
            assert agree(schema, value) is not None
        else:
            assert conforms(schema, value) is probe


def test_what_it_cannot_decide_goes_to_jsonschema() -> None:
    schema = schema_of("test_event")
    for odd in ({**SAMPLES["test_event"], "stamp_s": np.float64(1.5)}, ("not", "a", "dict")):
        with pytest.raises(Undecided):
            conforms(schema, odd)
    with pytest.raises(Undecided):
        conforms({"format": "email"}, "x")
    with pytest.raises(Undecided):
        conforms({"$ref": "other.json"}, 1)
    # the verdict is jsonschema's then: a numpy number is a number to it
    messages.validate("test_event", {**SAMPLES["test_event"], "stamp_s": np.float64(1.5)})
    with pytest.raises(MessageError, match="is not of type 'object'"):
        messages.validate("test_event", ("not", "a", "dict"))


def test_a_refused_message_carries_jsonschema_words() -> None:
    with pytest.raises(MessageError, match=r"test_event message invalid at event: 'go' is not one of "
                                           r"\['start', 'release', 'end', 'abort'\]"):
        messages.validate("test_event", {**SAMPLES["test_event"], "event": "go"})
    with pytest.raises(MessageError, match=r"invalid at dofs/head/trajectory/v_mps/1: True is not of type"):
        broken = json.loads(json.dumps(SAMPLES["phase"]))
        broken["dofs"]["head"]["trajectory"]["v_mps"][1] = True
        messages.validate("phase", broken)


def test_validating_valid_messages_imports_no_jsonschema() -> None:
    code = ("import sys; from pantomon_core.io import messages, events; "
            "e = messages.test_event('t', 'start', 1.0, {'kind': 'release', 'amplitude_m': 0.02}); "
            "events.check_events([e, messages.test_event('t', 'end', 9.0)]); "
            "print('jsonschema' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_another_draft_or_a_non_json_value_in_a_comparison_is_left_to_jsonschema() -> None:
    with pytest.raises(Undecided):
        conforms({"$schema": "http://json-schema.org/draft-07/schema#", "items": [{"type": "string"}]}, [1])
    with pytest.raises(Undecided):
        conforms({"const": [1, 2]}, [1, (2,)])
    assert conforms({"const": [1, 2]}, [1, 2.0]) is True


@pytest.mark.parametrize(("schema", "value", "valid"), [
    ({"enum": [{"x": 1}]}, {"x": 1, "y": 2}, False), ({"enum": [{"x": 1}]}, {"x": 1.0}, True),
    ({"const": {"x": 1}}, {}, False), ({"enum": [1]}, True, False), ({"const": False}, 0, False),
    ({"enum": [[1, True]]}, [1, 1], False), ({"enum": [[1, True]]}, [1.0, True], True), ({"const": None}, 0, False),
    ({"enum": ["a"]}, ["a"], False), ({"type": "integer"}, 2.0, True), ({"type": "integer"}, 2.5, False),
    ({"type": "number"}, False, False), ({"minimum": 0}, -1, False), ({"minimum": 0}, True, True),
    ({"maxLength": 2}, "abc", False), ({"maxLength": 2}, 123, True), ({"pattern": "^a$"}, "a\n", True),
])
def test_equality_and_types_follow_jsonschema(schema: dict[str, Any], value: Any, valid: bool) -> None:
    assert reference(schema, value) is valid  # the reference's reading, as written here
    assert agree(schema, value) is valid
