"""What a clause expansion receives (``Context``) and returns (``Configuration``).

The compiler resolves the plan-wide settings (L_U, speed, load, trials) into a ``Context``;
each clause module turns one combination of its axes into a ``Configuration``: the
resolved parameters that identify it plus everything a ``Trial`` of it carries. The
compiler then repeats it ``trials`` times (spec/compiler.py).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from isoplan.spec.geometry import P0, format_pose, path_length
from isoplan.spec.units import MASS, convert

if TYPE_CHECKING:
    from isoplan.spec.trial import Feature, Pose2, Solid


@dataclass(frozen=True)
class Context:
    """Plan-wide values resolved for one clause section (SI)."""

    clause: str
    lu: float
    lu_reason: str | None
    speed: float
    speed_label: str
    rated_load: float
    robot_width: float
    robot_length: float
    robot_height: float


@dataclass(frozen=True)
class Configuration:
    """One test configuration of a clause, ready to be repeated into trials."""

    key: str
    params: Mapping[str, Any]
    load: str
    load_kg: float
    command_poses: tuple[Pose2, ...]
    stops: tuple[bool, ...]
    measured: tuple[bool, ...]
    pass_through_radius: float
    goal_tolerance: float
    time_limit: float
    start: Pose2 = P0
    objects: tuple[Solid, ...] = ()
    features: tuple[Feature, ...] = ()
    area: tuple[float, float, float, float] | None = None
    evaluation: Mapping[str, float] = field(default_factory=dict)
    setup_steps: tuple[str, ...] = ()
    stage: tuple[Any, ...] = ()
    """Sort key the order policies keep (clause 9: per passage type, widest first)."""


def load_kg(load: str, rated_load: float) -> float:
    """ISO 18646-2 4.4: ``none`` -> 0 kg, ``rated`` -> the rated load, else the mass given."""
    if load == "none":
        return 0.0
    if load == "rated":
        return rated_load
    return convert(load, MASS)


def default_time_limit(length: float, speed: float, stops: int) -> float:
    """[default] time limit: 10 s + 3 x path length / speed + 5 s per stop, whole seconds."""
    return float(math.ceil(10.0 + 3.0 * length / max(speed, 1e-6) + 5.0 * stops))


def time_limit(
    section_limit: float | None,
    start: Pose2,
    poses: tuple[Pose2, ...],
    speed: float,
    stops: tuple[bool, ...],
) -> float:
    """The plan's time limit, or the [default] derived from path length and speed."""
    if section_limit is not None:
        return section_limit
    return default_time_limit(path_length(start, poses), speed, sum(stops))


def place_robot_step(ctx: Context, load: str, kg: float, start: Pose2 = P0) -> str:
    """The operator step every trial begins with."""
    what = f"load {load} ({kg:g} kg)" if load != "none" else "no load (0 kg)"
    return f"Place the robot at P0 {format_pose(start)} with {what}"


def speed_step(ctx: Context) -> str:
    return f"Command speed {ctx.speed:.3f} m/s ({ctx.speed_label})"


def base_params(ctx: Context, load: str, kg: float) -> dict[str, Any]:
    """Parameters every configuration carries (they enter its trial ids)."""
    return {
        "length_unit": ctx.lu,
        "speed": ctx.speed,
        "load": load,
        "load_kg": kg,
    }


def robot_evaluation(ctx: Context) -> dict[str, float]:
    return {"robot_height": ctx.robot_height}
