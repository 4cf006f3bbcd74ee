"""ISO 18646-2 clause 9 [default]: narrow passage.

Per trial (one configuration = one passage width ``evaluation["width"]``): success as in
clause 7 (goal within tolerance, no contact, within the time limit); lateral clearance =
minimum gap between the footprint and the passage walls while the footprint overlaps the
passage along the track (NaN for a robot that never entered it, e.g. one that refused a
width too narrow for it); traversal time
= from the footprint's front reaching ``passage_start`` to its rear leaving ``passage_end``
(along the first leg; from the walls' extent when the keys are absent); contacts.

Clause level, per load: the narrowest width whose trials all succeeded, on configuration
``"all"`` (one load) or ``"load=<load>"``.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence

import numpy as np
from isoplan.spec.metrics.common import Metric, aggregate_metric, keep, metric, rate_metric
from isoplan.spec.metrics.geometry import box_corners, min_gap
from isoplan.spec.metrics.trajectory import (
    along_and_lateral,
    ground_truth,
    observed,
    obstacles,
    reached_goal,
)
from isoplan.spec.trial import Trial, TrialRecord

CLAUSE = "narrow_passage"
VERSION = "9-2"


def passage_extent(trial: Trial) -> tuple[float, float]:
    """Along-track start and end (m) of the passage: evaluation keys or the walls' extent."""
    ev = trial.evaluation
    if "passage_start" in ev and "passage_end" in ev:
        return float(ev["passage_start"]), float(ev["passage_end"])
    walls = [s for s in trial.objects if s.role == "wall"]
    if not walls:
        return math.nan, math.nan
    pts = np.vstack([box_corners(w.x, w.y, w.theta_deg, w.length, w.width) for w in walls])
    along, _ = along_and_lateral(
        trial, np.column_stack([np.zeros(len(pts)), pts, np.zeros(len(pts))])
    )
    return float(along.min()), float(along.max())


def lateral_clearance(trial: Trial, record: TrialRecord) -> float:
    """Minimum footprint gap (m) to the walls over the samples inside the passage (NaN: none)."""
    walls = obstacles(trial, ("wall",))
    start, end = passage_extent(trial)
    if not walls or not observed(record) or not (math.isfinite(start) and math.isfinite(end)):
        return math.nan
    gt = ground_truth(record)
    along, _ = along_and_lateral(trial, gt)
    half = trial.footprint[0] / 2
    inside = (along + half >= start) & (along - half <= end)
    if not inside.any():
        return math.nan
    return float(min_gap(gt[inside, 1:4], trial.footprint, walls).min())


def traversal_time(trial: Trial, record: TrialRecord) -> float:
    """Seconds from the footprint front at the passage start to its rear past the end."""
    if not observed(record):
        return math.nan
    gt = ground_truth(record)
    start, end = passage_extent(trial)
    if not (math.isfinite(start) and math.isfinite(end)):
        return math.nan
    along, _ = along_and_lateral(trial, gt)
    half = trial.footprint[0] / 2
    enter = np.flatnonzero(along + half >= start)
    if not enter.size:
        return math.nan
    leave = np.flatnonzero(along[enter[0] :] - half >= end)
    if not leave.size:
        return math.nan
    return float(gt[enter[0] + leave[0], 0] - gt[enter[0], 0])


def width_of(trial: Trial) -> float:
    """The passage width W (m) of the trial's configuration."""
    if "width" in trial.evaluation:
        return float(trial.evaluation["width"])
    return float(trial.configuration.get("width", math.nan))


def evaluate(configuration: str, pairs: Sequence[tuple[Trial, TrialRecord]]) -> list[Metric]:
    """Clause 9 results of one width configuration (docs/metrics.md lists names and samples)."""
    if not pairs:
        return []
    common = {"clause": CLAUSE, "configuration": configuration, "version": VERSION}
    lateral = [lateral_clearance(t, r) for t, r in pairs]
    times = [traversal_time(t, r) for t, r in pairs]
    return keep([
        rate_metric([reached_goal(t, r) for t, r in pairs], name="success_rate", **common),
        aggregate_metric(lateral, "min", name="lateral_clearance_min", unit="m",
                         better="higher", **common),
        aggregate_metric(lateral, "mean", name="lateral_clearance_mean", unit="m",
                         better="higher", **common),
        aggregate_metric(times, "mean", name="traversal_time_mean", unit="s", better="lower",
                         **common),
        aggregate_metric([len(r.contacts()) for _, r in pairs], "sum", name="contact_count",
                         unit="1", better="lower", **common),
    ])  # fmt: skip


def evaluate_clause(pairs: Sequence[tuple[Trial, TrialRecord]]) -> list[Metric]:
    """Clause-level result: ``narrowest_width_passed`` per load (omitted if no width passed).

    value = min W over the widths whose every trial succeeded; samples = the widths passed;
    n = the trials of that width; no interval (a staircase summary, not an estimate).
    """
    by_load: dict[str, dict[float, list[bool]]] = defaultdict(lambda: defaultdict(list))
    for trial, rec in pairs:
        by_load[trial.load][width_of(trial)].append(reached_goal(trial, rec))
    out = []
    for load, widths in sorted(by_load.items()):
        passed = sorted(w for w, ok in widths.items() if ok and all(ok) and math.isfinite(w))
        if not passed:
            continue
        out.append(metric(
            clause=CLAUSE, configuration="all" if len(by_load) == 1 else f"load={load}",
            name="narrowest_width_passed", value=passed[0], unit="m", samples=passed,
            interval=(None, None), version=VERSION, better="lower",
            n=len(widths[passed[0]])))  # fmt: skip
    return out
