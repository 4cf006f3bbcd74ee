"""ISO 18646-2 clause 7: obstacle avoidance — configuration and trials ([default] method).

The straight path (5 L_U) with free space ``free_space`` (2 L_U) either side and one of
the layouts single / offset / slalom (spec/geometry.py) or an inline layout. Success =
goal reached within ``goal_tolerance`` (0.5 L_U), no contact, within the time limit.
"""

from __future__ import annotations

from typing import Any, ClassVar

from isoplan.spec.clauses.base import (
    CONFIGURATIONS_DESCRIPTION,
    EXCLUDE_DESCRIPTION,
    Combination,
    Load,
    LuLength,
    Model,
    TestSection,
    axis,
    check_names,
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
from isoplan.spec.geometry import AvoidanceLayout, avoidance_obstacles, box, format_pose, test_path
from isoplan.spec.units import Angle, Length
from pydantic import model_validator


class InlineObstacle(Model):
    """One upright box obstacle of an inline layout, in F (P0 at the origin, path along +x)."""

    x: LuLength = spec_field(description="Centre x along the path.")
    y: LuLength = spec_field(description="Centre y (left positive).")
    length: LuLength = spec_field(description="Extent along x.", gt=0)
    width: LuLength = spec_field(description="Extent along y.", gt=0)
    height: Length = spec_field(1.0, description="Height.", default_text="1 m", gt=0)
    theta: Angle = spec_field(0.0, description="Yaw of the box.")


class InlineLayout(Model):
    """A named obstacle layout (clause 7 facility)."""

    id: str = spec_field(
        description="Name used in configuration keys.", pattern=r"^[A-Za-z][\w-]*$"
    )
    obstacles: list[InlineObstacle] = spec_field(description="The obstacles.", min_length=1)


class AvoidanceCombination(Combination):
    """One obstacle-avoidance configuration: any subset of its axes."""

    layout: str | None = spec_field(None, description="Layout name.")
    load: Load | None = spec_field(None, description="Load.")


class ObstacleAvoidanceTest(TestSection):
    """Clause 7 section: obstacle avoidance."""

    clause: ClassVar[str] = "obstacle_avoidance"
    clause_number: ClassVar[str] = "7"
    default_trials: ClassVar[int] = 10
    axes: ClassVar[tuple[tuple[str, str], ...]] = (("layout", "layouts"), ("load", "loads"))
    combination: ClassVar[type[AvoidanceCombination]] = AvoidanceCombination

    layouts: axis(AvoidanceLayout | InlineLayout) = spec_field(
        default_factory=lambda: ["single", "offset", "slalom"],
        description="Layouts: single (centred at 2.5 L_U), offset (blocks half the path), "
        "slalom (2 L_U and 3.5 L_U, alternating sides), or inline layouts.",
        clause="7",
        default_text="[single, offset, slalom]",
        project_default=True,
        min_length=1,
    )
    path_length: LuLength = spec_field(
        description="Length of the straight path (goal P1).", clause="7", lu_default=5.0, gt=0
    )
    obstacle_size: LuLength = spec_field(
        description="Side of the square obstacle footprint.", clause="7", lu_default=1.0, gt=0
    )
    obstacle_height: Length = spec_field(
        1.0,
        description="Height of the built-in obstacles.",
        clause="7",
        default_text="1 m",
        project_default=True,
        gt=0,
    )
    free_space: LuLength = spec_field(
        description="Free space either side of the path.", clause="7", lu_default=2.0, gt=0
    )
    configurations: list[AvoidanceCombination] | None = spec_field(
        None, description=CONFIGURATIONS_DESCRIPTION
    )
    exclude: list[AvoidanceCombination] = spec_field(
        default_factory=list, description=EXCLUDE_DESCRIPTION
    )

    @model_validator(mode="after")
    def _unique_ids(self) -> ObstacleAvoidanceTest:
        names = [lay if isinstance(lay, str) else lay.id for lay in self.layouts]
        check_names(self, "layout", names, "layouts")
        return self

    def axis_values(self, loads: tuple[str, ...]) -> dict[str, list[Any]]:
        values = super().axis_values(loads)
        values["layout"] = [lay if isinstance(lay, str) else lay.id for lay in self.layouts]
        return values


def configure(section: ObstacleAvoidanceTest, ctx: Context, combo: dict[str, Any]) -> Configuration:
    """One avoidance configuration: the layout on the straight path, goal P1."""
    name, load = combo["layout"], combo["load"]
    inline = next(
        (lay for lay in section.layouts if isinstance(lay, InlineLayout) and lay.id == name), None
    )
    if inline is not None:
        objects = tuple(
            box(f"{name}_{i + 1}", "obstacle", o.x, o.y, o.length, o.width, o.height,
                f"obstacle {o.length * 1000:g} mm x {o.width * 1000:g} mm", theta=o.theta)
            for i, o in enumerate(inline.obstacles)
        )  # fmt: skip
    elif name in ("single", "offset", "slalom"):
        objects = avoidance_obstacles(
            name, ctx.lu, section.obstacle_size, section.obstacle_height, section.path_length
        )
    else:
        raise ValueError(f"layout {name!r} is not among tests.obstacle_avoidance.layouts")
    poses = test_path("straight", "ccw", ctx.lu, section.path_length)
    kg = load_kg(load, ctx.rated_load)
    stops = (True,)
    margin = ctx.lu
    area = (-margin, -section.free_space, section.path_length + margin, section.free_space)
    params = {
        **base_params(ctx, load, kg),
        "layout": name,
        "obstacles": [[o.x, o.y, o.theta_deg, o.length, o.width, o.z_max] for o in objects],
        "path_length": section.path_length,
        "free_space": section.free_space,
    }
    return Configuration(
        key=f"layout={name},load={load}",
        params=params,
        load=load,
        load_kg=kg,
        command_poses=poses,
        stops=stops,
        measured=stops,
        pass_through_radius=section.goal_tolerance,
        goal_tolerance=section.goal_tolerance,
        time_limit=time_limit(section.time_limit, (0.0, 0.0, 0.0), poses, ctx.speed * 0.5, stops),
        objects=objects,
        area=area,
        evaluation={**robot_evaluation(ctx), "free_space": section.free_space},
        setup_steps=(
            place_robot_step(ctx, load, kg),
            *(
                f"Place obstacle {o.id} ({o.description}) centred at {format_pose((o.x, o.y, o.theta_deg))}"
                for o in objects
            ),
            f"Keep {section.free_space:.3f} m free either side of the path",
            f"Program the goal P1 {format_pose(poses[-1])}",
            speed_step(ctx),
        ),
    )
