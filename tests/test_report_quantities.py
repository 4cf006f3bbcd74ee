"""Thresholds with units (acceptance limits, diff thresholds) and plan values with units."""

from __future__ import annotations

import pytest
from isoplan.runner.report.plan_units import unit_at, with_unit
from isoplan.runner.report.quantities import amount_in, is_relative, split_limit
from isoplan.spec.metrics.names import canonical
from isoplan.spec.units import UnitError


@pytest.mark.parametrize(
    "text, op, rest",
    [("< 20 mm", "<", "20 mm"), (">=90 %", ">=", "90 %"), ("≤ 2 deg", "<=", "2 deg")],
)
def test_split_limit(text: str, op: str, rest: str) -> None:
    assert split_limit(text) == (op, rest)


def test_a_limit_needs_a_comparison() -> None:
    with pytest.raises(UnitError, match="not a limit"):
        split_limit("20 mm")


@pytest.mark.parametrize(
    "text, unit, value",
    [("2 mm", "m", 0.002), ("2mm", "m", 0.002), ("0.5 deg", "deg", 0.5), ("90 %", "1", 0.9),
     ("0.25", "1", 0.25), ("1.5 s", "s", 1.5), ("100 ms", "s", 0.1), (3, "1", 3.0)],
)  # fmt: skip
def test_amount_in_the_metric_unit(text: str | int, unit: str, value: float) -> None:
    assert amount_in(text, unit) == pytest.approx(value)


def test_amount_of_the_wrong_dimension() -> None:
    with pytest.raises(UnitError, match="is a duration"):
        amount_in("2 s", "m")


def test_percent_is_relative_except_on_rates() -> None:
    assert is_relative("10 %", "m") and is_relative("5%", "s")
    assert not is_relative("5 %", "1") and not is_relative("2 mm", "m") and not is_relative(3, "m")


def test_spelled_out_names() -> None:
    assert canonical("position_accuracy") == "A_p"
    assert canonical("pose.orientation_repeatability") == "pose.R_o"
    assert canonical("detection_rate") == "detection_rate"


def test_plan_values_get_their_unit_from_the_plan_schema() -> None:
    assert unit_at("robot.width") == "m" and unit_at("robot.rated_load") == "kg"
    assert unit_at("conditions.temperature") == "degC"
    assert unit_at("facility.landmarks.x") == "m"
    assert with_unit(0.62, "m") == "620 mm" and with_unit(1.1, "m") == "1.1 m"
    assert with_unit(22.0, "degC") == "22 °C" and with_unit(0.1, "deg") == "0.1°"
    assert with_unit(True, None) == "True" and with_unit(None, "m") == ""
