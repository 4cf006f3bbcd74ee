"""The simulated differential-drive robot: plant, sensors, localisation and controller.

One ``RobotCore.tick()`` is one plant step (``plant_rate``); slower tasks (controller,
LiDAR, landmarks, map, measurement system) run on tick counters inside it, so the Drake
diagram needs a single periodic event (event count dominates the cost, see the shared
tech notes). The Drake wrapper (``system.py``) calls ``tick()`` from its discrete update
and feeds SceneGraph contact/clearance results back through ``report_distances``.

Physics (per step): wheel-speed commands -> first-order motor lag whose time constant grows
with total mass -> acceleration limit ``max_accel * m_robot / (m_robot + load)`` -> ground
speed with wheel-radius errors, tyre deflection under load and slip -> exact arc
integration. Sensors: quantised noisy encoders, a biased noisy gyro, the analytic LiDAR.
Localisation (ISO 18646-2 5.3, landmarks as external equipment): wheel-inertial odometry
(encoder distance, gyro heading) in an EKF, corrected by range-bearing observations of the
facility's landmarks when the firmware profile fuses them; odometry only otherwise.
Controller: pure pursuit along the route, a braking profile into stop goals, in-place
alignment to the goal heading and settling (clause 5), pass-through within a radius
(clause 8), an obstacle watch of the path envelope (clauses 6, 7, 9) and replanning.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from isoplan.backends.drake.lidar import Lidar
from isoplan.backends.drake.localisation import TWO_PI, PoseEKF, wrap
from isoplan.backends.drake.noise import NormalStream, streams
from isoplan.backends.drake.obstacles import ObstacleMemory
from isoplan.backends.drake.robot import SimSetup
from isoplan.backends.drake.world import World, points_in_rectangles
from isoplan.spec.trial import Event, Pose2


@dataclass(frozen=True)
class Waypoint:
    """A vertex of the route: position, heading to align to at a stop (rad) and goal index."""

    x: float
    y: float
    yaw: float | None = None
    stop: bool = False
    goal: int | None = None
    radius: float = 0.1


Planner = Callable[[tuple[float, float, float], Waypoint, np.ndarray], "PlanResult"]


@dataclass(frozen=True)
class PlanResult:
    """A planner's answer: a list of (x, y) vertices from start to goal, or a refusal."""

    path: tuple[tuple[float, float], ...] | None
    reason: str = ""


@dataclass
class Behaviour:
    """What the firmware does besides following the route (per clause)."""

    watch: bool = False
    """Watch the path envelope with the LiDAR and stop for anything in it (6, 7, 9)."""
    replan: bool = False
    """After stopping for an obstacle, plan around it (7, 9); else the trial ends (6)."""
    plan_at_start: bool = False
    """Plan the route from the first scan before moving (7, 9)."""
    envelope_margin: float = 0.05
    """m added to each side of the footprint in the obstacle watch."""
    mapping: bool = False
    """Build the occupancy grid from the LiDAR at the estimated pose (10)."""
    max_replans: int = 6


@dataclass
class Recorder:
    """The robot's own records: odometry samples and events (ground truth: take_measurements)."""

    odometry: list[tuple[float, float, float, float]] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)


class RobotCore:
    """The robot model stepped at the plant rate; all randomness from the trial seed."""

    def __init__(
        self,
        setup: SimSetup,
        *,
        start: Pose2,
        footprint: tuple[float, float],
        speed: float,
        load_kg: float,
        seed: int,
        world: World | None = None,
        behaviour: Behaviour | None = None,
        planner: Planner | None = None,
        mapper: object | None = None,
    ) -> None:
        s = setup.settings
        prof = s.robot_profile()
        self.setup = setup
        self.settings = s
        self.profile = prof
        self.behaviour = behaviour or Behaviour()
        self.world = world or World(())
        self.planner = planner
        self.mapper = mapper
        rng = streams(seed, ("hardware", "plant", "lidar", "landmarks", "measure", "placement"))
        self._tick_noise = NormalStream(rng["plant"], 5)
        self._lidar_rng = rng["lidar"]
        self._landmark_noise = NormalStream(rng["landmarks"], 2, chunk=512)
        self._measure_rng = rng["measure"]
        hw = rng["hardware"].standard_normal(2).tolist()
        pl = rng["placement"].standard_normal(3).tolist()

        self.dt = 1.0 / s.plant_rate
        self.length, self.width = float(footprint[0]), float(footprint[1])
        self.speed = float(speed)
        robot = setup.robot
        m_total = robot.mass + max(load_kg, 0.0)
        mass_ratio = m_total / robot.mass
        load_share = load_kg / robot.rated_load if robot.rated_load > 0 else 0.0
        # Hardware: true geometry (fixed errors + per-trial spread, tyre deflection by load).
        r0 = s.wheel_radius
        track0 = s.track if s.track is not None else 0.85 * robot.width
        squash = 1.0 - s.tyre_deflection * load_share
        self.r_left = r0 * (1.0 + s.wheel_radius_error_left + s.wheel_error_spread * hw[0]) * squash
        self.r_right = (
            r0 * (1.0 + s.wheel_radius_error_right + s.wheel_error_spread * hw[1]) * squash
        )
        self.track_true = track0 * (1.0 + s.track_error)
        # Firmware: nominal geometry (with the profile's calibration error).
        self.r_fw = r0 * (1.0 + prof.odometry_scale_error)
        self.track_fw = track0
        self.tau = s.motor_lag * mass_ratio
        self.a_max = s.max_accel / mass_ratio
        self.alpha_max = self.a_max / r0
        self.w_max = math.radians(s.max_angular_speed)
        # Firmware braking assumes the rated load (it does not weigh its payload).
        self.a_brake = (
            prof.brake_fraction * s.max_accel * robot.mass / (robot.mass + robot.rated_load)
        )
        # Emergency stops use the full drive force (again assuming the rated load).
        self.a_stop = s.max_accel * robot.mass / (robot.mass + robot.rated_load)
        self.slip0 = s.slip
        self.slip_k = s.slip_per_accel
        self.slip_sd = s.slip_noise
        self.ticks_per_rad = s.encoder_ticks / TWO_PI
        self.enc_sd = s.encoder_noise
        self.gyro_sd = math.radians(s.gyro_noise)
        self.gyro_bias = math.radians(s.gyro_bias)
        self._lim = self.alpha_max * self.dt
        self._gain = min(1.0, self.dt / self.tau)
        self._m_per_tick = self.r_fw / self.ticks_per_rad
        self._f_speed = self.dt / 0.1

        # True state: placement error around P0 (the operator places the robot).
        x0, y0, th0 = float(start[0]), float(start[1]), math.radians(start[2])
        self.x = x0 + s.placement_error * pl[0]
        self.y = y0 + s.placement_error * pl[1]
        self.th = th0 + math.radians(s.placement_yaw_error) * pl[2]
        self.wl = 0.0
        self.wr = 0.0
        self.v = 0.0
        self.om = 0.0
        self.phi_l = 0.0
        self.phi_r = 0.0
        self.enc_l = 0
        self.enc_r = 0
        # Estimate (EKF): starts where the robot is told it stands (P0).
        self.est = PoseEKF(
            x0,
            y0,
            th0,
            s.placement_error,
            math.radians(s.placement_yaw_error),
            self.gyro_sd * self.dt,
        )
        self.ve = 0.0
        self.ome = 0.0
        self.turning = False
        # Commands.
        self.v_ref = 0.0
        self.w_ref = 0.0
        self.v_cmd = 0.0
        self.w_cmd = 0.0
        self.cmd_l = 0.0
        self.cmd_r = 0.0

        # Rates as tick divisors.
        self.k = 0
        self.t = 0.0
        self.ctrl_div = max(1, round(s.plant_rate / s.controller_rate))
        self.lidar_div = max(1, round(s.plant_rate / s.lidar.rate))
        self.lm_div = max(self.lidar_div, round(s.plant_rate / prof.landmark_rate))
        self.contact_div = max(1, round(s.plant_rate / s.contact_rate))
        self.odom_div = max(1, round(s.plant_rate / 50.0))
        self.gt_period = 1.0 / setup.facility.rate
        self.gt_next = 0.0
        self.gt_sd_xy = setup.facility.position_accuracy / 2.0
        self.gt_sd_th = setup.facility.orientation_accuracy / 2.0

        lid = s.lidar
        self.lidar = Lidar(lid.beams, lid.field_of_view, lid.range, lid.min_range)
        self.cut = self.world.plane_cut(lid.mount_height, lid.min_reflectivity)
        self.landmarks = (
            [(lm.x, lm.y) for lm in setup.facility.landmarks] if prof.landmark_fusion else []
        )
        self.lidar_on = (not self.cut.empty) or bool(self.landmarks) or self.behaviour.mapping
        self.last_scan: np.ndarray | None = None
        self.memory = ObstacleMemory(s.shadow_depth)
        self.obstacle_gap = math.inf

        # Mission.
        self.route: list[Waypoint] = []
        self.anchor = (self.xe, self.ye)
        self.wp = 0
        self.phase = "plan" if self.behaviour.plan_at_start else "idle"
        self.phase_t = 0.0
        self.replans = 0
        self.finished = False
        self.persistent = False
        self.termination = ""
        self.final_goal: Waypoint | None = None
        self._stopped_sent = False
        self.min_clearance = math.inf
        self.contacts: set[str] = set()
        self.detection: dict[str, float] | None = None
        self.settle_time = s.settle_time
        self.rec = Recorder()
        self._truth: list[tuple[float, float, float, float]] = [(0.0, self.x, self.y, self.th)]
        self.gt_n = 1
        self.gt_next = self.gt_period
        self.rec.odometry.append((0.0, self.xe, self.ye, math.degrees(self.the)))

    @property
    def xe(self) -> float:
        """Estimated x (m)."""
        return self.est.x

    @property
    def ye(self) -> float:
        """Estimated y (m)."""
        return self.est.y

    @property
    def the(self) -> float:
        """Estimated heading (rad)."""
        return self.est.th

    # ----------------------------------------------------------------- mission
    def set_route(self, route: list[Waypoint], *, final: Waypoint | None = None) -> None:
        """Follow ``route`` from the current estimated pose (replaces any previous route)."""
        self.route = list(route)
        self.final_goal = final or (route[-1] if route else None)
        self.wp = 0
        self.anchor = (self.xe, self.ye)
        self._stopped_sent = False
        if self.phase not in ("plan",):
            self.phase = "drive" if route else "idle"
            self.phase_t = self.t

    def event(self, kind: str, detail: str = "") -> None:
        self.rec.events.append(Event(t=round(self.t, 6), kind=kind, detail=detail))

    def finish(self, termination: str) -> None:
        """End the trial; a persistent (live) robot goes idle and waits for new goals."""
        if self.persistent:
            self.termination = termination
            self.phase = "idle"
            self.route = []
            self.wp = 0
            self.v_ref = self.w_ref = 0.0
            return
        if not self.finished:
            self.finished = True
            self.termination = termination

    def add_goal(self, goal: Waypoint) -> None:
        """Append a goal to the route (live use); an idle robot starts toward it."""
        if self.planner is not None and self.behaviour.plan_at_start:
            self.final_goal = goal
            self.phase = "plan"
            return
        if self.phase in ("idle", "done") or not self.route:
            self.phase = "drive"
            self.set_route([goal])
        else:
            self.route.append(goal)
            self.final_goal = goal

    # ----------------------------------------------------------------- tick
    def tick(self) -> None:
        """Advance one plant step of ``dt`` seconds."""
        k = self.k
        if k % self.ctrl_div == 0:
            self._control()
        self._plant()
        self.k = k + 1
        self.t = self.k * self.dt
        if self.lidar_on and k % self.lidar_div == 0:
            self._perceive(k % self.lm_div == 0)
        if self.k % self.odom_div == 0:
            self.rec.odometry.append((self.t, self.xe, self.ye, math.degrees(self.the)))

    def contact_due(self) -> bool:
        return self.k % self.contact_div == 0 and bool(self.world.solids)

    def report_distances(self, distances: list[tuple[int, float]]) -> None:
        """SceneGraph results: (solid index, signed distance m) for nearby solids."""
        for i, d in distances:
            if d < self.min_clearance:
                self.min_clearance = d
            if d <= 0.0:
                sid = self.world.ids[i]
                if sid not in self.contacts:
                    self.contacts.add(sid)
                    self.event("contact", sid)
                    # The bumper triggers an emergency stop (at the drive's limits).
                    self._halt("contact")

    # ----------------------------------------------------------------- plant
    def _plant(self) -> None:
        dt = self.dt
        # Motor lag and the mass-dependent acceleration limit.
        lim = self._lim
        gain = self._gain
        dl = (self.cmd_l - self.wl) * gain
        dr = (self.cmd_r - self.wr) * gain
        dl = lim if dl > lim else (-lim if dl < -lim else dl)
        dr = lim if dr > lim else (-lim if dr < -lim else dr)
        wl = self.wl + dl
        wr = self.wr + dr
        self.wl, self.wr = wl, wr
        phi_l = self.phi_l + wl * dt
        phi_r = self.phi_r + wr * dt
        self.phi_l, self.phi_r = phi_l, phi_r
        # Ground contact: true radii, slip growing with acceleration; then the sensors.
        n0, n1, s0, s1, s2 = self._tick_noise.row()
        rl, rr = self.r_left, self.r_right
        k_acc = self.slip_k / dt
        base = 1.0 - self.slip0
        sd = self.slip_sd
        vl = wl * rl * (base - k_acc * abs(dl) * rl - sd * n0)
        vr = wr * rr * (base - k_acc * abs(dr) * rr - sd * n1)
        v = 0.5 * (vl + vr)
        om = (vr - vl) / self.track_true
        x0, y0, th0 = self.x, self.y, self.th
        mid = th0 + 0.5 * om * dt
        x1 = x0 + v * dt * math.cos(mid)
        y1 = y0 + v * dt * math.sin(mid)
        th1 = th0 + om * dt
        self.x, self.y, self.th = x1, y1, th1
        self.v, self.om = v, om
        # Measurement system (clause 5.3): true pose at its own rate, with its noise.
        t0 = self.t
        t1 = t0 + dt
        while self.gt_next <= t1 + 1e-9:
            tg = self.gt_next
            f = (tg - t0) / dt
            self._truth.append((tg, x0 + f * (x1 - x0), y0 + f * (y1 - y0), th0 + f * (th1 - th0)))
            self.gt_n += 1
            self.gt_next = self.gt_n * self.gt_period
        # Encoders (wheel rotation, slip unseen) and gyro -> odometry -> EKF predict.
        tpr = self.ticks_per_rad
        el = math.floor(phi_l * tpr + self.enc_sd * s0)
        er = math.floor(phi_r * tpr + self.enc_sd * s1)
        ds = 0.5 * ((el - self.enc_l) + (er - self.enc_r)) * self._m_per_tick
        self.enc_l, self.enc_r = el, er
        dth = (om + self.gyro_bias + self.gyro_sd * s2) * dt
        self.est.predict(ds, dth)
        # Speed estimates filtered over ~0.1 s (single encoder ticks are 0.1 mm).
        self.ve += self._f_speed * (ds / dt - self.ve)
        self.ome += self._f_speed * (dth / dt - self.ome)

    def take_measurements(self) -> np.ndarray:
        """The measurement system's samples (N, 4) ``t, x, y, theta_deg`` taken since the last
        call: true poses at the plan's rate plus Gaussian noise of sigma = accuracy / 2."""
        raw = np.asarray(self._truth, dtype=float).reshape(-1, 4)
        self._truth.clear()
        if not len(raw):
            return raw
        noise = self._measure_rng.standard_normal((len(raw), 3))
        out = raw.copy()
        out[:, 1:3] += self.gt_sd_xy * noise[:, :2]
        th = (raw[:, 3] + np.pi) % (2.0 * np.pi) - np.pi
        out[:, 3] = np.degrees(th) + self.gt_sd_th * noise[:, 2]
        return out

    # ----------------------------------------------------------------- localisation
    def _landmark_update(self, ranges: np.ndarray) -> None:
        """Range-bearing EKF updates from the nearest visible landmarks (at most 4)."""
        prof = self.profile
        lid = self.settings.lidar
        max_r = lid.range
        half_fov = math.radians(lid.field_of_view / 2.0)
        angles = self.lidar.angles
        n_beams = len(angles)
        a0 = float(angles[0])
        da = float(angles[1] - angles[0])
        seen = []
        for lx, ly in self.landmarks:
            dx, dy = lx - self.x, ly - self.y
            rng = math.hypot(dx, dy)
            if rng > max_r or rng < 0.2:
                continue
            bearing = wrap(math.atan2(dy, dx) - self.th)
            if lid.field_of_view < 360.0 and abs(bearing) > half_fov:
                continue
            beam = round((bearing - a0) / da)
            beam = beam % n_beams if lid.field_of_view >= 360.0 else min(max(beam, 0), n_beams - 1)
            if ranges[beam] < rng - 0.1:
                continue  # occluded
            seen.append((rng, bearing, lx, ly))
        if not seen:
            return
        seen.sort()
        sr = prof.landmark_range_noise
        sb = math.radians(prof.landmark_bearing_noise)
        for rng, bearing, lx, ly in seen[:4]:
            nz = self._landmark_noise.row()
            z_r = rng + prof.landmark_bias + sr * nz[0]
            z_b = bearing + sb * nz[1]
            k = prof.landmark_noise_model
            self.est.update_range_bearing(lx, ly, z_r, z_b, k * sr, k * sb)

    # ----------------------------------------------------------------- perception
    def _perceive(self, landmarks_due: bool) -> None:
        ranges = self.lidar.scan(self.cut, self.x, self.y, self.th)
        if self.settings.lidar.range_noise > 0:
            noise = self._lidar_rng.standard_normal(len(ranges))
            ranges = ranges + self.settings.lidar.range_noise * noise
        self.last_scan = ranges
        if landmarks_due and self.landmarks:
            self._landmark_update(ranges)
        b = self.behaviour
        if b.watch or b.replan or b.plan_at_start or b.mapping:
            pts = self.lidar.points(ranges, self.xe, self.ye, self.the)
            learned = 0
            if b.replan or b.plan_at_start:
                mem = self.memory
                self.obstacle_gap = mem.gap(
                    self.xe, self.ye, 0.5 * math.hypot(self.length, self.width)
                )
                mem.clear_seen(
                    ranges,
                    self.lidar.angles,
                    (self.xe, self.ye, self.the),
                    full_circle=self.settings.lidar.field_of_view >= 360.0,
                    max_range=self.settings.lidar.range,
                )
                learned = mem.remember(pts, self.xe, self.ye)
            if learned and b.replan and self.phase == "drive" and self._route_blocked():
                self._halt("obstacle")  # stop, then replan from rest with what is known
            if b.mapping and self.mapper is not None:
                self.mapper.insert(ranges, self.lidar.angles, self.xe, self.ye, self.the)
            if b.watch and self.phase == "drive" and len(pts):
                self._watch(pts)

    def _route_blocked(self) -> bool:
        """Do the remembered points now block the route ahead (footprint + inflation)?"""
        infl = self.settings.inflation
        ahead = 3.0
        poses = self._route_ahead(ahead)
        kp = self.known_points
        reach = ahead + math.hypot(self.length, self.width) + infl
        kp = kp[(kp[:, 0] - self.xe) ** 2 + (kp[:, 1] - self.ye) ** 2 < reach * reach]
        hit = points_in_rectangles(kp, poses, self.length / 2.0 + infl, self.width / 2.0 + infl)
        return bool(hit[3:].any())

    @property
    def known_points(self) -> np.ndarray:
        """Obstacle points the planner avoids (returns and their shadows)."""
        return self.memory.points

    def _watch(self, pts: np.ndarray) -> None:
        """Stop when a LiDAR return enters the path envelope ahead (clause 6)."""
        v = max(self.ve, 0.0)
        reach = v * v / (2.0 * self.a_stop) + v * (self.ctrl_div + self.lidar_div) * self.dt
        reach += self.settings.safety_distance
        poses = self._route_ahead(reach)
        hl = self.length / 2.0
        near = pts[
            (pts[:, 0] - self.xe) ** 2 + (pts[:, 1] - self.ye) ** 2 < (reach + hl + self.width) ** 2
        ]
        if not len(near):
            return
        hit = points_in_rectangles(
            near, poses, hl, self.width / 2.0 + self.behaviour.envelope_margin
        )
        if hit.any():
            if self.detection is None:
                self.detection = {"t": self.t, "x": self.x, "y": self.y, "speed": self.v}
            self._halt("obstacle")

    def _route_ahead(self, reach: float) -> np.ndarray:
        """Poses (x, y, yaw) every 0.1 m along the route from the robot, ``reach`` m ahead."""
        out = [(self.xe, self.ye, self.the)]
        px, py = self.xe, self.ye
        left = reach + self.length / 2.0
        for i in range(self.wp, len(self.route)):
            w = self.route[i]
            dx, dy = w.x - px, w.y - py
            seg = math.hypot(dx, dy)
            if seg < 1e-9:
                continue
            yaw = math.atan2(dy, dx)
            n = int(min(seg, left) / 0.1) + 1
            for j in range(1, n + 1):
                f = min(j * 0.1, seg, left)
                out.append((px + dx / seg * f, py + dy / seg * f, yaw))
            left -= seg
            px, py = w.x, w.y
            if left <= 0 or w.stop:
                break
        return np.array(out)

    # ----------------------------------------------------------------- control
    def _halt(self, reason: str) -> None:
        self.phase = "halt"
        self.phase_t = self.t
        self.halt_reason = reason
        self.v_ref = self.w_ref = 0.0
        self.v_cmd = self.w_cmd = 0.0
        self._set_wheels(0.0, 0.0)

    def _set_wheels(self, v: float, w: float) -> None:
        half = 0.5 * self.track_fw
        self.cmd_l = (v - w * half) / self.r_fw
        self.cmd_r = (v + w * half) / self.r_fw

    def _control(self) -> None:
        phase = self.phase
        if self.finished:
            self._set_wheels(0.0, 0.0)
            return
        if phase == "plan":
            self._plan()
        elif phase == "drive":
            self._drive()
        elif phase == "align":
            self._align()
        elif phase == "settle":
            self._settle()
        elif phase == "halt":
            self._halted()
        else:
            self.v_ref = self.w_ref = 0.0
        self._shape()

    def _shape(self) -> None:
        tc = self.ctrl_div * self.dt
        dv = self.a_brake * tc
        if self.v_ref >= self.v_cmd:
            self.v_cmd = min(self.v_ref, self.v_cmd + dv)
        else:
            self.v_cmd = max(self.v_ref, self.v_cmd - 2.0 * dv)
        dw = 3.0 * tc
        self.w_cmd = (
            min(self.w_ref, self.w_cmd + dw)
            if self.w_ref >= self.w_cmd
            else max(self.w_ref, self.w_cmd - dw)
        )
        self._set_wheels(self.v_cmd, self.w_cmd)

    def _plan(self) -> None:
        self.v_ref = self.w_ref = 0.0
        if self.k == 0 and self.lidar_on:
            self._perceive(True)
        goal = self.final_goal
        if goal is None or self.planner is None:
            self.phase = "drive"
            return
        result = self.planner((self.xe, self.ye, self.the), goal, self.known_points)
        if result.path is None:
            self.event("aborted_by_robot", result.reason or "no path")
            self.finish("aborted_by_robot")
            return
        if self.replans:
            self.event("replanned", str(self.replans))
        route = [Waypoint(x, y, radius=0.15) for x, y in result.path[1:-1]]
        route.append(goal)
        self.phase = "drive"
        self.set_route(route, final=goal)

    def _halted(self) -> None:
        self.v_ref = self.w_ref = 0.0
        at_rest = abs(self.ve) < 0.003 and abs(self.wl) + abs(self.wr) < 0.05
        if not at_rest:
            self.phase_t = self.t
            return
        if self.t - self.phase_t < 0.5:
            return
        if self.halt_reason == "obstacle" and self.behaviour.replan:
            self.replans += 1
            if self.replans > self.behaviour.max_replans:
                self.event("aborted_by_robot", "too many replans")
                self.finish("aborted_by_robot")
                return
            self.phase = "plan"
            return
        if not self._stopped_sent:
            self._stopped_sent = True
            self.event("stopped", self._current_goal())
        if self.t - self.phase_t >= 1.0:
            self.finish("stopped")

    def _current_goal(self) -> str:
        """Index of the goal being driven to (the final goal while on a planned detour)."""
        w = self.route[self.wp] if self.wp < len(self.route) else None
        if w is not None and w.goal is not None:
            return str(w.goal)
        if self.final_goal is not None and self.final_goal.goal is not None:
            return str(self.final_goal.goal)
        return ""

    def _drive(self) -> None:
        prof = self.profile
        if self.wp >= len(self.route):
            self.phase = "idle"
            return
        w = self.route[self.wp]
        ax, ay = (
            self.anchor if self.wp == 0 else (self.route[self.wp - 1].x, self.route[self.wp - 1].y)
        )
        xe, ye, the = self.xe, self.ye, self.the
        sx, sy = w.x - ax, w.y - ay
        seg = math.hypot(sx, sy)
        ux, uy = (sx / seg, sy / seg) if seg > 1e-9 else (math.cos(the), math.sin(the))
        dxg, dyg = w.x - xe, w.y - ye
        dist = math.hypot(dxg, dyg)
        along = dxg * ux + dyg * uy
        stop = w.stop or self.wp == len(self.route) - 1
        if stop:
            if dist < prof.goal_tolerance_xy or along <= 0.0:
                self.v_ref = self.w_ref = 0.0
                self.v_cmd = 0.0
                self.phase = "align"
                self.phase_t = self.t
                return
        elif dist < w.radius or along <= 0.0:
            if w.goal is not None:
                self.event("goal_reached", str(w.goal))
            self.wp += 1
            self._drive()
            return
        # Remaining distance to the next stop and the corner speed limit.
        rem = dist
        v_lim = self.speed
        if not stop:
            px, py = w.x, w.y
            prev_u = (ux, uy)
            corner_d = max(0.0, dist - w.radius)  # at corner speed when it switches
            for i in range(self.wp + 1, len(self.route)):
                nx = self.route[i]
                lx, ly = nx.x - px, nx.y - py
                ln = math.hypot(lx, ly)
                if ln < 1e-9:
                    continue
                cosang = (prev_u[0] * lx + prev_u[1] * ly) / ln
                if i == self.wp + 1:
                    turn = math.acos(max(-1.0, min(1.0, cosang)))
                    v_corner = self.speed * max(0.2, 1.0 - turn / math.pi * 1.5)
                    v_lim = min(v_lim, math.sqrt(v_corner**2 + 2 * self.a_brake * corner_d))
                rem += ln
                if nx.stop or i == len(self.route) - 1:
                    break
                prev_u = (lx / ln, ly / ln)
                px, py = nx.x, nx.y
        # The firmware anticipates its nominal motor lag when braking into a stop.
        rem_eff = max(0.0, rem - max(self.ve, 0.0) * self.settings.motor_lag)
        if self.obstacle_gap < self.settings.slow_zone:
            v_lim = min(v_lim, self.settings.slow_speed)
        v = min(
            v_lim,
            math.sqrt(2.0 * self.a_brake * rem_eff),
            prof.approach_gain * rem_eff + prof.creep_speed,
        )
        v = max(v, prof.creep_speed)
        # Pure pursuit on the route: look-ahead point beyond the projection onto the segment.
        proj = max(0.0, min(seg, (xe - ax) * ux + (ye - ay) * uy))
        # Look-ahead grows with speed (stable pure pursuit despite the motor lag).
        look = max(prof.lookahead, prof.lookahead_time * max(self.ve, 0.0))
        target_along = proj + look
        if target_along <= seg or stop:
            # Into a stop goal the look-ahead runs on along the segment's line, so the
            # robot arrives parallel to the path instead of turning onto the point.
            lx, ly = ax + ux * target_along, ay + uy * target_along
        else:
            lx, ly = self._point_beyond(target_along - seg)
        alpha = wrap(math.atan2(ly - ye, lx - xe) - the)
        if (
            not self.turning
            and abs(alpha) > math.radians(45.0)
            and dist > prof.goal_tolerance_xy * 3
        ):
            self.turning = True
        if self.turning:
            # Turn in place onto the path first (hysteresis: until within 3 degrees).
            if abs(alpha) < math.radians(3.0) and abs(self.ome) < 0.05:
                self.turning = False
            else:
                self.v_ref = 0.0
                self.w_ref = self._turn_rate(alpha)
                return
        ld = max(math.hypot(lx - xe, ly - ye), 1e-3)
        # Slow down while the heading is still off the path (after a corner).
        v = min(v, max(prof.creep_speed, self.speed * max(0.2, math.cos(alpha))))
        self.v_ref = v
        self.w_ref = max(-self.w_max, min(self.w_max, 2.0 * v * math.sin(alpha) / ld))

    def _point_beyond(self, extra: float) -> tuple[float, float]:
        px, py = self.route[self.wp].x, self.route[self.wp].y
        for i in range(self.wp + 1, len(self.route)):
            n = self.route[i]
            dx, dy = n.x - px, n.y - py
            ln = math.hypot(dx, dy)
            if ln >= extra or n.stop or i == len(self.route) - 1:
                f = min(extra, ln) / ln if ln > 1e-9 else 0.0
                return px + dx * f, py + dy * f
            extra -= ln
            px, py = n.x, n.y
        return px, py

    def _align(self) -> None:
        prof = self.profile
        w = self.route[self.wp]
        self.v_ref = 0.0
        if self.phase_t >= 0.0:
            # Wait for the robot to come to rest before judging the heading.
            if abs(self.ve) > 0.002 or abs(self.wl) + abs(self.wr) > 0.02:
                self.w_ref = 0.0
                return
            self.phase_t = -1.0
        if w.yaw is None:
            self._enter_settle(w)
            return
        err = wrap(w.yaw - self.the)
        if abs(err) < math.radians(prof.goal_tolerance_yaw):
            self.w_ref = 0.0
            if abs(self.ome) < 0.002 and abs(self.wl) + abs(self.wr) < 0.02:
                self._enter_settle(w)
            return
        self.w_ref = self._turn_rate(err)

    def _turn_rate(self, err: float) -> float:
        """In-place turn rate toward a heading error, anticipating the nominal motor lag."""
        cmd = self.profile.heading_gain * (err - self.ome * self.settings.motor_lag)
        floor = math.radians(1.5)
        if abs(cmd) < floor:
            cmd = math.copysign(floor, err)
        return max(-self.w_max, min(self.w_max, cmd))

    def _enter_settle(self, w: Waypoint) -> None:
        self.phase = "settle"
        self.phase_t = self.t
        self._stopped_sent = False
        if w.goal is not None:
            self.event("goal_reached", str(w.goal))

    def _settle(self) -> None:
        self.v_ref = self.w_ref = 0.0
        w = self.route[self.wp]
        if not self._stopped_sent and abs(self.ve) < 0.001 and abs(self.wl) + abs(self.wr) < 0.01:
            self._stopped_sent = True
            if w.goal is not None:
                self.event("stopped", str(w.goal))
        if self.t - self.phase_t < self.settle_time:
            return
        if self.wp >= len(self.route) - 1:
            self.finish("goal_reached")
            return
        self.wp += 1
        self.phase = "drive"
        self.turning = False
