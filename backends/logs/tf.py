"""TF chains: the pose of one frame in another, composed from ``/tf`` and ``/tf_static``.

A bag's ``tf2_msgs/msg/TFMessage`` topics hold the edges of the TF tree (parent ->
child transforms); ``/tf_static`` edges hold for all times. :func:`compose` walks the tree
from ``parent`` down to ``child`` (through their common ancestor, inverting the edges
walked upwards, as ``tf2`` lookups do), evaluates every edge at each sample time and
composes them in 3-D before projecting onto the floor plane (x, y, yaw).

Sample times are the stamps of the chain's most frequently published dynamic edge (for
map -> odom -> base_link, the odometry's odom -> base_link); the other dynamic edges are
interpolated there as ``tf2`` does (translation linearly, rotation by slerp), and a sample
time outside an edge's recorded span is dropped (``tf2`` refuses to extrapolate), with a note.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from isoplan.backends.logs.cdr_poses import TF_MESSAGE
from isoplan.backends.logs.clean import poses_from_quaternions
from isoplan.backends.logs.model import Track
from isoplan.spec.errors import BackendProtocolError, BackendUnavailable

__all__ = ["TF_MESSAGE", "Edge", "TfTree", "compose"]


@dataclass
class Edge:
    """One parent -> child transform over time: stamps (n,), translations (n, 3),
    quaternions (n, 4) ``x, y, z, w`` as recorded (normalised where used); ``static`` edges
    have one sample."""

    parent: str
    child: str
    t_ns: np.ndarray
    xyz: np.ndarray
    q: np.ndarray
    static: bool

    @functools.cached_property
    def yaw(self) -> np.ndarray:
        """Rotation about z of each sample (rad), for a planar chain (quaternion x, y ~ 0)."""
        return 2.0 * np.arctan2(self.q[:, 2], self.q[:, 3])

    @functools.cached_property
    def unit_q(self) -> np.ndarray:
        """The quaternions normalised."""
        return self.q / np.linalg.norm(self.q, axis=1, keepdims=True)


@dataclass
class TfTree:
    """The edges of a bag's TF tree, collected message by message or in bulk."""

    source: str
    _parts: dict[tuple[str, str, bool], list[tuple[np.ndarray, np.ndarray]]] = field(
        default_factory=dict
    )

    def add(self, parent: str, child: str, static: bool, t_ns: np.ndarray, values: np.ndarray) -> None:  # fmt: skip
        """Samples of one edge: ``values`` (n, 7) tx, ty, tz, qx, qy, qz, qw."""
        key = (parent.lstrip("/"), child.lstrip("/"), static)
        self._parts.setdefault(key, []).append((np.asarray(t_ns, np.int64), np.asarray(values, float)))  # fmt: skip

    def edges(self) -> dict[str, Edge]:
        """Child frame -> its edge (a TF tree gives every frame one parent)."""
        out: dict[str, Edge] = {}
        for (parent, child, static), parts in self._parts.items():
            t = np.concatenate([p[0] for p in parts])
            v = np.concatenate([p[1] for p in parts])
            d = np.diff(t)
            if not (d > 0).all():
                if (d < 0).any():
                    order = np.argsort(t, kind="stable")
                    t, v = t[order], v[order]
                keep = np.concatenate(([True], np.diff(t) > 0))
                t, v = t[keep], v[keep]
            if static:  # the latest static transform wins, as for a latched topic
                t, v = t[-1:], v[-1:]
            edge = Edge(parent, child, t, v[:, :3], v[:, 3:7], static)
            if child in out and out[child].parent != parent:
                raise BackendProtocolError(
                    f"{self.source}: frame {child} has two parents in the TF tree, "
                    f"{out[child].parent} and {parent}"
                )
            if child not in out or (out[child].static and not static):
                out[child] = edge
        return out


def compose(tree: TfTree, parent: str, child: str, notes: list[str]) -> Track:
    """The planar track of ``child`` in ``parent`` (see the module docstring)."""
    parent, child = parent.lstrip("/"), child.lstrip("/")
    edges = tree.edges()
    frames = sorted({e.child for e in edges.values()} | {e.parent for e in edges.values()})
    for frame in (parent, child):
        if frame not in frames:
            raise BackendUnavailable(
                f"{tree.source}: frame {frame!r} is not in the TF tree; frames: "
                f"{', '.join(frames) or 'none'}. Set pose_source.tf in the lab profile."
            )
    up_child, up_parent = _to_root(edges, child), _to_root(edges, parent)
    ancestors_child = [child, *(e.parent for e in up_child)]
    ancestors_parent = [parent, *(e.parent for e in up_parent)]
    common = next((f for f in ancestors_child if f in ancestors_parent), None)
    if common is None:
        raise BackendUnavailable(
            f"{tree.source}: frames {parent} and {child} are in separate TF trees "
            f"({' -> '.join(reversed(ancestors_parent))} and {' -> '.join(reversed(ancestors_child))})"  # fmt: skip
        )
    down = list(reversed(up_child[: ancestors_child.index(common)]))  # common -> child
    up = list(reversed(up_parent[: ancestors_parent.index(common)]))  # common -> parent
    chain = down + up
    dynamic = [e for e in chain if not e.static]
    if not dynamic:
        raise BackendUnavailable(
            f"{tree.source}: the TF chain {parent} -> {child} is static: no trajectory"
        )
    clock = max(dynamic, key=lambda e: e.t_ns.size)
    t = clock.t_ns  # sorted, without duplicates (TfTree.edges)
    first, stop = 0, t.size  # inside every dynamic edge's span: one range of the sorted t
    for e in dynamic:
        first = max(first, int(np.searchsorted(t, e.t_ns[0], side="left")))
        stop = min(stop, int(np.searchsorted(t, e.t_ns[-1], side="right")))
    stop = max(stop, first)
    if stop - first < t.size:
        notes.append(
            f"TF {parent} -> {child}: dropped {t.size - (stop - first)} of {t.size} sample times "
            f"outside the recorded span of an edge (no extrapolation, as in tf2)"
        )
    t = t[first:stop]
    planar = all(np.abs(e.q[:, :2]).max() < PLANAR_EPS for e in chain)

    def block(a: int, b: int) -> np.ndarray:
        if planar:
            return _planar_chain(down, up, t[a:b], clock, slice(first + a, first + b))
        xyz_c, q_c = _along(down, t[a:b])
        xyz_p, q_p = _along(up, t[a:b])
        inv_q = q_p * np.array([-1.0, -1.0, -1.0, 1.0])
        xyz = _rotate(inv_q, xyz_c - xyz_p)
        q = _qmul(inv_q, q_c)
        return poses_from_quaternions(xyz[:, 0], xyz[:, 1], q[:, 0], q[:, 1], q[:, 2], q[:, 3])

    poses = _blocks(block, t.size)
    path = [*ancestors_parent[: ancestors_parent.index(common) + 1], *ancestors_child[: ancestors_child.index(common)][::-1]]  # fmt: skip
    return Track(t, poses, parent, frames=tuple(path))


BLOCK = 1 << 16
"""Sample times composed together: every edge is evaluated and the chain composed block by
block (elementwise, so the result does not depend on the blocks), the temporaries staying
in the processor's caches, the blocks shared between threads (numpy releases the GIL)."""


def _blocks(rows_of: Callable[[int, int], np.ndarray], n: int) -> np.ndarray:
    """(n, 3) rows, ``rows_of(a, b)`` giving rows a..b, computed in blocks of ``BLOCK``."""
    out = np.empty((n, 3))
    bounds = [(a, min(a + BLOCK, n)) for a in range(0, n, BLOCK)]

    def fill(ab: tuple[int, int]) -> None:
        out[ab[0] : ab[1]] = rows_of(*ab)

    if len(bounds) < 2:
        for ab in bounds:
            fill(ab)
        return out
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(min(len(bounds), os.cpu_count() or 1, 4), thread_name_prefix="isoplan-tf") as pool:  # fmt: skip
        list(pool.map(fill, bounds))
    return out


PLANAR_EPS = 1e-12
"""Quaternion x, y below this on every edge: the chain turns about z only (a ground robot's
map, odom and base frames) and is composed in the plane, exactly and much faster."""


def _planar_chain(down: list[Edge], up: list[Edge], t: np.ndarray, clock: Edge, own: slice) -> np.ndarray:  # fmt: skip
    """(n, 3) x, y, theta_deg of the chain (``up`` walked backwards), in the plane; the
    ``clock`` edge is taken at its own samples ``own`` (the range of its stamps ``t``)."""

    def along(chain: list[Edge]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        zero = np.zeros(t.size)
        x, y, th = zero, zero, zero
        for k, e in enumerate(chain):
            ex, ey, eth = _planar_at(e, t, own if e is clock else None)
            if k == 0:
                x, y, th = ex, ey, eth
            elif e.static and not e.xyz[0, :2].any():  # a pure height or turn offset
                th = th + eth
            else:
                c, s = np.cos(th), np.sin(th)
                x, y, th = x + c * ex - s * ey, y + s * ex + c * ey, th + eth
        return np.broadcast_to(x, t.shape), np.broadcast_to(y, t.shape), np.broadcast_to(th, t.shape)  # fmt: skip

    xc, yc, thc = along(down)
    if not up:  # parent is an ancestor of child: nothing to invert
        theta = np.degrees((thc + np.pi) % (2 * np.pi) - np.pi)
        return np.column_stack([xc, yc, theta])
    xp, yp, thp = along(up)
    c, s = np.cos(thp), np.sin(thp)
    dx, dy = xc - xp, yc - yp
    theta = np.degrees((thc - thp + np.pi) % (2 * np.pi) - np.pi)
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy, theta])


def _planar_at(e: Edge, t: np.ndarray, own: slice | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Edge ``e`` at times ``t`` in the plane: x, y linear, yaw along the shorter arc (what
    slerp does for rotations about z); at its own samples ``own`` when given."""
    if e.static or e.t_ns.size == 1:
        n = t.size
        return np.full(n, e.xyz[0, 0]), np.full(n, e.xyz[0, 1]), np.full(n, e.yaw[0])
    if own is not None:
        return e.xyz[own, 0], e.xyz[own, 1], e.yaw[own]
    hi = np.clip(np.searchsorted(e.t_ns, t, side="left"), 1, e.t_ns.size - 1)
    lo = hi - 1
    f = np.clip((t - e.t_ns[lo]) / (e.t_ns[hi] - e.t_ns[lo]).astype(float), 0.0, 1.0)
    yaw = e.yaw
    turn = (yaw[hi] - yaw[lo] + np.pi) % (2 * np.pi) - np.pi
    x = e.xyz[lo, 0] + f * (e.xyz[hi, 0] - e.xyz[lo, 0])
    y = e.xyz[lo, 1] + f * (e.xyz[hi, 1] - e.xyz[lo, 1])
    return x, y, yaw[lo] + f * turn


def _to_root(edges: dict[str, Edge], frame: str) -> list[Edge]:
    """Edges from ``frame`` up to its tree's root (frame's own edge first)."""
    out: list[Edge] = []
    seen = {frame}
    while frame in edges:
        e = edges[frame]
        out.append(e)
        frame = e.parent
        if frame in seen:
            raise BackendProtocolError(f"TF tree has a cycle through {frame}")
        seen.add(frame)
    return out


def _along(chain: list[Edge], t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Composition of ``chain`` (outermost first) at times ``t``: translations, quaternions."""
    xyz = np.zeros((t.size, 3))
    q = np.tile([0.0, 0.0, 0.0, 1.0], (t.size, 1))
    for e in chain:
        e_xyz, e_q = _at(e, t)
        xyz = xyz + _rotate(q, e_xyz)
        q = _qmul(q, e_q)
    return xyz, q


def _at(e: Edge, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Edge ``e`` at times ``t`` (inside its span): linear translation, slerp rotation."""
    q = e.unit_q
    if e.static or e.t_ns.size == 1:
        return np.broadcast_to(e.xyz[0], (t.size, 3)), np.broadcast_to(q[0], (t.size, 4))
    hi = np.clip(np.searchsorted(e.t_ns, t, side="left"), 1, e.t_ns.size - 1)
    lo = hi - 1
    span = (e.t_ns[hi] - e.t_ns[lo]).astype(float)
    f = np.clip((t - e.t_ns[lo]) / span, 0.0, 1.0)
    xyz = e.xyz[lo] + f[:, None] * (e.xyz[hi] - e.xyz[lo])
    return xyz, _slerp(q[lo], q[hi], f)


def _slerp(q0: np.ndarray, q1: np.ndarray, f: np.ndarray) -> np.ndarray:
    dot = np.sum(q0 * q1, axis=1)
    q1 = np.where((dot < 0)[:, None], -q1, q1)
    dot = np.abs(dot)
    angle = np.arccos(np.clip(dot, -1.0, 1.0))
    small = angle < 1e-9
    s = np.sin(np.where(small, 1.0, angle))
    w0 = np.where(small, 1.0 - f, np.sin((1.0 - f) * angle) / s)
    w1 = np.where(small, f, np.sin(f * angle) / s)
    q = w0[:, None] * q0 + w1[:, None] * q1
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ax, ay, az, aw = a.T
    bx, by, bz, bw = b.T
    return np.column_stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors ``v`` (n, 3) rotated by unit quaternions ``q`` (n, 4)."""
    u, w = q[:, :3], q[:, 3:4]
    c = np.cross(u, v)
    return v + 2.0 * w * c + 2.0 * np.cross(u, c)
