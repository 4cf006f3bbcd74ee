"""Per-trial measures of a ground-truth trajectory shared by clauses 6, 7 and 9.

Ground truth rows are ``t_s, x_m, y_m, theta_deg`` in F (``TrialRecord.ground_truth``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from isoplan.spec.errors import MetricError
from isoplan.spec.metrics.common import recast_deg
from isoplan.spec.standstill import TIME_EPS
from isoplan.spec.trial import Solid, Trial, TrialRecord

PATH_SAMPLE_INTERVAL = 0.1
"""s between the samples that :func:`path_length` sums (keeps measurement noise out)."""
MOTION_THRESHOLD = 0.01
"""m the robot must move from its first sample for its motion to count as begun."""


def ground_truth(record: TrialRecord) -> np.ndarray:
    """The record's ground truth as a checked float array (N, 4), N >= 1."""
    gt = np.asarray(record.ground_truth, dtype=float)
    if gt.ndim != 2 or gt.shape[1] < 4:
        raise MetricError(
            f"trial {record.trial_id}: ground truth must have shape (N, 4), got {gt.shape}"
        )
    if gt.shape[0] == 0:
        raise MetricError(f"trial {record.trial_id}: ground truth has no samples")
    return gt


def observed(record: TrialRecord) -> bool:
    """True when the record has at least one ground-truth sample (a failed trial may not)."""
    return (
        np.asarray(record.ground_truth).ndim == 2 and np.asarray(record.ground_truth).shape[0] > 0
    )


def first_contact_time(record: TrialRecord) -> float:
    """Time of the first ``contact`` event, inf when there was none."""
    times = [e.t for e in record.contacts()]
    return min(times) if times else math.inf


def path_length(gt: np.ndarray, interval: float = PATH_SAMPLE_INTERVAL) -> float:
    """Travelled length (m) summed over samples taken every ``interval`` s plus the last one."""
    t = gt[:, 0]
    marks = np.arange(t[0], t[-1], interval)
    picks = np.searchsorted(t, marks - TIME_EPS, side="left")
    idx = np.unique(np.concatenate([picks, [len(t) - 1]]))
    xy = gt[idx, 1:3]
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def motion_start(gt: np.ndarray, threshold: float = MOTION_THRESHOLD) -> float:
    """Time of the first sample farther than ``threshold`` from the first one (inf: never)."""
    moved = np.hypot(gt[:, 1] - gt[0, 1], gt[:, 2] - gt[0, 2]) > threshold
    return float(gt[np.argmax(moved), 0]) if moved.any() else math.inf


def arrival_time(gt: np.ndarray, goal: Iterable[float], tolerance: float) -> float:
    """Time of the first sample after which the robot stays within ``tolerance`` of the goal.

    NaN when the last sample is outside the tolerance.
    """
    g = list(goal)
    inside = np.hypot(gt[:, 1] - g[0], gt[:, 2] - g[1]) <= tolerance
    if not inside[-1]:
        return math.nan
    outside = np.flatnonzero(~inside)
    return float(gt[outside[-1] + 1 if outside.size else 0, 0])


def final_pose(trial: Trial, record: TrialRecord) -> np.ndarray:
    """The final pose: the attained pose at the last goal when measured, else the last sample."""
    att = np.asarray(record.attained, dtype=float).reshape(-1, 3)
    if att.shape[0] == len(trial.command_poses) and att.shape[0] and np.isfinite(att[-1]).all():
        return att[-1]
    if not observed(record):
        return np.full(3, np.nan)
    return ground_truth(record)[-1, 1:4]


def final_errors(trial: Trial, record: TrialRecord) -> tuple[float, float]:
    """Final position error (m) and |orientation error| (deg) at the last goal."""
    goal = trial.command_poses[-1]
    pose = final_pose(trial, record)
    return (
        math.hypot(pose[0] - goal[0], pose[1] - goal[1]),
        abs(float(recast_deg(pose[2] - goal[2]))),
    )


def reached_goal(trial: Trial, record: TrialRecord) -> bool:
    """Clauses 7 and 9 success: final position within ``goal_tolerance`` of the last goal,
    no contact, and arrival (from the first sample) within ``time_limit`` (when > 0).
    A trial without ground truth did not succeed."""
    if not observed(record):
        return False
    gt = ground_truth(record)
    position_error, _ = final_errors(trial, record)
    if not position_error <= trial.goal_tolerance or record.contacts():
        return False
    arrive = arrival_time(gt, trial.command_poses[-1], trial.goal_tolerance)
    if math.isnan(arrive):
        # the final attained pose is inside but the last raw sample is not: noise at the edge
        arrive = float(gt[-1, 0])
    return trial.time_limit <= 0 or arrive - gt[0, 0] <= trial.time_limit


def travel_time(trial: Trial, record: TrialRecord) -> float:
    """Seconds from the start of motion to arrival at the last goal (NaN if never arrived)."""
    if not observed(record):
        return math.nan
    gt = ground_truth(record)
    return arrival_time(gt, trial.command_poses[-1], trial.goal_tolerance) - motion_start(gt)


def obstacles(trial: Trial, roles: tuple[str, ...] = ("obstacle", "wall")) -> list[Solid]:
    """The trial's solids of the given roles that reach into the robot's height band.

    A solid whose lower edge is at or above ``evaluation["robot_height"]`` (an overhang the
    robot passes under) is left out; without a robot height every solid counts.
    """
    height = float(trial.evaluation.get("robot_height", math.inf))
    return [s for s in trial.objects if s.role in roles and s.z_min < height]


def path_frame(trial: Trial) -> tuple[np.ndarray, np.ndarray]:
    """Origin (start position) and unit direction of the first leg of the commanded path."""
    origin = np.array(trial.start[:2], dtype=float)
    d = np.array(trial.command_poses[0][:2], dtype=float) - origin
    norm = math.hypot(*d)
    if norm == 0:
        raise MetricError(f"trial {trial.trial_id}: the first goal coincides with the start")
    return origin, d / norm


def along_and_lateral(trial: Trial, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Along-track and signed lateral coordinates (m) of the samples w.r.t. the first leg."""
    origin, u = path_frame(trial)
    rel = gt[:, 1:3] - origin
    return rel @ u, rel[:, 1] * u[0] - rel[:, 0] * u[1]
