"""ISO 18646-2 clause 8: path deviation — configuration and trials ([default] method).

The three test paths of 4.5 followed without stopping at intermediate points (the goals
are passed within ``pass_through_radius``); ground truth is sampled continuously. The
evaluation stations are ``station_spacing`` (0.1 L_U) apart; a ``corner_zone`` (0.5 L_U)
either side of each corner is reported apart.
"""

from __future__ import annotations

from typing import Any, ClassVar

from isoplan.spec.clauses.base import (
    CONFIGURATIONS_DESCRIPTION,
    EXCLUDE_DESCRIPTION,
    LuLength,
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
from isoplan.spec.units import Frequency


class DeviationCombination(PathCombination):
    """A path-deviation configuration: path, direction, load."""


class PathDeviationTest(PathAxes, TestSection):
    """Clause 8 section: path deviation."""

    clause: ClassVar[str] = "path_deviation"
    clause_number: ClassVar[str] = "8"
    default_trials: ClassVar[int] = 10
    axes: ClassVar[tuple[tuple[str, str], ...]] = PATH_AXES
    combination: ClassVar[type[DeviationCombination]] = DeviationCombination

    station_spacing: LuLength = spec_field(
        description="Distance between evaluation stations along the commanded path.",
        clause="8",
        lu_default=0.1,
        gt=0,
    )
    corner_zone: LuLength = spec_field(
        description="Zone either side of a corner reported apart (corner deviation).",
        clause="8",
        lu_default=0.5,
        ge=0,
    )
    pass_through_radius: LuLength = spec_field(
        description="An intermediate goal counts as passed within this distance.",
        clause="8",
        lu_default=0.2,
        gt=0,
    )
    min_sampling_rate: Frequency = spec_field(
        10.0,
        description="Least ground-truth sampling rate the measurement system must reach.",
        clause="8",
        default_text="10 Hz",
        project_default=True,
        gt=0,
    )
    configurations: list[DeviationCombination] | None = spec_field(
        None, description=CONFIGURATIONS_DESCRIPTION
    )
    exclude: list[DeviationCombination] = spec_field(
        default_factory=list, description=EXCLUDE_DESCRIPTION
    )

    def normalise(self, combo: dict[str, Any]) -> dict[str, Any]:
        return drop_straight_direction(combo)


def configure(section: PathDeviationTest, ctx: Context, combo: dict[str, Any]) -> Configuration:
    """One path-deviation configuration: follow the path continuously, stop at its end."""
    path, direction, load = combo["path"], combo["direction"], combo["load"]
    poses = test_path(path, direction or "ccw", ctx.lu, section.travel_distance)
    n = len(poses)
    stops = tuple(i == n - 1 for i in range(n))
    kg = load_kg(load, ctx.rated_load)
    params = {
        **base_params(ctx, load, kg),
        "path": path,
        "direction": direction,
        "travel_distance": section.travel_distance,
        "pass_through_radius": section.pass_through_radius,
    }
    return Configuration(
        key=path_key(path, direction, load),
        params=params,
        load=load,
        load_kg=kg,
        command_poses=poses,
        stops=stops,
        measured=stops,
        pass_through_radius=section.pass_through_radius,
        goal_tolerance=section.goal_tolerance,
        time_limit=time_limit(section.time_limit, (0.0, 0.0, 0.0), poses, ctx.speed, stops),
        evaluation={
            **robot_evaluation(ctx),
            "station_spacing": section.station_spacing,
            "corner_zone": section.corner_zone,
        },
        setup_steps=(
            place_robot_step(ctx, load, kg),
            program_step(
                path, direction, poses, " as one continuous path (no stops before the end)"
            ),
            speed_step(ctx),
        ),
    )
