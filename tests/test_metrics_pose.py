"""ISO 18646-2 clause 5 (spec/metrics/pose.py): hand-worked fixtures and a naive twin."""

from __future__ import annotations

import math

import numpy as np
import pytest
from isoplan.spec import pose_characteristics
from isoplan.spec.errors import MetricError
from isoplan.spec.evaluate import evaluate
from isoplan.spec.metrics.pose import pose_labels, pose_metrics
from test_metrics_common import make_record, make_trial


def naive_pose(command, attained):
    """Plain-loop transcription of ISO 18646-2 5.2 (independent of the vectorised code)."""
    xc, yc, oc = command
    n = len(attained)
    xb = sum(p[0] for p in attained) / n
    yb = sum(p[1] for p in attained) / n
    z = []
    for p in attained:
        d = p[2] - oc
        while d > 180:
            d -= 360
        while d <= -180:
            d += 360
        z.append(d)
    zb = sum(z) / n
    ls = [math.sqrt((xb - p[0]) ** 2 + (yb - p[1]) ** 2) for p in attained]
    lb = sum(ls) / n
    s_l = math.sqrt(sum((lb - v) ** 2 for v in ls) / (n - 1))
    s_o = math.sqrt(sum((v - zb) ** 2 for v in z) / (n - 1))
    return {
        "A_p": math.sqrt((xb - xc) ** 2 + (yb - yc) ** 2),
        "A_o": abs(zb),
        "R_p": lb + 3 * s_l,
        "R_o": 3 * s_o,
    }


FIVE = np.array(
    [[1.3, 2.0, 91.0], [1.2, 2.1, 89.0], [1.1, 2.0, 92.0], [1.2, 1.9, 88.0], [1.2, 2.0, 95.0]]
)


def test_five_poses_by_hand() -> None:
    r = pose_characteristics((1.0, 2.0, 90.0), FIVE)
    # barycentre (1.2, 2.0); l = 0.1, 0.1, 0.1, 0.1, 0; l̄ = 0.08; S_l = sqrt(0.008 / 4)
    assert r.barycentre == (pytest.approx(1.2, abs=1e-12), pytest.approx(2.0, abs=1e-12))
    assert r.A_p == pytest.approx(0.2, abs=1e-12)
    assert r.R_p == pytest.approx(0.08 + 3 * math.sqrt(0.002), abs=1e-12)
    # z = 1, -1, 2, -2, 5; z̄ = 1; Σ(z - z̄)² = 30; S_o = sqrt(7.5)
    assert r.A_o == pytest.approx(1.0, abs=1e-12)
    assert r.R_o == pytest.approx(3 * math.sqrt(7.5), abs=1e-12)
    assert r.n == 5 and r.warning is True
    assert r.mean_orientation == pytest.approx(91.0)


def test_orientation_wraps_around_180() -> None:
    r = pose_characteristics((0.0, 0.0, 179.0), np.array([[0.0, 0.0, -179.0], [0.0, 0.0, -179.0]]))
    assert r.z.tolist() == pytest.approx([2.0, 2.0])  # never -358
    assert r.A_o == pytest.approx(2.0) and r.R_o == pytest.approx(0.0)
    cluster = np.array(
        [[0, 0, -179.0], [0, 0, -178.0], [0, 0, 179.0], [0, 0, 180.0], [0, 0, 178.0]]
    )
    r = pose_characteristics((0.0, 0.0, 179.0), cluster)
    # z = 2, 3, 0, 1, -1 -> z̄ = 1, Σ(z - z̄)² = 10
    assert r.A_o == pytest.approx(1.0, abs=1e-12)
    assert r.R_o == pytest.approx(3 * math.sqrt(2.5), abs=1e-12)
    assert r.mean_orientation == pytest.approx(180.0)


def test_matches_the_naive_twin_on_random_clusters() -> None:
    rng = np.random.default_rng(18646)
    for n in (2, 3, 10, 31):
        cmd = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-180, 180))
        att = np.column_stack([
            cmd[0] + rng.normal(0.02, 0.01, n), cmd[1] + rng.normal(-0.01, 0.02, n),
            cmd[2] + rng.normal(0.0, 3.0, n) + 360 * rng.integers(-2, 3, n)])  # fmt: skip
        got = pose_characteristics(cmd, att)
        want = naive_pose(cmd, att.tolist())
        for key, value in want.items():
            assert getattr(got, key) == pytest.approx(value, abs=1e-9), key


def test_fewer_than_two_poses_is_a_clear_error() -> None:
    with pytest.raises(MetricError, match="at least 2 attained poses"):
        pose_characteristics((0, 0, 0), np.array([[0.0, 0.0, 0.0]]))
    with pytest.raises(MetricError, match=r"shape \(n, 3\)"):
        pose_characteristics((0, 0, 0), np.zeros((3, 2)))
    with pytest.raises(MetricError, match="finite"):
        pose_characteristics((0, 0, 0), np.array([[0, 0, 0], [np.nan, 0, 0]]))


def test_pose_metrics_carry_units_intervals_samples_and_version() -> None:
    ms = {m.name: m for m in pose_metrics("straight/none@P1", (1.0, 2.0, 90.0), FIVE)}
    assert set(ms) == {"A_p", "A_o", "R_p", "R_o"}
    assert ms["A_p"].unit == "m" and ms["R_o"].unit == "deg" and ms["A_p"].version == "5.2-1"
    assert ms["R_p"].samples == pytest.approx([0.1, 0.1, 0.1, 0.1, 0.0])
    assert ms["A_o"].samples == pytest.approx([1, -1, 2, -2, 5])
    for m in ms.values():
        assert m.n == 5 and m.warning and m.better == "lower"
        assert m.ci_low <= m.value <= m.ci_high or m.name == "R_p"
    # R_o: 3 × chi-square interval of S_o
    assert ms["R_o"].ci_low == pytest.approx(3 * math.sqrt(7.5 * 4 / 11.143286781877796))


def test_single_trial_keeps_accuracy_and_omits_repeatability() -> None:
    ms = pose_metrics("k@P1", (0.0, 0.0, 0.0), np.array([[0.3, 0.4, 2.0]]))
    assert {m.name: m.value for m in ms} == {"A_p": pytest.approx(0.5), "A_o": 2.0}
    assert all(m.ci_low is None for m in ms)


def test_pose_labels_follow_the_path() -> None:
    rect = make_trial(command_poses=((5, 0, 0), (5, 3, 90), (0, 3, 180), (0, 0, -90)),
                      stops=(False, False, False, True), measured=(False, False, False, True))  # fmt: skip
    assert pose_labels(rect) == ["P1", "P2", "P3", "P0"]


def test_evaluate_groups_configurations_and_skips_unmeasured_trials() -> None:
    pairs = []
    for j, row in enumerate(FIVE):
        t = make_trial(trial_id=f"a{j}", command_poses=((1.0, 2.0, 90.0),))
        pairs.append((t, make_record(t, attained=row[None, :])))
    t = make_trial(trial_id="a-missed", command_poses=((1.0, 2.0, 90.0),))
    pairs.append((t, make_record(t)))  # NaN attained: never reached
    t = make_trial(trial_id="b0", configuration_key="composite/rated", command_poses=((1, 0, 0),))
    pairs.append((t, make_record(t, attained=np.array([[1.0, 0.1, 0.0]]))))
    out = evaluate(pairs)
    by = {(m.configuration, m.name): m for m in out}
    assert by[("straight/none@P1", "A_p")].value == pytest.approx(0.2)
    assert by[("straight/none@P1", "R_p")].n == 5
    assert ("composite/rated@P1", "R_p") not in by
    assert by[("composite/rated@P1", "A_p")].value == pytest.approx(0.1)
