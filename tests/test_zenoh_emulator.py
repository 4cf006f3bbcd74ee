"""A small kinematic robot emulator for the zenoh tests (tests only; the shipped simulated
robot is drake's LiveRobot). It has the LiveRobot interface that ``isoplan sim-robot``
drives: ``set_goal(pose, stop)``, ``step(dt) -> state`` and ``occupancy_map()``.

Behaviour: a unicycle that turns towards the goal, drives at the trial's speed with a
bounded acceleration, stops at a stop goal and turns to its heading; it stops in front of
any object in its corridor (a perfect obstacle detector with a fixed clearance).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from isoplan.spec.trial import OccupancyGrid, Pose2, Solid, Trial

ACCEL = 1.0  # m/s^2
TURN = 90.0  # deg/s
CLEARANCE = 0.30  # m, gap kept in front of an obstacle


@dataclass
class State:
    """LiveState's fields, without its own measurements (sim-robot adds the noise)."""

    t: float
    true_pose: Pose2
    estimated_pose: Pose2
    linear_velocity: float
    angular_velocity: float
    contacts: tuple[str, ...] = ()


def _wrap(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def _radius(o: Solid) -> float:
    return o.length / 2 if o.kind == "cylinder" else math.hypot(o.length, o.width) / 2


class KinematicRobot:
    blind = False
    """A blind robot does not see obstacles: it drives on until it touches one, then halts."""

    def __init__(self, plan: object, trial: Trial, seed: int) -> None:
        self.trial = trial
        self.x, self.y, self.th = trial.start
        self.v = 0.0
        self.t = 0.0
        self.goal: Pose2 | None = None
        self.stop = True
        self.speed = trial.speed
        self.half_width = trial.footprint[1] / 2
        self.front = trial.footprint[0] / 2
        self.obstacles = [o for o in trial.objects if o.role == "obstacle"]

    def set_goal(self, pose: Pose2, stop: bool) -> None:
        self.goal, self.stop = tuple(pose), stop

    def _free_ahead(self) -> float:
        """Distance the robot may still drive before keeping CLEARANCE to an obstacle."""
        c, s = math.cos(math.radians(self.th)), math.sin(math.radians(self.th))
        free = math.inf
        for o in [] if self.blind else self.obstacles:
            dx, dy = o.x - self.x, o.y - self.y
            along, across = c * dx + s * dy, -s * dx + c * dy
            r = _radius(o)
            if along > 0 and abs(across) < self.half_width + r:
                free = min(free, along - r - self.front - CLEARANCE)
        return free

    def _touching(self) -> tuple[str, ...]:
        return tuple(
            o.id
            for o in self.obstacles
            if math.hypot(o.x - self.x, o.y - self.y) <= _radius(o) + self.front + 1e-3
        )

    def step(self, dt: float) -> State:
        self.t += dt
        contacts = self._touching()
        if contacts:
            self.v = 0.0
        elif self.goal is not None:
            gx, gy, gth = self.goal
            dist = math.hypot(gx - self.x, gy - self.y)
            if dist > 0.005:
                bearing = math.degrees(math.atan2(gy - self.y, gx - self.x))
                err = _wrap(bearing - self.th)
                self.th = _wrap(self.th + max(-TURN * dt, min(TURN * dt, err)))
                aligned = abs(err) < 5.0
                limit = dist if self.stop else math.inf
                limit = min(limit, max(self._free_ahead(), 0.0))
                v_max = min(self.speed, math.sqrt(2 * ACCEL * limit)) if aligned else 0.0
                self.v = min(v_max, self.v + ACCEL * dt)
                step = min(self.v * dt, dist) if self.stop else self.v * dt
                self.x += step * math.cos(math.radians(self.th))
                self.y += step * math.sin(math.radians(self.th))
            else:
                self.v = 0.0
                if self.stop:
                    err = _wrap(gth - self.th)
                    self.th = _wrap(self.th + max(-TURN * dt, min(TURN * dt, err)))
        pose = (self.x, self.y, self.th)
        return State(self.t, pose, pose, self.v, 0.0, contacts)

    def occupancy_map(self) -> OccupancyGrid | None:
        if self.trial.clause != "mapping":
            return None
        return OccupancyGrid(np.zeros((10, 10), dtype=np.int8), 0.05, (0.0, 0.0, 0.0))


def factory(plan: object, trial: Trial, seed: int) -> KinematicRobot:
    return KinematicRobot(plan, trial, seed)


def pose_trial(trial_id: str = "pose-1", speed: float = 1.0, length: float = 2.0) -> Trial:
    """A straight pose trial (clause 5) P0 -> P1, stopping at P1."""
    return Trial(
        trial_id=trial_id,
        clause="pose",
        configuration_key="straight/none",
        configuration={"path": "straight"},
        repetition=0,
        seed=7,
        order=0,
        length_unit=1.0,
        load="none",
        load_kg=0.0,
        speed=speed,
        footprint=(0.6, 0.5),
        start=(0.0, 0.0, 0.0),
        command_poses=((length, 0.0, 0.0),),
        stops=(True,),
        measured=(True,),
        pass_through_radius=0.1,
        goal_tolerance=0.05,
        time_limit=60.0,
        evaluation={
            "standstill_speed": 0.01 * speed,
            "standstill_time": 1.0,
            "averaging_time": 0.5,
        },
    )


def test_emulator_reaches_a_stop_goal() -> None:
    trial = pose_trial()
    robot = KinematicRobot(None, trial, 0)
    robot.set_goal(trial.command_poses[0], True)
    for _ in range(500):
        state = robot.step(0.01)
    assert state.true_pose[0] == _approx(2.0)
    assert state.linear_velocity == 0.0


def test_emulator_stops_before_an_obstacle() -> None:
    trial = pose_trial()
    o = Solid("O1", "obstacle", "cylinder", 1.5, 0.0, 0.0, 0.2, 0.2, 0.0, 0.4)
    trial = Trial.from_json({**trial.to_json(), "objects": [o.__dict__]})
    robot = KinematicRobot(None, trial, 0)
    robot.set_goal(trial.command_poses[0], True)
    for _ in range(500):
        state = robot.step(0.01)
    assert (
        1.5 - 0.1 - 0.3 - CLEARANCE - 0.01
        <= state.true_pose[0]
        <= 1.5 - 0.1 - 0.3 - CLEARANCE + 0.01
    )


def _approx(v: float):  # noqa: ANN201 - tiny alias to keep imports light
    import pytest

    return pytest.approx(v, abs=0.006)
