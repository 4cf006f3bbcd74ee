"""``isoplan sim-robot``: a simulated robot served over Zenoh exactly as a real one appears.

The robot answers on the lab profile's topics in either key convention: it subscribes to
``geometry_msgs/PoseStamped`` goals (map frame), and publishes ground truth (a motion-capture
``PoseStamped`` at the measurement rate, with measurement noise), ``nav_msgs/Odometry``,
``nav_msgs/OccupancyGrid`` and the condition topics the profile names. Since a simulator
has no operator to place the robot and the obstacles, it declares a queryable on the
emulated operator channel ``isoplan/trial``: the backend's query carries the Trial's JSON,
the server builds that trial's world (robot at P0, objects placed) and replies. Contacts
are reported on ``isoplan/events`` (``std_msgs/String`` JSON ``{"stamp_ns", "kind",
"detail"}``), the emulated observer of the lab.

The robot model is the drake backend's ``LiveRobot`` (``backends/drake/live.py``):
``LiveRobot(plan, trial, seed)`` with ``set_goal(pose, stop)``, ``step(dt) -> LiveState``
and ``occupancy_map()``; any factory with that interface can be given instead.

Faults for rehearsals and tests arrive as JSON on ``isoplan/sim/fault`` (or ``--fault``):
``{"mocap_silence": s}`` stops the ground truth for ``s`` wall-clock seconds,
``{"malformed": "ground_truth"}`` publishes one undecodable payload on that topic,
``{"exit": 3}`` kills the process; ``"on_goal": n`` delays a fault to the n-th goal.
"""

from __future__ import annotations

import json
import math
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from isoplan.backends import rosio
from isoplan.spec.lab_profile import LabProfile
from isoplan.spec.trial import OccupancyGrid, Pose2, Trial

from .action import NAVIGATE_THROUGH_POSES, NAVIGATE_TO_POSE
from .frames import Planar
from .keys import EVENT_CHANNEL, FAULT_CHANNEL, TRIAL_CHANNEL, Attacher, AttachmentStyle, KeyScheme
from .link import LinkSettings, open_session
from .nav_server import Misbehaviour, NavServer


class RobotModel(Protocol):
    """The live-simulation interface sim-robot drives (drake's ``LiveRobot``)."""

    def set_goal(self, pose: Pose2, stop: bool) -> None: ...

    def step(self, dt: float) -> Any: ...

    def occupancy_map(self) -> OccupancyGrid | None: ...


ModelFactory = Callable[[Any, Trial, int], RobotModel]
"""``factory(plan, trial, seed) -> RobotModel``."""


def drake_factory(plan: Any, trial: Trial, seed: int) -> RobotModel:
    """The drake backend's live robot (imported on first use)."""
    from isoplan.backends.drake.live import LiveRobot

    return LiveRobot(plan, trial, seed)


@dataclass
class SimSettings:
    """How the simulated robot runs: clock, measurement system, slow topics."""

    speed_factor: float = 1.0
    """Simulated seconds per wall-clock second."""
    rate_hz: float = 100.0
    """Motion-capture rate (simulated clock)."""
    noise_m: float = 0.0005
    noise_deg: float = 0.05
    odom_every: int = 2
    """Odometry is published every this many measurement steps."""
    map_period: float = 1.0
    """s (simulated) between two map publications; ``inf``: published once per world, as
    Nav2's map_server does (transient local)."""
    conditions: dict[str, float] = field(default_factory=dict)
    """Condition key (``temperature_degC``...) -> value published on the sensor topics."""
    seed: int = 0
    misbehave: Misbehaviour = field(default_factory=Misbehaviour)
    """Nav2 faults (abort every k-th goal, reject goals while busy)."""


def _xyt(pose: Any) -> Pose2:
    x, y, th = (float(v) for v in pose)
    return x, y, th


class SimRobotServer:
    """Serves one simulated robot on a Zenoh session until ``stop()``."""

    def __init__(
        self,
        link: LinkSettings,
        profile: LabProfile,
        *,
        plan: Any = None,
        factory: ModelFactory = drake_factory,
        settings: SimSettings | None = None,
        world: Trial | None = None,
        operator_channel: bool = True,
    ) -> None:
        """``world``: a trial whose world is built at start; ``operator_channel=False`` makes
        the robot ignore ``isoplan/trial`` as a real robot does (the lab places it)."""
        self.link, self.profile, self.plan, self.factory = link, profile, plan, factory
        self.operator_channel = operator_channel
        self.settings = settings or SimSettings()
        self.keys = KeyScheme.from_profile(profile)
        self._style = AttachmentStyle(
            "compact" if profile.attachment == "auto" else profile.attachment
        )
        self.X_MF = Planar.of(profile.map_from_facility)
        self.X_GF = Planar.of(profile.ground_truth_from_facility)
        self._map_odom = (self.X_MF.x, self.X_MF.y, self.X_MF.theta_deg)
        """TF map -> odom: the odometry (an estimate of the pose in F) is in the frame F."""
        self._rng = np.random.default_rng(self.settings.seed)
        self._lock = threading.Lock()
        self._model: RobotModel | None = None
        self._trial: Trial | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._session: Any = None
        self._entities: list[Any] = []
        self._pubs: dict[str, tuple[Any, Attacher]] = {}
        self._mocap_silent_until = 0.0
        self._malformed: set[str] = set()
        self._touching: set[str] = set()
        self._armed: list[dict[str, Any]] = []
        self._last_pose: Pose2 | None = None
        self._model_t0 = 0.0
        self.sim_t = 0.0
        self.epoch_ns = time.time_ns()
        self.goals_received = 0
        self.trials_received = 0
        self.stops_received = 0
        self.maps_published = 0
        self.nav: NavServer | None = None
        if world is not None:
            self._model, self._trial = factory(plan, world, world.seed), world

    # --- session ----------------------------------------------------------------------

    def start(self) -> SimRobotServer:
        """Open the session, declare the entities and start the simulation thread."""
        self._session = open_session(self.link)
        topics = self.profile.topics
        self._publisher("ground_truth", topics.ground_truth, rosio.POSE_STAMPED)
        if topics.odom:
            self._publisher("odom", topics.odom, rosio.ODOMETRY)
            self._publisher("tf", "tf", rosio.TF_MESSAGE)  # map -> odom -> base_link
        if topics.map:
            self._publisher("map", topics.map, rosio.OCCUPANCY_GRID, latched=True)
        for sensor in rosio.CONDITION_TOPICS:
            topic = getattr(topics, sensor.profile_key)
            if topic:
                self._publisher(sensor.condition, topic, sensor.msgtype)
        self._events = self._session.declare_publisher(self.keys.isoplan_key(EVENT_CHANNEL))
        s = self._session
        # as a ROS node: its own type hash in the key (a publisher of another distro's
        # hash is not heard)
        goal_key = self.keys.publish_key(topics.goal, rosio.POSE_STAMPED)
        self._entities += [
            s.declare_subscriber(goal_key, self._on_goal),
            s.declare_subscriber(self.keys.isoplan_key(FAULT_CHANNEL), self._on_fault),
        ]
        if self.operator_channel:
            self._entities.append(
                s.declare_queryable(self.keys.isoplan_key(TRIAL_CHANNEL), self._on_trial)
            )
        if topics.cmd_vel:
            key = self.keys.publish_key(topics.cmd_vel, rosio.TWIST)
            self._entities.append(s.declare_subscriber(key, self._on_cmd_vel))
        actions = self.profile.actions
        names = {NAVIGATE_TO_POSE: actions.navigate_to_pose}
        if actions.navigate_through_poses:
            names[NAVIGATE_THROUGH_POSES] = actions.navigate_through_poses
        self.nav = NavServer(
            s,
            self.keys,
            self.profile.ros_distro,
            names,
            lock=self._lock,
            control=self._control,
            halt=self._halt,
            trial=lambda: self._trial if self._model is not None else None,
            X_MF=self.X_MF,
            misbehave=self.settings.misbehave,
            attachment=self._style.setting,
        )
        self._entities += self._declare_graph(names)
        self._thread = threading.Thread(target=self._loop, name="sim-robot", daemon=True)
        self._thread.start()
        return self

    def _declare_graph(self, actions: dict[str, str]) -> list[Any]:
        """Liveliness tokens of the robot's publishers, subscriptions and navigation actions,
        as rmw_zenoh or zenoh-bridge-ros2dds declare them (``ros_graph.py``; read by
        ``isoplan check``)."""
        from .ros_graph import declare_robot_graph

        topics = self.profile.topics
        named = [(topics.odom, rosio.ODOMETRY), (topics.map, rosio.OCCUPANCY_GRID)]
        named += [(getattr(topics, c.profile_key), c.msgtype) for c in rosio.CONDITION_TOPICS]
        pubs = [(topics.ground_truth, rosio.POSE_STAMPED, False)]
        pubs += [(t, m, m == rosio.OCCUPANCY_GRID) for t, m in named if t]
        pubs += [("tf", rosio.TF_MESSAGE, False)] if topics.odom else []
        subs = [(topics.goal, rosio.POSE_STAMPED)]
        subs += [(topics.cmd_vel, rosio.TWIST)] if topics.cmd_vel else []
        navigators = [(name, kind) for kind, name in actions.items()]
        return declare_robot_graph(self._session, self.keys, pubs, subs, navigators)

    def _publisher(self, name: str, topic: str, msgtype: str, *, latched: bool = False) -> None:
        """``latched``: transient local, as Nav2's map: an advanced publisher whose cache
        keeps the last sample for late subscribers (zenoh-bridge-ros2dds, rmw_zenoh)."""
        import zenoh
        import zenoh.ext

        key = self.keys.publish_key(topic, msgtype)
        block = zenoh.CongestionControl.BLOCK
        if latched:
            pub = zenoh.ext.declare_advanced_publisher(
                self._session,
                key,
                congestion_control=block,
                cache=zenoh.ext.CacheConfig(max_samples=1),
                publisher_detection=True,
            )
        else:
            pub = self._session.declare_publisher(key, congestion_control=block)
        self._pubs[name] = (pub, Attacher(style=self._style))

    def stop(self) -> None:
        """Stop the simulation and close the session (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        if self.nav is not None:
            self.nav.close()
        if self._session is not None:
            self._session.close()
            self._session = None

    def wait(self) -> None:
        """Block until ``stop()`` (or Ctrl-C in the caller)."""
        while not self._stop.wait(0.5):
            pass

    # --- callbacks --------------------------------------------------------------------

    def _on_trial(self, query: Any) -> None:
        """Emulated operator: build the world of the trial in the query and reply."""
        try:
            trial = Trial.from_json(json.loads(query.payload.to_bytes()))
            model = self.factory(self.plan, trial, trial.seed)
        except Exception as exc:
            query.reply_err(f"cannot set up the trial: {type(exc).__name__}: {exc}".encode())
            return
        with self._lock:
            if self.nav is not None:
                self.nav.reset("the world was set up anew")
            self._model, self._trial = model, trial
            self._model_t0 = self.sim_t
            self._touching = set()
            self.trials_received += 1
        query.reply(query.key_expr, f"sim-robot: world of trial {trial.trial_id} ready".encode())

    def _on_goal(self, sample: Any) -> None:
        try:
            msg = rosio.deserialize(sample.payload.to_bytes(), rosio.POSE_STAMPED)
            _, *pose_M = rosio.decode_pose(msg)
        except Exception:
            return  # a robot ignores goals it cannot read
        pose_F = self.X_MF.inverse().apply(tuple(pose_M))
        with self._lock:
            if self._model is None:
                return
            if self.nav is not None:  # bt_navigator: its own NavigateToPose goal
                self.nav.submit(NAVIGATE_TO_POSE, [pose_F], stop=self._stops_at(pose_F))
            else:
                self._control(pose_F, self._stops_at(pose_F))

    def _control(self, pose_F: Pose2, stop: bool) -> bool:
        """Send the model to ``pose_F`` (lock held); counts goals and fires armed faults."""
        if self._model is None:
            return False
        self._model.set_goal(pose_F, stop)
        self.goals_received += 1
        due = [f for f in self._armed if f["on_goal"] == self.goals_received]
        for fault in due:
            self._armed.remove(fault)
            self._apply({k: v for k, v in fault.items() if k != "on_goal"})
        return True

    def _halt(self) -> None:
        """Brake the model to rest where it is (lock held): a cancelled goal, a zero Twist."""
        model = self._model
        halt = getattr(model, "halt", None)
        if halt is not None:
            halt()
        elif model is not None and self._last_pose is not None:
            model.set_goal(self._last_pose, True)

    def _on_cmd_vel(self, sample: Any) -> None:
        try:
            msg = rosio.deserialize(sample.payload.to_bytes(), rosio.TWIST)
        except Exception:
            return
        if msg.linear.x == msg.linear.y == msg.angular.z == 0.0:
            with self._lock:
                self.stops_received += 1
                if self.nav is not None:
                    self.nav.stop_motion()
                else:
                    self._halt()

    def _stops_at(self, pose_F: Pose2) -> bool:
        """Whether the task program stops at this goal (the trial's ``stops``)."""
        trial = self._trial
        if trial is None:
            return True
        for i, goal in enumerate(trial.command_poses):
            if math.hypot(goal[0] - pose_F[0], goal[1] - pose_F[1]) < 1e-3:
                return bool(trial.stops[i]) or i == len(trial.command_poses) - 1
        return True

    def _on_fault(self, sample: Any) -> None:
        try:
            fault = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        if isinstance(fault, dict):
            self.inject(fault)

    def inject(self, fault: dict[str, Any]) -> None:
        """Apply a fault now, or at the ``on_goal``-th goal received (counting from 1).

        ``{"mocap_silence": s}``: no ground truth for ``s`` wall-clock seconds;
        ``{"malformed": "ground_truth"}``: one undecodable sample on that topic;
        ``{"exit": code}``: the process dies at once (a crashed robot);
        ``{"abort_every": k}``: every k-th accepted action goal is aborted;
        ``{"reject_while_busy": true}``: goals are rejected while one is active.
        """
        if "on_goal" in fault:
            armed = dict(fault)
            armed["on_goal"] = int(armed["on_goal"])
            self._armed.append(armed)
            return
        self._apply(fault)

    def _apply(self, fault: dict[str, Any]) -> None:
        misbehave = self.settings.misbehave
        if "abort_every" in fault:
            misbehave.abort_every = int(fault["abort_every"])
        if "reject_while_busy" in fault:
            misbehave.reject_while_busy = bool(fault["reject_while_busy"])
        if "mocap_silence" in fault:
            self._mocap_silent_until = time.monotonic() + float(fault["mocap_silence"])
        if "malformed" in fault:
            self._malformed.add(str(fault["malformed"]))
        if "exit" in fault:
            os._exit(int(fault["exit"]))

    # --- simulation -------------------------------------------------------------------

    def _put(self, name: str, raw: bytes, stamp_ns: int) -> None:
        pub, attacher = self._pubs[name]
        if name in self._malformed:
            self._malformed.discard(name)
            raw = b"\x00\x01\x00\x00\xde\xad"
        attachment = attacher.next(stamp_ns) if self.keys.attached else None
        pub.put(raw, attachment=attachment)

    def _loop(self) -> None:
        s = self.settings
        dt = 1.0 / s.rate_hz
        wall0 = time.monotonic()
        sim0 = self.sim_t
        step = 0
        next_map = 0.0
        mapped: Any = None  # the model whose world the map was last published for
        while not self._stop.is_set():
            with self._lock:
                model = self._model
                state = model.step(dt) if model is not None else None
                if state is not None:
                    self._last_pose = _xyt(state.true_pose)
                    if self.nav is not None:
                        stamp_now = self.epoch_ns + int(round((self.sim_t + dt) * 1e9))
                        self.nav.step(state, stamp_now, self.sim_t + dt, self._pass_radius())
            self.sim_t += dt
            step += 1
            stamp = self.epoch_ns + int(round(self.sim_t * 1e9))
            if state is not None:
                self._publish_state(state, stamp, step)
                if model is not mapped:  # a new world: its map at once
                    mapped, next_map = model, self.sim_t
                if self.sim_t >= next_map and "map" in self._pubs:
                    next_map = self.sim_t + s.map_period
                    self._publish_slow(model, stamp)
            ahead = (self.sim_t - sim0) / s.speed_factor - (time.monotonic() - wall0)
            if ahead > 0:
                time.sleep(ahead)
            else:  # behind: still let the navigators' query callbacks take the lock
                time.sleep(0)
                if ahead < -0.5:  # cannot keep up: re-anchor instead of bursting
                    wall0, sim0 = time.monotonic(), self.sim_t

    def _publish_state(self, state: Any, stamp: int, step: int) -> None:
        """Publish one step: ground truth, odometry, new contacts and refusals.

        A model that measures itself (LiveState ``measurements``: the plan's motion-capture
        rate and noise) is published sample by sample, stamped on the model's clock; any
        other model's true pose gets this server's noise once per step.
        """
        s = self.settings
        samples = getattr(state, "measurements", None)
        if samples is None:
            x, y, th = _xyt(state.true_pose)
            nx, ny = self._rng.normal(0.0, s.noise_m, 2) if s.noise_m > 0 else (0.0, 0.0)
            nth = self._rng.normal(0.0, s.noise_deg) if s.noise_deg > 0 else 0.0
            measured = [(stamp, x + nx, y + ny, th + nth)]
        else:
            measured = [(self._model_stamp(t), x, y, th) for t, x, y, th in samples]
        if time.monotonic() >= self._mocap_silent_until:
            for t_ns, x, y, th in measured:
                gx, gy, gth = self.X_GF.apply((x, y, th))
                raw = rosio.serialize(rosio.pose_stamped(t_ns, gx, gy, gth, "mocap"))
                self._put("ground_truth", raw, t_ns)
        if "odom" in self._pubs:
            odometry = getattr(state, "odometry", None)
            if odometry is None:
                odometry = [(None, *state.estimated_pose)] if step % s.odom_every == 0 else []
            v = float(getattr(state, "linear_velocity", 0.0))
            wz = math.degrees(float(getattr(state, "angular_velocity", 0.0)))
            for t, x, y, th in odometry:
                t_ns = stamp if t is None else self._model_stamp(t)
                raw = rosio.serialize(rosio.odometry(t_ns, x, y, th, vx=v, wz_deg=wz))
                self._put("odom", raw, t_ns)
                self._put("tf", rosio.serialize(rosio.tf_message(t_ns, [("map", "odom", *self._map_odom), ("odom", "base_link", x, y, th)])), t_ns)  # fmt: skip
        touching = {str(c) for c in getattr(state, "contacts", ()) or ()}
        new, self._touching = touching - self._touching, touching
        for contact in sorted(new):
            text = json.dumps({"stamp_ns": stamp, "kind": "contact", "detail": str(contact)})
            self._events.put(rosio.serialize(rosio.string_msg(text)))
        for e in getattr(state, "events", ()) or ():  # events since the previous step
            if e.kind == "aborted_by_robot":  # the robot refused (e.g. a passage too narrow)
                when = self._model_stamp(e.t)
                text = json.dumps({"stamp_ns": when, "kind": e.kind, "detail": e.detail})
                self._events.put(rosio.serialize(rosio.string_msg(text)))

    def _pass_radius(self) -> float:
        trial = self._trial
        fallback = trial.pass_through_radius if trial is not None else 0.1
        return self.profile.pass_through_radius or fallback

    def _model_stamp(self, t: float) -> int:
        """Stamp (ns) of the model's time ``t`` (its clock starts when its world is built)."""
        return self.epoch_ns + int(round((self._model_t0 + float(t)) * 1e9))

    def _publish_slow(self, model: RobotModel, stamp: int) -> None:
        grid = model.occupancy_map()
        if grid is not None:
            grid_M = OccupancyGrid(grid.data, grid.resolution, self.X_MF.apply(grid.origin))
            self._put("map", rosio.serialize(rosio.occupancy_grid(grid_M, stamp)), stamp)
            self.maps_published += 1
        for sensor in rosio.CONDITION_TOPICS:
            value = self.settings.conditions.get(sensor.condition)
            if sensor.condition in self._pubs and value is not None:
                self._put(sensor.condition, rosio.serialize(sensor.message(value, stamp)), stamp)
