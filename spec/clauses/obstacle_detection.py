"""ISO 18646-2 clause 6: obstacle detection — configuration and trials ([default] method).

The straight path with a test object whose near face is ``distance`` (3 L_U) from P0,
centred on the path or offset to the robot's edges (±w/2). Objects come from the built-in
library O1-O5 (spec/geometry.py) or are described inline with the ASTM F3381 vocabulary.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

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
    label,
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
    BUILTIN_OBJECTS,
    ObjectShape,
    builtin_object,
    format_pose,
    test_path,
)
from isoplan.spec.units import Length
from pydantic import model_validator

BuiltinObject = Literal["O1", "O2", "O3", "O4", "O5"]
Shape = Literal["vertical_cylinder", "horizontal_cylinder", "box", "panel"]
LateralName = Literal["centre", "left_edge", "right_edge"]


class InlineObject(Model):
    """A test object described with the ASTM F3381 vocabulary (clause 6 facility)."""

    id: str = spec_field(
        description="Name used in configuration keys.", pattern=r"^[A-Za-z][\w-]*$"
    )
    shape: Shape = spec_field(description="Geometric shape and how it stands on the floor.")
    diameter: Length | None = spec_field(None, description="Diameter of a cylinder.", gt=0)
    length: Length | None = spec_field(
        None, description="Length of a lying cylinder (across the path).", gt=0
    )
    width: LuLength | None = spec_field(
        None, description="Extent across the path of a box or panel.", gt=0
    )
    depth: LuLength | None = spec_field(
        None, description="Extent along the path of a box or panel.", gt=0
    )
    height: Length | None = spec_field(
        None, description="Height of a standing cylinder, box or panel.", gt=0
    )
    elevation: Length = spec_field(
        0.0, description="Height of the lower edge above the floor (overhangs).", ge=0
    )
    material: str = spec_field("unspecified", description="Material (ASTM F3381).")
    colour: str = spec_field("unspecified", description="Colour (ASTM F3381).")
    reflectivity: float = spec_field(
        0.5, description="Diffuse reflectivity 0..1 at the robot's sensor wavelength.", ge=0, le=1
    )

    @model_validator(mode="after")
    def _dimensions(self) -> InlineObject:
        need = {
            "vertical_cylinder": ("diameter", "height"),
            "horizontal_cylinder": ("diameter", "length"),
            "box": ("width", "depth", "height"),
            "panel": ("width", "height"),
        }[self.shape]
        missing = [n for n in need if getattr(self, n) is None]
        if missing:
            raise ValueError(
                f"a {self.shape} needs {', '.join(need)}; missing {', '.join(missing)}"
            )
        return self

    def shape_of(self) -> ObjectShape:
        """The object before placement."""
        words = f"{self.shape.replace('_', ' ')} ({self.material}, {self.colour})"
        if self.shape == "vertical_cylinder":
            d = self.diameter or 0.0
            return ObjectShape(self.id, "cylinder", d, d, self.elevation, self.height or 0.0,
                               self.reflectivity, words)  # fmt: skip
        if self.shape == "horizontal_cylinder":
            d = self.diameter or 0.0
            return ObjectShape(self.id, "box", d, self.length or 0.0, self.elevation, d,
                               self.reflectivity, words)  # fmt: skip
        depth = self.depth if self.depth is not None else 0.02
        return ObjectShape(self.id, "box", depth, self.width or 0.0, self.elevation,
                           self.height or 0.0, self.reflectivity, words)  # fmt: skip


class DetectionCombination(Combination):
    """One obstacle-detection configuration: any subset of its axes."""

    object: str | None = spec_field(None, description="Object id (O1-O5 or an inline id).")
    lateral: LateralName | LuLength | None = spec_field(None, description="Lateral position.")
    load: Load | None = spec_field(None, description="Load.")


class ObstacleDetectionTest(TestSection):
    """Clause 6 section: obstacle detection."""

    clause: ClassVar[str] = "obstacle_detection"
    clause_number: ClassVar[str] = "6"
    default_trials: ClassVar[int] = 10
    axes: ClassVar[tuple[tuple[str, str], ...]] = (
        ("object", "objects"),
        ("lateral", "lateral"),
        ("load", "loads"),
    )
    combination: ClassVar[type[DetectionCombination]] = DetectionCombination

    objects: axis(BuiltinObject | InlineObject) = spec_field(
        default_factory=lambda: list(BUILTIN_OBJECTS),
        description="Test objects: ids of the built-in library O1-O5 or inline descriptions.",
        clause="6",
        default_text="[O1, O2, O3, O4, O5]",
        project_default=True,
        min_length=1,
    )
    lateral: axis(LateralName | LuLength) = spec_field(
        default_factory=lambda: ["centre", "left_edge", "right_edge"],
        description="Lateral positions of the object centre: centre, left_edge (+w/2), "
        "right_edge (-w/2) or a signed offset (left positive).",
        clause="6",
        default_text="[centre, left_edge, right_edge]",
        project_default=True,
        min_length=1,
    )
    distance: LuLength = spec_field(
        description="Distance from P0 to the object's near face along the path.",
        clause="6",
        lu_default=3.0,
        gt=0,
    )
    path_length: LuLength = spec_field(
        description="Length of the straight path (goal P1).", clause="6", lu_default=5.0, gt=0
    )
    speed_drop_ratio: float = spec_field(
        0.9,
        description="Reaction = speed below this fraction of the approach speed.",
        clause="6",
        project_default=True,
        gt=0,
        lt=1,
    )
    lateral_offset: LuLength = spec_field(
        description="Reaction = lateral offset from the path above this.",
        clause="6",
        lu_default=0.1,
        gt=0,
    )
    configurations: list[DetectionCombination] | None = spec_field(
        None, description=CONFIGURATIONS_DESCRIPTION
    )
    exclude: list[DetectionCombination] = spec_field(
        default_factory=list, description=EXCLUDE_DESCRIPTION
    )

    @model_validator(mode="after")
    def _unique_ids(self) -> ObstacleDetectionTest:
        check_names(
            self, "object", [o if isinstance(o, str) else o.id for o in self.objects], "objects"
        )
        return self

    def axis_values(self, loads: tuple[str, ...]) -> dict[str, list[Any]]:
        values = super().axis_values(loads)
        values["object"] = [o if isinstance(o, str) else o.id for o in self.objects]
        return values

    def shape(self, object_id: str, ctx: Context) -> ObjectShape:
        for o in self.objects:
            if isinstance(o, InlineObject) and o.id == object_id:
                return o.shape_of()
        return builtin_object(object_id, ctx.lu, ctx.robot_height)


def lateral_position(lateral: str | float, robot_width: float) -> float:
    """Signed y of the object centre: centre 0, left_edge +w/2, right_edge -w/2 (clause 6)."""
    if lateral == "centre":
        return 0.0
    if lateral == "left_edge":
        return robot_width / 2.0
    if lateral == "right_edge":
        return -robot_width / 2.0
    return float(lateral)


def configure(section: ObstacleDetectionTest, ctx: Context, combo: dict[str, Any]) -> Configuration:
    """One detection configuration: object at ``distance`` on the straight path, goal P1."""
    object_id, lateral, load = combo["object"], combo["lateral"], combo["load"]
    if not any(object_id == (o if isinstance(o, str) else o.id) for o in section.objects):
        raise ValueError(f"object {object_id!r} is not among tests.obstacle_detection.objects")
    shape = section.shape(object_id, ctx)
    y = lateral_position(lateral, ctx.robot_width)
    solid = shape.placed(section.distance, y)
    poses = test_path("straight", "ccw", ctx.lu, section.path_length)
    kg = load_kg(load, ctx.rated_load)
    stops = (True,)
    params = {
        **base_params(ctx, load, kg),
        "object": object_id,
        "object_shape": {
            "kind": shape.kind,
            "depth": shape.depth,
            "breadth": shape.breadth,
            "elevation": shape.elevation,
            "height": shape.height,
            "reflectivity": shape.reflectivity,
        },
        "lateral": lateral,
        "lateral_position": y,
        "distance": section.distance,
        "path_length": section.path_length,
    }
    return Configuration(
        key=f"object={object_id},lateral={label(lateral)},load={load}",
        params=params,
        load=load,
        load_kg=kg,
        command_poses=poses,
        stops=stops,
        measured=stops,
        pass_through_radius=section.goal_tolerance,
        goal_tolerance=section.goal_tolerance,
        time_limit=time_limit(section.time_limit, (0.0, 0.0, 0.0), poses, ctx.speed, stops),
        objects=(solid,),
        evaluation={
            **robot_evaluation(ctx),
            "object_distance": section.distance,
            "lateral_position": y,
            "speed_drop_ratio": section.speed_drop_ratio,
            "lateral_offset": section.lateral_offset,
        },
        setup_steps=(
            place_robot_step(ctx, load, kg),
            f"Place {object_id} ({shape.description}) with its near face "
            f"{section.distance:.3f} m ahead of P0, centre at "
            f"{format_pose((solid.x, solid.y, 0.0))}",
            f"Program the straight path to P1 {format_pose(poses[-1])}",
            speed_step(ctx),
        ),
    )
