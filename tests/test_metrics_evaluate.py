"""evaluate() over a compiled plan (plans/full.yaml) with ideal synthetic records: every
clause gives its results with units, intervals and versions, and none of them crashes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from isoplan.spec.compiler import compile_plan
from isoplan.spec.evaluate import evaluate
from isoplan.spec.metrics.mapping import visible_surface_samples
from isoplan.spec.plan import load_plan
from isoplan.spec.standstill import attained_poses
from isoplan.spec.trial import OccupancyGrid, Trial, TrialRecord

PLAN = Path(__file__).resolve().parents[1] / "plans" / "full.yaml"
HZ = 50
REST = 2.5


def ideal_run(trial: Trial) -> np.ndarray:
    """Straight legs at the commanded speed, resting REST s at every stop (and at the start)."""
    rows = [np.column_stack([np.zeros(1), [trial.start[0]], [trial.start[1]], [trial.start[2]]])]
    t, here = 0.0, np.array(trial.start[:2], dtype=float)
    for goal, stop in zip(trial.command_poses, trial.stops, strict=True):
        target = np.array(goal[:2], dtype=float)
        length = float(np.hypot(*(target - here)))
        heading = math.degrees(math.atan2(*(target - here)[::-1])) if length else goal[2]
        steps = max(1, round(length / trial.speed * HZ))
        u = np.arange(1, steps + 1)[:, None] / steps
        xy = here + u * (target - here)
        rows.append(np.column_stack([t + np.arange(1, steps + 1) / HZ, xy,
                                     np.full(steps, heading)]))  # fmt: skip
        t += steps / HZ
        here = target
        if stop:
            k = round(REST * HZ)
            rows.append(np.column_stack([t + np.arange(1, k + 1) / HZ, np.tile(target, (k, 1)),
                                         np.full(k, goal[2])]))  # fmt: skip
            t += k / HZ
    return np.vstack(rows)


def ideal_map(trial: Trial, res: float = 0.05) -> OccupancyGrid:
    x0, y0, x1, y1 = trial.area
    pts, _ = visible_surface_samples(trial.objects, trial.area, res / 4)
    origin = (x0 - 0.5 - 0.01, y0 - 0.5 - 0.01, 0.0)
    cols = int((x1 - x0 + 1) / res) + 2
    rows = int((y1 - y0 + 1) / res) + 2
    data = np.zeros((rows, cols), dtype=np.int8)
    data[
        ((pts[:, 1] - origin[1]) / res).astype(int), ((pts[:, 0] - origin[0]) / res).astype(int)
    ] = 100
    return OccupancyGrid(data=data, resolution=res, origin=origin)


@pytest.fixture(scope="module")
def results():
    trials = compile_plan(load_plan(PLAN)).trials
    pairs = []
    for trial in trials:
        gt = ideal_run(trial)
        rec = TrialRecord(trial_id=trial.trial_id, ground_truth=gt,
                          attained=attained_poses(gt, trial), termination="goal_reached",
                          duration=float(gt[-1, 0]),
                          occupancy_map=ideal_map(trial) if trial.clause == "mapping" else None)  # fmt: skip
        pairs.append((trial, rec))
    return trials, evaluate(pairs)


def test_every_clause_has_results(results) -> None:
    trials, metrics = results
    assert {m.clause for m in metrics} == {t.clause for t in trials}
    for m in metrics:
        assert m.unit in {"m", "deg", "s", "1", "%"}, m
        assert m.version and m.n >= 1 and len(m.samples) >= 1, m
        if m.ci_low is not None:
            assert m.ci_low <= m.ci_high, m
        assert set(m.to_json()) >= {"clause", "configuration", "metric", "value"}


def test_ideal_robot_values(results) -> None:
    _, metrics = results
    pose = [m for m in metrics if m.clause == "pose" and m.name in ("A_p", "R_p", "A_o")]
    assert pose and max(m.value for m in pose) < 1e-9
    assert all("@P" in m.configuration for m in pose)
    path = [m for m in metrics if m.clause == "path_deviation" and m.name == "deviation_max"]
    assert path and max(m.value for m in path) < 1e-9
    avoid = [m for m in metrics if m.clause == "obstacle_avoidance" and m.name == "success_rate"]
    assert avoid  # the ideal robot drives through the obstacles (no contact events here)
    narrow = [m for m in metrics if m.name == "narrowest_width_passed"]
    assert narrow and narrow[0].unit == "m"
    mapping = {m.name: m.value for m in metrics if m.clause == "mapping"}
    assert mapping["features_found"] == 1.0
    assert mapping["alignment_max"] < 0.05 and mapping["coverage"] > 0.99
    detection = [m for m in metrics if m.name == "detection_rate"]
    # stopping only at P1, beyond the object: never a reaction in front of it
    assert detection and all(m.value == 0.0 for m in detection)


def test_every_result_name_is_in_the_catalogue(results) -> None:
    """Plans' accept/threshold keys are checked against spec.metrics.names: keep it complete."""
    from isoplan.spec.metrics.names import METRICS

    _, metrics = results
    for m in metrics:
        assert METRICS[m.clause].get(m.name) == m.unit, m
