"""Geometry of the tests in the facility frame F (metres, degrees).

Conventions (docs/plan-language.md, "Geometry"): P0 is the origin of F with the robot
heading +x; y is to the robot's left; angles are counter-clockwise, wrapped to
(-180, 180]. Everything here is a pure function of the plan's resolved numbers.

- ISO 18646-2 4.5: L_U and the three test paths ([default] geometry: straight 5 L_U;
  rectangle 5 L_U x 3 L_U; composite 5 L_U then a 90 deg turn and 5 L_U).
- Clause 6: the built-in test objects O1-O5 and their placement on the straight path.
- Clause 7: the single / offset / slalom obstacle layouts.
- Clause 9: the corridor or door walls.
- Clause 10: the mapping enclosure, its default features and the mapping loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:  # trial imports numpy; `isoplan validate` must not pay for it
    from isoplan.spec.trial import Feature, Pose2, Solid

PathName = Literal["straight", "rectangular", "composite"]
Direction = Literal["ccw", "cw"]

P0: tuple[float, float, float] = (0.0, 0.0, 0.0)
"""The start pose of every test: the origin of F, heading +x."""

LU_STEP = 0.5
"""ISO 18646-2 4.5: L_U is w rounded up to a multiple of 500 mm."""


def computed_length_unit(width: float) -> float:
    """ISO 18646-2 4.5: L_U = ceil(w / 500 mm) x 500 mm (w in m, protrusions included)."""
    if not width > 0:
        raise ValueError("robot width must be positive")
    return math.ceil(width / LU_STEP - 1e-9) * LU_STEP


def wrap_deg(angle: float) -> float:
    """Wrap an angle in degrees into (-180, 180]."""
    a = math.fmod(angle, 360.0)
    if a <= -180.0:
        a += 360.0
    elif a > 180.0:
        a -= 360.0
    return a + 0.0


def _heading(a: tuple[float, float], b: tuple[float, float]) -> float:
    return wrap_deg(math.degrees(math.atan2(b[1] - a[1], b[0] - a[0])))


def path_points(
    name: PathName, direction: Direction, lu: float, leg: float | None = None
) -> tuple[tuple[float, float], ...]:
    """The corner points P1.. of a test path after P0 (4.5, [default] dimensions).

    ``leg`` is the travel distance of the long legs (default 5 L_U); the short side of the
    rectangle is 3/5 of it.
    """
    long_leg = 5.0 * lu if leg is None else leg
    side = 0.6 * long_leg
    sign = 1.0 if direction == "ccw" else -1.0
    if name == "straight":
        return ((long_leg, 0.0),)
    if name == "rectangular":
        return ((long_leg, 0.0), (long_leg, sign * side), (0.0, sign * side), (0.0, 0.0))
    if name == "composite":
        return ((long_leg, 0.0), (long_leg, sign * long_leg))
    raise ValueError(f"unknown test path {name!r}")


def command_poses(points: tuple[tuple[float, float], ...], start: Pose2 = P0) -> tuple[Pose2, ...]:
    """Command poses at ``points``: heading of the arriving leg; back at the start: its heading."""
    poses: list[Pose2] = []
    prev = (start[0], start[1])
    for p in points:
        if math.isclose(p[0], start[0], abs_tol=1e-12) and math.isclose(
            p[1], start[1], abs_tol=1e-12
        ):
            theta = start[2]
        else:
            theta = _heading(prev, p)
        poses.append((p[0] + 0.0, p[1] + 0.0, theta))
        prev = p
    return tuple(poses)


def test_path(
    name: PathName, direction: Direction, lu: float, leg: float | None = None
) -> tuple[Pose2, ...]:
    """Command poses of a test path of 4.5 (the goals after P0)."""
    return command_poses(path_points(name, direction, lu, leg))


def path_length(start: Pose2, poses: tuple[Pose2, ...]) -> float:
    """Length of the polyline start -> poses (m)."""
    total = 0.0
    x, y = start[0], start[1]
    for p in poses:
        total += math.hypot(p[0] - x, p[1] - y)
        x, y = p[0], p[1]
    return total


@dataclass(frozen=True)
class ObjectShape:
    """A test object before placement (clause 6), in the ASTM F3381 vocabulary.

    ``depth`` is its extent along the path, ``breadth`` across it; a vertical cylinder has
    ``depth == breadth ==`` its diameter. ``elevation`` is the height of its lower edge.
    """

    id: str
    kind: Literal["box", "cylinder"]
    depth: float
    breadth: float
    elevation: float
    height: float
    reflectivity: float
    description: str

    def placed(self, near_face_x: float, y: float, role: str = "obstacle") -> Solid:
        """The object on the path with its near face at ``near_face_x`` and centre at ``y``."""
        from isoplan.spec.trial import Solid

        return Solid(
            id=self.id,
            role=role,  # type: ignore[arg-type]
            kind=self.kind,
            x=near_face_x + self.depth / 2.0,
            y=y,
            theta_deg=0.0,
            length=self.depth,
            width=self.breadth,
            z_min=self.elevation,
            z_max=self.elevation + self.height,
            reflectivity=self.reflectivity,
            description=self.description,
        )


BUILTIN_OBJECTS = ("O1", "O2", "O3", "O4", "O5")

PANEL_THICKNESS = 0.02
"""[default] depth of the O4 panel along the path (m)."""
PANEL_HEIGHT = 0.5
"""[default] height of the O4 panel (m)."""


def builtin_object(object_id: str, lu: float, robot_height: float) -> ObjectShape:
    """The default test objects O1-O5 of clause 6 ([default] set, iso18646-2.md)."""
    if object_id == "O1":
        return ObjectShape(
            "O1", "cylinder", 0.07, 0.07, 0.0, 0.4, 0.5,
            "vertical cylinder 70 mm diameter x 400 mm, standing (ISO 3691-4 test piece)",
        )  # fmt: skip
    if object_id == "O2":
        return ObjectShape(
            "O2", "box", 0.2, 0.6, 0.0, 0.2, 0.5,
            "horizontal cylinder 200 mm diameter x 600 mm, lying across the path "
            "(ISO 3691-4 test piece)",
        )  # fmt: skip
    if object_id == "O3":
        return ObjectShape(
            "O3", "box", 0.2 * lu, lu, 0.0, 0.1, 0.5,
            f"box {lu * 1000:g} mm wide x {0.2 * lu * 1000:g} mm deep x 100 mm high (low obstacle)",
        )  # fmt: skip
    if object_id == "O4":
        lower = 2.0 / 3.0 * robot_height
        return ObjectShape(
            "O4", "box", PANEL_THICKNESS, lu, lower, PANEL_HEIGHT, 0.5,
            f"panel {lu * 1000:g} mm wide, lower edge at {lower * 1000:.0f} mm "
            "(2/3 of robot height, overhang)",
        )  # fmt: skip
    if object_id == "O5":
        return ObjectShape(
            "O5", "box", 0.2 * lu, lu, 0.0, 0.5, 0.05,
            f"box {lu * 1000:g} mm wide x {0.2 * lu * 1000:g} mm deep x 500 mm high, matte "
            "black (low reflectivity)",
        )  # fmt: skip
    raise ValueError(f"unknown built-in test object {object_id!r}; known: {BUILTIN_OBJECTS}")


def box(
    sid: str, role: str, x: float, y: float, length: float, width: float, height: float,
    description: str, theta: float = 0.0, z_min: float = 0.0, reflectivity: float = 0.5,
) -> Solid:  # fmt: skip
    """An upright box footprint ``length`` x ``width`` centred at (x, y)."""
    from isoplan.spec.trial import Solid

    return Solid(
        id=sid,
        role=role,  # type: ignore[arg-type]
        kind="box",
        x=x,
        y=y,
        theta_deg=theta,
        length=length,
        width=width,
        z_min=z_min,
        z_max=z_min + height,
        reflectivity=reflectivity,
        description=description,
    )


AvoidanceLayout = Literal["single", "offset", "slalom"]


def avoidance_obstacles(
    layout: AvoidanceLayout, lu: float, size: float, height: float, path_length_m: float
) -> tuple[Solid, ...]:
    """Clause 7 [default] layouts on the straight path of length ``path_length_m``.

    single: one ``size`` x ``size`` box centred on the path at half its length; offset: the
    same box shifted left so that it blocks half the path (its right edge on the path);
    slalom: two boxes at 0.4 and 0.7 of the path length (2 L_U and 3.5 L_U of 5 L_U), left
    then right, each with its inner edge on the path.
    """
    half = path_length_m / 2.0
    desc = f"obstacle {size * 1000:g} mm x {size * 1000:g} mm x {height * 1000:g} mm"
    if layout == "single":
        return (box("A1", "obstacle", half, 0.0, size, size, height, desc + ", centred"),)
    if layout == "offset":
        return (box("A1", "obstacle", half, size / 2.0, size, size, height, desc + ", offset"),)
    if layout == "slalom":
        return (
            box("A1", "obstacle", 0.4 * path_length_m, size / 2.0, size, size, height, desc + ", left"),
            box("A2", "obstacle", 0.7 * path_length_m, -size / 2.0, size, size, height, desc + ", right"),
        )  # fmt: skip
    raise ValueError(f"unknown obstacle layout {layout!r}")


def passage_walls(
    start: float, length: float, width: float, thickness: float, height: float, kind: str
) -> tuple[Solid, Solid]:
    """Clause 9: two rigid walls from ``start`` to ``start + length`` with a gap ``width``."""
    x = start + length / 2.0
    offset = width / 2.0 + thickness / 2.0
    desc = f"{kind} wall {length * 1000:g} mm long, gap {width * 1000:.0f} mm"
    return (
        box("W_left", "wall", x, offset, length, thickness, height, desc + " (left)"),
        box("W_right", "wall", x, -offset, length, thickness, height, desc + " (right)"),
    )


@dataclass(frozen=True)
class Enclosure:
    """Clause 10 mapping area: bounds in F (P0 on the mapping loop's first corner)."""

    x_min: float
    y_min: float
    x_max: float
    y_max: float

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return (self.x_min, self.y_min, self.x_max, self.y_max)


def mapping_enclosure(size_x: float, size_y: float, route_offset: float) -> Enclosure:
    """The enclosed area ``size_x`` x ``size_y`` placed so the loop starts at P0."""
    return Enclosure(-route_offset, -route_offset, size_x - route_offset, size_y - route_offset)


def enclosure_walls(area: Enclosure, thickness: float, height: float) -> tuple[Solid, ...]:
    """Four flat walls just outside the area's bounds (their inner faces are the bounds)."""
    w = area.x_max - area.x_min
    h = area.y_max - area.y_min
    cx = (area.x_min + area.x_max) / 2.0
    cy = (area.y_min + area.y_max) / 2.0
    t = thickness
    desc = f"mapping enclosure wall, {height * 1000:g} mm high"
    return (
        box("wall_south", "wall", cx, area.y_min - t / 2, w + 2 * t, t, height, desc),
        box("wall_north", "wall", cx, area.y_max + t / 2, w + 2 * t, t, height, desc),
        box("wall_west", "wall", area.x_min - t / 2, cy, t, h, height, desc),
        box("wall_east", "wall", area.x_max + t / 2, cy, t, h, height, desc),
    )


def default_mapping_layout(
    area: Enclosure, lu: float, pillar: float, height: float
) -> tuple[tuple[Solid, ...], tuple[Feature, ...]]:
    """Clause 10 [default] layout: 2 pillars ``pillar`` square, 2 wall panels; 16 features.

    Features: the 4 inner corners of the enclosure, the 4 outer corners of each pillar, the
    centre of each pillar and the centre of each panel's face. Pillars stand on the area's
    long centre line at 3/8 and 5/8 of its length (inside the mapping loop); panels are
    0.5 L_U wide, 0.1 L_U deep, on the middle of the south and north walls.
    """
    from isoplan.spec.trial import Feature

    cx = (area.x_min + area.x_max) / 2.0
    cy = (area.y_min + area.y_max) / 2.0
    length = area.x_max - area.x_min
    solids: list[Solid] = []
    features: list[Feature] = [
        Feature("C1", "corner_inner", area.x_min, area.y_min),
        Feature("C2", "corner_inner", area.x_max, area.y_min),
        Feature("C3", "corner_inner", area.x_max, area.y_max),
        Feature("C4", "corner_inner", area.x_min, area.y_max),
    ]
    for k, frac in enumerate((3.0 / 8.0, 5.0 / 8.0), start=1):
        px = area.x_min + frac * length
        solids.append(
            box(f"pillar{k}", "feature", px, cy, pillar, pillar, height,
                f"pillar {pillar * 1000:g} mm square")
        )  # fmt: skip
        features.append(Feature(f"P{k}", "pillar", px, cy))
        h = pillar / 2.0
        for j, (sx, sy) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1)), start=1):
            features.append(Feature(f"P{k}C{j}", "corner_outer", px + sx * h, cy + sy * h))
    depth = 0.1 * lu
    width = 0.5 * lu
    for name, y_wall, sign in (("south", area.y_min, 1.0), ("north", area.y_max, -1.0)):
        y = y_wall + sign * depth / 2.0
        solids.append(
            box(f"panel_{name}", "feature", cx, y, width, depth, height,
                f"panel {width * 1000:g} mm wide on the {name} wall")
        )  # fmt: skip
        features.append(Feature(f"N_{name}", "panel", cx, y_wall + sign * depth))
    return tuple(solids), tuple(features)


def mapping_loop(area: Enclosure, route_offset: float) -> tuple[Pose2, ...]:
    """Command poses of the counter-clockwise mapping loop ``route_offset`` inside the walls.

    It starts at P0 (the south-west corner of the loop, heading +x) and ends there.
    """
    x0, y0 = area.x_min + route_offset, area.y_min + route_offset
    x1, y1 = area.x_max - route_offset, area.y_max - route_offset
    return command_poses(((x1, y0), (x1, y1), (x0, y1), (x0, y0)), (x0, y0, 0.0))


def format_pose(pose: Pose2) -> str:
    """``(1.0, 0.0, 90.0)`` -> ``'(1.000 m, 0.000 m, 90.0 deg)'``."""
    return f"({pose[0]:.3f} m, {pose[1]:.3f} m, {pose[2]:.1f} deg)"
