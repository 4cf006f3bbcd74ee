"""SE(2) path planning with OMPL around what the LiDAR saw (ISO 18646-2 clauses 7 and 9).

A planning request: the robot's estimated pose, the goal, the obstacle points perceived so
far. The footprint (plus the inflation margin) must stay clear of every point.

1. Fit check (exact necessary condition, cheap): the inscribed disc of the inflated
   footprint (radius w/2 + inflation) must be able to move from start to goal on a distance
   grid of the points; if not, no orientation of the rectangle fits either and the robot
   refuses at once (clause 9: a passage narrower than w + 2 x inflation).
2. OMPL (RRTConnect by default) on SE2 with a rectangle-vs-points validity checker, then
   ``simplifyMax`` + ``smoothBSpline`` and a dense re-check of the result at
   ``planner_resolution`` (OMPL's own motion checks are at a fraction of the space extent).

Determinism: OMPL seeds every sampler from a process-wide seed sequence. ``ou.RNG.setSeed``
re-seeds that sequence each time it is called, so every request resets it to a fixed seed
and then draws ``seed % 509`` dummy generators: the planner's samplers then depend only on
the trial seed, never on which trials ran before in the process (tested).
"""

from __future__ import annotations

import math

import numpy as np
from isoplan.backends.drake.model import PlanResult, Waypoint
from isoplan.spec.simulator import SimulatorSettings

_OMPL_SEED = 18646
_GRID = 0.02
RELAX_RADIUS = 0.3
"""m around the start within which the inflation margin is not required."""
PLAN_ATTEMPTS = 5
OMPL_CHECK = 0.03
"""m between OMPL's validity checks along motions (the result is re-checked densely)."""
SWEEP_STEP = math.radians(3.0)
"""rad between checked headings when the dense re-check sweeps a turn in place."""
"""OMPL runs per request when a found path fails the differential-drive re-check."""


def _ompl():  # noqa: ANN202 - module handles
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    return ob, og, ou


def reseed_ompl(seed: int) -> None:
    """Put OMPL's seed sequence in a state that depends only on ``seed``."""
    _, _, ou = _ompl()
    ou.RNG.setSeed(_OMPL_SEED)
    for _ in range(int(seed) % 509):
        ou.RNG()


class SE2Planner:
    """Plans collision-free SE(2) paths for a rectangular footprint (length, width)."""

    def __init__(
        self,
        settings: SimulatorSettings,
        *,
        footprint: tuple[float, float],
        bounds: tuple[float, float, float, float],
        seed: int,
        lane: tuple[tuple[float, float], tuple[float, float], float] | None = None,
    ) -> None:
        """``lane`` = (p0, p1, half_width): keep within half_width of the line p0-p1
        (clause 9: the passage walls close the test lane, so the robot cannot go round)."""
        self.settings = settings
        self.hl0, self.hw0 = footprint[0] / 2.0, footprint[1] / 2.0
        self._set_margin(settings.inflation)
        self.start = (math.inf, math.inf, 0.0)
        self.bounds = bounds
        self.seed = int(seed)
        self.calls = 0
        self.virtual = np.zeros((0, 2))
        if lane is not None:
            self.virtual = _lane_points(*lane, bounds)

    def _set_margin(self, margin: float) -> None:
        self.hl = self.hl0 + margin
        self.hw = self.hw0 + margin

    # ------------------------------------------------------------ geometry
    def _prepare(self, points: np.ndarray) -> None:
        from scipy import ndimage

        x0, y0, x1, y1 = self.bounds
        self.cols = int(math.ceil((x1 - x0) / _GRID)) + 1
        self.rows = int(math.ceil((y1 - y0) / _GRID)) + 1
        occ = np.zeros((self.rows, self.cols), dtype=bool)
        self.points = points
        if len(points):
            c = np.clip(((points[:, 0] - x0) / _GRID).astype(int), 0, self.cols - 1)
            r = np.clip(((points[:, 1] - y0) / _GRID).astype(int), 0, self.rows - 1)
            occ[r, c] = True
        self.dist = ndimage.distance_transform_edt(~occ) * _GRID if occ.any() else None

    def _cell(self, x: float, y: float) -> tuple[int, int]:
        x0, y0, _, _ = self.bounds
        c = min(max(int((x - x0) / _GRID), 0), self.cols - 1)
        r = min(max(int((y - y0) / _GRID), 0), self.rows - 1)
        return r, c

    def valid(self, x: float, y: float, yaw: float) -> bool:
        """Is the inflated footprint at (x, y, yaw) free of every perceived point?

        Within ``RELAX_RADIUS`` of the start the bare footprint is enough, so a robot that
        stopped closer than the inflation margin can still plan its way out.
        """
        if self.dist is None:
            return True
        hl, hw = self.hl, self.hw
        if (x - self.start[0]) ** 2 + (y - self.start[1]) ** 2 < RELAX_RADIUS**2:
            hl, hw = self.hl0, self.hw0
        d = self.dist[self._cell(x, y)]
        if d > math.hypot(hl, hw) + _GRID:
            return True
        if d < hw - _GRID:
            return False
        p = self.points
        r = math.hypot(self.hl, self.hw)
        near = p[(np.abs(p[:, 0] - x) <= r) & (np.abs(p[:, 1] - y) <= r)]
        if not len(near):
            return True
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = near[:, 0] - x, near[:, 1] - y
        lx = c * dx + s * dy
        ly = -s * dx + c * dy
        return not bool(((np.abs(lx) <= hl) & (np.abs(ly) <= hw)).any())

    def _fits(self, start: tuple[float, float, float], goal: Waypoint) -> str:
        """'' when the inscribed disc connects start and goal; else the refusal reason."""
        if self.dist is None:
            return ""
        from scipy import ndimage

        free = self.dist > self.hw
        gr = self._cell(goal.x, goal.y)
        if not free[gr]:
            return "goal blocked for footprint + inflation"
        sr = self._cell(start[0], start[1])
        if not free[sr]:
            return ""  # the robot stands closer than the margin: let the planner try
        labels, _ = ndimage.label(free)
        if labels[sr] != labels[gr]:
            return f"no opening fits the footprint width + 2 x inflation ({2 * self.hw:.3f} m)"
        return ""

    def _dense_ok(self, pts: list[tuple[float, float, float]]) -> bool:
        res = self.settings.planner_resolution
        for (x0, y0, a0), (x1, y1, a1) in zip(pts, pts[1:], strict=False):
            da = math.atan2(math.sin(a1 - a0), math.cos(a1 - a0))
            n = max(
                1,
                int(math.ceil(math.hypot(x1 - x0, y1 - y0) / res)),
                int(math.ceil(abs(da) / SWEEP_STEP)),
            )
            for i in range(n + 1):
                f = i / n
                if not self.valid(x0 + f * (x1 - x0), y0 + f * (y1 - y0), a0 + f * da):
                    return False
        return True

    # ------------------------------------------------------------ planning
    def __call__(
        self, start: tuple[float, float, float], goal: Waypoint, points: np.ndarray
    ) -> PlanResult:
        """Plan from ``start`` (x, y, yaw rad) to ``goal`` around ``points`` (K, 2)."""
        self.start = start
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        self._prepare(np.vstack([pts, self.virtual]) if len(self.virtual) else pts)
        s = self.settings
        margins = (
            [s.inflation + s.planner_clearance, s.inflation]
            if s.planner_clearance
            else [s.inflation]
        )
        result = PlanResult(path=None, reason="no margin tried")
        for margin in margins:
            self._set_margin(margin)
            result = self._plan(start, goal)
            if result.path is not None:
                break
        self._set_margin(s.inflation)
        return result

    def _plan(self, start: tuple[float, float, float], goal: Waypoint) -> PlanResult:
        goal_yaw = (
            goal.yaw if goal.yaw is not None else math.atan2(goal.y - start[1], goal.x - start[0])
        )
        straight = [start, (goal.x, goal.y, math.atan2(goal.y - start[1], goal.x - start[0]))]
        if self._dense_ok(straight):
            return PlanResult(path=((start[0], start[1]), (goal.x, goal.y)))
        reason = self._fits(start, goal)
        if reason:
            return PlanResult(path=None, reason=reason)
        return self._ompl(start, (goal.x, goal.y, goal_yaw))

    def _ompl(
        self, start: tuple[float, float, float], goal: tuple[float, float, float]
    ) -> PlanResult:
        result = PlanResult(path=None, reason="planner found no path")
        for _ in range(PLAN_ATTEMPTS):
            result = self._ompl_once(start, goal)
            if result.path is not None or result.reason == "planner found no path":
                break
        return result

    def _ompl_once(
        self, start: tuple[float, float, float], goal: tuple[float, float, float]
    ) -> PlanResult:
        ob, og, _ = _ompl()
        reseed_ompl(self.seed * 7919 + self.calls)
        self.calls += 1
        space = ob.SE2StateSpace()
        b = ob.RealVectorBounds(2)
        x0, y0, x1, y1 = self.bounds
        b.setLow(0, x0)
        b.setLow(1, y0)
        b.setHigh(0, x1)
        b.setHigh(1, y1)
        space.setBounds(b)
        ss = og.SimpleSetup(space)
        ss.setStateValidityChecker(lambda s: self.valid(s.getX(), s.getY(), s.getYaw()))
        si = ss.getSpaceInformation()
        extent = max(x1 - x0, y1 - y0)
        # OMPL's own motion checks every OMPL_CHECK m; the result is re-checked densely.
        si.setStateValidityCheckingResolution(min(0.05, OMPL_CHECK / extent))
        st = space.allocState()
        st.setX(start[0])
        st.setY(start[1])
        st.setYaw(start[2])
        gl = space.allocState()
        gl.setX(goal[0])
        gl.setY(goal[1])
        gl.setYaw(goal[2])
        ss.setStartAndGoalStates(st, gl, 0.05)
        ss.setPlanner(getattr(og, self.settings.planner)(si))
        solved = ss.solve(self.settings.planner_time)
        if not solved or not ss.haveExactSolutionPath():
            return PlanResult(path=None, reason="planner found no path")
        ss.simplifySolution()
        path = ss.getSolutionPath()
        raw = [_xyyaw(path.getState(i)) for i in range(path.getStateCount())]
        smoothed = og.PathSimplifier(si)
        smoothed.smoothBSpline(path)
        smooth = [_xyyaw(path.getState(i)) for i in range(path.getStateCount())]
        for candidate in (smooth, raw, self._shortcut(raw, start[2])):
            if candidate and self._dense_ok(_tangent_poses(candidate, start[2])):
                return PlanResult(path=tuple((x, y) for x, y, _ in candidate))
        return PlanResult(path=None, reason="planned path fails the dense re-check")

    def _shortcut(
        self, path: list[tuple[float, float, float]], yaw0: float
    ) -> list[tuple[float, float, float]] | None:
        """Greedy deterministic shortcut of ``path`` in differential-drive moves (turn in
        place, then straight), from each vertex to the farthest vertex reachable."""
        out = [path[0]]
        yaw, i = yaw0, 0
        while i < len(path) - 1:
            for j in range(len(path) - 1, i, -1):
                (x0, y0, _), (x1, y1, _) = path[i], path[j]
                seg = math.atan2(y1 - y0, x1 - x0)
                if self._dense_ok([(x0, y0, yaw), (x0, y0, seg), (x1, y1, seg)]):
                    out.append(path[j])
                    yaw, i = seg, j
                    break
            else:
                return None
        return out


def _lane_points(
    p0: tuple[float, float],
    p1: tuple[float, float],
    half: float,
    bounds: tuple[float, float, float, float],
) -> np.ndarray:
    """Points every grid cell along both borders of the lane, across the planning bounds."""
    x0, y0, x1, y1 = bounds
    d = np.array(p1, dtype=float) - np.array(p0, dtype=float)
    n = float(np.hypot(*d))
    if n < 1e-9:
        return np.zeros((0, 2))
    u = d / n
    normal = np.array([-u[1], u[0]])
    span = float(np.hypot(x1 - x0, y1 - y0))
    s = np.arange(-span, span, _GRID)
    line = np.array(p0)[None, :] + s[:, None] * u[None, :]
    out = np.vstack([line + half * normal, line - half * normal])
    keep = (out[:, 0] >= x0) & (out[:, 0] <= x1) & (out[:, 1] >= y0) & (out[:, 1] <= y1)
    return out[keep]


def _tangent_poses(
    path: list[tuple[float, float, float]], yaw0: float
) -> list[tuple[float, float, float]]:
    """The poses a differential-drive robot takes along ``path``: heading = segment direction,
    turning in place at every vertex (so the dense check sweeps those turns too)."""
    out = [(path[0][0], path[0][1], yaw0)]
    for (x0, y0, _), (x1, y1, _) in zip(path, path[1:], strict=False):
        if math.hypot(x1 - x0, y1 - y0) < 1e-9:
            continue
        yaw = math.atan2(y1 - y0, x1 - x0)
        out.append((x0, y0, yaw))
        out.append((x1, y1, yaw))
    return out


def _xyyaw(state) -> tuple[float, float, float]:  # noqa: ANN001 - OMPL state
    return (state.getX(), state.getY(), state.getYaw())
