"""Pure parts of the drake backend: LiDAR, scan plane, EKF, obstacle memory, map export."""

from __future__ import annotations

import math

import numpy as np
import pytest
from isoplan.backends.drake.lidar import Lidar
from isoplan.backends.drake.localisation import PoseEKF, wrap
from isoplan.backends.drake.mapping import OccupancyMapper
from isoplan.backends.drake.obstacles import ObstacleMemory
from isoplan.backends.drake.world import World, points_in_rectangles
from isoplan.backends.logs.map_server import read_map_server, write_map_server
from isoplan.spec.trial import Solid


def _approx(value: float) -> object:
    return pytest.approx(value, abs=1e-9)


BOX = Solid("B", "obstacle", "box", 3.0, 0.0, 0.0, 0.2, 1.0, 0.0, 0.5)
POST = Solid("C", "obstacle", "cylinder", 0.0, 2.0, 0.0, 0.4, 0.4, 0.0, 1.0)
PANEL = Solid("P", "obstacle", "box", 1.5, -1.0, 0.0, 0.02, 1.0, 0.73, 1.23)


def test_lidar_is_exact_and_respects_the_scan_plane() -> None:
    lidar = Lidar(360, 360.0, 12.0, 0.05)
    cut = World((BOX, POST, PANEL)).plane_cut(0.15)
    assert set(cut.segment_owner.tolist()) == {0} and cut.circle_owner.tolist() == [1]
    ranges = lidar.scan(cut, 0.0, 0.0, 0.0)
    front = int(np.argmin(np.abs(lidar.angles)))
    left = int(np.argmin(np.abs(lidar.angles - math.pi / 2)))
    assert ranges[front] == _approx(2.9)
    assert ranges[left] == _approx(1.8)
    assert np.isinf(ranges[int(np.argmin(np.abs(lidar.angles + math.pi / 2)))])
    pts = lidar.points(ranges, 0.0, 0.0, 0.0)
    assert len(pts) == int(np.isfinite(ranges).sum())


def test_points_in_rectangles() -> None:
    poses = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, math.pi / 2]])
    pts = np.array([[0.35, 0.0]])
    assert points_in_rectangles(pts, poses, 0.39, 0.31).tolist() == [True, False]


def test_ekf_converges_on_landmarks_and_gates_outliers() -> None:
    ekf = PoseEKF(0.05, -0.04, math.radians(2.0), 0.05, math.radians(2.0), 1e-4)
    marks = [(3.0, 2.0), (-2.0, 3.0), (2.5, -3.0)]
    for _ in range(30):
        for lx, ly in marks:
            r = math.hypot(lx, ly)
            b = math.atan2(ly, lx)
            ekf.update_range_bearing(lx, ly, r, b, 0.004, math.radians(0.15))
    assert math.hypot(ekf.x, ekf.y) < 0.003 and abs(ekf.th) < math.radians(0.1)
    assert not ekf.update_range_bearing(
        3.0, 2.0, math.hypot(3, 2) + 1.0, math.atan2(2, 3), 0.004, 0.003
    )
    x0, p0 = ekf.x, ekf.P[0]
    ekf.predict(1.0, 0.0)
    assert ekf.x == pytest.approx(x0 + 1.0, abs=1e-3) and ekf.P[0] > p0
    assert wrap(3 * math.pi) == _approx(math.pi)


def test_shadows_are_remembered_and_cleared_by_free_beams() -> None:
    mem = ObstacleMemory(0.3)
    assert mem.remember(np.array([[2.0, 0.0]]), 0.0, 0.0) == 1
    assert mem.remember(np.array([[2.001, 0.0]]), 0.0, 0.0) == 0  # same 2 cm cell
    assert len(mem.shadows) == 3 and mem.shadows[:, 0].max() == _approx(2.3)
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    ranges = np.full(360, np.inf)  # a later scan from the side sees through the shadows
    mem.clear_seen(ranges, angles, (2.2, 1.0, 0.0), full_circle=True, max_range=12.0)
    assert len(mem.shadows) == 0 and len(mem.hits) == 1
    assert mem.gap(0.0, 0.0, 0.5) == _approx(1.5)


def test_map_server_round_trip(tmp_path) -> None:  # noqa: ANN001
    mapper = OccupancyMapper((0.0, 0.0, 4.0, 3.0), 0.05)
    lidar = Lidar(360, 360.0, 12.0, 0.05)
    wall = Solid("W", "wall", "box", 3.5, 1.5, 0.0, 0.1, 3.0, 0.0, 1.0)
    cut = World((wall,)).plane_cut(0.15)
    for _ in range(3):
        mapper.insert(lidar.scan(cut, 1.0, 1.5, 0.0), lidar.angles, 1.0, 1.5, 0.0)
    grid = mapper.grid()
    occupied = np.argwhere(grid.data >= 65)
    assert len(occupied) > 10
    xs = grid.origin[0] + (occupied[:, 1] + 0.5) * grid.resolution
    assert np.all(np.abs(xs - 3.45) < 0.06)  # the wall's near face
    yaml_path, _ = write_map_server(grid, str(tmp_path / "m"))
    with open(yaml_path, encoding="utf-8") as fh:
        text = fh.read()
    assert "resolution: 0.05" in text and "origin: [0, 0, 0]" in text
    back = read_map_server(yaml_path)
    assert np.array_equal(back.data == 100, grid.data >= 65)
    assert np.all(back.data[grid.data == -1] == -1)  # trinary: undecided cells are unknown
    assert np.array_equal(back.data == 0, (grid.data >= 0) & (grid.data <= 19.6))
