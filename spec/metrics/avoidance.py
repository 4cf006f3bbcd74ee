"""ISO 18646-2 clause 7 [default]: obstacle avoidance.

Per trial: success = final position within ``goal_tolerance`` of the goal, no contact, and
arrival within ``time_limit`` (:func:`~isoplan.spec.metrics.trajectory.reached_goal`);
clearance = minimum gap between the robot footprint and any obstacle or wall (in the
robot's height band) over the trajectory; path-length ratio = travelled length (samples
every 0.1 s) / straight-line distance start -> goal; travel time = start of motion to
arrival; final position and orientation error at the goal.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from isoplan.spec.metrics.common import Metric, aggregate_metric, keep, rate_metric
from isoplan.spec.metrics.geometry import min_gap
from isoplan.spec.metrics.trajectory import (
    final_errors,
    ground_truth,
    observed,
    obstacles,
    path_length,
    reached_goal,
    travel_time,
)
from isoplan.spec.trial import Trial, TrialRecord

CLAUSE = "obstacle_avoidance"
VERSION = "7-1"

# name -> (unit, better, aggregates, smallest possible value)
RESULTS: dict[str, tuple[str, str, tuple[str, ...], float]] = {
    "clearance": ("m", "higher", ("min", "mean"), 0.0),
    "path_length_ratio": ("1", "lower", ("mean",), 1.0),
    "travel_time": ("s", "lower", ("mean",), 0.0),
    "final_position_error": ("m", "lower", ("mean", "max"), 0.0),
    "final_orientation_error": ("deg", "lower", ("mean", "max"), 0.0),
}


def clearance(
    trial: Trial, record: TrialRecord, roles: tuple[str, ...] = ("obstacle", "wall")
) -> float:
    """Minimum footprint gap (m) to the solids of ``roles`` over the trajectory (NaN: none)."""
    solids = obstacles(trial, roles)
    if not solids or not observed(record):
        return math.nan
    return float(min_gap(ground_truth(record)[:, 1:4], trial.footprint, solids).min())


def trial_values(trial: Trial, record: TrialRecord) -> dict[str, float]:
    """Per-trial clause 7 values (NaN where the record has no ground truth)."""
    straight = math.hypot(trial.command_poses[-1][0] - trial.start[0],
                          trial.command_poses[-1][1] - trial.start[1])  # fmt: skip
    pos_err, ori_err = final_errors(trial, record)
    return {
        "clearance": clearance(trial, record),
        "path_length_ratio": path_length(ground_truth(record)) / straight
        if straight > 0 and observed(record)
        else math.nan,
        "travel_time": travel_time(trial, record),
        "final_position_error": pos_err,
        "final_orientation_error": ori_err,
    }


def evaluate(configuration: str, pairs: Sequence[tuple[Trial, TrialRecord]]) -> list[Metric]:
    """Clause 7 results of one configuration (docs/metrics.md lists names and samples)."""
    if not pairs:
        return []
    common = {"clause": CLAUSE, "configuration": configuration, "version": VERSION}
    out: list[Metric | None] = [
        rate_metric([reached_goal(t, r) for t, r in pairs], name="success_rate", **common)
    ]
    per = [trial_values(t, r) for t, r in pairs]
    for name, (unit, better, hows, floor) in RESULTS.items():
        vals = np.array([p[name] for p in per])
        for how in hows:
            out.append(aggregate_metric(vals, how, name=f"{name}_{how}", unit=unit,
                                        better=better, floor=floor, **common))  # fmt: skip
    out.append(aggregate_metric([len(r.contacts()) for _, r in pairs], "sum",
                                name="contact_count", unit="1", better="lower", **common))  # fmt: skip
    return keep(out)
