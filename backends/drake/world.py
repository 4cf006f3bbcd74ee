"""The facility of one trial as exact 2-D geometry: what the LiDAR plane cuts, what collides.

Boxes become four segments, vertical cylinders circles (``Solid`` convention of
spec/trial.py). ``plane_cut(h)`` keeps only solids whose height range contains ``h``, so an
overhang above the scan plane (clause 6, O4) is invisible to a 2-D scanner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from isoplan.spec.trial import Solid


def box_corners(cx: float, cy: float, theta_deg: float, length: float, width: float) -> np.ndarray:
    """(4, 2) corners of an oriented rectangle, counter-clockwise."""
    c, s = math.cos(math.radians(theta_deg)), math.sin(math.radians(theta_deg))
    hl, hw = length / 2.0, width / 2.0
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.array([cx, cy])


@dataclass(frozen=True)
class PlaneCut:
    """The solids crossing one horizontal plane: segments (S, 4) and circles (C, 3)."""

    segments: np.ndarray
    segment_owner: np.ndarray
    circles: np.ndarray
    circle_owner: np.ndarray

    @property
    def empty(self) -> bool:
        return len(self.segments) == 0 and len(self.circles) == 0


class World:
    """The solids of a trial with their 2-D outlines."""

    def __init__(self, solids: tuple[Solid, ...]) -> None:
        self.solids = solids
        self.ids = tuple(s.id for s in solids)

    def plane_cut(self, height: float, min_reflectivity: float = 0.0) -> PlaneCut:
        """Outlines of the solids that a scan plane at ``height`` m intersects."""
        segs: list[np.ndarray] = []
        seg_own: list[int] = []
        circ: list[tuple[float, float, float]] = []
        circ_own: list[int] = []
        for i, s in enumerate(self.solids):
            if not (s.z_min <= height <= s.z_max) or s.reflectivity < min_reflectivity:
                continue
            if s.kind == "cylinder":
                circ.append((s.x, s.y, s.length / 2.0))
                circ_own.append(i)
            else:
                c = box_corners(s.x, s.y, s.theta_deg, s.length, s.width)
                segs.append(np.hstack([c, np.roll(c, -1, axis=0)]))
                seg_own.extend([i] * 4)
        return PlaneCut(
            segments=np.vstack(segs) if segs else np.zeros((0, 4)),
            segment_owner=np.array(seg_own, dtype=int),
            circles=np.array(circ, dtype=float).reshape(-1, 3),
            circle_owner=np.array(circ_own, dtype=int),
        )

    def extent(self, margin: float = 1.0) -> tuple[float, float, float, float]:
        """Bounds (x_min, y_min, x_max, y_max) of every solid, widened by ``margin``."""
        if not self.solids:
            return (-margin, -margin, margin, margin)
        pts = []
        for s in self.solids:
            r = math.hypot(s.length, s.width) / 2.0
            pts.append((s.x - r, s.y - r))
            pts.append((s.x + r, s.y + r))
        a = np.array(pts)
        return (
            float(a[:, 0].min() - margin),
            float(a[:, 1].min() - margin),
            float(a[:, 0].max() + margin),
            float(a[:, 1].max() + margin),
        )


def points_in_rectangles(
    points: np.ndarray, poses: np.ndarray, half_length: float, half_width: float
) -> np.ndarray:
    """Bool per pose: does any point lie in the robot rectangle at that pose (x, y, yaw rad)?"""
    if len(points) == 0 or len(poses) == 0:
        return np.zeros(len(poses), dtype=bool)
    dx = points[None, :, 0] - poses[:, None, 0]
    dy = points[None, :, 1] - poses[:, None, 1]
    c = np.cos(poses[:, 2])[:, None]
    s = np.sin(poses[:, 2])[:, None]
    lx = c * dx + s * dy
    ly = -s * dx + c * dy
    inside = (np.abs(lx) <= half_length) & (np.abs(ly) <= half_width)
    return inside.any(axis=1)
