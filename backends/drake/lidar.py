"""An exact analytic 2-D LiDAR: every beam intersected with segments and circles (numpy).

Drake's QueryObject has no ray casting (see shared tech notes); in a plane this is exact
and costs ~0.1 ms per 360-beam scan. Ranges beyond ``max_range`` are ``inf`` (no return).
"""

from __future__ import annotations

import math

import numpy as np
from isoplan.backends.drake.world import PlaneCut


class Lidar:
    """Beam geometry of one scanner; ``scan`` casts from a sensor pose."""

    def __init__(self, beams: int, fov_deg: float, max_range: float, min_range: float) -> None:
        fov = math.radians(fov_deg)
        if fov_deg >= 360.0:
            self.angles = np.linspace(-math.pi, math.pi, beams, endpoint=False)
        else:
            self.angles = np.linspace(-fov / 2.0, fov / 2.0, beams)
        self.max_range = max_range
        self.min_range = min_range

    def scan(self, cut: PlaneCut, x: float, y: float, yaw: float) -> np.ndarray:
        """Ranges (beams,) in m from sensor pose (x, y, yaw rad); inf where nothing is hit."""
        a = self.angles + yaw
        dx, dy = np.cos(a), np.sin(a)
        best = np.full(len(a), np.inf)
        if len(cut.segments):
            s = cut.segments
            ex = s[:, 2] - s[:, 0]
            ey = s[:, 3] - s[:, 1]
            wx = s[:, 0] - x
            wy = s[:, 1] - y
            den = dx[:, None] * ey[None, :] - dy[:, None] * ex[None, :]
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (wx[None, :] * ey[None, :] - wy[None, :] * ex[None, :]) / den
                u = (wx[None, :] * dy[:, None] - wy[None, :] * dx[:, None]) / den
            ok = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
            best = np.minimum(best, np.where(ok, t, np.inf).min(axis=1))
        if len(cut.circles):
            c = cut.circles
            px = c[:, 0] - x
            py = c[:, 1] - y
            proj = dx[:, None] * px[None, :] + dy[:, None] * py[None, :]
            d2 = px**2 + py**2
            disc = proj**2 - (d2 - c[:, 2] ** 2)[None, :]
            with np.errstate(invalid="ignore"):
                t = proj - np.sqrt(disc)
            ok = (disc >= 0) & (t > 0)
            best = np.minimum(best, np.where(ok, t, np.inf).min(axis=1))
        best[(best > self.max_range) | (best < self.min_range)] = np.inf
        return best

    def points(self, ranges: np.ndarray, x: float, y: float, yaw: float) -> np.ndarray:
        """(K, 2) hit points in the frame of the given pose, for the finite ranges."""
        ok = np.isfinite(ranges)
        r = ranges[ok]
        a = self.angles[ok] + yaw
        return np.column_stack([x + r * np.cos(a), y + r * np.sin(a)])
