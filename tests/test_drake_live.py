"""LiveRobot: the batch backend's robot stepped by the caller (for ``isoplan sim-robot``)."""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("pydrake")
pytest.importorskip("ompl")

from isoplan.backends.base import BackendOptions  # noqa: E402
from isoplan.backends.drake import DrakeBackend  # noqa: E402
from isoplan.backends.drake import scenarios as sc  # noqa: E402
from isoplan.backends.drake.live import LiveRobot, LiveState  # noqa: E402
from isoplan.backends.drake.robot import RobotSpec  # noqa: E402
from isoplan.spec.trial import Trial  # noqa: E402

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


# --- the batch episode's mission logic, per goal (clauses 6, 7, 9) ----------------------------

PLANS = Path(__file__).resolve().parent.parent / "plans"


@functools.cache
def _plan_trials(name: str) -> tuple[Any, tuple[Trial, ...]]:
    from isoplan.spec.compiler import compile_plan
    from isoplan.spec.plan import load_plan

    plan = load_plan(str(PLANS / f"{name}.yaml"))
    return plan, tuple(compile_plan(plan).trials)


def _trial(name: str, key: str, value: object) -> tuple[Any, Trial]:
    plan, trials = _plan_trials(name)
    trial = next(t for t in trials if t.configuration.get(key) == value)
    return plan, trial


def _live_run(
    plan: Any, trial: Trial, *, idle_before: float = 0.0
) -> tuple[LiveState, list[tuple[float, str, str]], np.ndarray]:
    """Send the trial's goals as sim-robot does and step until the robot reports an outcome."""
    robot = LiveRobot(plan, trial, trial.seed)
    events: list[tuple[float, str, str]] = []
    meas: list[tuple[float, float, float, float]] = []
    for _ in range(round(idle_before / 0.02)):
        state = robot.step(0.02)
        assert state.outcome == "" and state.phase == "idle"
        meas += state.measurements
    n = len(trial.command_poses)
    for i, goal in enumerate(trial.command_poses):
        robot.set_goal(goal, stop=bool(trial.stops[i]) or i == n - 1)
    for _ in range(round(float(trial.time_limit) / 0.02)):
        state = robot.step(0.02)
        events += [(e.t, e.kind, e.detail) for e in state.events]
        meas += state.measurements
        if state.outcome:
            break
    return state, events, np.asarray(meas, dtype=float).reshape(-1, 4)


def _assert_as_batch(plan: Any, trial: Trial) -> tuple[LiveState, np.ndarray]:
    """Same seed, goals at t = 0: the live robot's outcome, events and measured trajectory
    are the batch episode's, sample for sample."""
    record = DrakeBackend(BackendOptions(plan=plan)).execute(trial, deadline=60)
    state, events, meas = _live_run(plan, trial)
    assert state.outcome == record.termination
    assert events == [(e.t, e.kind, e.detail) for e in record.events]
    n = len(record.ground_truth)
    assert len(meas) >= n
    np.testing.assert_array_equal(meas[:n], record.ground_truth)
    aborted = [e.detail for e in record.events if e.kind == "aborted_by_robot"]
    assert state.reason == (aborted[-1] if aborted else "")
    return state, meas


def test_live_refuses_the_670_mm_passage_as_the_batch_backend() -> None:
    plan, trial = _trial("narrow_passage", "width", 0.67)
    w = trial.footprint[1]
    assert w + 0.05 == pytest.approx(0.67)  # footprint + 50 mm < footprint + 2 x inflation
    state, meas = _assert_as_batch(plan, trial)
    assert state.outcome == "aborted_by_robot"
    assert state.reason.startswith("no opening fits the footprint width + 2 x inflation")
    assert state.phase == "idle" and not state.contacts
    assert np.ptp(meas[:, 1]) < 0.01 and np.ptp(meas[:, 2]) < 0.01  # refused before moving


def test_live_refusal_when_the_goal_arrives_later() -> None:
    """sim-robot steps the robot at P0 before the backend's first goal: still refused."""
    plan, trial = _trial("narrow_passage", "width", 0.67)
    state, events, meas = _live_run(plan, trial, idle_before=1.0)
    assert state.outcome == "aborted_by_robot"
    assert [k for _, k, _ in events] == ["aborted_by_robot"]
    assert state.reason.startswith("no opening fits")
    assert np.ptp(meas[:, 1]) < 0.01 and not state.contacts


def test_live_traverses_a_passable_width_inside_the_passage() -> None:
    plan, trial = _trial("narrow_passage", "width", pytest.approx(0.92))
    state, meas = _assert_as_batch(plan, trial)
    assert state.outcome == "goal_reached" and not state.contacts
    cfg = trial.configuration
    inside = meas[(meas[:, 1] > cfg["passage_start"]) & (meas[:, 1] < cfg["passage_end"])]
    assert len(inside) > 10
    assert np.abs(inside[:, 2]).max() < cfg["clearance"] / 2.0  # through, not round the walls
    assert math.hypot(state.true_pose[0] - 5.0, state.true_pose[1]) < 0.05


def test_live_plans_around_an_avoidance_layout_without_contact() -> None:
    plan, trial = _trial("obstacle_avoidance", "layout", "single")
    state, meas = _assert_as_batch(plan, trial)
    assert state.outcome == "goal_reached" and not state.contacts
    assert np.abs(meas[:, 2]).max() > 0.3  # went round the obstacle


def test_live_stops_for_a_detected_object() -> None:
    plan, trial = _trial("obstacle_detection", "object", "O2")
    state, _ = _assert_as_batch(plan, trial)
    assert state.outcome == "stopped" and not state.contacts
    assert state.true_pose[0] < trial.objects[0].x - trial.footprint[0] / 2.0
