"""LiveRobot: the batch backend's robot stepped by the caller (for ``isoplan sim-robot``)."""

from __future__ import annotations

import math

import pytest

pytest.importorskip("pydrake")

from isoplan.backends.drake import scenarios as sc  # noqa: E402
from isoplan.backends.drake.live import LiveRobot  # noqa: E402
from isoplan.backends.drake.robot import RobotSpec  # noqa: E402

pytestmark = pytest.mark.drake


def test_live_goals_in_sequence_and_idle_after() -> None:
    robot = LiveRobot(RobotSpec(), None, seed=4)
    robot.set_goal((2.0, 0.0, 0.0), stop=False)
    robot.set_goal((2.0, 1.5, 90.0), stop=True)
    events, meas = [], 0
    for _ in range(1000):
        state = robot.step(0.02)
        events += [(e.kind, e.detail) for e in state.events]
        meas += len(state.measurements)
        if state.phase == "idle":
            break
    assert ("goal_reached", "0") in events and ("stopped", "1") in events
    assert state.phase == "idle"
    x, y, th = state.true_pose
    assert math.hypot(x - 2.0, y - 1.5) < 0.05 and abs(th - 90.0) < 2.0
    assert meas > 1000  # measurement system at 100 Hz, drained each step
    again = robot.set_goal((0.0, 1.5, 180.0))
    assert again == 2
    for _ in range(600):
        state = robot.step(0.02)
    assert abs(state.true_pose[0]) < 0.05


def test_live_mapping_and_scan() -> None:
    trial = sc.mapping_trial(2)
    robot = LiveRobot(None, trial, seed=2)
    robot.set_goal(trial.command_poses[0], stop=False)
    for _ in range(100):
        robot.step(0.05)
    angles, ranges = robot.scan()
    assert len(angles) == len(ranges) == 360
    grid = robot.occupancy_map()
    assert grid is not None and (grid.data >= 65).any()
