"""ISO 18646-2 clause 6 [default]: obstacle detection.

Per trial, from the ground truth:

- speed v = :func:`isoplan.spec.standstill.robust_speed` (displacement over a window);
  approach speed v_a = median of v over the samples with v >= 0.5 max(v) (the cruise);
- reaction = the first sample, after v first reached (1 + ``speed_drop_ratio``) / 2 × v_a
  (hysteresis, so noise on the acceleration ramp is no reaction), at which v drops below
  ``speed_drop_ratio`` × v_a, or the first sample at which the lateral offset from
  the path exceeds ``lateral_offset`` (whichever comes first), provided the evidence for it
  precedes the first contact (the reaction sample plus half the speed window, which looks
  that far ahead, is earlier than the contact: a robot stopped by the collision itself has
  not reacted), while the footprint is still clear of the object and its centre is not past
  the object's centre along the path;
- detected = a reaction exists; detection distance = gap between the robot footprint and
  the nearest test object at the reaction sample; stopping clearance = that gap at the
  start of the first standstill after the reaction (speed below ``standstill_speed`` for
  ``standstill_time``, before any contact);
- contacts = ``contact`` events.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from isoplan.spec.metrics.common import Metric, aggregate_metric, keep, rate_metric
from isoplan.spec.metrics.geometry import min_gap
from isoplan.spec.metrics.trajectory import (
    along_and_lateral,
    first_contact_time,
    ground_truth,
    observed,
    obstacles,
)
from isoplan.spec.standstill import (
    DEFAULT_STANDSTILL_RATIO,
    DEFAULT_STANDSTILL_TIME,
    effective_window,
    robust_speed,
    standstill_intervals,
)
from isoplan.spec.trial import Trial, TrialRecord

CLAUSE = "obstacle_detection"
VERSION = "6-2"


@dataclass(frozen=True)
class Detection:
    """One trial's clause 6 observations (m, s); NaN where undefined."""

    detected: bool
    reaction_time: float
    detection_distance: float
    stopping_clearance: float
    contacts: int


def reaction_index(
    gt: np.ndarray, lateral: np.ndarray, speed_drop_ratio: float, lateral_offset: float
) -> int | None:
    """Index of the reaction sample (see module docstring), or None."""
    v = robust_speed(gt)
    if v.size == 0 or v.max() <= 0:
        return None
    approach = float(np.median(v[v >= 0.5 * v.max()]))
    threshold = speed_drop_ratio * approach
    armed = 0.5 * (1.0 + speed_drop_ratio) * approach  # hysteresis: noise on the ramp-up
    candidates = []
    reached = np.flatnonzero(v >= armed)
    if reached.size:
        slow = np.flatnonzero(v[reached[0] :] < threshold)
        if slow.size:
            candidates.append(reached[0] + int(slow[0]))
    swerve = np.flatnonzero(np.abs(lateral) > lateral_offset)
    if swerve.size:
        candidates.append(int(swerve[0]))
    return min(candidates) if candidates else None


def trial_detection(trial: Trial, record: TrialRecord) -> Detection:
    """Clause 6 observations of one trial (not detected without ground truth)."""
    contacts = len(record.contacts())
    if not observed(record):
        return Detection(False, math.nan, math.nan, math.nan, contacts)
    gt = ground_truth(record)
    ev = trial.evaluation
    solids = obstacles(trial, ("obstacle",))
    t_contact = first_contact_time(record)
    along, lateral = along_and_lateral(trial, gt)
    nan = math.nan
    idx = reaction_index(gt, lateral, float(ev.get("speed_drop_ratio", 0.9)),
                         float(ev.get("lateral_offset", 0.1 * trial.length_unit)))  # fmt: skip
    if idx is None or not solids:
        return Detection(False, nan, nan, nan, contacts)
    gaps = min_gap(gt[:, 1:4], trial.footprint, solids)
    origin_along = along_and_lateral(trial, np.array([[0.0, s.x, s.y, 0.0] for s in solids]))[0]
    passed = along[idx] > origin_along.max()
    evidence_end = gt[idx, 0] + effective_window(gt[:, 0]) / 2
    if evidence_end >= t_contact or gaps[idx] <= 0 or passed:
        return Detection(False, nan, nan, nan, contacts)
    speed = float(ev.get("standstill_speed", DEFAULT_STANDSTILL_RATIO * trial.speed))
    hold = float(ev.get("standstill_time", DEFAULT_STANDSTILL_TIME))
    stops = standstill_intervals(gt, speed, hold) if speed > 0 else np.empty((0, 2))
    stops = stops[(stops[:, 0] >= gt[idx, 0]) & (stops[:, 0] < t_contact)]
    clearance = nan
    if stops.shape[0]:
        k = int(np.searchsorted(gt[:, 0], stops[0, 0], side="left"))
        clearance = float(gaps[k])
    return Detection(True, float(gt[idx, 0]), float(gaps[idx]), clearance, contacts)


def evaluate(configuration: str, pairs: Sequence[tuple[Trial, TrialRecord]]) -> list[Metric]:
    """Clause 6 results of one configuration (docs/metrics.md lists names and samples)."""
    if not pairs:
        return []
    obs = [trial_detection(t, r) for t, r in pairs]
    common = {"clause": CLAUSE, "configuration": configuration, "version": VERSION}
    out: list[Metric | None] = [rate_metric([o.detected for o in obs], name="detection_rate",
                                            **common)]  # fmt: skip
    for name, vals in (("detection_distance", [o.detection_distance for o in obs]),
                       ("stopping_clearance", [o.stopping_clearance for o in obs])):  # fmt: skip
        for how in ("mean", "min", "max", "std"):
            out.append(aggregate_metric(vals, how, name=f"{name}_{how}", unit="m",
                                        better=None if how == "std" else "higher", **common))  # fmt: skip
    out.append(aggregate_metric([o.contacts for o in obs], "sum", name="contact_count", unit="1",
                                better="lower", **common))  # fmt: skip
    return keep(out)
