"""Automatic segmentation: standstills split one continuous recording into trials.

The recording is cut in schedule order (docs/replay.md, "Automatic segmentation"):

1. Standstills are found with :func:`isoplan.spec.standstill.standstill_intervals` and each
   trial's own clause-5 parameters (``standstill_speed``, ``standstill_time``; turning on
   the spot counts as motion, as for the attained poses).
2. Trial k starts at the first standstill, not before trial k-1's last one, whose mean
   position lies within the lab profile's ``start_tolerance`` of the trial's P0 and that is
   followed by motion. t = 0 is :data:`LEAD` s before the robot leaves (or when it came to
   rest, if later).
3. Trial k ends at its final standstill: the first standstill after its start and up to
   trial k+1's start that lies within the capture radius of the last goal; if there is
   none (the robot stopped short, e.g. before an obstacle), the last standstill before
   trial k+1's start (for the last trial: before the robot's final rest back at P0). The segment ends ``standstill_time + averaging_time`` + :data:`TAIL`
   after the robot came to rest there (when the attained pose is complete).
4. A trial whose start cannot be found, or motion from a P0 after the last trial, means the
   recording and the schedule disagree: ``BackendError`` naming the trial's configuration.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from isoplan.backends.logs.model import Recording
from isoplan.backends.replay.segment import Segment, Segmentation
from isoplan.spec.errors import BackendError
from isoplan.spec.standstill import (
    capture_radius,
    interval_centres,
    standstill_intervals,
    standstill_parameters,
    turn_radius,
)
from isoplan.spec.trial import Trial

LEAD = 0.5
"""s of rest at P0 kept before the robot leaves."""
TAIL = 0.1
"""s kept after the attained pose's averaging window."""


_Rest = tuple[float, float, float, float]
"""One standstill: start, end (s since the first sample), mean x, mean y."""


@dataclass(frozen=True)
class _Rests:
    """Standstill intervals (K, 2) in s since the first sample, and their mean positions."""

    intervals: np.ndarray
    centres: np.ndarray


def _rests(gt: np.ndarray, speed: float, hold: float, radius: float) -> _Rests:
    iv = standstill_intervals(gt, speed, hold, radius=radius)
    return _Rests(iv, interval_centres(gt, iv))


def _label(trial: Trial) -> str:
    return f"trial {trial.trial_id} (configuration {trial.configuration_key}, repetition {trial.repetition})"


def auto_segments(rec: Recording, trials: Sequence[Trial], start_tolerance: float) -> tuple[Segmentation, list[str]]:  # fmt: skip
    """Segments of ``trials`` (schedule order) in ``rec`` and a printable table of the split."""
    t0 = int(rec.ground_truth.t_ns[0])
    gt = np.column_stack([(rec.ground_truth.t_ns - t0) / 1e9, rec.ground_truth.poses])
    cache: dict[tuple[float, float, float], _Rests] = {}

    def rests(trial: Trial) -> _Rests:
        speed, hold, _ = standstill_parameters(trial)
        key = (speed, hold, turn_radius(trial))
        if key not in cache:
            cache[key] = _rests(gt, *key)
        return cache[key]

    starts: list[float] = []  # time at which each trial's start standstill ends (departure)
    start_rest: list[tuple[float, float]] = []
    cursor = -np.inf
    for k, trial in enumerate(trials):
        r = rests(trial)
        near = np.hypot(*(r.centres - np.asarray(trial.start[:2])).T) <= start_tolerance
        ok = (
            near
            & (r.intervals[:, 1] > cursor)
            & (np.arange(len(r.intervals)) < len(r.intervals) - 1)
        )
        if not ok.any():
            raise BackendError(
                f"automatic segmentation of {rec.source}: found {k} of the {len(trials)} scheduled "
                f"trials; {_label(trial)}: no standstill within {start_tolerance} m of its start "
                f"P0 ({trial.start[0]:g}, {trial.start[1]:g}) after t = {max(cursor, 0.0):.2f} s "
                f"({len(r.intervals)} standstills in the recording). Give a manifest (--log "
                "manifest.yaml) or check start_tolerance in the lab profile."
            )
        i = int(np.argmax(ok))
        a, b = r.intervals[i]
        starts.append(b)
        start_rest.append((a, b))
        cursor = b
    limits = [*starts[1:], _return_to_start(rests(trials[-1]), trials[-1], starts[-1], start_tolerance)]  # fmt: skip
    ends = [
        _final_rest(rests(trial), trial, starts[k], limits[k]) for k, trial in enumerate(trials)
    ]
    _check_no_extra_trial(rec, trials, rests(trials[-1]), ends[-1], start_tolerance)
    found: Segmentation = {}
    table = [f"automatic segmentation of {rec.source} into {len(trials)} trials:"]
    for k, trial in enumerate(trials):
        a, b = start_rest[k]
        begin = max(a, b - LEAD)
        end_rest = ends[k]
        if end_rest is None:
            found[trial.trial_id] = f"the recording ends before the final standstill of {_label(trial)}"  # fmt: skip
            table.append(f"  {trial.trial_id}: starts at {begin:.2f} s, no final standstill")
            continue
        _, hold, average = standstill_parameters(trial)
        stop = min(end_rest[1], end_rest[0] + hold + average + TAIL)
        found[trial.trial_id] = Segment(trial.trial_id, rec, t0 + round(begin * 1e9), t0 + round(stop * 1e9), "auto")  # fmt: skip
        table.append(
            f"  {trial.trial_id} ({trial.configuration_key}): {begin:9.2f} s -> {stop:9.2f} s, "
            f"at rest at ({end_rest[2]:.3f}, {end_rest[3]:.3f})"
        )
    return found, table


def _return_to_start(r: _Rests, trial: Trial, left: float, tol: float) -> float:
    """Start of the recording's last standstill if the robot ended there back at P0, else inf."""
    if not len(r.intervals) or r.intervals[-1, 0] <= left:
        return np.inf
    back = np.hypot(*(r.centres[-1] - np.asarray(trial.start[:2]))) <= tol
    return float(r.intervals[-1, 0]) if back else np.inf


def _final_rest(r: _Rests, trial: Trial, left: float, next_left: float) -> _Rest | None:
    """(start, end, x, y) of the trial's final standstill, or None if the recording ends first."""
    after = (r.intervals[:, 0] >= left) & (r.intervals[:, 0] <= next_left)
    if not after.any():
        return None
    goal = np.asarray(trial.command_poses[-1][:2]) if trial.command_poses else np.asarray(trial.start[:2])  # fmt: skip
    at_goal = after & (np.hypot(*(r.centres - goal).T) <= capture_radius(trial))
    if at_goal.any():
        j = int(np.argmax(at_goal))
    else:
        before_next = after & (r.intervals[:, 1] < next_left)
        j = (
            int(np.flatnonzero(before_next)[-1])
            if before_next.any()
            else int(np.flatnonzero(after)[0])
        )
    return (*r.intervals[j], *r.centres[j])


def _check_no_extra_trial(rec: Recording, trials: Sequence[Trial], r: _Rests, last_end: _Rest | None, tol: float) -> None:  # fmt: skip
    """Motion that leaves a P0 after the last trial means the recording holds more trials."""
    if last_end is None:
        return
    p0 = np.unique(np.asarray([t.start[:2] for t in trials]), axis=0)
    for i in np.flatnonzero(r.intervals[:, 0] > last_end[1]):
        if i == len(r.intervals) - 1:
            break
        if (np.hypot(*(p0 - r.centres[i]).T) <= tol).any():
            raise BackendError(
                f"automatic segmentation of {rec.source}: the recording holds more trials than the "
                f"{len(trials)} scheduled; the robot leaves P0 again at {r.intervals[i, 1]:.2f} s, "
                f"after the last one, {_label(trials[-1])}. Give a manifest (--log manifest.yaml)."
            )
