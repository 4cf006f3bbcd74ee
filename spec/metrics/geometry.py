"""Vectorised planar geometry behind the clause results (ISO 18646-2 clauses 6–10).

- :func:`distance_to_segments` / :func:`closest_on_segments`: exact distance of many points
  to a set of segments (chunked: per segment a few passes over a cache-sized chunk of
  points, no (N, S) matrix of the whole input), with the nearest segment for the latter;
- :func:`solid_edges`: the boundary segments of facility solids (boxes and cylinders);
- :func:`footprint_gap`: exact gap between the robot's rectangular footprint at many poses
  and one facility solid (0 when they overlap).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from isoplan.spec.errors import MetricError
from isoplan.spec.trial import Solid

CHUNK = 1 << 13
"""Points per chunk of :func:`closest_on_segments`."""
CIRCLE_EDGES = 64
"""Segments of the polygon approximating a cylinder's outline in :func:`solid_edges`."""


@dataclass(frozen=True)
class Closest:
    """Per point: distance to the nearest segment, its index, and the parameter u in [0, 1]."""

    distance: np.ndarray
    segment: np.ndarray
    u: np.ndarray


def _check_segments(points: np.ndarray, a: np.ndarray, b: np.ndarray):
    p = np.asarray(points, dtype=float)
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    if p.ndim != 2 or p.shape[1] < 2:
        raise MetricError(f"points must have shape (N, 2), got {p.shape}")
    if a.shape[0] == 0:
        raise MetricError("no segments to measure against")
    return p, a, b


def _nearest_squared(
    p: np.ndarray, a: np.ndarray, b: np.ndarray, track: bool
) -> tuple[np.ndarray, np.ndarray | None]:
    """Squared distance to the nearest segment per point, and (``track``) its index.

    Each point is a complex number; per segment one complex multiply by the conjugate unit
    direction gives (along, across) in the segment's frame; the excess of ``along`` beyond
    [0, length] and ``across`` give the squared distance. Chunks of :data:`CHUNK` points.
    """
    n, nseg = p.shape[0], a.shape[0]
    best = np.empty(n)
    seg = np.empty(n, dtype=np.intp) if track else None
    z_all = np.empty(n, dtype=complex)
    z_all.real, z_all.imag = p[:, 0], p[:, 1]
    d = (b[:, 0] - a[:, 0]) + 1j * (b[:, 1] - a[:, 1])
    length = np.abs(d)
    turn = np.conj(np.where(length > 0, d / np.where(length > 0, length, 1.0), 1.0))
    offset = (a[:, 0] + 1j * a[:, 1]) * turn
    size = max(1, min(CHUNK // max(1, nseg // 4) if track else CHUNK, n))
    w = np.empty(size, dtype=complex)
    tmp, sq = np.empty(size), np.empty(size)
    block = np.empty((nseg, size)) if track else None
    mask = np.empty(size, dtype=bool)
    for lo in range(0, n, size):
        z = z_all[lo : lo + size]
        k = z.size
        cw, ct = w[:k], tmp[:k]
        for s in range(nseg):
            np.multiply(z, turn[s], out=cw)
            cw -= offset[s]
            along = cw.real
            np.clip(along, 0.0, length[s], out=ct)
            along -= ct  # distance beyond the segment's ends, along it
            d2 = block[s, :k] if block is not None else sq[:k]
            np.multiply(along, along, out=d2)
            across = cw.imag
            np.multiply(across, across, out=ct)
            d2 += ct
            if block is None:
                if s == 0:
                    best[lo : lo + k] = d2
                else:
                    np.minimum(best[lo : lo + k], d2, out=best[lo : lo + k])
        if block is not None and seg is not None:
            bd, bs = best[lo : lo + k], seg[lo : lo + k]
            np.minimum.reduce(block[:, :k], axis=0, out=bd)
            hit = mask[:k]
            for s in range(nseg - 1, -1, -1):  # descending: the lowest index wins a tie
                np.equal(block[s, :k], bd, out=hit)
                np.copyto(bs, s, where=hit)
    return best, seg


def distance_to_segments(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Exact distance from each point (N, 2) to the nearest of the segments a[s] -> b[s]."""
    p, a, b = _check_segments(points, a, b)
    best, _ = _nearest_squared(p, a, b, track=False)
    return np.sqrt(best, out=best)


def closest_on_segments(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> Closest:
    """:func:`distance_to_segments` plus the nearest segment and the parameter on it.

    Ties go to the segment with the lowest index. Degenerate segments (a == b) are points.
    """
    p, a, b = _check_segments(points, a, b)
    best, seg = _nearest_squared(p, a, b, track=True)
    assert seg is not None
    ax, ay = a[:, 0], a[:, 1]
    ux, uy = b[:, 0] - ax, b[:, 1] - ay
    ll = ux * ux + uy * uy
    inv = np.divide(1.0, ll, out=np.zeros_like(ll), where=ll > 0)
    par = ((p[:, 0] - ax[seg]) * ux[seg] + (p[:, 1] - ay[seg]) * uy[seg]) * inv[seg]
    np.clip(par, 0.0, 1.0, out=par)
    return Closest(np.sqrt(best, out=best), seg, par)


def point_segment_distances(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (S,) of one point (2,) to each segment a[s] -> b[s]."""
    q = np.asarray(point, dtype=float)
    u = b - a
    ll = np.einsum("ij,ij->i", u, u)
    t = np.clip(np.einsum("ij,ij->i", q - a, u) / np.where(ll > 0, ll, 1.0), 0.0, 1.0)
    return np.hypot(*(a + t[:, None] * u - q).T)


def box_corners(x: float, y: float, theta_deg: float, length: float, width: float) -> np.ndarray:
    """The four corners (4, 2) of an oriented rectangle, counter-clockwise."""
    c, s = np.cos(np.radians(theta_deg)), np.sin(np.radians(theta_deg))
    hl, hw = length / 2, width / 2
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    return np.column_stack(
        [x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1]]
    )


def solid_edges(solids: Sequence[Solid]) -> tuple[np.ndarray, np.ndarray]:
    """Boundary segments (a, b), each (S, 2), of the solids' 2-D footprints.

    Boxes give their four sides; cylinders a regular :data:`CIRCLE_EDGES`-gon inscribed in
    the circle (the chord error is below 0.13 % of the radius).
    """
    starts: list[np.ndarray] = []
    for solid in solids:
        if solid.kind == "box":
            poly = box_corners(solid.x, solid.y, solid.theta_deg, solid.length, solid.width)
        else:
            ang = np.linspace(0.0, 2 * np.pi, CIRCLE_EDGES, endpoint=False)
            r = solid.length / 2
            poly = np.column_stack([solid.x + r * np.cos(ang), solid.y + r * np.sin(ang)])
        starts.append(np.stack([poly, np.roll(poly, -1, axis=0)], axis=1))
    if not starts:
        return np.empty((0, 2)), np.empty((0, 2))
    seg = np.concatenate(starts)
    return seg[:, 0], seg[:, 1]


def inside_solid(points: np.ndarray, solid: Solid, margin: float = 0.0) -> np.ndarray:
    """True where a point lies inside the solid's footprint shrunk by ``margin``."""
    p = np.asarray(points, dtype=float)
    dx, dy = p[:, 0] - solid.x, p[:, 1] - solid.y
    if solid.kind == "cylinder":
        return np.hypot(dx, dy) < solid.length / 2 - margin
    c, s = np.cos(np.radians(solid.theta_deg)), np.sin(np.radians(solid.theta_deg))
    qx, qy = c * dx + s * dy, -s * dx + c * dy
    return (np.abs(qx) < solid.length / 2 - margin) & (np.abs(qy) < solid.width / 2 - margin)


def _point_box_distance(qx: np.ndarray, qy: np.ndarray, hl: float, hw: float) -> np.ndarray:
    """Distance of points given in a box's own frame to that box (0 inside)."""
    ex = np.maximum(np.abs(qx) - hl, 0.0)
    ey = np.maximum(np.abs(qy) - hw, 0.0)
    return np.hypot(ex, ey)


def footprint_gap(poses: np.ndarray, footprint: tuple[float, float], solid: Solid) -> np.ndarray:
    """Exact gap (m) between the robot footprint at each pose (N, 3) and one solid; 0 on overlap.

    The footprint is the rectangle ``footprint = (length, width)`` centred on the pose and
    aligned with its heading. Cylinders: distance of the centre to the rectangle minus the
    radius. Boxes: separating-axis test for overlap, else the smallest vertex-to-rectangle
    distance in either direction (exact for two convex rectangles).
    """
    p = np.asarray(poses, dtype=float)
    hl, hw = footprint[0] / 2, footprint[1] / 2
    th = np.radians(p[:, 2])
    c, s = np.cos(th), np.sin(th)
    dx, dy = solid.x - p[:, 0], solid.y - p[:, 1]
    if solid.kind == "cylinder":
        qx, qy = c * dx + s * dy, -s * dx + c * dy
        return np.maximum(_point_box_distance(qx, qy, hl, hw) - solid.length / 2, 0.0)
    obj = box_corners(solid.x, solid.y, solid.theta_deg, solid.length, solid.width)
    ohl, ohw = solid.length / 2, solid.width / 2
    # object corners in each robot frame -> distance to the robot rectangle
    ox = obj[None, :, 0] - p[:, 0, None]
    oy = obj[None, :, 1] - p[:, 1, None]
    qx = c[:, None] * ox + s[:, None] * oy
    qy = -s[:, None] * ox + c[:, None] * oy
    d1 = _point_box_distance(qx, qy, hl, hw).min(axis=1)
    # robot corners in the object frame -> distance to the object rectangle
    loc = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    rx = p[:, 0, None] + c[:, None] * loc[:, 0] - s[:, None] * loc[:, 1]
    ry = p[:, 1, None] + s[:, None] * loc[:, 0] + c[:, None] * loc[:, 1]
    oc, os_ = np.cos(np.radians(solid.theta_deg)), np.sin(np.radians(solid.theta_deg))
    rqx = oc * (rx - solid.x) + os_ * (ry - solid.y)
    rqy = -os_ * (rx - solid.x) + oc * (ry - solid.y)
    d2 = _point_box_distance(rqx, rqy, ohl, ohw).min(axis=1)
    # separating axes: the robot's two axes (object corners qx/qy) and the object's (rqx/rqy)
    sep = (
        (qx.min(axis=1) > hl)
        | (qx.max(axis=1) < -hl)
        | (qy.min(axis=1) > hw)
        | (qy.max(axis=1) < -hw)
        | (rqx.min(axis=1) > ohl)
        | (rqx.max(axis=1) < -ohl)
        | (rqy.min(axis=1) > ohw)
        | (rqy.max(axis=1) < -ohw)
    )
    return np.where(sep, np.minimum(d1, d2), 0.0)


def min_gap(
    poses: np.ndarray, footprint: tuple[float, float], solids: Sequence[Solid]
) -> np.ndarray:
    """Per pose, the smallest :func:`footprint_gap` to any of the solids (inf if none)."""
    p = np.asarray(poses, dtype=float)
    out = np.full(p.shape[0], np.inf)
    for solid in solids:
        np.minimum(out, footprint_gap(p, footprint, solid), out=out)
    return out


def polyline_arclength(vertices: np.ndarray) -> np.ndarray:
    """Cumulative arc length at each vertex of a polyline (k, 2), starting at 0."""
    v = np.asarray(vertices, dtype=float)
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(v, axis=0).T))])
