"""Standstills and attained poses (spec/standstill.py, ISO 18646-2 clause 5 [default])."""

from __future__ import annotations

import math

import numpy as np
import pytest
from isoplan.spec.errors import MetricError
from isoplan.spec.standstill import attained_poses, robust_speed, standstill_intervals
from test_metrics_common import make_trial

HZ = 100


def naive_speed(gt: np.ndarray, window: float = 0.5) -> list[float]:
    """Plain-loop twin of robust_speed: means of the two half windows, over their mean times."""
    out = []
    for i in range(len(gt)):
        eps = 1e-6  # window edges include samples within 1 µs
        left = [j for j in range(len(gt)) if gt[i, 0] - window / 2 - eps <= gt[j, 0] <= gt[i, 0]]
        right = [j for j in range(len(gt)) if gt[i, 0] <= gt[j, 0] <= gt[i, 0] + window / 2 + eps]

        def mean(idx: list[int], c: int) -> float:
            return sum(gt[j, c] for j in idx) / len(idx)

        dt = mean(right, 0) - mean(left, 0)
        if dt <= 0:
            out.append(0.0)
            continue
        out.append(math.hypot(mean(right, 1) - mean(left, 1), mean(right, 2) - mean(left, 2)) / dt)
    return out


def segment(t0: float, t1: float, p0, p1) -> np.ndarray:
    """Samples (t, x, y, theta) moving linearly from p0 to p1 over [t0, t1)."""
    t = np.arange(round(t0 * HZ), round(t1 * HZ)) / HZ
    u = ((t - t0) / (t1 - t0))[:, None]
    return np.column_stack([t, (1 - u) * np.asarray(p0) + u * np.asarray(p1)])


def two_goal_run() -> np.ndarray:
    """Rest at P0, drive to (2, 0), rest 2 s, drive to (2, 2), rest 2 s."""
    rest1 = segment(5, 7, (2.01, 0.02, 0.0), (2.01, 0.02, 0.0))
    rest1[:, 3] = np.where(np.arange(len(rest1)) % 2, 179.5, -179.5)  # heading wraps
    return np.vstack([
        segment(0, 1, (0, 0, 180.0), (0, 0, 180.0)),
        segment(1, 5, (0, 0, 180.0), (2.01, 0.02, 180.0)),
        rest1,
        segment(7, 9, (2.01, 0.02, 180.0), (2.0, 2.03, 90.5)),
        segment(9, 11.01, (2.0, 2.03, 90.5), (2.0, 2.03, 90.5)),
    ])  # fmt: skip


def trial():
    return make_trial(
        command_poses=((2.0, 0.0, 180.0), (2.0, 2.0, 90.0), (6.0, 6.0, 0.0)),
        stops=(True, True, True),
        measured=(True, True, True),
        evaluation={"standstill_speed": 0.01, "standstill_time": 1.0, "averaging_time": 0.5},
    )


def test_intervals_of_a_stop_and_go_run() -> None:
    iv = standstill_intervals(two_goal_run(), 0.01, 1.0)
    # the 0.76 s of rest before the start (the half window reaches the motion) is too short
    assert iv.shape == (2, 2)
    # arrival at 5.00 s at ~0.5025 m/s. At 5.21 s the left half [4.96, 5.21] holds 26 samples,
    # 4 still moving (0.020 + 0.015 + 0.010 + 0.005 m short): 0.05 / 26 / 0.25 s = 7.7 mm/s;
    # at 5.20 s five (0.075 m): 11.5 mm/s. Leaving at 7.00 s at ~1.005 m/s: at 6.78 s the
    # right half holds 0.0603 m / 26 / 0.25 s = 9.3 mm/s, at 6.79 s 15.5 mm/s.
    assert iv[0] == pytest.approx([5.21, 6.78], abs=1e-9)
    assert iv[1, 1] == pytest.approx(11.0, abs=1e-9)
    assert standstill_intervals(two_goal_run(), 0.01, 3.0).shape == (0, 2)
    assert standstill_intervals(two_goal_run(), 0.01, 0.5).shape == (3, 2)


def test_speed_matches_the_naive_twin() -> None:
    gt = two_goal_run()[::3]  # keeps the plain loops fast
    assert np.max(np.abs(robust_speed(gt) - naive_speed(gt))) < 1e-9
    # at 1/0.07 Hz the window widens to hold 10 samples: 0.7 s
    sparse = two_goal_run()[::7]
    wide = 10 * float(np.median(np.diff(sparse[:, 0])))
    assert wide == pytest.approx(0.7)
    assert np.max(np.abs(robust_speed(sparse) - naive_speed(sparse, wide))) < 1e-9


def test_attained_poses_average_after_the_standstill_time() -> None:
    got = attained_poses(two_goal_run(), trial())
    assert got[0, :2] == pytest.approx([2.01, 0.02], abs=1e-12)
    # window [6.21, 6.71] s: 26 samples at 179.5 (z = -0.5), 25 at -179.5 (z = +0.5)
    assert got[0, 2] == pytest.approx(180.0 - 0.5 / 51, abs=1e-9)
    assert got[1] == pytest.approx([2.0, 2.03, 90.5], abs=1e-12)
    assert np.isnan(got[2]).all()  # never reached


def test_unmeasured_goal_gives_nan_and_still_consumes_its_standstill() -> None:
    t = make_trial(command_poses=((2.0, 0.0, 180.0), (2.0, 2.0, 90.0)), stops=(True, True),
                   measured=(False, True), evaluation={"standstill_speed": 0.01})  # fmt: skip
    got = attained_poses(two_goal_run(), t)
    assert np.isnan(got[0]).all()
    assert got[1] == pytest.approx([2.0, 2.03, 90.5], abs=1e-12)


def test_speed_is_robust_to_measurement_noise() -> None:
    gt = two_goal_run()
    noisy = gt.copy()
    noisy[:, 1:3] += np.random.default_rng(0).normal(0, 2e-4, (len(gt), 2))
    raw = np.hypot(*np.diff(noisy[:, 1:3], axis=0).T) * HZ
    assert raw[50:90].max() > 0.02  # raw differences would never see a standstill
    assert robust_speed(noisy)[:70].max() < 0.01
    got = attained_poses(noisy, trial())
    assert got[0, :2] == pytest.approx([2.01, 0.02], abs=1e-4)


def test_bad_ground_truth_is_rejected() -> None:
    with pytest.raises(MetricError, match=r"shape \(N, 4\)"):
        standstill_intervals(np.zeros((5, 2)), 0.01, 1.0)
    with pytest.raises(MetricError, match="sorted"):
        robust_speed(np.array([[1.0, 0, 0, 0], [0.0, 0, 0, 0]]))


def test_turning_on_the_spot_is_not_a_standstill() -> None:
    gt = two_goal_run()
    turning = (gt[:, 0] >= 5.0) & (gt[:, 0] < 6.0)  # first second at (2.01, 0.02): a 90° turn
    gt[turning, 3] = 90.0 + 90.0 * (gt[turning, 0] - 5.0)
    gt[(gt[:, 0] >= 6.0) & (gt[:, 0] < 7.0), 3] = 180.0
    assert standstill_intervals(gt, 0.01, 0.5).shape == (3, 2)  # position alone: at rest
    iv = standstill_intervals(gt, 0.01, 0.5, radius=0.5)
    # turning at 90°/s until 6.00 s; at 6.22 s the left half still holds 177.3°, 178.2°,
    # 179.1°: 5.4° / 26 / 0.25 s = 0.83°/s, × 0.5 m = 7.2 mm/s (6.21 s: 12 mm/s)
    assert iv[1, 0] == pytest.approx(6.22, abs=1e-9)
    t = trial()
    got = attained_poses(gt, make_trial(**{**t.__dict__, "evaluation": {
        "standstill_speed": 0.01, "standstill_time": 0.5, "averaging_time": 0.25}}))  # fmt: skip
    assert got[0] == pytest.approx([2.01, 0.02, 180.0], abs=1e-12)


def test_times_rounded_to_ns_give_the_same_attained_poses() -> None:
    """A bag stores ns stamps: accumulated float times (0.30000000000000004) come back as
    the nearest double of the ns value; samples on window edges must not move."""
    gt = two_goal_run()
    drifting = gt.copy()
    drifting[:, 0] = np.concatenate([[0.0], np.cumsum(np.full(len(gt) - 1, 0.01))])
    rounded = drifting.copy()
    rounded[:, 0] = np.round(drifting[:, 0] * 1e9) / 1e9
    assert (drifting[:, 0] != rounded[:, 0]).any()
    a, b = attained_poses(drifting, trial()), attained_poses(rounded, trial())
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(standstill_intervals(drifting, 0.01, 1.0),
                               standstill_intervals(rounded, 0.01, 1.0), rtol=0, atol=1e-9)  # fmt: skip
