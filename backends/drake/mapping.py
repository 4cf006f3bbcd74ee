"""Occupancy-grid mapping from the 2-D LiDAR at the *estimated* pose (ISO 18646-2 clause 10).

Log-odds grid: every return marks its cell occupied, the cells the beam crossed free; since
the scans are placed at the robot's own pose estimate, localisation drift shows in the map.
The export to the ROS map_server convention is :func:`isoplan.backends.logs.map_server.write_map_server`.
"""

from __future__ import annotations

import math

import numpy as np
from isoplan.spec.trial import OccupancyGrid

L_OCC = 0.85
L_FREE = -0.4
L_MIN, L_MAX = -4.0, 6.0


class OccupancyMapper:
    """A log-odds grid over fixed bounds, updated scan by scan."""

    def __init__(self, bounds: tuple[float, float, float, float], resolution: float) -> None:
        x0, y0, x1, y1 = bounds
        self.resolution = float(resolution)
        self.origin = (float(x0), float(y0))
        self.cols = max(1, int(math.ceil((x1 - x0) / resolution)))
        self.rows = max(1, int(math.ceil((y1 - y0) / resolution)))
        self.logodds = np.zeros((self.rows, self.cols), dtype=np.float32)
        self.seen = np.zeros((self.rows, self.cols), dtype=bool)

    def insert(
        self, ranges: np.ndarray, angles: np.ndarray, x: float, y: float, yaw: float
    ) -> None:
        """Add one scan taken at estimated pose (x, y, yaw rad); inf ranges = no return."""
        res = self.resolution
        hit = np.isfinite(ranges)
        r = np.where(hit, ranges, 0.0)
        max_free = np.where(hit, r, 0.0)
        a = angles + yaw
        c, s = np.cos(a), np.sin(a)
        # Free space: samples along each beam up to one cell before the return.
        steps = np.arange(0.0, float(max_free.max(initial=0.0)), res)
        if len(steps):
            keep = steps[None, :] < (max_free[:, None] - res)
            fx = (x + steps[None, :] * c[:, None])[keep]
            fy = (y + steps[None, :] * s[:, None])[keep]
            self._add(fx, fy, L_FREE)
        self._add(x + r[hit] * c[hit], y + r[hit] * s[hit], L_OCC)

    def _add(self, px: np.ndarray, py: np.ndarray, value: float) -> None:
        """Add ``value`` once to every cell hit (a fancy-index write applies a repeated
        index once, so several samples in one cell count once per scan)."""
        col = np.floor((px - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((py - self.origin[1]) / self.resolution).astype(np.int64)
        ok = (col >= 0) & (col < self.cols) & (row >= 0) & (row < self.rows)
        flat = row[ok] * self.cols + col[ok]
        view = self.logodds.reshape(-1)
        view[flat] = np.clip(view[flat] + value, L_MIN, L_MAX)
        self.seen.reshape(-1)[flat] = True

    def grid(self) -> OccupancyGrid:
        """nav_msgs convention: -1 unknown, 0..100 occupancy probability, row 0 at the bottom."""
        p = 1.0 / (1.0 + np.exp(-self.logodds.astype(np.float64)))
        data = np.rint(p * 100.0).astype(np.int8)
        data[~self.seen] = -1
        return OccupancyGrid(
            data=data, resolution=self.resolution, origin=(self.origin[0], self.origin[1], 0.0)
        )
