"""Plan models (spec/plan.py): SI values after loading, L_U, defaults, located errors."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
from isoplan.spec.errors import PlanError
from isoplan.spec.geometry import computed_length_unit
from isoplan.spec.plan import Plan, fields_at, load_plan, load_plan_text, plan_from_document
from isoplan.spec.source import load_document, load_document_text

PLANS = Path(__file__).resolve().parents[1] / "plans"


def full_data() -> dict[str, Any]:
    return copy.deepcopy(load_document(PLANS / "full.yaml").data)


def test_full_plan_in_si() -> None:
    plan = load_plan(PLANS / "full.yaml")
    r = plan.robot
    assert (r.model, r.firmware, r.width, r.length, r.height) == (
        "Courier X",
        "2.4.1",
        0.62,
        0.78,
        1.1,
    )
    assert (r.rated_speed, r.rated_load, r.mass) == (1.0, 40.0, 85.0)
    m = plan.facility.measurement
    assert (m.type, m.position_accuracy, m.orientation_accuracy, m.rate) == (
        "motion capture",
        0.001,
        0.1,
        100.0,
    )
    assert plan.facility.landmarks[1].theta == 180.0
    assert (
        plan.conditions.temperature,
        plan.conditions.humidity,
        plan.conditions.illumination,
    ) == (22.0, 45.0, 450.0)
    assert plan.defaults.seed == 20261214 and plan.defaults.retries == 2
    assert plan.tests.pose.accept == {
        "position_accuracy": "< 50 mm",
        "orientation_accuracy": "< 3 deg",
    }
    assert plan.diff.thresholds["position_accuracy"] == "2 mm"
    assert plan.simulator is not None and plan.zenoh is None
    assert plan.tests.narrow_passage.clearances == pytest.approx([0.5, 0.3, 0.2, 0.1, 0.05])
    assert plan.tests.mapping.area == (8.0, 6.0)


def test_plan_is_frozen() -> None:
    plan = load_plan(PLANS / "full.yaml")
    with pytest.raises(Exception, match="frozen"):
        plan.name = "other"  # type: ignore[misc]


@pytest.mark.parametrize(
    ("w", "lu"), [(0.62, 1.0), (0.5, 0.5), (0.501, 1.0), (0.3, 0.5), (1.2, 1.5), (1.0, 1.0)]
)
def test_length_unit_from_width(w: float, lu: float) -> None:
    assert computed_length_unit(w) == lu


def test_lu_defaults_follow_the_test_length_unit() -> None:
    data = full_data()
    data["robot"]["width"] = "501 mm"
    data["tests"]["mapping"]["length_unit"] = {"value": "1500 mm", "reason": "long robot"}
    plan = Plan.model_validate(data)
    assert plan.length_unit_of("pose") == 1.0
    assert plan.length_unit_of("mapping") == 1.5
    assert plan.length_unit_reason("mapping") == "long robot"
    assert plan.tests.mapping.area == (12.0, 9.0)  # 8 L_U x 6 L_U
    assert plan.tests.mapping.route_offset == 1.5
    assert plan.tests.narrow_passage.clearances[0] == pytest.approx(0.5)
    assert plan.tests.obstacle_detection.distance == 3.0


def test_length_unit_override_below_computed_names_both_values() -> None:
    data = full_data()
    data["tests"]["pose"]["length_unit"] = {"value": "800 mm", "reason": "small hall"}
    with pytest.raises(
        Exception, match=r"800 mm is below the L_U computed from robot.width: 1000 mm"
    ):
        Plan.model_validate(data)
    data = full_data()
    data["length_unit"] = {"value": "0.9 m", "reason": "x"}
    doc = load_document_text("isoplan: 1\n")
    doc.data = data
    with pytest.raises(PlanError) as err:
        plan_from_document(doc)
    assert any(
        i.field == "length_unit.value" and "900 mm" in i.message and "1000 mm" in i.message
        for i in err.value.issues
    )


def test_single_values_are_lists_and_loads_checked() -> None:
    data = full_data()
    data["tests"]["pose"]["paths"] = "straight"
    data["tests"]["pose"]["loads"] = ["20 kg", "rated"]
    plan = Plan.model_validate(data)
    assert plan.tests.pose.paths == ["straight"]
    data["tests"]["pose"]["loads"] = ["heavy"]
    with pytest.raises(Exception, match="a load is 'none', 'rated' or a mass"):
        Plan.model_validate(data)


def test_inline_object_needs_its_dimensions() -> None:
    data = full_data()
    data["tests"]["obstacle_detection"]["objects"] = [
        {"id": "pole", "shape": "vertical_cylinder", "height": "1 m"}
    ]
    with pytest.raises(
        Exception, match="a vertical_cylinder needs diameter, height; missing diameter"
    ):
        Plan.model_validate(data)


def test_combination_keys_are_checked_and_located() -> None:
    text = (
        (PLANS / "full.yaml")
        .read_text()
        .replace(
            "    directions: [ccw]\n",
            "    directions: [ccw]\n    exclude: [{path: straight, colour: red}]\n",
            1,
        )
    )
    with pytest.raises(PlanError) as err:
        load_plan_text(text, "full.yaml", str(PLANS))
    (issue,) = err.value.issues
    line = text.splitlines().index("    exclude: [{path: straight, colour: red}]") + 1
    assert issue.field == "tests.pose.exclude[0].colour" and issue.line == line
    assert "unknown key 'colour'" in issue.message


def test_several_errors_reported_at_once_with_did_you_mean() -> None:
    data = full_data()
    data["robot"]["widht"] = data["robot"].pop("width")
    data["conditions"]["temperature"] = 22
    data["tests"]["pose"]["trials"] = -1
    doc = load_document_text("isoplan: 1\n")
    doc.data = data
    with pytest.raises(PlanError) as err:
        plan_from_document(doc)
    text = str(err.value)
    assert "robot.widht: unknown key 'widht'; did you mean 'width'?" in text
    assert "robot.width: missing required key 'width'" in text
    assert "conditions.temperature: 22 has no unit" in text
    assert "tests.pose.trials: Input should be greater than or equal to 1" in text


def test_fields_at_walks_unions_and_lists() -> None:
    assert "shape" in fields_at(("tests", "obstacle_detection", "objects", 0))
    assert "paths" in fields_at(("tests", "pose"))
    assert fields_at(("robot", "width")) == []


def test_needs_a_test_and_a_known_standard() -> None:
    data = full_data()
    data["tests"] = {}
    with pytest.raises(Exception, match="a plan needs at least one test"):
        Plan.model_validate(data)
    data = full_data()
    data["standard"] = "ISO 18646-2:2019"
    with pytest.raises(Exception, match="ISO 18646-2:2024"):
        Plan.model_validate(data)


def test_acceptance_limits_and_diff_thresholds_are_checked() -> None:
    data = full_data()
    data["tests"]["pose"]["accept"] = {"position_accuracy": "<= 20 mm", "R_p": "< 0.05 m"}
    data["diff"] = {"thresholds": {"position_accuracy": "2 mm", "detection_rate": "0.05"}}
    Plan.model_validate(data)
    data["tests"]["pose"]["accept"] = {"A_pp": "< 20 mm"}  # a misspelt result is no criterion
    with pytest.raises(Exception, match=r"unknown result name 'A_pp' \(did you mean 'A_p'\?\)"):
        Plan.model_validate(data)
    data["tests"]["pose"]["accept"] = {"detection_rate": ">= 0.9"}  # not a clause-5 result
    with pytest.raises(Exception, match="results of pose: A_p, A_o, R_p, R_o"):
        Plan.model_validate(data)
    data["tests"]["pose"]["accept"] = {}
    data["tests"]["pose"]["accept"] = {"position_accuracy": "20 mm"}
    with pytest.raises(Exception, match="position_accuracy: '20 mm' is not a limit"):
        Plan.model_validate(data)
    data["tests"]["pose"]["accept"] = {"position_accuracy": "< 20 parsecs"}
    with pytest.raises(Exception, match="unknown unit 'parsecs'"):
        Plan.model_validate(data)
    data = full_data()
    data["diff"] = {"thresholds": {"A_p": "2 furlongs"}}
    with pytest.raises(Exception, match="threshold of A_p"):
        Plan.model_validate(data)
    data["diff"] = {"thresholds": {"pose.coverage": "2 %"}}
    with pytest.raises(Exception, match="unknown result name 'pose.coverage'"):
        Plan.model_validate(data)


def test_combinations_must_name_declared_objects_and_axes() -> None:
    text = (
        (PLANS / "full.yaml")
        .read_text()
        .replace(
            "    lateral: [centre, left_edge, right_edge]\n",
            "    lateral: [centre, left_edge, right_edge]\n    exclude: [{object: O9}]\n",
        )
    )
    with pytest.raises(PlanError) as err:
        load_plan_text(text, "full.yaml", str(PLANS))
    (issue,) = err.value.issues
    assert issue.field == "tests.obstacle_detection.exclude[0].object"
    assert "'O9' is not among objects (O1, O2, O3, O4, O5)" in issue.message
    data = full_data()
    data["tests"]["obstacle_avoidance"]["layouts"] = ["single", "single"]
    with pytest.raises(Exception, match="duplicate name single"):
        Plan.model_validate(data)
    data = full_data()
    data["tests"]["narrow_passage"] = {"widths": ["0.8 m"], "exclude": [{"clearance": "0.1 m"}]}
    with pytest.raises(Exception, match="this test sweeps widths; use width"):
        Plan.model_validate(data)
    data["tests"]["narrow_passage"] = {"widths": ["0.8 m"], "clearances": ["0.1 m"]}
    with pytest.raises(Exception, match="either clearances or widths"):
        Plan.model_validate(data)


def test_short_pair_is_located_on_the_list() -> None:
    data = full_data()
    data["tests"]["mapping"]["area"] = ["8 L_U"]
    doc = load_document_text("isoplan: 1\n")
    doc.data = data
    with pytest.raises(
        PlanError, match=r"tests.mapping.area: too few values: item \[1\] is missing"
    ):
        plan_from_document(doc)


@pytest.mark.parametrize(
    "clause, setting, message",
    [
        (
            "pose",
            "goal_tolerance: -3 mm",
            "tests.pose.goal_tolerance: Input should be greater than 0",
        ),
        ("pose", "time_limit: 0 s", "tests.pose.time_limit: Input should be greater than 0"),
        (
            "pose",
            "travel_distance: -5 m",
            "tests.pose.travel_distance: Input should be greater than 0",
        ),
        (
            "pose",
            "standstill_speed: -1 mm/s",
            "tests.pose.standstill_speed: Input should be greater",
        ),
        ("obstacle_detection", "lateral_offset: -10 mm", "lateral_offset: Input should be greater"),
        ("mapping", "area: [-8 m, 6 m]", "tests.mapping.area: the area's sides must be > 0 m"),
    ],
)
def test_lengths_and_times_that_must_be_positive(clause: str, setting: str, message: str) -> None:
    text = f"extends: {PLANS / (clause + '.yaml')}\ntests:\n  {clause}:\n    {setting}\n"
    with pytest.raises(PlanError) as err:
        load_plan_text(text, "neg.yaml", str(PLANS))
    assert message in str(err.value) and "neg.yaml:4:" in str(err.value)
