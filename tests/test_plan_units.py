"""Quantities with units (spec/units.py): parsing, SI conversion, errors naming the units."""

from __future__ import annotations

import math

import pytest
from isoplan.spec import units
from isoplan.spec.units import UnitError, convert, length_unit_scope


@pytest.mark.parametrize(
    ("text", "dim", "expected"),
    [
        ("620 mm", units.LENGTH, 0.62),
        ("1.1 m", units.LENGTH, 1.1),
        ("12cm", units.LENGTH, 0.12),
        ("1.2 m/s", units.SPEED, 1.2),
        ("3.6 km/h", units.SPEED, 1.0),
        ("90 deg", units.ANGLE, 90.0),
        ("90°", units.ANGLE, 90.0),
        ("3.141592653589793 rad", units.ANGLE, 180.0),
        ("40 kg", units.MASS, 40.0),
        ("500 g", units.MASS, 0.5),
        ("22 degC", units.TEMPERATURE, 22.0),
        ("-5 °C", units.TEMPERATURE, -5.0),
        ("45 %", units.PERCENT, 45.0),
        ("450 lx", units.ILLUMINANCE, 450.0),
        ("2 klx", units.ILLUMINANCE, 2000.0),
        ("500 ms", units.DURATION, 0.5),
        ("2 min", units.DURATION, 120.0),
        ("100 Hz", units.FREQUENCY, 100.0),
        ("1e3 mm", units.LENGTH, 1.0),
        (".5 m", units.LENGTH, 0.5),
    ],
)
def test_converts_to_si(text: str, dim: units.Dimension, expected: float) -> None:
    assert math.isclose(convert(text, dim), expected, rel_tol=1e-12)


def test_bare_number_names_the_accepted_units() -> None:
    with pytest.raises(
        UnitError, match=r"620 has no unit: write a length with one of mm, cm, m, km"
    ):
        convert(620, units.LENGTH)
    with pytest.raises(UnitError, match="'1.5' has no unit"):
        convert("1.5", units.SPEED)


def test_wrong_dimension_names_both() -> None:
    with pytest.raises(
        UnitError, match=r"'40 kg' is a mass, expected a length \(units: mm, cm, m, km\)"
    ):
        convert("40 kg", units.LENGTH)


def test_unknown_unit_and_garbage() -> None:
    with pytest.raises(UnitError, match="unknown unit 'furlong'"):
        convert("3 furlong", units.LENGTH)
    with pytest.raises(
        UnitError, match=r"'fast' is not a speed: write a number and a unit, e.g. '1.2 m/s'"
    ):
        convert("fast", units.SPEED)
    with pytest.raises(UnitError, match="is not a quantity"):
        units.parse_quantity("fast")
    with pytest.raises(UnitError, match="expected a speed"):
        convert(True, units.SPEED)
    with pytest.raises(UnitError, match="expected a length"):
        convert(["1 m"], units.LENGTH)


def test_length_unit_relative_lengths() -> None:
    with length_unit_scope(1.5):
        assert convert("0.3 L_U", units.LENGTH, allow_lu=True) == pytest.approx(0.45)
    with pytest.raises(UnitError, match="only inside tests"):
        convert("0.3 L_U", units.LENGTH)
    with length_unit_scope(None), pytest.raises(UnitError, match="L_U is unknown"):
        convert("0.3 L_U", units.LENGTH, allow_lu=True)


def test_parse_any_and_format() -> None:
    assert units.parse_any("2 mm") == (pytest.approx(0.002), units.LENGTH)
    assert units.parse_any("0.2 deg")[1] is units.ANGLE
    assert units.format_length(0.5) == "500mm"
    assert units.format_length(0.6705) == "670.5mm"
    with pytest.raises(UnitError):
        units.parse_any("2 parsecs")
