"""The parameter set: the paper's operating point as default, files, and refusal of invalid values."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pantomon_core.errors import ParameterError
from pantomon_core.model.params import PantographParams, load_params, save_params

POSITIVE = ("m_p", "m_s", "k_p", "k_s")
DAMPING = ("c_p", "c_s")


def test_default_is_the_papers_operating_point() -> None:
    p = PantographParams()
    assert (p.m_p, p.m_s, p.k_p, p.k_s, p.c_p, p.c_s) == (8.0621, 15.0, 256.99, 3242.0, 52.81, 0.0)
    assert p.as_dict() == {"m_p": 8.0621, "m_s": 15.0, "k_p": 256.99, "k_s": 3242.0, "c_p": 52.81, "c_s": 0.0}


def test_frozen() -> None:
    p = PantographParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.m_p = 1.0  # type: ignore[misc]


def test_integers_become_floats() -> None:
    p = PantographParams(m_s=15)
    assert isinstance(p.m_s, float) and p.m_s == 15.0


@pytest.mark.parametrize("name", POSITIVE)
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_non_positive_mass_or_stiffness_refused_naming_the_field(name: str, value: float) -> None:
    with pytest.raises(ParameterError, match=rf"parameter {name} \(.*\) must be positive, got {value!r}"):
        PantographParams(**{name: value})


@pytest.mark.parametrize("name", DAMPING)
def test_negative_damping_refused_naming_the_field(name: str) -> None:
    with pytest.raises(ParameterError, match=rf"parameter {name} \(.*\) must not be negative, got -0.5"):
        PantographParams(**{name: -0.5})


@pytest.mark.parametrize("name", DAMPING)
def test_zero_damping_allowed(name: str) -> None:
    assert getattr(PantographParams(**{name: 0.0}), name) == 0.0


@pytest.mark.parametrize("name", POSITIVE + DAMPING)
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_refused_naming_the_field(name: str, value: float) -> None:
    with pytest.raises(ParameterError, match=rf"parameter {name} \(.*\) must be finite"):
        PantographParams(**{name: value})


@pytest.mark.parametrize("value", ["8", None, True, [1.0]])
def test_non_numbers_refused(value: object) -> None:
    with pytest.raises(ParameterError, match=r"parameter m_p \(.*\) must be a number"):
        PantographParams(m_p=value)  # type: ignore[arg-type]


def test_replace_is_validated() -> None:
    p = PantographParams().replace(c_p=5.0)
    assert p.c_p == 5.0 and p.k_p == 256.99
    with pytest.raises(ParameterError, match="k_s"):
        PantographParams().replace(k_s=-1.0)


def test_from_mapping_refuses_unknown_keys_and_non_mappings() -> None:
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) k_x, mass; known: c_p, c_s, k_p"):
        PantographParams.from_mapping({"mass": 1.0, "k_x": 2.0})
    with pytest.raises(ParameterError, match="expected a mapping"):
        PantographParams.from_mapping([1.0, 2.0])


@pytest.mark.parametrize("suffix", [".yaml", ".yml", ".json"])
def test_save_load_round_trip(tmp_path, suffix: str) -> None:
    p = PantographParams(m_p=9.5, k_p=300.25, c_p=40.0, c_s=1.5)
    path = tmp_path / f"p{suffix}"
    save_params(p, path)
    assert load_params(path) == p
    if suffix == ".json":
        assert json.loads(path.read_text())["k_p"] == 300.25


def test_partial_and_empty_files_keep_defaults(tmp_path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text("# only the frame mass\nm_p: 10.5   # kg\n")
    assert load_params(path) == PantographParams(m_p=10.5)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert load_params(empty) == PantographParams()


def test_file_with_invalid_value_names_file_and_field(tmp_path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("c_p: -3\n")
    with pytest.raises(ParameterError, match=r"bad\.yaml.*parameter c_p .*must not be negative"):
        load_params(path)
    nan = tmp_path / "nan.yaml"
    nan.write_text("k_s: .nan\n")
    with pytest.raises(ParameterError, match=r"parameter k_s .*must be finite"):
        load_params(nan)
    nan_json = tmp_path / "nan.json"
    nan_json.write_text('{"m_s": NaN}')
    with pytest.raises(ParameterError, match=r"parameter m_s .*must be finite"):
        load_params(nan_json)
    text = tmp_path / "text.yaml"
    text.write_text("m_p: heavy\n")
    with pytest.raises(ParameterError, match=r"parameter m_p .*must be a number"):
        load_params(text)


def test_unreadable_or_unparsable_files(tmp_path) -> None:
    with pytest.raises(ParameterError, match="cannot read parameter file"):
        load_params(tmp_path / "missing.yaml")
    with pytest.raises(ParameterError, match="cannot read parameter file"):
        load_params(tmp_path)  # a directory
    bad = tmp_path / "bad.yaml"
    bad.write_text("m_p: [1, 2\n")
    with pytest.raises(ParameterError, match="is not valid yaml"):
        load_params(bad)
    bad_json = tmp_path / "bad.json"
    bad_json.write_text("{m_p: 1}")
    with pytest.raises(ParameterError, match="is not valid json"):
        load_params(bad_json)
    listing = tmp_path / "list.yaml"
    listing.write_text("- 1\n- 2\n")
    with pytest.raises(ParameterError, match="expected a mapping"):
        load_params(listing)


positive = st.floats(min_value=1e-3, max_value=1e6, allow_nan=False)
non_negative = st.floats(min_value=0.0, max_value=1e6, allow_nan=False)


@settings(max_examples=50, deadline=None)
@given(positive, positive, positive, positive, non_negative, non_negative)
def test_mapping_round_trip(m_p: float, m_s: float, k_p: float, k_s: float, c_p: float, c_s: float) -> None:
    p = PantographParams(m_p, m_s, k_p, k_s, c_p, c_s)
    assert PantographParams.from_mapping(p.as_dict()) == p
