"""Property tests (hypothesis) on the core: reconstruction invariants, the indices' symmetry and
scaling, JSON message parsing and parameter-file parsing of arbitrary input.

Runs are derandomised (the same examples every run, so CI is not flaky) and small (``max_examples``
modest); the whole file takes a few seconds.
"""

from __future__ import annotations

import json
import math
import tempfile
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pantomon_core.errors import AnalysisError, MessageError, ParameterError
from pantomon_core.io import messages
from pantomon_core.method.phase_plot import ReferencePoint, discrepancy, pair_distances, reference_points
from pantomon_core.method.reconstruction import DofTrajectory, Reconstruction, reconstruct
from pantomon_core.model.constants import STANDARD_GRAVITY_MPS2
from pantomon_core.model.faults import apply_faults
from pantomon_core.model.params import PantographParams, load_params
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import Recording, SimulationConfig, simulate_test

G = STANDARD_GRAVITY_MPS2
PROPS = settings(max_examples=15, deadline=None, derandomize=True,
                 suppress_health_check=[HealthCheck.too_slow])
FAST = settings(max_examples=200, deadline=None, derandomize=True)


@cache
def _recording(hold_s: float, noise: float) -> Recording:
    sensor = AccelerometerModel.with_noise_std(noise, 500.0)
    config = SimulationConfig(rate_hz=500.0, duration_s=20.0, seed=7, frame_sensor=sensor, head_sensor=sensor)
    return simulate_test(apply_faults(PantographParams()), Release(0.02, hold_s), config)


@cache
def _base(hold_s: float, noise: float) -> Reconstruction:
    r = _recording(hold_s, noise)
    return reconstruct(r.t_s, r.frame_specific_force[:, 2], r.head_specific_force[:, 2])


CASES = st.sampled_from([(2.0, 0.0), (2.0, 0.003), (0.0, 0.003)])  # (hold, noise): with a hold or from the release


def _close(a: np.ndarray, b: np.ndarray, rel: float) -> None:
    n = min(a.shape[0], b.shape[0])
    assert n > 0.9 * max(a.shape[0], b.shape[0])
    scale = float(np.max(np.abs(b[:n])))
    assert float(np.max(np.abs(a[:n] - b[:n]))) <= rel * scale


# --- reconstruction invariants ----------------------------------------------------------------------------

@PROPS
@given(case=CASES, k=st.floats(0.1, 5.0))
def test_scaling_the_accelerations_scales_x_and_v(case: tuple[float, float], k: float) -> None:
    """The motion (reading minus gravity) times k: displacement, velocity and pair distances times k."""
    r = _recording(*case)
    base = _base(*case)
    f, h = r.frame_specific_force[:, 2], r.head_specific_force[:, 2]
    rec = reconstruct(r.t_s, G + k * (f - G), G + k * (h - G))
    assert rec.release_index == base.release_index
    for dof, ref in ((rec.frame, base.frame), (rec.head, base.head)):
        _close(dof.x_m, k * ref.x_m, 1e-6)
        _close(dof.v_mps, k * ref.v_mps, 1e-6)
        np.testing.assert_allclose(pair_distances(reference_points(dof)),
                                   k * np.array(pair_distances(reference_points(ref))), rtol=1e-6)
    assert rec.initial_displacement_m[0] == pytest.approx(k * base.initial_displacement_m[0], rel=1e-6)


@PROPS
@given(case=st.sampled_from([(2.0, 0.0), (2.0, 0.003)]),
       shift=st.one_of(st.floats(-1e3, 1e3), st.floats(1.5e9, 2.1e9)))
def test_time_shift_changes_nothing(case: tuple[float, float], shift: float) -> None:
    """Stamps on another clock (seconds since boot, since the epoch): the same motion, from the release.

    With noise the settling instant may move by a sample when the shifted stamps round differently, which
    moves the fitted rest constraints a little; hence 0.5 % there."""
    r = _recording(*case)
    base = _base(*case)
    rec = reconstruct(r.t_s + shift, r.frame_specific_force[:, 2], r.head_specific_force[:, 2])
    assert rec.release_index == base.release_index
    assert rec.release_time_s == pytest.approx(base.release_time_s, abs=1e-3)
    rel = 1e-4 if case[1] == 0.0 else 5e-3
    for dof, ref in ((rec.frame, base.frame), (rec.head, base.head)):
        _close(dof.t_s, ref.t_s, 1e-4)
        _close(dof.x_m, ref.x_m, rel)
        _close(dof.v_mps, ref.v_mps, rel)


@pytest.mark.parametrize("noise", [0.0, 0.003])
def test_time_shift_changes_nothing_from_the_release(noise: float) -> None:
    r = _recording(0.0, noise)
    base = _base(0.0, noise)
    rec = reconstruct(r.t_s + 1.0, r.frame_specific_force[:, 2], r.head_specific_force[:, 2])
    _close(rec.frame.x_m, base.frame.x_m, 5e-3)


@PROPS
@given(case=CASES, bias_f=st.floats(-0.5, 0.5), bias_h=st.floats(-0.5, 0.5))
def test_constant_bias_changes_nothing(case: tuple[float, float], bias_f: float, bias_h: float) -> None:
    """A constant bias on either accelerometer (or local gravity other than standard) is removed."""
    r = _recording(*case)
    base = _base(*case)
    rec = reconstruct(r.t_s, r.frame_specific_force[:, 2] + bias_f, r.head_specific_force[:, 2] + bias_h)
    assert rec.release_index == base.release_index
    for dof, ref in ((rec.frame, base.frame), (rec.head, base.head)):
        _close(dof.x_m, ref.x_m, 1e-6)
        _close(dof.v_mps, ref.v_mps, 1e-6)


@PROPS
@given(n=st.integers(0, 40), rate=st.floats(20.0, 2000.0))
def test_reconstruct_refuses_flat_or_short_input_with_analysis_error(n: int, rate: float) -> None:
    """Whatever the length and rate of a flat recording, reconstruct refuses it with the reason."""
    t = np.arange(n) / rate
    with pytest.raises(AnalysisError):
        reconstruct(t, np.full(n, G), np.full(n, G))


# --- indices: symmetry and scaling ------------------------------------------------------------------------

DIST = st.floats(1e-6, 1.0)
POS_LISTS = st.lists(DIST, min_size=0, max_size=12)


@FAST
@given(d=POS_LISTS)
def test_discrepancy_of_a_reference_with_itself_is_zero(d: list[float]) -> None:
    assert discrepancy(d, d) == [0.0] * len(d)


@FAST
@given(pairs=st.lists(st.tuples(DIST, DIST), max_size=12), k=st.floats(1e-3, 1e3))
def test_discrepancy_is_scale_free(pairs: list[tuple[float, float]], k: float) -> None:
    """Indices are relative: a test at k times the amplitude (linear model) gives the same indices."""
    d = [p[0] for p in pairs]
    ref = [p[1] for p in pairs]
    np.testing.assert_allclose(discrepancy([k * x for x in d], [k * x for x in ref]), discrepancy(d, ref),
                               rtol=1e-9, atol=1e-9)


@FAST
@given(ref=POS_LISTS, e=st.floats(0.0, 0.99))
def test_discrepancy_symmetric_about_the_reference(ref: list[float], e: float) -> None:
    """A distance e above or e below the reference is the same discrepancy, 100 e %."""
    up = discrepancy([r * (1 + e) for r in ref], ref)
    down = discrepancy([r * (1 - e) for r in ref], ref)
    np.testing.assert_allclose(up, down, rtol=1e-9, atol=1e-7)
    np.testing.assert_allclose(up, [100 * e] * len(ref), rtol=1e-9, atol=1e-7)


@FAST
@given(d=st.lists(DIST, max_size=12), ref=st.lists(st.floats(0.0, 1.0), max_size=12))
def test_discrepancy_non_negative_and_of_the_shared_pairs(d: list[float], ref: list[float]) -> None:
    out = discrepancy(d, ref)
    assert all(x >= 0 for x in out)
    assert len(out) == sum(1 for r in ref[: len(d)] if r > 0)


POINTS = st.lists(st.tuples(st.floats(-1.0, 1.0), st.floats(-1e-3, 1e-3)), max_size=15).map(
    lambda xs: [ReferencePoint(str(i), float(i), x, v) for i, (x, v) in enumerate(xs)])


@FAST
@given(points=POINTS, k=st.floats(-100.0, 100.0), offset=st.floats(-1.0, 1.0))
def test_pair_distances_scale_with_amplitude_and_ignore_offsets(points: list[ReferencePoint], k: float,
                                                                 offset: float) -> None:
    d = pair_distances(points)
    assert len(d) == len(points) // 2
    assert all(x >= 0 for x in d)
    scaled = [ReferencePoint(p.label, p.t_s, k * p.x_m, k * p.v_mps) for p in points]
    np.testing.assert_allclose(pair_distances(scaled), [abs(k) * x for x in d], rtol=1e-9, atol=1e-12)
    moved = [ReferencePoint(p.label, p.t_s, p.x_m + offset, p.v_mps) for p in points]
    np.testing.assert_allclose(pair_distances(moved), d, rtol=1e-9, atol=1e-9)


@FAST
@given(points=POINTS)
def test_pair_distances_are_of_disjoint_pairs(points: list[ReferencePoint]) -> None:
    """A-B, C-D, ...: a trailing unpaired point adds nothing; a pair is its points' phase-plane distance."""
    d = pair_distances(points)
    for i, di in enumerate(d):
        a, b = points[2 * i], points[2 * i + 1]
        assert di == pytest.approx(math.hypot(b.x_m - a.x_m, b.v_mps - a.v_mps))
    assert pair_distances(points[: 2 * len(d)]) == d


@PROPS
@given(amp=st.floats(1e-4, 0.1), sign=st.sampled_from([1.0, -1.0]), zeta=st.floats(0.01, 0.3),
       f_hz=st.floats(0.3, 5.0))
def test_reference_points_scale_free(amp: float, sign: float, zeta: float, f_hz: float) -> None:
    """On a damped oscillation, the reference points fall at the same instants at any amplitude or sign,
    and their displacements and pair distances scale with it."""
    rate = 500.0
    t = np.arange(0.0, 4.0 / f_hz, 1.0 / rate)
    w = 2 * math.pi * f_hz
    wd = w * math.sqrt(1 - zeta**2)
    x = np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta * w / wd * np.sin(wd * t))  # from rest at x = 1
    v = np.gradient(x, t)
    v[0] = 0.0
    unit = reference_points(DofTrajectory(t, x, v, np.zeros_like(t)))
    k = sign * amp
    scaled = reference_points(DofTrajectory(t, k * x, k * v, np.zeros_like(t)))
    assert [p.label for p in scaled] == [p.label for p in unit]
    np.testing.assert_allclose([p.t_s for p in scaled], [p.t_s for p in unit], atol=1e-9)
    np.testing.assert_allclose([p.x_m for p in scaled], [k * p.x_m for p in unit], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(pair_distances(scaled), [amp * d for d in pair_distances(unit)], rtol=1e-9)
    assert len(unit) >= 4  # four half-periods of motion: the points exist to compare


# --- JSON messages ----------------------------------------------------------------------------------------

SCHEMAS = st.sampled_from([*messages.SCHEMA_NAMES, "no_such_schema"])
JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False, allow_infinity=False) | st.text(),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=12), children, max_size=5),
    max_leaves=20,
)


def _decode_or_message_error(name: str, text: str) -> dict[str, Any] | None:
    try:
        return messages.decode(name, text)
    except MessageError:
        return None


@FAST
@given(name=SCHEMAS, text=st.text(max_size=200))
def test_decode_of_arbitrary_text_raises_only_message_error(name: str, text: str) -> None:
    msg = _decode_or_message_error(name, text)
    assert msg is None or isinstance(msg, dict)


@FAST
@given(name=SCHEMAS, value=JSON_VALUES)
def test_decode_of_arbitrary_json_raises_only_message_error(name: str, value: Any) -> None:
    """Any JSON document: a message that then encodes again (it conforms), or MessageError."""
    msg = _decode_or_message_error(name, json.dumps(value))
    if msg is not None:
        assert json.loads(messages.encode(name, msg)) == msg


@FAST
@given(field=st.sampled_from(["schema", "test_id", "event", "stamp_s", "excitation", "reason", "extra"]),
       value=JSON_VALUES)
def test_decode_of_a_test_event_with_one_field_replaced(field: str, value: Any) -> None:
    event = messages.test_event("t-1", "start", 12.5, {"kind": "release", "amplitude_m": 0.02})
    event[field] = value
    msg = _decode_or_message_error("test_event", json.dumps(event))
    if msg is not None:
        assert json.loads(messages.encode("test_event", msg)) == msg


@FAST
@given(depth=st.integers(1, 5000), opener=st.sampled_from(["[", '{"a":']))
def test_decode_of_deeply_nested_json(depth: int, opener: str) -> None:
    _decode_or_message_error("verdict", opener * depth)


@pytest.mark.parametrize("text", [
    '{"schema": "pantomon/test_event/1", "test_id": "a", "event": "start", "stamp_s": NaN}',
    '{"schema": "pantomon/test_event/1", "test_id": "a", "event": "start", "stamp_s": Infinity}',
    '{"schema": "pantomon/test_event/1", "test_id": "a", "event": "start", "stamp_s": 1, '
    '"excitation": {"kind": "release", "amplitude_m": -Infinity}}',
])
def test_decode_refuses_non_json_numbers(text: str) -> None:
    with pytest.raises(MessageError):
        messages.decode("test_event", text)


# --- parameter files --------------------------------------------------------------------------------------

def _load(text: str, suffix: str) -> PantographParams | None:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"params{suffix}"
        path.write_text(text, encoding="utf-8")
        try:
            return load_params(path)
        except ParameterError:
            return None


# A YAML date that does not exist, an integer beyond float range and deep nesting are tested one by one in
# test_load_params_known_escapes below; the generated inputs leave those classes out.
def _no_known_bug(text: str) -> bool:
    import re

    date = re.search(r"\b\d{4}-\d{1,2}-\d{1,2}\b", text) is not None
    huge = re.search(r"\d{300,}", text.replace("_", "")) is not None
    deep = max(text.count("["), text.count("{")) > 200
    return not (date or huge or deep)


SUFFIXES = st.sampled_from([".yaml", ".yml", ".json", ".txt"])
SCALARS = st.one_of(
    st.sampled_from(["1", "-1", "0", "1e3", ".inf", "-.inf", ".nan", "NaN", "true", "null", "~", "''", "x", "[]",
                     "{}", "[1, 2]", "0x1F", "0o17", "1_000", "12:30:00", "!!float 3", "!!str 3", "&a 1", "*a",
                     "!!binary aGk=", "!!python/name:os.system", "2001-12-14", '"\\u0000"']),
    st.integers(-10**12, 10**12).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(max_size=20).map(json.dumps),
)
NAMES = st.sampled_from(["m_p", "m_s", "k_p", "k_s", "c_p", "c_s", "M_P", "x", "1", "null", "''"])


@FAST
@given(text=st.text(max_size=200).filter(_no_known_bug), suffix=SUFFIXES)
def test_load_params_of_arbitrary_text_raises_only_parameter_error(text: str, suffix: str) -> None:
    p = _load(text, suffix)
    assert p is None or isinstance(p, PantographParams)


@FAST
@given(items=st.lists(st.tuples(NAMES, SCALARS), max_size=8), suffix=SUFFIXES)
def test_load_params_of_arbitrary_mappings(items: list[tuple[str, str]], suffix: str) -> None:
    """YAML mappings of names to any scalar: valid parameters, or ParameterError naming the problem."""
    text = "\n".join(f"{k}: {v}" for k, v in items)
    if not _no_known_bug(text):
        return
    p = _load(text, suffix)
    if p is not None:
        for v in p.as_dict().values():
            assert math.isfinite(v) and v >= 0


@FAST
@given(values=st.dictionaries(st.sampled_from(["m_p", "m_s", "k_p", "k_s", "c_p", "c_s"]), JSON_VALUES, max_size=6))
def test_load_params_of_arbitrary_json(values: dict[str, Any]) -> None:
    p = _load(json.dumps(values), ".json")
    if p is not None:
        for k, v in values.items():
            assert getattr(p, k) == v


@pytest.mark.parametrize(("content", "suffix"), [
    (b"m_p: 2001-02-30\n", ".yaml"),          # yaml.safe_load: ValueError (no such day)
    (b"m_p: 1" + b"0" * 400 + b"\n", ".yaml"),  # OverflowError in math.isfinite
    (b'{"m_p": 1' + b"0" * 400 + b"}", ".json"),
    (b"[" * 100_000, ".json"),                 # RecursionError
    (b"\xff\xfe m_p: 1", ".yaml"),             # not UTF-8: UnicodeDecodeError
])
def test_load_params_known_escapes(content: bytes, suffix: str) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"p{suffix}"
        path.write_bytes(content)
        with pytest.raises(ParameterError):
            load_params(path)


_COMMANDS = st.lists(st.tuples(st.sampled_from(["receive", "block"]), st.integers(0, 2),
                               st.one_of(st.none(), st.integers(-50, 400)), st.integers(1, 60)), max_size=60)


@given(ops=_COMMANDS)
@settings(max_examples=200, deadline=None)
def test_command_schedule_knows_whether_it_is_engaged(ops: list[tuple[str, int, int | None, int]]) -> None:
    """Whatever arrives and is consumed, ``engaged()`` says whether the current or any queued command holds or
    pushes the frame (kept as a count, not recomputed)."""
    from pantomon_core.rig.commands import CommandSchedule, ShakerCommand, ShakerMode

    sched = CommandSchedule(timeout_ns=10_000_000_000)
    now = 0
    for op, mode, stamp_ms, n in ops:
        if op == "receive":
            cmd = ShakerCommand(ShakerMode(mode), 0.01 * mode, 0.0, 0.0)
            sched.receive(cmd, None if stamp_ms is None else now + stamp_ms * 1_000_000, now, steady_s=now * 1e-9)
        else:
            sched.block(now, 1e6, n)
            now += n * 1_000_000
        queued = any(c.mode != ShakerMode.RELEASED for c in sched._cmds)
        assert sched.engaged() == (sched.current.mode != ShakerMode.RELEASED or queued)
