"""ISO 18646-2 clause 5: pose accuracy and repeatability — configuration and trials.

Six configurations by default: {straight, rectangular, composite} x {no load, rated load}
(5.3); [default] 30 trials each (at least 10, the validator warns below 30). The attained
pose is taken at standstill (speed below ``standstill_speed`` for ``standstill_time``)
as the mean over ``averaging_time``; intermediate poses are measured only when
``measure_intermediate`` asks the robot to stop there.
"""

from __future__ import annotations

from typing import Any, ClassVar

from isoplan.spec.clauses.base import (
    CONFIGURATIONS_DESCRIPTION,
    EXCLUDE_DESCRIPTION,
    TestSection,
    spec_field,
)
from isoplan.spec.clauses.context import (
    Configuration,
    Context,
    base_params,
    load_kg,
    place_robot_step,
    robot_evaluation,
    speed_step,
    time_limit,
)
from isoplan.spec.clauses.paths import (
    PATH_AXES,
    PathAxes,
    PathCombination,
    drop_straight_direction,
    path_key,
    program_step,
)
from isoplan.spec.geometry import test_path
from isoplan.spec.units import Duration, Speed


class PoseCombination(PathCombination):
    """A pose configuration: path, direction, load."""


class PoseTest(PathAxes, TestSection):
    """Clause 5 section: pose characteristics (accuracy and repeatability)."""

    clause: ClassVar[str] = "pose"
    clause_number: ClassVar[str] = "5"
    default_trials: ClassVar[int] = 30
    axes: ClassVar[tuple[tuple[str, str], ...]] = PATH_AXES
    combination: ClassVar[type[PoseCombination]] = PoseCombination

    measure_intermediate: bool = spec_field(
        False,
        description="Stop completely at the intermediate poses and measure them too "
        "(otherwise only the goal pose is measured).",
        clause="5.3",
        project_default=True,
    )
    standstill_speed: Speed | None = spec_field(
        None,
        description="Speed below which the robot counts as at rest (default: 1 % of the "
        "commanded speed).",
        clause="5.3",
        default_text="0.01 x speed",
        project_default=True,
        gt=0,
    )
    standstill_time: Duration = spec_field(
        1.0,
        description="How long the speed must stay below standstill_speed before the pose is taken.",
        clause="5.3",
        default_text="1 s",
        project_default=True,
        gt=0,
    )
    averaging_time: Duration = spec_field(
        0.5,
        description="Measurement time averaged into the attained pose.",
        clause="5.3",
        default_text="0.5 s",
        project_default=True,
        gt=0,
    )
    configurations: list[PoseCombination] | None = spec_field(
        None, description=CONFIGURATIONS_DESCRIPTION
    )
    exclude: list[PoseCombination] = spec_field(
        default_factory=list, description=EXCLUDE_DESCRIPTION
    )

    def normalise(self, combo: dict[str, Any]) -> dict[str, Any]:
        return drop_straight_direction(combo)


def configure(section: PoseTest, ctx: Context, combo: dict[str, Any]) -> Configuration:
    """One pose configuration (5.3): P0 -> the path's command poses at the commanded speed."""
    path, direction, load = combo["path"], combo["direction"], combo["load"]
    poses = test_path(path, direction or "ccw", ctx.lu, section.travel_distance)
    n = len(poses)
    stops = tuple(section.measure_intermediate or i == n - 1 for i in range(n))
    kg = load_kg(load, ctx.rated_load)
    params = {
        **base_params(ctx, load, kg),
        "path": path,
        "direction": direction,
        "travel_distance": section.travel_distance,
        "measure_intermediate": section.measure_intermediate,
    }
    standstill = section.standstill_speed
    return Configuration(
        key=path_key(path, direction, load),
        params=params,
        load=load,
        load_kg=kg,
        command_poses=poses,
        stops=stops,
        measured=stops,
        pass_through_radius=section.goal_tolerance,
        goal_tolerance=section.goal_tolerance,
        time_limit=time_limit(section.time_limit, (0.0, 0.0, 0.0), poses, ctx.speed, stops),
        evaluation={
            **robot_evaluation(ctx),
            "standstill_speed": 0.01 * ctx.speed if standstill is None else standstill,
            "standstill_time": section.standstill_time,
            "averaging_time": section.averaging_time,
        },
        setup_steps=(
            place_robot_step(ctx, load, kg),
            program_step(
                path,
                direction,
                poses,
                ", stopping at every pose" if section.measure_intermediate else "",
            ),
            speed_step(ctx),
        ),
    )
