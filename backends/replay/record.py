"""Build a trial's :class:`TrialRecord` from its segment of a recording.

Times become seconds since the segment start (t = 0 of the trial); poses are in the
facility frame already (:func:`isoplan.backends.replay.frames.to_facility`). A ground-truth gap longer
than ``timeouts.ground_truth_gap`` inside the segment (edges included) aborts the trial as
an infrastructure error, as it would live. Attained poses come from the one shared
function, :func:`isoplan.spec.standstill.attained_poses` (docs/architecture.md).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from isoplan.backends.logs.model import Track
from isoplan.backends.replay.segment import Segment
from isoplan.spec.errors import TrialAborted
from isoplan.spec.lab_profile import LabProfile
from isoplan.spec.standstill import attained_poses
from isoplan.spec.trial import Event, Trial, TrialRecord

MAP_CLAUSES = frozenset({"mapping"})


def _slice(track: Track, seg: Segment) -> tuple[np.ndarray, np.ndarray]:
    lo = int(np.searchsorted(track.t_ns, seg.start_ns, side="left"))
    hi = int(np.searchsorted(track.t_ns, seg.end_ns, side="right"))
    return (track.t_ns[lo:hi] - seg.start_ns) / 1e9, track.poses[lo:hi]


def _check_gaps(trial: Trial, seg: Segment, t: np.ndarray, limit: float) -> None:
    if t.size == 0:
        raise TrialAborted(f"trial {trial.trial_id}: no ground truth in {seg.describe()}")
    edges = np.concatenate(([0.0], t, [seg.duration]))
    gaps = np.diff(edges)
    k = int(np.argmax(gaps))
    if gaps[k] > limit:
        raise TrialAborted(
            f"trial {trial.trial_id}: ground-truth gap of {gaps[k]:.3f} s at t = {edges[k]:.3f} s "
            f"(limit timeouts.ground_truth_gap = {limit} s) in {seg.describe()}"
        )


def _events(seg: Segment) -> tuple[Event, ...]:
    out = []
    for e in seg.recording.events:
        if seg.start_ns <= e.t_ns <= seg.end_ns:
            t = e.value.get("t", (e.t_ns - seg.start_ns) / 1e9)
            out.append(Event(t=float(t), kind=str(e.value.get("kind", "")), detail=str(e.value.get("detail", ""))))  # fmt: skip
    return tuple(sorted(out, key=lambda e: e.t))


def _map(trial: Trial, seg: Segment) -> Any:
    if seg.occupancy_map is not None:
        return seg.occupancy_map
    inside = [m for m in seg.recording.maps if seg.start_ns <= m.t_ns <= seg.end_ns]
    if inside:
        return max(inside, key=lambda m: m.t_ns).value
    if trial.clause in MAP_CLAUSES:
        where = seg.recording.topics.get("map", "no map topic")
        raise TrialAborted(
            f"trial {trial.trial_id}: no occupancy grid ({where}) in {seg.describe()}"
        )
    return None


def _conditions(seg: Segment) -> dict[str, float]:
    """Declared conditions (end marker, manifest), else the latest sample of each condition
    topic up to the segment end, as the live backend keeps the latest value."""
    declared = dict(seg.marker.get("conditions") or {})
    if declared:
        return {str(k): float(v) for k, v in declared.items()}
    out = {}
    for key, samples in seg.recording.conditions.items():
        before = [s for s in samples if s.t_ns <= seg.end_ns]
        if before:
            out[key] = float(max(before, key=lambda s: s.t_ns).value)
    return out


def _termination(trial: Trial, seg: Segment, gt: np.ndarray, events: tuple[Event, ...], duration: float) -> str:  # fmt: skip
    """The recorded termination, else derived: robot abort, time limit (a segment as long as
    the limit: the robot was stopped there), goal reached, stopped."""
    if seg.marker.get("termination"):
        return str(seg.marker["termination"])
    if any(e.kind == "aborted_by_robot" for e in events):
        return "aborted_by_robot"
    if duration >= trial.time_limit:
        return "time_limit"
    goal = trial.command_poses[-1] if trial.command_poses else trial.start
    reached = math.hypot(gt[-1, 1] - goal[0], gt[-1, 2] - goal[1]) <= trial.goal_tolerance
    return "goal_reached" if reached else "stopped"


def build_record(trial: Trial, seg: Segment, profile: LabProfile) -> TrialRecord:
    """The record of ``trial`` observed in ``seg``; raises ``TrialAborted`` when unusable."""
    rec = seg.recording
    outcome = seg.marker.get("outcome")
    if outcome in {"infrastructure_error", "skipped"}:
        raise TrialAborted(f"trial {trial.trial_id} was recorded as {outcome} in {rec.source}")
    t, poses = _slice(rec.ground_truth, seg)
    _check_gaps(trial, seg, t, profile.timeouts.ground_truth_gap)
    gt = np.column_stack([t, poses])
    odometry = None
    if rec.odometry is not None:
        t_o, p_o = _slice(rec.odometry, seg)
        odometry = np.column_stack([t_o, p_o]) if t_o.size else None
    events = _events(seg)
    duration = float(seg.marker.get("duration", seg.duration))
    return TrialRecord(
        trial_id=trial.trial_id,
        ground_truth=gt,
        attained=attained_poses(gt, trial),
        termination=_termination(trial, seg, gt, events, duration),
        duration=duration,
        odometry=odometry,
        events=events,
        occupancy_map=_map(trial, seg),
        conditions=_conditions(seg),
        extras={
            "replay": {
                "source": rec.source,
                "mode": seg.mode,
                "start_s": seg.start_ns / 1e9,
                "end_s": seg.end_ns / 1e9,
                "frame_id": rec.ground_truth.frame_id,
                "topics": dict(rec.topics),
                "contacts_recorded": "events" in rec.topics,
                "notes": list(rec.notes),
            }
        },
    )
