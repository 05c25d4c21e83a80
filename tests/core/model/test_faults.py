"""The fault library: what each fault does to the plant, composition, and refused specifications."""

from __future__ import annotations

import math

import pytest

from pantomon_core.errors import ParameterError
from pantomon_core.model.faults import (
    REFERENCE_DISPLACEMENT_M,
    Fault,
    FaultKind,
    PlantModel,
    apply_faults,
    parse_fault_kind,
)
from pantomon_core.model.params import PantographParams

HEALTHY = PantographParams()


@pytest.mark.parametrize(
    ("spec", "field", "value"),
    [
        ("dashpot_leak=0.9", "c_p", 52.81 * 0.1),
        ("principal_spring_loss=0.25", "k_p", 256.99 * 0.75),
        ("head_spring_loss=0.5", "k_s", 1621.0),  # one of the two springs broken
        ("head_mass_change=0.2", "m_s", 18.0),
        ("head_mass_change=-0.1", "m_s", 13.5),
    ],
)
def test_linear_fault_changes_one_parameter(spec: str, field: str, value: float) -> None:
    plant = apply_faults(HEALTHY, [Fault.parse(spec)])
    assert getattr(plant.params, field) == pytest.approx(value, rel=1e-14)
    others = {k: v for k, v in plant.params.as_dict().items() if k != field}
    assert others == {k: v for k, v in HEALTHY.as_dict().items() if k != field}
    assert plant.is_linear and plant.hinge_friction_n == 0.0 and plant.head_free_play_m == 0.0


def test_nonlinear_faults_scale_with_the_reference_displacement() -> None:
    assert REFERENCE_DISPLACEMENT_M == 0.02
    plant = apply_faults(HEALTHY, [Fault.parse("hinge_friction=0.3"), Fault.parse("head_free_play=0.05")])
    assert plant.hinge_friction_n == pytest.approx(0.3 * 256.99 * 0.02, rel=1e-14)
    assert plant.head_free_play_m == pytest.approx(0.05 * 0.02, rel=1e-14)
    assert plant.params == HEALTHY
    assert not plant.is_linear


def test_faults_compose() -> None:
    faults = [Fault.parse("dashpot_leak=0.5"), Fault.parse("dashpot_leak=0.5"),
              Fault.parse("head_spring_loss=0.5"), Fault.parse("hinge_friction=0.1"),
              Fault.parse("hinge_friction=0.2")]
    plant = apply_faults(HEALTHY, faults)
    assert plant.params.c_p == pytest.approx(52.81 * 0.25, rel=1e-14)
    assert plant.params.k_s == pytest.approx(1621.0, rel=1e-14)
    assert plant.hinge_friction_n == pytest.approx(0.3 * 256.99 * 0.02, rel=1e-14)
    assert plant.faults == tuple(faults)
    assert apply_faults(HEALTHY) == PlantModel(HEALTHY)


def test_full_dashpot_leak_is_allowed() -> None:
    assert apply_faults(HEALTHY, [Fault(FaultKind.DASHPOT_LEAK, 1.0)]).params.c_p == 0.0


def test_parse_and_str_round_trip() -> None:
    f = Fault.parse(" head_spring_loss = 0.5")
    assert f == Fault(FaultKind.HEAD_SPRING_LOSS, 0.5)
    assert str(f) == "head_spring_loss=0.5"
    assert Fault.parse(str(f)) == f
    assert Fault("dashpot_leak", 1).kind is FaultKind.DASHPOT_LEAK  # type: ignore[arg-type]
    assert [k.is_linear for k in FaultKind] == [True, True, True, True, False, False]


@pytest.mark.parametrize("kind", ["dashpot_leak", "principal_spring_loss", "head_spring_loss", "hinge_friction",
                                  "head_free_play"])
@pytest.mark.parametrize("severity", [-0.1, 1.5])
def test_fraction_out_of_range_refused(kind: str, severity: float) -> None:
    with pytest.raises(ParameterError, match=rf"fault {kind}: severity must be a fraction in \[0, 1\], got "
                                             rf"{severity!r}"):
        Fault.parse(f"{kind}={severity}")


def test_head_mass_change_must_stay_above_minus_one() -> None:
    with pytest.raises(ParameterError, match="fault head_mass_change: severity must be > -1, got -1.0"):
        Fault.parse("head_mass_change=-1")
    assert Fault.parse("head_mass_change=3").severity == 3.0


@pytest.mark.parametrize("severity", [math.nan, math.inf, True, "0.5"])
def test_non_finite_or_non_number_severity_refused(severity: object) -> None:
    with pytest.raises(ParameterError, match="fault dashpot_leak: severity must be a finite number"):
        Fault(FaultKind.DASHPOT_LEAK, severity)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="severity must be a finite number"):
        Fault.parse("dashpot_leak=nan")


def test_unknown_kind_refused_with_the_known_ones() -> None:
    known = ", ".join(k.value for k in FaultKind)
    with pytest.raises(ParameterError, match=rf"unknown fault kind 'worn_strip'; known: {known}"):
        Fault.parse("worn_strip=0.5")
    with pytest.raises(ParameterError, match="unknown fault kind"):
        parse_fault_kind("DASHPOT_LEAK")
    with pytest.raises(ParameterError, match="unknown fault kind 'bogus'"):
        Fault("bogus", 0.5)  # type: ignore[arg-type]


def test_malformed_specifications_refused() -> None:
    with pytest.raises(ParameterError, match=r"fault 'dashpot_leak': expected KIND=SEVERITY"):
        Fault.parse("dashpot_leak")
    with pytest.raises(ParameterError, match=r"fault 'dashpot_leak=lots': severity 'lots' is not a number"):
        Fault.parse("dashpot_leak=lots")


@pytest.mark.parametrize(("spec", "field"), [("principal_spring_loss=1", "k_p"), ("head_spring_loss=1", "k_s")])
def test_fault_leading_to_an_invalid_parameter_is_refused(spec: str, field: str) -> None:
    with pytest.raises(ParameterError, match=rf"fault {spec}: parameter {field} .*must be positive"):
        apply_faults(HEALTHY, [Fault.parse(spec)])
