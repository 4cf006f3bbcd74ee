"""ISO 18646-2 clause 10 (spec/metrics/mapping.py): SE(2) fit, distortion, grid features."""

from __future__ import annotations

import math

import numpy as np
import pytest
from isoplan.spec import map_alignment
from isoplan.spec.errors import MetricError
from isoplan.spec.evaluate import evaluate
from isoplan.spec.metrics.mapping import extract_features, fit_se2, occupied_points, surface_errors
from isoplan.spec.trial import Feature, OccupancyGrid, Solid
from test_metrics_common import make_record, make_trial

SURVEYED = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0], [2.0, 1.5], [1.0, 2.5]])


def rot(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s], [s, c]])


def test_known_rigid_shift_is_recovered_with_zero_residual() -> None:
    r, t = rot(5.0), np.array([0.3, -0.2])
    mapped = (SURVEYED - t) @ r  # surveyed = R mapped + t
    al = map_alignment(SURVEYED, mapped)
    assert al.rotation_deg == pytest.approx(5.0, abs=1e-9)
    assert al.translation == (pytest.approx(0.3, abs=1e-9), pytest.approx(-0.2, abs=1e-9))
    assert al.rms == pytest.approx(0.0, abs=1e-9) and al.max == pytest.approx(0.0, abs=1e-9)
    assert al.pairwise_max == pytest.approx(0.0, abs=1e-9)
    assert al.apply(mapped) == pytest.approx(SURVEYED, abs=1e-9)
    assert al.n == 6


def test_known_distortion_one_percent_scale() -> None:
    c = SURVEYED.mean(axis=0)
    mapped = c + 1.01 * (SURVEYED - c)
    al = map_alignment(SURVEYED, mapped)
    # every pair distance is 1 % too long; the best rigid fit is the identity
    assert al.pairwise_relative_pct == pytest.approx(1.0, abs=1e-9)
    assert al.pairwise_relative_max_pct == pytest.approx(1.0, abs=1e-9)
    d = np.hypot(*(SURVEYED[:, None] - SURVEYED[None]).T)[np.triu_indices(6, 1)]
    assert al.pairwise_mean == pytest.approx(0.01 * d.mean(), abs=1e-12)
    assert al.rotation_deg == pytest.approx(0.0, abs=1e-9)
    radii = np.hypot(*(SURVEYED - c).T)
    assert al.rms == pytest.approx(0.01 * math.sqrt(np.mean(radii**2)), abs=1e-12)
    assert al.max == pytest.approx(0.01 * radii.max(), abs=1e-12)


def test_fit_never_returns_a_reflection() -> None:
    mirrored = SURVEYED * [-1.0, 1.0]
    theta, _ = fit_se2(mirrored, SURVEYED)
    al = map_alignment(SURVEYED, mirrored)
    assert np.linalg.det(al.rotation) == pytest.approx(1.0)
    assert al.rms > 0.5  # a mirror image cannot be aligned rigidly
    assert math.isfinite(theta)


def test_alignment_input_errors() -> None:
    with pytest.raises(MetricError, match="at least 2"):
        map_alignment(SURVEYED[:1], SURVEYED[:1])
    with pytest.raises(MetricError, match="coincide"):
        map_alignment(np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(MetricError, match=r"\(m, 2\)"):
        map_alignment(SURVEYED, SURVEYED[:3])


# -- a 4 m x 3 m room with one pillar, rasterised by hand ------------------------------------

RES = 0.05
ORIGIN = (-0.51, -0.51, 0.0)  # keeps every true surface off the cell boundaries
WALLS = (
    Solid("S", "wall", "box", 2.0, -0.05, 0.0, 4.2, 0.1, 0.0, 1.0),
    Solid("N", "wall", "box", 2.0, 3.05, 0.0, 4.2, 0.1, 0.0, 1.0),
    Solid("W", "wall", "box", -0.05, 1.5, 0.0, 0.1, 3.0, 0.0, 1.0),
    Solid("E", "wall", "box", 4.05, 1.5, 0.0, 0.1, 3.0, 0.0, 1.0),
    Solid("P", "feature", "box", 2.0, 1.5, 0.0, 0.5, 0.5, 0.0, 1.0),
)
FEATURES = (
    Feature("C1", "corner_inner", 0.0, 0.0),
    Feature("C2", "corner_inner", 4.0, 0.0),
    Feature("C3", "corner_inner", 4.0, 3.0),
    Feature("C4", "corner_inner", 0.0, 3.0),
    Feature("PC", "pillar", 2.0, 1.5),
    Feature("PC1", "corner_outer", 1.75, 1.25),
)
VISIBLE = [  # the surfaces a robot inside the room sees
    ((0, 0), (4, 0)), ((4, 0), (4, 3)), ((4, 3), (0, 3)), ((0, 3), (0, 0)),
    ((1.75, 1.25), (2.25, 1.25)), ((2.25, 1.25), (2.25, 1.75)),
    ((2.25, 1.75), (1.75, 1.75)), ((1.75, 1.75), (1.75, 1.25)),
]  # fmt: skip


def raster(origin=ORIGIN) -> OccupancyGrid:
    data = np.zeros((90, 110), dtype=np.int8)
    for a, b in VISIBLE:
        u = np.linspace(0, 1, 2000)[:, None]
        p = (1 - u) * np.array(a) + u * np.array(b)
        col = np.floor((p[:, 0] - ORIGIN[0]) / RES).astype(int)
        row = np.floor((p[:, 1] - ORIGIN[1]) / RES).astype(int)
        data[row, col] = 100
    return OccupancyGrid(data=data, resolution=RES, origin=origin)


def test_features_extracted_from_the_grid_by_hand() -> None:
    found = extract_features(raster(), FEATURES, WALLS, search_radius=0.5)
    # every true surface falls 0.015 m before a cell centre: cells sit at +0.015 in x and y
    assert found["C1"] == pytest.approx([0.015, 0.015], abs=1e-9)
    assert found["C2"] == pytest.approx([4.015, 0.015], abs=1e-9)
    assert found["C3"] == pytest.approx([4.015, 3.015], abs=1e-9)
    assert found["C4"] == pytest.approx([0.015, 3.015], abs=1e-9)
    assert found["PC"] == pytest.approx([2.015, 1.515], abs=1e-9)  # hollow square's centroid
    assert found["PC1"] == pytest.approx([1.765, 1.265], abs=1e-9)
    al = map_alignment(
        np.array([[f.x, f.y] for f in FEATURES]), np.array([found[f.id] for f in FEATURES])
    )
    assert al.translation == (pytest.approx(-0.015), pytest.approx(-0.015))
    assert al.rms == pytest.approx(0.0, abs=1e-9)


def test_surface_errors_and_coverage_by_hand() -> None:
    cells = occupied_points(raster())
    se = surface_errors(cells, WALLS, RES, area=(0.0, 0.0, 4.0, 3.0))
    # every cell centre is 0.015 m from its surface, except the one at the pillar's
    # north-east corner (2.25, 1.75), which lies outside both faces: 0.015 sqrt(2)
    m = len(cells)
    assert se.cells == m
    assert se.mean == pytest.approx((0.015 * (m - 1) + 0.015 * math.sqrt(2)) / m, abs=1e-12)
    assert se.max == pytest.approx(0.015 * math.sqrt(2), abs=1e-12)
    assert se.p95 == pytest.approx(0.015, abs=1e-12)
    assert se.coverage == pytest.approx(1.0)
    # drop the east wall from the map: 3 m of the 16 m of visible surface lose their cells
    cells = cells[cells[:, 0] < 3.9]
    se = surface_errors(cells, WALLS, RES, area=(0.0, 0.0, 4.0, 3.0))
    assert se.coverage == pytest.approx(13.0 / 16.0, abs=0.01)


def test_evaluate_clause_10_with_a_shifted_map_and_its_registration() -> None:
    trials = []
    for j, reg in enumerate(("identity", "feature_fit")):
        t = make_trial(trial_id=f"m{j}", clause="mapping", configuration_key=f"reg={reg}",
                       configuration={"registration": reg}, objects=WALLS, features=FEATURES,
                       area=(0.0, 0.0, 4.0, 3.0), evaluation={"coverage_radius_cells": 2.0})  # fmt: skip
        grid = raster(origin=(ORIGIN[0] + 0.1, ORIGIN[1], 0.0))  # the map is 0.1 m east
        trials.append((t, make_record(t, occupancy_map=grid)))
    by = {(m.configuration, m.name): m for m in evaluate(trials)}
    assert by[("reg=identity", "alignment_translation")].value == pytest.approx(
        math.hypot(0.115, 0.015), abs=1e-9
    )
    assert by[("reg=identity", "pair_error_max")].value == pytest.approx(0.0, abs=1e-9)
    assert by[("reg=identity", "features_found")].value == 1.0
    # identity keeps the 0.1 m shift in (c); the declared feature fit removes it
    assert by[("reg=identity", "cell_distance_p95")].value == pytest.approx(0.115, abs=1e-9)
    # the fit moves the cells by the features' common offset (-0.115, -0.015): onto the surfaces
    assert by[("reg=feature_fit", "cell_distance_max")].value == pytest.approx(0.0, abs=1e-9)
    assert by[("reg=identity", "coverage")].unit == "1"
    assert by[("reg=identity", "pair_error_relative")].unit == "%"


def test_visible_surface_excludes_what_other_solids_hide() -> None:
    from isoplan.spec.metrics.mapping import visible_surface_samples

    _, w = visible_surface_samples(WALLS, (0.0, 0.0, 4.0, 3.0), 0.01)
    assert w.sum() == pytest.approx(16.0, abs=1e-9)  # 2 (4 + 3) of walls + 2 m of pillar
    panel = Solid("N_south", "feature", "box", 2.0, 0.05, 0.0, 0.5, 0.1, 0.0, 1.0)
    _, w = visible_surface_samples((*WALLS, panel), (0.0, 0.0, 4.0, 3.0), 0.01)
    # the 0.5 m of wall behind the panel is hidden; its face (0.5 m) and ends (2 x 0.1 m) show
    assert w.sum() == pytest.approx(16.0 - 0.5 + 0.5 + 0.2, abs=1e-9)
