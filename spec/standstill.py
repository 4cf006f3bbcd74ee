"""Standstills in a ground-truth trajectory and the attained poses taken there.

ISO 18646-2 clause 5 [default]: the robot is at standstill once its speed has stayed below
``standstill_speed`` for ``standstill_time``; the attained pose is the mean of the
measurement over the next ``averaging_time``. Every backend (live or replay) calls
:func:`attained_poses`, so a replay gives the same attained poses as the live run.

The speed is estimated robustly against measurement noise from the means of the two halves
of a centred window of :data:`SPEED_WINDOW` s (:func:`window_rates`), not from raw sample
differences, which at 1 kHz turn 0.1 mm of noise into 0.1 m/s: at rest with 1 mm of
motion-capture noise at 100 Hz it reads about 1.4 mm/s, far below the 10 mm/s threshold of
a 1 m/s robot.
"""

from __future__ import annotations

import numpy as np
from isoplan.spec.errors import MetricError
from isoplan.spec.trial import Trial

SPEED_WINDOW = 0.5
"""s, width of the centred window of :func:`window_rates`."""
TIME_EPS = 1e-6
"""s: samples this close to a window edge count as inside it, so times that went through
a float -> ns -> float round trip (a replayed bag) fall into the same windows."""
MIN_WINDOW_SAMPLES = 10
"""The speed window holds at least this many (median-spaced) samples."""
DEFAULT_STANDSTILL_TIME = 1.0
DEFAULT_AVERAGING_TIME = 0.5
DEFAULT_STANDSTILL_RATIO = 0.01
"""standstill_speed default = this × the trial's commanded speed."""


def _check_ground_truth(ground_truth: np.ndarray) -> np.ndarray:
    gt = np.asarray(ground_truth, dtype=float)
    if gt.ndim != 2 or gt.shape[1] < 3:
        raise MetricError(
            f"ground truth must have shape (N, 4) rows t, x, y, theta; got {gt.shape}"
        )
    if gt.shape[0] and np.any(np.diff(gt[:, 0]) < 0):
        raise MetricError("ground-truth time stamps must be sorted")
    return gt


def effective_window(t: np.ndarray, window: float = SPEED_WINDOW) -> float:
    """The width (s) :func:`window_rates` uses: ``window``, widened at low measurement rates
    to hold at least ``MIN_WINDOW_SAMPLES`` (median-spaced) samples. A rate at time t depends
    on the samples up to t + width / 2."""
    tt = np.asarray(t, dtype=float)
    if tt.size > 1:
        return max(window, MIN_WINDOW_SAMPLES * float(np.median(np.diff(tt))))
    return window


def window_rates(t: np.ndarray, values: np.ndarray, window: float = SPEED_WINDOW) -> np.ndarray:
    """Per-sample rate of change (units/s) of ``values`` (N, k) sampled at sorted times ``t``.

    Difference of the means over the two halves of a centred window, ``[t_i - w/2, t_i]``
    and ``[t_i, t_i + w/2]`` (both hold sample i), divided by the difference of their mean
    times: exact for motion at constant speed, and averaging n/2 samples per half cuts the
    noise by sqrt(n/4) against a plain difference of the window's end samples. Truncated at
    the ends of the recording; 0 where a window holds a single sample. Below
    ``MIN_WINDOW_SAMPLES / window`` Hz the window widens to hold that many samples.
    """
    tt = np.asarray(t, dtype=float)
    v = np.asarray(values, dtype=float).reshape(tt.size, -1)
    window = effective_window(tt, window)
    i = np.arange(tt.size)
    lo = np.searchsorted(tt, tt - window / 2 - TIME_EPS, side="left")
    hi = np.searchsorted(tt, tt + window / 2 + TIME_EPS, side="right")
    rel = tt - (tt[0] if tt.size else 0.0)
    ct = np.concatenate([[0.0], np.cumsum(rel)])
    cv = np.vstack([np.zeros((1, v.shape[1])), np.cumsum(v - (v[0] if tt.size else 0.0), axis=0)])
    n_left, n_right = (i + 1 - lo), (hi - i)
    dt = (ct[hi] - ct[i]) / n_right - (ct[i + 1] - ct[lo]) / n_left
    dv = (cv[hi] - cv[i]) / n_right[:, None] - (cv[i + 1] - cv[lo]) / n_left[:, None]
    safe = np.where(dt > 0, dt, 1.0)[:, None]
    return np.where((dt > 0)[:, None], dv / safe, 0.0)


def robust_speed(ground_truth: np.ndarray, window: float = SPEED_WINDOW) -> np.ndarray:
    """Planar speed (m/s) per sample from :func:`window_rates` of x and y."""
    gt = _check_ground_truth(ground_truth)
    rate = window_rates(gt[:, 0], gt[:, 1:3], window)
    return np.hypot(rate[:, 0], rate[:, 1])


def robust_turn_rate(ground_truth: np.ndarray, window: float = SPEED_WINDOW) -> np.ndarray:
    """|yaw rate| (deg/s) per sample from :func:`window_rates` of the unwrapped heading."""
    gt = _check_ground_truth(ground_truth)
    if gt.shape[1] < 4 or gt.shape[0] == 0:
        return np.zeros(gt.shape[0])
    heading = np.unwrap(gt[:, 3], period=360.0)
    return np.abs(window_rates(gt[:, 0], heading, window)[:, 0])


def standstill_intervals(
    ground_truth: np.ndarray,
    speed_threshold: float,
    min_duration: float,
    *,
    radius: float = 0.0,
    window: float = SPEED_WINDOW,
) -> np.ndarray:
    """Maximal time intervals (K, 2) ``[t_start, t_end]`` of speed below the threshold.

    The speed is :func:`robust_speed` plus, with ``radius`` > 0, the speed a point at that
    distance from the reference point gets from turning (``radius`` × yaw rate), so a robot
    turning on the spot is not at standstill. Only intervals lasting at least
    ``min_duration`` s are returned, in time order. The replay backend uses this to split a
    continuous recording into trials.
    """
    gt = _check_ground_truth(ground_truth)
    if speed_threshold <= 0 or min_duration < 0:
        raise MetricError("standstill needs speed_threshold > 0 and min_duration >= 0")
    if gt.shape[0] == 0:
        return np.empty((0, 2))
    speed = robust_speed(gt, window)
    if radius > 0:
        speed = speed + np.radians(robust_turn_rate(gt, window)) * radius
    slow = speed < speed_threshold
    edges = np.diff(np.concatenate([[0], slow.astype(np.int8), [0]]))
    first = np.flatnonzero(edges == 1)
    last = np.flatnonzero(edges == -1) - 1
    t = gt[:, 0]
    iv = np.column_stack([t[first], t[last]])
    return iv[(iv[:, 1] - iv[:, 0]) >= min_duration] if iv.size else np.empty((0, 2))


def settled_since(
    ground_truth: np.ndarray,
    speed_threshold: float,
    duration: float,
    *,
    radius: float,
    window: float = SPEED_WINDOW,
) -> float | None:
    """Start of the standstill in progress at the end of ``ground_truth`` if it has lasted
    ``duration`` s, else None: the settle detector of live arrival decisions.

    The same test as :func:`standstill_intervals` (position **and** heading: a point
    ``radius`` from the reference point must be slow too), on the newest samples: a robot
    that still turns on the spot, or moved again since it stopped, has not settled.
    """
    gt = _check_ground_truth(ground_truth)
    if gt.shape[0] < 3:
        return None
    iv = standstill_intervals(gt, speed_threshold, 0.0, radius=radius, window=window)
    if not iv.size or iv[-1, 1] < gt[-1, 0] - TIME_EPS:
        return None
    start, end = float(iv[-1, 0]), float(iv[-1, 1])
    return start if end - start >= duration else None


def standstill_parameters(trial: Trial) -> tuple[float, float, float]:
    """(standstill_speed m/s, standstill_time s, averaging_time s) of a trial (clause 5)."""
    ev = trial.evaluation
    speed = float(ev.get("standstill_speed", DEFAULT_STANDSTILL_RATIO * trial.speed))
    if speed <= 0:
        raise MetricError(f"trial {trial.trial_id}: standstill_speed must be > 0 (got {speed})")
    return (
        speed,
        float(ev.get("standstill_time", DEFAULT_STANDSTILL_TIME)),
        float(ev.get("averaging_time", DEFAULT_AVERAGING_TIME)),
    )


def turn_radius(trial: Trial) -> float:
    """Half the footprint diagonal: the radius at which a turn on the spot counts as motion."""
    return 0.5 * float(np.hypot(*trial.footprint))


def interval_centres(ground_truth: np.ndarray, intervals: np.ndarray) -> np.ndarray:
    """Mean (x, y) of the samples inside each interval (K, 2) ``[t_start, t_end]``."""
    t, xy = ground_truth[:, 0], ground_truth[:, 1:3]
    if intervals.size == 0:
        return np.empty((0, 2))
    lo = np.searchsorted(t, intervals[:, 0], side="left")
    hi = np.searchsorted(t, intervals[:, 1], side="right")
    csum = np.vstack([np.zeros(2), np.cumsum(xy, axis=0)])
    return (csum[hi] - csum[lo]) / np.maximum(hi - lo, 1)[:, None]


def capture_radius(trial: Trial) -> float:
    """How close a standstill must be to a goal to count as the standstill at that goal."""
    return trial.goal_tolerance if trial.goal_tolerance > 0 else 0.5 * trial.length_unit


def rest_matches(ground_truth: np.ndarray, trial: Trial) -> tuple[np.ndarray, np.ndarray, float]:
    """The standstill matched to each goal (ISO 18646-2 clause 5 [default]).

    A standstill needs every point of the footprint slow: :func:`standstill_intervals` with
    ``radius`` = half the footprint's diagonal (a turn on the spot is motion). Standstills
    are matched to the stopping goals in order: goal i takes the first unused standstill
    (after the robot has left its start) whose mean position lies within
    :func:`capture_radius` of goal i. Returns the standstills (K, 2), the index of the one
    matched to each goal (-1: none, or a goal that neither stops nor is measured) and the
    time the robot left its start (inf: never).
    """
    gt = _check_ground_truth(ground_truth)
    goals = np.asarray(trial.command_poses, dtype=float).reshape(-1, 3)
    matched = np.full(goals.shape[0], -1)
    if goals.shape[0] == 0 or gt.shape[0] == 0:
        return np.empty((0, 2)), matched, float("inf")
    speed, hold, _ = standstill_parameters(trial)
    intervals = standstill_intervals(gt, speed, hold, radius=turn_radius(trial))
    xy = gt[:, 1:3]
    radius = capture_radius(trial)
    away = np.hypot(*(xy - xy[0]).T) > radius
    left_at = float(gt[np.argmax(away), 0]) if away.any() else float("inf")
    centres = interval_centres(gt, intervals)
    cursor = 0
    for i, goal in enumerate(goals):
        if not (trial.stops[i] or trial.measured[i]):
            continue
        near = np.hypot(*(centres[cursor:] - goal[:2]).T) <= radius
        near &= intervals[cursor:, 0] >= left_at
        if near.any():
            matched[i] = cursor + int(np.argmax(near))
            cursor = matched[i] + 1
    return intervals, matched, left_at


def averaging_window(ground_truth: np.ndarray, interval: np.ndarray, trial: Trial) -> np.ndarray:
    """Mask of the samples averaged into the attained pose of the standstill ``interval``:
    ``[t_s + standstill_time, t_s + standstill_time + averaging_time]`` (clause 5 [default])."""
    _, hold, average = standstill_parameters(trial)
    t, start = ground_truth[:, 0], float(interval[0]) + hold
    return (t >= start - TIME_EPS) & (t <= start + average + TIME_EPS)


def attained_poses(ground_truth: np.ndarray, trial: Trial) -> np.ndarray:
    """Attained pose per command pose (ISO 18646-2 clause 5 [default]), shape (goals, 3),
    NaN where none is found (``isoplan.spec.accounting.attained_gap`` says why: the results
    and ``isoplan trial`` show it).

    For every measured goal with a standstill (:func:`rest_matches`) the attained pose is the
    mean of the samples in its :func:`averaging_window`; the orientation is the command
    heading plus the mean of the wrapped differences to it, recast into (-180, 180].
    """
    from isoplan.spec.metrics.common import recast_deg

    gt = _check_ground_truth(ground_truth)
    goals = np.asarray(trial.command_poses, dtype=float).reshape(-1, 3)
    out = np.full((goals.shape[0], 3), np.nan)
    intervals, matched, _ = rest_matches(gt, trial)
    for i, goal in enumerate(goals):
        if matched[i] < 0 or not trial.measured[i]:
            continue
        sel = averaging_window(gt, intervals[matched[i]], trial)
        if not sel.any():
            continue
        z = recast_deg(gt[sel, 3] - goal[2])
        out[i, :2] = gt[sel, 1:3].mean(axis=0)
        out[i, 2] = recast_deg(goal[2] + z.mean())
    return out
