"""What the robot remembers of obstacles for planning (ISO 18646-2 clauses 7 and 9).

LiDAR returns on a 2 cm grid (each cell once), plus a *shadow* of ``shadow_depth`` behind
each return along its beam: the unseen part of an obstacle, which plans must not cut
through. A shadow point is forgotten as soon as a later beam passes through it.
"""

from __future__ import annotations

import math

import numpy as np

CELL = 0.02
"""m, grid of remembered returns."""
SHADOW_STEP = 0.1
"""m between shadow points along a beam."""


class ObstacleMemory:
    """Remembered returns and shadows in the facility frame (at the estimated pose)."""

    def __init__(self, shadow_depth: float) -> None:
        self.hits = np.zeros((0, 2))
        self.shadows = np.zeros((0, 2))
        self._keys: set[tuple[int, int]] = set()
        depth = max(0.0, shadow_depth)
        self._steps = np.arange(SHADOW_STEP, depth + 1e-9, SHADOW_STEP)

    @property
    def points(self) -> np.ndarray:
        """Every point a plan must keep clear of: returns and shadows."""
        return np.vstack([self.hits, self.shadows])

    def remember(self, pts: np.ndarray, sensor_x: float, sensor_y: float) -> int:
        """Add the returns ``pts`` (K, 2) seen from (sensor_x, sensor_y); returns how many new."""
        if not len(pts):
            return 0
        keys = np.floor(pts / CELL).astype(np.int64)
        new = []
        for i, key in enumerate(map(tuple, keys.tolist())):
            if key not in self._keys:
                self._keys.add(key)
                new.append(i)
        if new:
            fresh = pts[new]
            ray = fresh - np.array([sensor_x, sensor_y])
            ray /= np.maximum(np.hypot(ray[:, 0], ray[:, 1]), 1e-9)[:, None]
            self.hits = np.vstack([self.hits, fresh])
            self.shadows = np.vstack([self.shadows, *(fresh + k * ray for k in self._steps)])
        return len(new)

    def clear_seen(
        self,
        ranges: np.ndarray,
        angles: np.ndarray,
        pose: tuple[float, float, float],
        *,
        full_circle: bool,
        max_range: float,
    ) -> None:
        """Forget shadow points that a beam of this scan (from ``pose``) saw to be free."""
        sp = self.shadows
        if not len(sp):
            return
        x, y, yaw = pose
        n = len(angles)
        dx, dy = sp[:, 0] - x, sp[:, 1] - y
        r = np.hypot(dx, dy)
        bearing = (np.arctan2(dy, dx) - yaw + math.pi) % (2.0 * math.pi) - math.pi
        idx = np.rint((bearing - angles[0]) / (angles[1] - angles[0])).astype(np.int64)
        if full_circle:
            idx %= n
        inside = (idx >= 0) & (idx < n) & (r < max_range)
        beam = np.where(inside, ranges[np.clip(idx, 0, n - 1)], -np.inf)
        seen_free = inside & (beam > r + 0.05)
        if seen_free.any():
            self.shadows = sp[~seen_free]

    def gap(self, x: float, y: float, radius: float) -> float:
        """Distance from (x, y) to the nearest remembered return, minus ``radius`` (m)."""
        if not len(self.hits):
            return math.inf
        d2 = (self.hits[:, 0] - x) ** 2 + (self.hits[:, 1] - y) ** 2
        return math.sqrt(float(d2.min())) - radius
