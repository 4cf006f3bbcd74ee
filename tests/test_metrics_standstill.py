"""Standstills and attained poses (spec/standstill.py, ISO 18646-2 clause 5 [default])."""

from __future__ import annotations

import numpy as np
import pytest
from isoplan.spec.errors import MetricError
from isoplan.spec.standstill import attained_poses, robust_speed, standstill_intervals
from test_metrics_common import make_trial

HZ = 100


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
    # the 0.88 s of rest before the start (window reaches the motion at 0.875 s) is too short
    assert iv.shape == (2, 2)
    # arrival at 5 s; the centred 0.25 s window at 5.12 s starts at the first rest sample
    assert iv[0] == pytest.approx([5.12, 6.88], abs=1e-9)
    assert iv[1] == pytest.approx([9.12, 11.0], abs=1e-9)
    assert standstill_intervals(two_goal_run(), 0.01, 3.0).shape == (0, 2)
    assert standstill_intervals(two_goal_run(), 0.01, 0.5).shape == (3, 2)


def test_attained_poses_average_after_the_standstill_time() -> None:
    got = attained_poses(two_goal_run(), trial())
    assert got[0, :2] == pytest.approx([2.01, 0.02], abs=1e-12)
    # window [6.12, 6.62] s: 26 samples at -179.5 (z = +0.5), 25 at 179.5 (z = -0.5)
    assert got[0, 2] == pytest.approx(-180.0 + 0.5 / 51, abs=1e-9)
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
    assert robust_speed(noisy)[20:85].max() < 0.01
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
    assert iv[1, 0] == pytest.approx(6.12, abs=1e-9)  # once the turn has ended
    t = trial()
    got = attained_poses(gt, make_trial(**{**t.__dict__, "evaluation": {
        "standstill_speed": 0.01, "standstill_time": 0.5, "averaging_time": 0.3}}))  # fmt: skip
    assert got[0] == pytest.approx([2.01, 0.02, 180.0], abs=1e-12)
