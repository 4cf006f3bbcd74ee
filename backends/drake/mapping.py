"""Occupancy-grid mapping from the 2-D LiDAR at the *estimated* pose (ISO 18646-2 clause 10).

Log-odds grid: every return marks its cell occupied, the cells the beam crossed free; since
the scans are placed at the robot's own pose estimate, localisation drift shows in the map.
``write_map_server`` exports the ROS map_server convention (YAML + binary PGM, row 0 of the
image = the top of the map, ``negate: 0``, thresholds 0.65 / 0.196).
"""

from __future__ import annotations

import math
import os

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


def write_map_server(
    grid: OccupancyGrid, stem: str, *, occupied_thresh: float = 0.65, free_thresh: float = 0.196
) -> tuple[str, str]:
    """Write ``<stem>.pgm`` and ``<stem>.yaml`` (ROS map_server, trinary); returns both paths."""
    os.makedirs(os.path.dirname(stem) or ".", exist_ok=True)
    data = np.asarray(grid.data)
    img = np.full(data.shape, 205, dtype=np.uint8)  # unknown
    occ = data >= 0
    prob = np.where(occ, data, 0) / 100.0
    img[occ & (prob >= occupied_thresh)] = 0
    img[occ & (prob <= free_thresh)] = 254
    img = img[::-1]  # image row 0 is the top (max y)
    pgm = stem + ".pgm"
    with open(pgm, "wb") as fh:
        fh.write(f"P5\n{img.shape[1]} {img.shape[0]}\n255\n".encode("ascii"))
        fh.write(img.tobytes())
    yaml_path = stem + ".yaml"
    ox, oy, oth = grid.origin
    with open(yaml_path, "w", encoding="utf-8") as fh:
        fh.write(
            f"image: {os.path.basename(pgm)}\n"
            f"mode: trinary\n"
            f"resolution: {grid.resolution:.6g}\n"
            f"origin: [{ox:.6g}, {oy:.6g}, {math.radians(oth):.6g}]\n"
            f"negate: 0\n"
            f"occupied_thresh: {occupied_thresh}\n"
            f"free_thresh: {free_thresh}\n"
        )
    return yaml_path, pgm


def read_map_server(yaml_path: str) -> OccupancyGrid:
    """Read a map written by ``write_map_server`` back (for tests and the replay side)."""
    import yaml

    with open(yaml_path, encoding="utf-8") as fh:
        meta = yaml.safe_load(fh)
    pgm = os.path.join(os.path.dirname(yaml_path), meta["image"])
    with open(pgm, "rb") as fh:
        raw = fh.read()
    parts = raw.split(b"\n", 3)
    w, h = (int(v) for v in parts[1].split())
    img = np.frombuffer(parts[3], dtype=np.uint8).reshape(h, w)[::-1]
    data = np.full((h, w), -1, dtype=np.int8)
    data[img == 0] = 100
    data[img == 254] = 0
    ox, oy, oth = meta["origin"]
    return OccupancyGrid(
        data=data, resolution=float(meta["resolution"]), origin=(ox, oy, math.degrees(oth))
    )
