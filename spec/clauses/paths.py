"""The test-path axes shared by clause 5 (pose) and clause 8 (path deviation), ISO 4.5."""

from __future__ import annotations

from typing import Any

from isoplan.spec.clauses.base import Combination, Load, LuLength, Model, axis, spec_field
from isoplan.spec.geometry import Direction, PathName

ALL_PATHS: list[PathName] = ["straight", "rectangular", "composite"]


class PathAxes(Model):
    """Paths and directions of 4.5; ``travel_distance`` sets the long legs."""

    paths: axis(PathName) = spec_field(
        default_factory=lambda: list(ALL_PATHS),
        description="Test paths of 4.5: straight (P0-P1), rectangular (P0-P1-P2-P3-P0), "
        "composite (P0-P1-P2).",
        clause="4.5",
        default_text="[straight, rectangular, composite]",
        min_length=1,
    )
    directions: axis(Direction) = spec_field(
        default_factory=lambda: ["ccw"],
        description="Directions of the rectangular and composite paths: ccw and/or cw "
        "(the straight path has none).",
        clause="4.5",
        default_text="[ccw]",
        project_default=True,
        min_length=1,
    )
    travel_distance: LuLength = spec_field(
        description="Length of the long legs (the rectangle's short side is 3/5 of it); a "
        "manufacturer may specify another distance (4.5).",
        clause="4.5",
        lu_default=5.0,
        gt=0,
    )


class PathCombination(Combination):
    """One combination of a path test: any subset of its axes."""

    path: PathName | None = spec_field(None, description="Test path.")
    direction: Direction | None = spec_field(None, description="Direction (not for straight).")
    load: Load | None = spec_field(None, description="Load.")


PATH_AXES = (("path", "paths"), ("direction", "directions"), ("load", "loads"))


POSE_NAMES: dict[str, tuple[str, ...]] = {
    "straight": ("P1",),
    "rectangular": ("P1", "P2", "P3", "P0"),
    "composite": ("P1", "P2"),
}
"""Names of the command poses of each test path of 4.5, in order."""


def program_step(path: str, direction: str | None, poses: tuple[Any, ...], how: str) -> str:
    """Operator step: program the path's command poses (named as in 4.5)."""
    from isoplan.spec.geometry import format_pose

    named = ", ".join(f"{n} {format_pose(p)}" for n, p in zip(POSE_NAMES[path], poses, strict=True))
    turn = f" ({direction})" if direction else ""
    return f"Program the {path} path{turn}{how}: {named}"


def path_key(path: str, direction: str | None, load: str) -> str:
    """Configuration key of a path test (5, 8): ``path=P[,direction=D],load=L``."""
    parts = [f"path={path}"]
    if direction:
        parts.append(f"direction={direction}")
    parts.append(f"load={load}")
    return ",".join(parts)


def drop_straight_direction(combo: dict[str, Any]) -> dict[str, Any]:
    """The straight path has no direction: its configurations ignore the direction axis."""
    if combo.get("path") == "straight":
        return {**combo, "direction": None}
    return combo
