"""A simulated robot stepped in real time, for a Zenoh-facing robot emulator (``sim-robot``).

``LiveRobot`` runs exactly the batch backend's model and Drake diagram (``episode.make_core``
+ ``system.build_simulator``); it only swaps the trial's fixed goal list for goals that
arrive one by one (``set_goal``) and keeps running after the last one (it idles).

Example::

    robot = LiveRobot(plan_or_robot_spec, trial, seed=7)
    robot.set_goal((5.0, 0.0, 0.0), stop=True)
    while True:
        state = robot.step(0.02)      # publish state.estimated_pose, state.measurements ...
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from isoplan.backends.drake.episode import make_core
from isoplan.backends.drake.model import Waypoint, wrap
from isoplan.backends.drake.robot import RobotSpec, SimSetup, setup_from_plan
from isoplan.spec.trial import Event, OccupancyGrid, Pose2, Trial


@dataclass(frozen=True)
class LiveState:
    """The robot after a ``step``: time s, poses (x m, y m, theta deg), velocities, news.

    ``measurements``: motion-capture samples (t, x, y, theta_deg) taken since the previous
    step, with the measurement system's noise; ``odometry``: the robot's estimates since
    then; ``events``: contacts, goals reached and stops since then; ``contacts``: ids of every
    solid touched so far.
    """

    t: float
    true_pose: Pose2
    estimated_pose: Pose2
    linear_velocity: float
    """m/s, forward speed of the true robot."""
    angular_velocity: float
    """rad/s, yaw rate of the true robot."""
    phase: str
    contacts: tuple[str, ...]
    measurements: tuple[tuple[float, float, float, float], ...] = ()
    odometry: tuple[tuple[float, float, float, float], ...] = ()
    events: tuple[Event, ...] = field(default_factory=tuple)


def _free_trial(robot: RobotSpec, seed: int) -> Trial:
    """An empty facility: the robot at the origin, heading +x, no goals yet."""
    return Trial(
        trial_id=f"live-{seed}",
        clause="pose",
        configuration_key="live",
        configuration={},
        repetition=0,
        seed=seed,
        order=0,
        length_unit=max(0.5, math.ceil(robot.width / 0.5) * 0.5),
        load="none",
        load_kg=0.0,
        speed=robot.rated_speed,
        footprint=(robot.length, robot.width),
        start=(0.0, 0.0, 0.0),
        command_poses=(),
        stops=(),
        measured=(),
        pass_through_radius=0.1,
        goal_tolerance=0.5,
        time_limit=math.inf,
        evaluation={"robot_height": robot.height},
    )


class LiveRobot:
    """The drake backend's robot, advanced by the caller's clock."""

    def __init__(
        self,
        robot_spec_or_plan: RobotSpec | SimSetup | Any = None,
        trial: Trial | None = None,
        seed: int | None = None,
    ) -> None:
        if isinstance(robot_spec_or_plan, SimSetup):
            setup = robot_spec_or_plan
        elif isinstance(robot_spec_or_plan, RobotSpec):
            setup = SimSetup(robot=robot_spec_or_plan)
        else:
            setup = setup_from_plan(robot_spec_or_plan)
        self.setup = setup
        seed = int(seed if seed is not None else (trial.seed if trial is not None else 0))
        base = trial if trial is not None else _free_trial(setup.robot, seed)
        self.trial = replace(base, seed=seed, command_poses=(), stops=(), measured=())
        self._goals = 0
        self.core = make_core(setup, self.trial)
        self.core.persistent = True
        from isoplan.backends.drake.system import build_simulator

        height = float(self.trial.evaluation.get("robot_height", setup.robot.height))
        self._simulator, _ = build_simulator(self.core, height)

    def set_goal(self, pose: Pose2, stop: bool = True) -> int:
        """Queue a goal (x m, y m, theta deg); ``stop`` = stop and align there. Returns its index."""
        index = self._goals
        self._goals += 1
        self.core.add_goal(
            Waypoint(
                x=float(pose[0]),
                y=float(pose[1]),
                yaw=math.radians(float(pose[2])) if stop else None,
                stop=bool(stop),
                goal=index,
                radius=max(float(self.trial.pass_through_radius), 0.02),
            )
        )
        return index

    def step(self, dt: float) -> LiveState:
        """Advance the simulation by ``dt`` seconds of simulated time and report."""
        if dt <= 0:
            raise ValueError(f"step dt must be > 0 s (got {dt})")
        core = self.core
        self._simulator.AdvanceTo(self._simulator.get_context().get_time() + dt)
        rec = core.rec
        meas = tuple(tuple(row) for row in core.take_measurements().tolist())
        odo, events = tuple(rec.odometry), tuple(rec.events)
        rec.odometry.clear()
        rec.events.clear()
        return LiveState(
            t=core.t,
            true_pose=(core.x, core.y, math.degrees(wrap(core.th))),
            estimated_pose=(core.xe, core.ye, math.degrees(core.the)),
            linear_velocity=core.v,
            angular_velocity=core.om,
            phase=core.phase,
            contacts=tuple(sorted(core.contacts)),
            measurements=meas,
            odometry=odo,
            events=events,
        )

    def scan(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Latest LiDAR scan as (angles rad in the robot frame, ranges m; inf = no return)."""
        if self.core.last_scan is None:
            return None
        return self.core.lidar.angles.copy(), self.core.last_scan.copy()

    def occupancy_map(self) -> OccupancyGrid | None:
        """The map built so far (clause 10 trials only; None otherwise)."""
        return self.core.mapper.grid() if self.core.mapper is not None else None
