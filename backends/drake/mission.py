"""From a Trial to what the simulated robot is asked to do (ISO 18646-2 clauses 5-10).

The route is the trial's command poses; the behaviour says what the firmware does on the
way: nothing extra for pose (5) and path deviation (8), an obstacle watch that stops for
anything in the path envelope (6), watch + OMPL (re)planning around what the LiDAR saw
(7, and 9 where the plan must pass the passage), LiDAR mapping at the estimated pose (10).
"""

from __future__ import annotations

import math

from isoplan.backends.drake.model import Behaviour, Waypoint
from isoplan.spec.simulator import SimulatorSettings
from isoplan.spec.trial import Pose2, Trial


def route_of(trial: Trial) -> list[Waypoint]:
    """Waypoints for the command poses: stop + align where ``stops[i]`` (and at the end)."""
    n = len(trial.command_poses)
    return [
        goal_waypoint(
            trial,
            pose,
            stop=(bool(trial.stops[i]) if i < len(trial.stops) else False) or i == n - 1,
            goal=i,
        )
        for i, pose in enumerate(trial.command_poses)
    ]


def goal_waypoint(trial: Trial, pose: Pose2, *, stop: bool, goal: int) -> Waypoint:
    """One command pose (x m, y m, theta deg) as a route goal: a stop goal aligns to theta
    (clause 5), a pass-through goal is passed within the trial's radius (clause 8)."""
    return Waypoint(
        x=float(pose[0]),
        y=float(pose[1]),
        yaw=math.radians(float(pose[2])) if stop else None,
        stop=bool(stop),
        goal=int(goal),
        radius=max(float(trial.pass_through_radius), 0.02),
    )


def behaviour_of(trial: Trial, settings: SimulatorSettings) -> Behaviour:
    """The firmware behaviour a clause exercises."""
    clause = trial.clause
    if clause == "obstacle_detection":
        return Behaviour(watch=True, envelope_margin=settings.detection_margin)
    if clause in ("obstacle_avoidance", "narrow_passage"):
        return Behaviour(
            watch=True, replan=True, plan_at_start=True, envelope_margin=settings.inflation / 2.0
        )
    if clause == "mapping":
        return Behaviour(mapping=True)
    return Behaviour()


def settle_time(trial: Trial, settings: SimulatorSettings) -> float:
    """Rest at stop goals long enough for the clause-5 standstill + averaging windows."""
    ev = trial.evaluation
    need = float(ev.get("standstill_time", 1.0)) + float(ev.get("averaging_time", 0.5)) + 0.5
    return max(settings.settle_time, need)
