"""ISO 18646-2 clause 10: mapping accuracy — configuration and trials ([default] method).

An enclosed area 8 L_U x 6 L_U of flat walls with at least 8 surveyed reference features
(the default layout: 4 inner corners, 2 pillars 0.5 L_U square with their corners, 2 wall
panels). The robot maps it in its normal mapping mode while following a loop
``route_offset`` (1 L_U) inside the walls, starting and ending at P0, and exports its map.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar, Literal

from isoplan.spec.clauses.base import (
    CONFIGURATIONS_DESCRIPTION,
    EXCLUDE_DESCRIPTION,
    Combination,
    Load,
    LuLength,
    Model,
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
from isoplan.spec.geometry import (
    box,
    default_mapping_layout,
    enclosure_walls,
    format_pose,
    mapping_enclosure,
    mapping_loop,
)
from isoplan.spec.units import Length
from pydantic import field_validator

if TYPE_CHECKING:
    from isoplan.spec.trial import Feature, Solid

FeatureKind = Literal["corner_inner", "corner_outer", "pillar", "panel"]


class InlineFeature(Model):
    """A surveyed reference feature in F; pillars and panels also get a solid of ``size``."""

    id: str = spec_field(description="Feature name.", pattern=r"^[A-Za-z][\w-]*$")
    kind: FeatureKind = spec_field(description="What the feature is.")
    x: LuLength = spec_field(description="Surveyed x in F.")
    y: LuLength = spec_field(description="Surveyed y in F.")
    size: LuLength | None = spec_field(
        None, description="Side of a pillar, or width of a panel (a solid is placed).", gt=0
    )


class MappingCombination(Combination):
    """One mapping configuration: any subset of its axes."""

    load: Load | None = spec_field(None, description="Load.")


class MappingTest(TestSection):
    """Clause 10 section: mapping accuracy."""

    clause: ClassVar[str] = "mapping"
    clause_number: ClassVar[str] = "10"
    default_trials: ClassVar[int] = 3
    default_loads: ClassVar[tuple[str, ...]] = ("rated",)
    axes: ClassVar[tuple[tuple[str, str], ...]] = (("load", "loads"),)
    combination: ClassVar[type[MappingCombination]] = MappingCombination

    area: tuple[LuLength, LuLength] = spec_field(
        default_factory=lambda: _lu_pair(8.0, 6.0),
        description="Size of the enclosed area [x, y] (P0 is on the loop's south-west corner).",
        clause="10",
        default_text="[8 L_U, 6 L_U]",
        project_default=True,
    )

    @field_validator("area")
    @classmethod
    def _positive_area(cls, value: tuple[float, float]) -> tuple[float, float]:
        if min(value) <= 0:
            raise ValueError(
                f"the area's sides must be > 0 m (got {value[0]:g} m x {value[1]:g} m)"
            )
        return value

    features: Literal["default"] | list[InlineFeature] = spec_field(
        "default",
        description="Reference features: 'default' (the built-in layout) or a surveyed list "
        "(at least 8).",
        clause="10",
        project_default=True,
    )
    route_offset: LuLength = spec_field(
        description="Distance of the mapping loop from the walls.",
        clause="10",
        lu_default=1.0,
        gt=0,
    )
    pillar_size: LuLength = spec_field(
        description="Side of the default layout's pillars.", clause="10", lu_default=0.5, gt=0
    )
    wall_thickness: Length = spec_field(
        0.1,
        description="Thickness of the walls.",
        default_text="100 mm",
        project_default=True,
        gt=0,
    )
    wall_height: Length = spec_field(
        1.0, description="Height of walls, pillars and panels.", default_text="1 m",
        project_default=True, gt=0,
    )  # fmt: skip
    map_format: Literal["occupancy_grid", "landmarks"] = spec_field(
        "occupancy_grid",
        description="What the robot exports: an occupancy grid (ROS map_server YAML+PGM) or a "
        "landmark list.",
        clause="10",
        project_default=True,
    )
    registration: Literal["feature_fit", "identity"] = spec_field(
        "feature_fit",
        description="Registration of the map to F for map-to-geometry errors: the SE(2) "
        "feature fit, or identity (map frame = F). Declared, never silently fitted.",
        clause="10",
        project_default=True,
    )
    coverage_radius_cells: int = spec_field(
        2,
        description="Cells within which a true wall counts as covered by an occupied cell.",
        clause="10",
        project_default=True,
        ge=0,
    )
    configurations: list[MappingCombination] | None = spec_field(
        None, description=CONFIGURATIONS_DESCRIPTION
    )
    exclude: list[MappingCombination] = spec_field(
        default_factory=list, description=EXCLUDE_DESCRIPTION
    )


def _lu_pair(a: float, b: float) -> tuple[float, float]:
    from isoplan.spec.clauses.base import _lu_or_nan

    lu = _lu_or_nan()
    return (a * lu, b * lu)


def layout(section: MappingTest, ctx: Context) -> tuple[tuple[Solid, ...], tuple[Feature, ...]]:
    """The solids (pillars, panels) and surveyed features of the mapping area."""
    from isoplan.spec.trial import Feature

    area = mapping_enclosure(section.area[0], section.area[1], section.route_offset)
    if section.features == "default":
        return default_mapping_layout(area, ctx.lu, section.pillar_size, section.wall_height)
    solids: list[Solid] = []
    features: list[Feature] = []
    for f in section.features:
        features.append(Feature(f.id, f.kind, f.x, f.y))
        if f.size is not None and f.kind in ("pillar", "panel"):
            depth = f.size if f.kind == "pillar" else 0.1 * ctx.lu
            solids.append(
                box(f.id, "feature", f.x, f.y, f.size, depth, section.wall_height,
                    f"{f.kind} {f.size * 1000:g} mm")
            )  # fmt: skip
    return tuple(solids), tuple(features)


def configure(section: MappingTest, ctx: Context, combo: dict[str, Any]) -> Configuration:
    """One mapping configuration: the enclosure, its features, the loop back to P0."""
    load = combo["load"]
    area = mapping_enclosure(section.area[0], section.area[1], section.route_offset)
    walls = enclosure_walls(area, section.wall_thickness, section.wall_height)
    solids, features = layout(section, ctx)
    poses = mapping_loop(area, section.route_offset)
    kg = load_kg(load, ctx.rated_load)
    stops = tuple(i == len(poses) - 1 for i in range(len(poses)))
    params = {
        **base_params(ctx, load, kg),
        "area": list(section.area),
        "route_offset": section.route_offset,
        "features": [[f.id, f.kind, f.x, f.y] for f in features],
        "map_format": section.map_format,
        "registration": section.registration,
    }
    return Configuration(
        key=f"load={load}",
        params=params,
        load=load,
        load_kg=kg,
        command_poses=poses,
        stops=stops,
        measured=stops,
        pass_through_radius=0.2 * ctx.lu,
        goal_tolerance=section.goal_tolerance,
        time_limit=time_limit(section.time_limit, (0.0, 0.0, 0.0), poses, ctx.speed, stops),
        objects=(*walls, *solids),
        features=features,
        area=area.bounds,
        evaluation={
            **robot_evaluation(ctx),
            "coverage_radius_cells": float(section.coverage_radius_cells),
            "route_offset": section.route_offset,
        },
        setup_steps=(
            f"Build the enclosure {section.area[0]:.3f} m x {section.area[1]:.3f} m with "
            f"bounds {tuple(round(b, 3) for b in area.bounds)} and its {len(features)} surveyed "
            "features; clear the robot's previous map",
            place_robot_step(ctx, load, kg),
            "Start the robot's normal mapping mode; loop through "
            + ", ".join(format_pose(p) for p in poses),
            speed_step(ctx),
            f"Export the map ({section.map_format})",
        ),
    )
