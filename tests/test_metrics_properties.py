"""Property tests (hypothesis) of the clause 5, 8 and 10 formulas: invariance under rigid
motion of the whole scene, R_p >= 0, and a common offset moving A_p but not R_p."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from isoplan.spec import map_alignment, path_deviation, pose_characteristics

coord = st.floats(-50, 50, allow_nan=False, allow_infinity=False)
angle = st.floats(-180, 180, allow_nan=False, allow_infinity=False)
small = st.floats(-0.5, 0.5, allow_nan=False, allow_infinity=False)


def motion(xy: np.ndarray, phi: float, tx: float, ty: float) -> np.ndarray:
    c, s = math.cos(math.radians(phi)), math.sin(math.radians(phi))
    return xy @ np.array([[c, s], [-s, c]]) + [tx, ty]


clusters = st.integers(2, 25).flatmap(
    lambda n: st.tuples(
        arrays(float, (n, 2), elements=small), arrays(float, n, elements=st.floats(-20, 20))
    )  # fmt: skip
)


@settings(max_examples=60, deadline=None)
@given(clusters, coord, coord, angle, angle, coord, coord)
def test_pose_results_are_invariant_under_rigid_motion(cl, cx, cy, ctheta, phi, tx, ty) -> None:
    offsets, dtheta = cl
    command = np.array([cx, cy, ctheta])
    attained = np.column_stack([command[:2] + offsets, ctheta + dtheta])
    a = pose_characteristics(command, attained)
    moved_cmd = np.concatenate([motion(command[None, :2], phi, tx, ty)[0], [ctheta + phi]])
    moved = np.column_stack([motion(attained[:, :2], phi, tx, ty), attained[:, 2] + phi])
    b = pose_characteristics(moved_cmd, moved)
    for key in ("A_p", "R_p", "A_o", "R_o"):
        assert math.isclose(getattr(a, key), getattr(b, key), rel_tol=1e-9, abs_tol=1e-9), key
    assert a.R_p >= 0 and a.R_o >= 0 and a.A_p >= 0


@settings(max_examples=60, deadline=None)
@given(clusters, small, small)
def test_common_offset_moves_a_p_not_r_p(cl, dx, dy) -> None:
    offsets, dtheta = cl
    attained = np.column_stack([offsets, dtheta])
    a = pose_characteristics((0.0, 0.0, 0.0), attained)
    b = pose_characteristics((0.0, 0.0, 0.0), attained + [dx, dy, 0.0])
    assert math.isclose(a.R_p, b.R_p, rel_tol=1e-9, abs_tol=1e-12)
    want = math.hypot(a.barycentre[0] + dx, a.barycentre[1] + dy)
    assert math.isclose(b.A_p, want, rel_tol=1e-9, abs_tol=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 6).flatmap(lambda k: arrays(float, (k, 2), elements=coord)),
       st.integers(1, 50).flatmap(lambda n: arrays(float, (n, 3), elements=coord)),
       angle, coord, coord)  # fmt: skip
def test_path_deviation_is_invariant_under_rigid_motion(poly, samples, phi, tx, ty) -> None:
    if np.all(np.hypot(*np.diff(poly, axis=0).T) < 1e-3):
        return  # degenerate path
    poly = poly[np.concatenate([[True], np.hypot(*np.diff(poly, axis=0).T) >= 1e-3])]
    if len(poly) < 2:
        return
    a = path_deviation(poly, samples)
    b = path_deviation(motion(poly, phi, tx, ty),
                       np.column_stack([motion(samples[:, :2], phi, tx, ty), samples[:, 2] + phi]))  # fmt: skip
    for key in ("max", "mean", "rms"):
        assert math.isclose(getattr(a, key), getattr(b, key), rel_tol=1e-9, abs_tol=1e-9), key
    eps = 1e-12 * max(1.0, a.max)
    assert a.max + eps >= a.rms and a.rms + eps >= a.mean >= 0


@settings(max_examples=60, deadline=None)
@given(st.integers(3, 12).flatmap(lambda n: arrays(float, (n, 2), elements=coord)),
       angle, coord, coord)  # fmt: skip
def test_map_alignment_recovers_any_rigid_motion(surveyed, phi, tx, ty) -> None:
    i, j = np.triu_indices(len(surveyed), 1)
    if np.hypot(*(surveyed[i] - surveyed[j]).T).min() < 1e-2:
        return  # coincident features
    if np.ptp(surveyed, axis=0).max() < 1.0:
        return
    mapped = motion(surveyed, phi, tx, ty)
    al = map_alignment(surveyed, mapped)
    assert al.rms < 1e-9 * max(1.0, np.abs(mapped).max())
    assert al.pairwise_max < 1e-9 * max(1.0, np.abs(mapped).max())
    assert math.isclose(math.remainder(al.rotation_deg + phi, 360.0), 0.0, abs_tol=1e-7)


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 5).flatmap(lambda n: arrays(float, (n, 2), elements=small)),
       angle, coord, coord)  # fmt: skip
def test_path_accuracy_is_invariant_under_rigid_motion(offsets, phi, tx, ty) -> None:
    from isoplan.spec.metrics.path import path_accuracy

    path = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]])
    s = np.linspace(-0.5, 7.5, 161)
    base = np.column_stack([np.clip(s, None, 4.0), np.clip(s - 4.0, 0.0, None)])
    runs = [base + [0.5 * dx, 0.5 * dy] * np.array([[1.0, 0.0]]) + [0.0, 0.2 * dy]
            for dx, dy in offsets]  # fmt: skip
    a = path_accuracy(path, runs, 0.5)
    b = path_accuracy(motion(path, phi, tx, ty), [motion(r, phi, tx, ty) for r in runs], 0.5)
    assert math.isclose(a.AT_p, b.AT_p, rel_tol=1e-9, abs_tol=1e-9)
    assert math.isclose(a.RT_p, b.RT_p, rel_tol=1e-9, abs_tol=1e-9)
    assert a.RT_p >= 0
