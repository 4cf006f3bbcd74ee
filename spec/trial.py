"""The contracts between compiler, backends and clause results (see docs/design.md).

``Trial`` is what the compiler emits and a backend executes: frozen, JSON-serialisable,
every length in metres, every angle in degrees, every time in seconds, all poses in the
facility frame F (the measurement system's frame). ``TrialRecord`` is what a backend
observes while executing one trial; it never contains ISO results, only observations.

Frame and name conventions: a pose is ``(x_m, y_m, theta_deg)`` of the robot's reference
point (centre of the footprint) in F; theta is measured from the x axis, counter-clockwise.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, is_dataclass
from typing import Any, Literal

import numpy as np

Pose2 = tuple[float, float, float]
"""(x_m, y_m, theta_deg) in the facility frame."""

ClauseName = Literal[
    "pose",
    "obstacle_detection",
    "obstacle_avoidance",
    "path_deviation",
    "narrow_passage",
    "mapping",
]

CLAUSE_NUMBERS: dict[str, str] = {
    "pose": "5",
    "obstacle_detection": "6",
    "obstacle_avoidance": "7",
    "path_deviation": "8",
    "narrow_passage": "9",
    "mapping": "10",
}
"""Clause name -> the clause of ISO 18646-2 that defines the test."""

CLAUSE_METHODS: dict[str, str] = {
    "pose": "ISO 18646-2:2024 clause 5 (formulas of 5.2 as stated by the standard; the "
    "standstill that defines the attained pose and the trial count are project [default]s)",
    "obstacle_detection": "project [default] method for clause 6 (the standard's text was not "
    "available): after ISO 3691-4 test pieces and the ASTM F3381 vocabulary",
    "obstacle_avoidance": "project [default] method for clause 7 (the standard's text was not "
    "available): after ASTM F3244/F3265",
    "path_deviation": "project [default] method for clause 8 (the standard's text was not "
    "available): after ISO 9283 path accuracy and repeatability",
    "narrow_passage": "project [default] method for clause 9 (the standard's text was not "
    "available): widths stepped down after ASTM F3244",
    "mapping": "project [default] method for clause 10 (the standard's text was not "
    "available): after NIST map-quality metrics",
}
"""Clause name -> whose method isoplan applies: the standard's ([ISO]) or a documented
project [default] (shared/iso18646-2.md labels); every report states it per clause."""


@dataclass(frozen=True)
class Solid:
    """A rigid object of the facility in F: test object, obstacle, wall, pillar or panel.

    The 2-D footprint is a circle of diameter ``length`` for ``kind="cylinder"`` (vertical
    axis) and an oriented rectangle ``length`` (along the object's own x) by ``width``
    (along its own y) for ``kind="box"``. A lying cylinder is a ``box`` whose footprint is
    its diameter by its length. It occupies heights ``z_min`` to ``z_max`` above the floor
    (an overhang has ``z_min > 0``).
    """

    id: str
    role: Literal["obstacle", "wall", "feature"]
    kind: Literal["box", "cylinder"]
    x: float
    y: float
    theta_deg: float
    length: float
    width: float
    z_min: float
    z_max: float
    reflectivity: float = 0.5
    description: str = ""


@dataclass(frozen=True)
class Feature:
    """A surveyed reference feature of the mapping area (clause 10) at (x, y) in F."""

    id: str
    kind: Literal["corner_inner", "corner_outer", "pillar", "panel"]
    x: float
    y: float


@dataclass(frozen=True)
class Trial:
    """One execution of one test configuration (ISO 18646-2 vocabulary: trial).

    ``command_poses`` are the goals in order after ``start``. ``stops[i]`` says the robot
    must come to a complete standstill at goal i (the last goal always stops);
    ``measured[i]`` says an attained pose is taken there (clause 5). For continuous paths
    (clause 8) intermediate goals are passed through within ``pass_through_radius``.
    ``evaluation`` holds the clause's evaluation parameters in SI; the keys per clause are
    listed in docs/design.md ("Trial.evaluation keys").
    """

    trial_id: str
    clause: ClauseName
    configuration_key: str
    configuration: Mapping[str, Any]
    repetition: int
    seed: int
    order: int
    length_unit: float
    load: str
    load_kg: float
    speed: float
    footprint: tuple[float, float]
    """Robot (length, width) in m, protrusions included; height is in ``evaluation``."""
    start: Pose2
    command_poses: tuple[Pose2, ...]
    stops: tuple[bool, ...]
    measured: tuple[bool, ...]
    pass_through_radius: float
    goal_tolerance: float
    time_limit: float
    objects: tuple[Solid, ...] = ()
    features: tuple[Feature, ...] = ()
    area: tuple[float, float, float, float] | None = None
    """Bounds (x_min, y_min, x_max, y_max) of the test area in F, when the clause has one."""
    evaluation: Mapping[str, float] = field(default_factory=dict)
    setup_steps: tuple[str, ...] = ()

    @property
    def clause_number(self) -> str:
        return CLAUSE_NUMBERS[self.clause]

    def to_json(self) -> dict[str, Any]:
        """A plain JSON-compatible dict (lists for tuples); treat it as read-only.

        Trials the compiler made share the JSON of their configuration (``_json_base``, a
        :class:`SharedJSON` computed once per configuration, when first needed); only the
        per-trial fields are filled in here.
        """
        shared = self.__dict__.get("_json_base")
        if shared is None:
            return _jsonable(self)
        out = dict(shared.get())
        out.update(trial_id=self.trial_id, repetition=self.repetition, seed=self.seed, order=self.order)  # fmt: skip
        return out

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Trial:
        d = dict(data)
        d["start"] = tuple(d["start"])
        d["footprint"] = tuple(d["footprint"])
        for key in ("command_poses",):
            d[key] = tuple(tuple(p) for p in d[key])
        for key in ("stops", "measured", "setup_steps"):
            d[key] = tuple(d[key])
        d["objects"] = tuple(Solid(**o) for o in d.get("objects", ()))
        d["features"] = tuple(Feature(**f) for f in d.get("features", ()))
        if d.get("area") is not None:
            d["area"] = tuple(d["area"])
        return cls(**d)


@dataclass(frozen=True)
class Event:
    """Something a backend saw happen at time ``t`` (s, trial clock).

    Kinds: ``contact`` (detail: object id), ``stopped`` (detail: goal index),
    ``goal_reached`` (detail: goal index), ``aborted_by_robot`` (detail: reason),
    ``replanned``, ``operator`` (detail: the confirmed step).
    """

    t: float
    kind: str
    detail: str = ""


@dataclass(frozen=True)
class OccupancyGrid:
    """A map in the ROS map_server / nav_msgs/OccupancyGrid convention.

    ``data[row, col]``: -1 unknown, 0 free .. 100 occupied; row 0 is the bottom row (the
    origin side, as in nav_msgs). ``origin`` is the pose of cell (0, 0)'s corner in the map
    frame, ``resolution`` metres per cell.
    """

    data: np.ndarray
    resolution: float
    origin: Pose2


@dataclass
class TrialRecord:
    """What a backend observed during one trial. Arrays are float64.

    ``ground_truth``: (N, 4) rows ``t_s, x_m, y_m, theta_deg`` from the measurement system
    in F, sorted by t. ``attained``: (len(command_poses), 3) attained pose per goal, NaN rows
    where no pose was measured. ``odometry``: (M, 4) the robot's own estimate, when
    available. ``conditions``: recorded test conditions, keys ``temperature_degC``,
    ``humidity_pct``, ``illuminance_lx``, ``battery_pct``. ``termination``: why execution
    ended: ``goal_reached``, ``stopped``, ``time_limit``, ``aborted_by_robot``.
    """

    trial_id: str
    ground_truth: np.ndarray
    attained: np.ndarray
    termination: str
    duration: float
    odometry: np.ndarray | None = None
    events: tuple[Event, ...] = ()
    occupancy_map: OccupancyGrid | None = None
    conditions: dict[str, float] = field(default_factory=dict)
    extras: dict[str, Any] = field(default_factory=dict)
    """Backend-specific observations (e.g. ground-truth latency), JSON-compatible."""

    def contacts(self) -> tuple[Event, ...]:
        return tuple(e for e in self.events if e.kind == "contact")


class SharedJSON:
    """The JSON of a template trial, made on first use and shared by every trial copied
    from it (the compiler's trials of one configuration: ``Trial.to_json``)."""

    __slots__ = ("_json", "_trial")

    def __init__(self, trial: Trial) -> None:
        self._trial: Trial | None = trial
        self._json: dict[str, Any] | None = None

    def get(self) -> dict[str, Any]:
        if self._json is None:
            self._json = _jsonable(self._trial)
            self._trial = None
        return self._json


_FIELDS: dict[type, tuple[str, ...]] = {}
"""Field names per dataclass type (``dataclasses.fields`` is slow to call per value)."""


def _jsonable(value: Any) -> Any:
    """JSON-compatible copy: dataclasses as dicts (field order), tuples as lists,
    non-finite floats as None, numpy scalars as Python numbers (``asdict`` without the
    deep copies)."""
    kind = type(value)
    if kind is str or kind is int or kind is bool or value is None:
        return value
    if kind is float:
        return value if math.isfinite(value) else None
    if kind is tuple or kind is list:
        return [_jsonable(v) for v in value]
    if isinstance(value, (str, int, bool)):
        return value
    names = _FIELDS.get(kind)
    if names is None and is_dataclass(value) and not isinstance(value, type):
        names = _FIELDS[type(value)] = tuple(f.name for f in fields(value))
    if names is not None:
        return {name: _jsonable(getattr(value, name)) for name in names}
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, np.generic):
        return value.item()
    return value
