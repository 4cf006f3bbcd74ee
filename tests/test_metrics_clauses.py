"""ISO 18646-2 clauses 6, 7 and 9 (detection.py, avoidance.py, passage.py) and footprint gaps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from isoplan.spec.evaluate import evaluate
from isoplan.spec.metrics.geometry import box_corners, footprint_gap
from isoplan.spec.metrics.passage import lateral_clearance, traversal_time
from isoplan.spec.trial import Event, Solid
from scipy.stats import beta
from test_metrics_common import make_record, make_trial
from test_metrics_standstill import naive_speed

HZ = 100


def naive_gap(pose, footprint, solid) -> float:
    """Plain-loop gap of two rectangles: 0 if any edges cross or a corner is inside."""
    a = box_corners(pose[0], pose[1], pose[2], *footprint).tolist()
    b = box_corners(solid.x, solid.y, solid.theta_deg, solid.length, solid.width).tolist()

    def seg_dist(p, s0, s1):
        ux, uy = s1[0] - s0[0], s1[1] - s0[1]
        t = max(0.0, min(1.0, ((p[0] - s0[0]) * ux + (p[1] - s0[1]) * uy) / (ux * ux + uy * uy)))
        return math.hypot(p[0] - s0[0] - t * ux, p[1] - s0[1] - t * uy)

    def inside(p, poly):
        sign = []
        for i in range(4):
            s0, s1 = poly[i], poly[(i + 1) % 4]
            sign.append((s1[0] - s0[0]) * (p[1] - s0[1]) - (s1[1] - s0[1]) * (p[0] - s0[0]) >= 0)
        return all(sign) or not any(sign)

    def cross(p1, p2, q1, q2):
        def orient(a, b, c):
            return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

        return (orient(p1, p2, q1) * orient(p1, p2, q2) < 0) and (
            orient(q1, q2, p1) * orient(q1, q2, p2) < 0
        )

    if any(inside(p, b) for p in a) or any(inside(p, a) for p in b):
        return 0.0
    for i in range(4):
        for j in range(4):
            if cross(a[i], a[(i + 1) % 4], b[j], b[(j + 1) % 4]):
                return 0.0
    best = math.inf
    for poly, other in ((a, b), (b, a)):
        for p in poly:
            for j in range(4):
                best = min(best, seg_dist(p, other[j], other[(j + 1) % 4]))
    return best


def test_footprint_gap_matches_the_naive_twin() -> None:
    rng = np.random.default_rng(6)
    box = Solid("B", "obstacle", "box", 1.0, 0.5, 30.0, 1.0, 0.4, 0.0, 1.0)
    poses = np.column_stack([rng.uniform(-2, 4, 2000), rng.uniform(-2, 3, 2000),
                             rng.uniform(-180, 180, 2000)])  # fmt: skip
    got = footprint_gap(poses, (0.8, 0.6), box)
    want = np.array([naive_gap(p, (0.8, 0.6), box) for p in poses])
    assert np.max(np.abs(got - want)) < 1e-9
    assert (got == 0).any() and (got > 0).any()


def test_footprint_gap_to_a_cylinder_by_hand() -> None:
    cyl = Solid("O1", "obstacle", "cylinder", 3.035, 0.0, 0.0, 0.07, 0.07, 0.0, 0.4)
    gap = footprint_gap(np.array([[2.0, 0.0, 0.0], [2.0, 0.0, 90.0], [3.0, 0.5, 0.0]]),
                        (0.8, 0.6), cyl)  # fmt: skip
    # front at 2.4 -> 3.0 - 2.4; turned 90°: side at 2.3 -> 0.7; beside it, 0.5 - 0.3 - 0.035
    assert gap == pytest.approx([0.6, 0.7, 0.165], abs=1e-12)


# -- clause 6 ----------------------------------------------------------------------------------

O1 = Solid("O1", "obstacle", "cylinder", 3.035, 0.0, 0.0, 0.07, 0.07, 0.0, 0.4)


def braking_run() -> np.ndarray:
    """1 m/s to x = 2 at t = 2 s, then -1 m/s² to rest at x = 2.5 (t = 3 s), rest to 5 s."""
    t = np.arange(0, 5 * HZ + 1) / HZ
    x = np.where(t < 2, t, np.where(t < 3, 2 + (t - 2) - (t - 2) ** 2 / 2, 2.5))
    return np.column_stack([t, x, np.zeros_like(t), np.zeros_like(t)])


def detection_trial(i: int):
    return make_trial(trial_id=f"d{i}", clause="obstacle_detection", configuration_key="O1",
                      objects=(O1,), speed=1.0,
                      evaluation={"speed_drop_ratio": 0.9, "lateral_offset": 0.1,
                                  "standstill_speed": 0.01, "standstill_time": 1.0})  # fmt: skip


def test_detection_distance_and_stopping_clearance_by_hand() -> None:
    pairs = [(detection_trial(i), None) for i in range(4)]
    pairs = [(t, make_record(t, braking_run())) for t, _ in pairs[:3]]
    t = detection_trial(3)  # drives straight through, touching O1 at 2.6 s
    run = np.column_stack([np.arange(501) / HZ, np.arange(501) / HZ, np.zeros((501, 2))])
    pairs.append((t, make_record(t, run, events=(Event(2.6, "contact", "O1"),))))
    ms = {m.name: m for m in evaluate(pairs)}
    rate = ms["detection_rate"]
    assert rate.value == 0.75 and rate.samples == (1.0, 1.0, 1.0, 0.0)
    assert (rate.ci_low, rate.ci_high) == (pytest.approx(beta.ppf(0.025, 3, 2)),
                                          pytest.approx(0.975 ** 0.25))  # fmt: skip
    # the reaction sample from the plain-loop speed twin: approach speed 1 m/s (the
    # cruise), first sample below 0.9 m/s after reaching it
    v = np.array(naive_speed(braking_run()))
    assert np.median(v[v >= 0.5 * v.max()]) == pytest.approx(1.0)
    t_r = braking_run()[np.flatnonzero(v < 0.9)[0], 0]
    assert t_r == pytest.approx(2.09)
    # x(2.09) = 2 + 0.09 - 0.09² / 2 = 2.08595 m: front at 2.48595 m, object face at 3.0 m
    assert ms["detection_distance_mean"].value == pytest.approx(3.0 - 2.48595, abs=1e-9)
    assert ms["detection_distance_mean"].n == 3
    # at rest from x = 2.5 m: front at 2.9 m
    assert ms["stopping_clearance_min"].value == pytest.approx(0.1, abs=1e-9)
    assert ms["detection_distance_std"].value == pytest.approx(0.0, abs=1e-12)
    assert ms["contact_count"].value == 1.0 and ms["contact_count"].unit == "1"


def test_lateral_swerve_counts_as_reaction() -> None:
    t = detection_trial(0)
    time = np.arange(0, 4 * HZ + 1) / HZ
    y = np.where(time < 1.5, 0.0, 0.4 * (time - 1.5))
    run = np.column_stack([time, time, y, np.zeros_like(time)])
    ms = {m.name: m for m in evaluate([(t, make_record(t, run))])}
    # |y| > 0.1 first at t = 1.76 s (x = 1.76): front 2.16, gap 0.84 to the face at 3.0
    assert ms["detection_rate"].value == 1.0
    assert ms["detection_distance_mean"].value == pytest.approx(0.84, abs=1e-9)
    assert "stopping_clearance_mean" not in ms  # it never stopped


def test_a_robot_stopped_by_the_collision_has_not_reacted() -> None:
    """An unseen overhang: cruise at 1 m/s into contact at 2.6 s, halted there by it."""
    t = detection_trial(0)
    time = np.arange(0, 5 * HZ + 1) / HZ
    x = np.minimum(time, 2.6)
    run = np.column_stack([time, x, np.zeros((time.size, 2))])
    record = make_record(t, run, events=(Event(2.6, "contact", "O1"),))
    ms = {m.name: m for m in evaluate([(t, record)])}
    assert ms["detection_rate"].value == 0.0
    assert "detection_distance_mean" not in ms
    # the same braking run as above, but touching the object after its reaction: detected
    late = make_record(t, braking_run(), events=(Event(2.9, "contact", "O1"),))
    assert {m.name: m for m in evaluate([(t, late)])}["detection_rate"].value == 1.0


# -- clause 7 ----------------------------------------------------------------------------------

BLOCK = Solid("A", "obstacle", "box", 2.5, 0.0, 0.0, 1.0, 1.0, 0.0, 0.5)


def detour(speed: float = 1.0) -> np.ndarray:
    """(0,0) -> (1.2,1.6) -> (3.8,1.6) -> (5,0): legs 2.0, 2.6, 2.0 m, heading along each."""
    v = np.array([[0, 0], [1.2, 1.6], [3.8, 1.6], [5.0, 0.0]])
    cum = np.array([0, 2.0, 4.6, 6.6])
    t = np.arange(0, round(6.6 / speed * HZ) + 1) / HZ
    s = np.minimum(t * speed, 6.6)
    x, y = np.interp(s, cum, v[:, 0]), np.interp(s, cum, v[:, 1])
    leg = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, 2)
    d = np.diff(v, axis=0)
    th = np.degrees(np.arctan2(d[:, 1], d[:, 0]))[leg]
    rest = np.column_stack([t[-1] + np.arange(1, 101) / HZ, np.full((100, 2), [5.0, 0.0]),
                            np.full(100, th[-1])])  # fmt: skip
    return np.vstack([np.column_stack([t, x, y, th]), rest])


def test_avoidance_results() -> None:
    ok = make_trial(trial_id="a0", clause="obstacle_avoidance", configuration_key="single",
                    objects=(BLOCK,), time_limit=30.0)  # fmt: skip
    late = make_trial(trial_id="a1", clause="obstacle_avoidance", configuration_key="single",
                      objects=(BLOCK,), time_limit=5.0)  # fmt: skip
    gt = detour()
    pairs = [(ok, make_record(ok, gt)), (late, make_record(late, gt))]
    ms = {m.name: m for m in evaluate(pairs)}
    assert ms["success_rate"].value == 0.5  # the second arrives after its 5 s limit
    assert ms["path_length_ratio_mean"].value == pytest.approx(6.6 / 5.0, abs=2e-3)
    naive = min(naive_gap(p, (0.8, 0.6), BLOCK) for p in gt[:, 1:4])
    assert ms["clearance_min"].value == pytest.approx(naive, abs=1e-9)
    assert ms["travel_time_mean"].value == pytest.approx(6.6 - 0.5 - 0.01, abs=0.02)
    assert ms["final_position_error_max"].value == pytest.approx(0.0, abs=1e-12)
    assert ms["final_orientation_error_mean"].value == pytest.approx(
        abs(math.degrees(math.atan2(-1.6, 1.2))), abs=1e-9
    )


# -- clause 9 ----------------------------------------------------------------------------------


def passage_trial(i: int, width: float):
    half = width / 2 + 0.05
    walls = (Solid("L", "wall", "box", 2.5, half, 0.0, 1.0, 0.1, 0.0, 1.0),
             Solid("R", "wall", "box", 2.5, -half, 0.0, 1.0, 0.1, 0.0, 1.0))  # fmt: skip
    return make_trial(trial_id=f"n{i}-{width}", clause="narrow_passage",
                      configuration_key=f"width={width}", objects=walls,
                      evaluation={"width": width, "passage_start": 2.0, "passage_end": 3.0})  # fmt: skip


def straight_run(y: float) -> np.ndarray:
    t = np.arange(0, 6 * HZ + 1) / HZ
    x = np.minimum(t, 5.0)
    return np.column_stack([t, x, np.full_like(t, y), np.zeros_like(t)])


def test_narrow_passage_results() -> None:
    pairs = []
    for i in range(2):
        t = passage_trial(i, 0.8)
        pairs.append((t, make_record(t, straight_run(0.05))))
    t = passage_trial(0, 0.7)
    pairs.append((t, make_record(t, straight_run(0.0))))
    t = passage_trial(1, 0.7)
    pairs.append((t, make_record(t, straight_run(0.0), events=(Event(2.0, "contact", "L"),))))
    out = evaluate(pairs)
    by = {(m.configuration, m.name): m for m in out}
    # walls' inner faces at ±0.4; robot side at 0.05 + 0.3
    assert by[("width=0.8", "lateral_clearance_min")].value == pytest.approx(0.05, abs=1e-12)
    assert by[("width=0.8", "success_rate")].value == 1.0
    assert by[("width=0.7", "success_rate")].value == 0.5
    # front reaches 2.0 when the centre is at 1.6 (t = 1.6); rear leaves 3.0 at 3.4 (t = 3.4)
    assert by[("width=0.8", "traversal_time_mean")].value == pytest.approx(1.8, abs=1e-9)
    narrowest = by[("all", "narrowest_width_passed")]
    assert narrowest.value == 0.8 and narrowest.unit == "m" and narrowest.n == 2
    # a run that stops at x = 0.99 m never reaches the passage
    assert math.isnan(traversal_time(t, make_record(t, straight_run(0.0)[:100])))


def test_a_refused_width_has_no_lateral_clearance() -> None:
    """A robot that stays at P0 (refusing the width) did not pass between the walls."""
    t = passage_trial(0, 0.5)
    still = np.column_stack([np.arange(101) / HZ, np.zeros((101, 3))])
    refused = make_record(t, still)
    assert math.isnan(lateral_clearance(t, refused))
    by = {m.name: m for m in evaluate([(t, refused)])}
    assert by["success_rate"].value == 0.0 and "lateral_clearance_min" not in by
    # centre 0.02 m off the axis inside the passage: side at 0.32 m, inner wall face at 0.35 m
    t = passage_trial(1, 0.7)
    off = straight_run(0.0)
    off[(off[:, 1] > 1.5) & (off[:, 1] < 3.5), 2] = 0.02
    assert lateral_clearance(t, make_record(t, off)) == pytest.approx(0.03, abs=1e-12)


def test_a_failed_trial_without_ground_truth_counts_as_failure() -> None:
    ok = make_trial(trial_id="a0", clause="obstacle_avoidance", configuration_key="single",
                    objects=(BLOCK,))  # fmt: skip
    lost = make_trial(trial_id="a1", clause="obstacle_avoidance", configuration_key="single",
                      objects=(BLOCK,))  # fmt: skip
    det = detection_trial(9)
    pas = passage_trial(9, 0.8)
    empty = np.empty((0, 4))
    pairs = [(ok, make_record(ok, detour())), (lost, make_record(lost, empty)),
             (det, make_record(det, empty)), (pas, make_record(pas, empty))]  # fmt: skip
    by = {(m.clause, m.name): m for m in evaluate(pairs)}
    assert by[("obstacle_avoidance", "success_rate")].samples == (1.0, 0.0)
    assert by[("obstacle_avoidance", "travel_time_mean")].n == 1
    assert by[("obstacle_detection", "detection_rate")].value == 0.0
    assert by[("narrow_passage", "success_rate")].value == 0.0
    assert ("narrow_passage", "narrowest_width_passed") not in by


def test_noise_on_the_acceleration_ramp_is_no_reaction() -> None:
    """A slow ramp 0.85 -> 1 m/s wobbling across 0.9 v_a (the windowed speed dips back
    below it at t = 0.79 s), then a cruise into an unseen object 8 m ahead: without the
    hysteresis the wobble would read as a reaction."""
    far = Solid("O1", "obstacle", "cylinder", 8.035, 0.0, 0.0, 0.07, 0.07, 0.0, 0.4)
    t = make_trial(trial_id="ramp", clause="obstacle_detection", configuration_key="O1",
                   objects=(far,), speed=1.0,
                   evaluation={"speed_drop_ratio": 0.9, "lateral_offset": 0.1,
                               "standstill_speed": 0.01, "standstill_time": 1.0})  # fmt: skip
    time = np.arange(0, 12 * HZ + 1) / HZ
    v = np.interp(time, [0.0, 0.4, 4.4, 12.0], [0.0, 0.85, 1.0, 1.0])
    v += np.where((time > 0.4) & (time < 4.4), 0.04 * np.sin(2 * np.pi * (time - 0.4)), 0.0)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(time))])
    x = np.minimum(x, 7.6)  # stopped by the object it ran into
    run = np.column_stack([time, x, np.zeros((time.size, 2))])
    contact = Event(float(time[np.argmax(x >= 7.6)]), "contact", "O1")
    assert {m.name: m for m in evaluate([(t, make_record(t, run, events=(contact,)))])}[
        "detection_rate"
    ].value == 0.0
