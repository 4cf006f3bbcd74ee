"""The ``zenoh`` backend: runs ISO 18646-2 trials on a real ROS 2 robot reached over Zenoh.

Per trial (docs/zenoh.md):

1. The trial's JSON is offered as a query on the emulated operator channel
   (``isoplan/trial``); ``isoplan sim-robot`` sets up its world and answers, a real robot
   has no such queryable and the query ends at once.
2. The link is checked: ground truth (and odometry, when the lab has it) must be flowing.
   A silent robot is waited for ``timeouts.reconnect`` s (Zenoh reconnects by itself),
   then the run pauses for the operator; still silent -> ``TrialAborted``.
3. Start check (clauses 5-10, "place the robot at P0"): the ground truth must show the robot
   within ``start_tolerance`` of P0; otherwise it is driven back with a goal
   (``return: drive``) or the operator is asked to place it (``return: operator``).
4. One ``geometry_msgs/PoseStamped`` goal per command pose, in the map frame: the next goal
   is sent once the robot has been at standstill within ``goal_tolerance`` for
   ``standstill_time + averaging_time`` (stop goals, clause 5), or once it enters
   ``pass_through_radius`` (continuous paths, clause 8).
5. The trial ends when the last goal is reached (``goal_reached``), the robot stands still
   away from the goal for ``timeouts.stall`` s in an obstacle-detection trial (``stopped``,
   clause 6), or the time limit or the goal timeout passes (``time_limit``).

Faults: two consecutive ground-truth capture stamps further apart than
``timeouts.ground_truth_gap`` (a gap in the measurement, judged on the robot's clock as the
replay backend does, so a busy host delaying delivery is no gap), or nothing received on
ground truth or odometry for ``timeouts.robot_silence`` wall-clock s (a dead link or
robot) -> ``TrialAborted`` with the reason and
the partial record attached as ``exc.record``; an undecodable payload ->
``BackendProtocolError`` naming topic and key. The trial clock is the ground truth's capture
stamp, so a simulated robot running faster than real time is measured in its own time.
"""

from __future__ import annotations

import contextlib
import math
import time
from typing import Any, ClassVar

import numpy as np
from isoplan.backends import rosio
from isoplan.backends.base import Backend, BackendOptions, Capability
from isoplan.backends.lab import resolve_profile
from isoplan.spec.errors import TrialAborted
from isoplan.spec.trial import Event, OccupancyGrid, Pose2, Trial, TrialRecord

from .action import (
    CANCELED,
    NAVIGATE_THROUGH_POSES,
    NAVIGATE_TO_POSE,
    SUCCEEDED,
)
from .frames import Planar
from .keys import EVENT_CHANNEL, TRIAL_CHANNEL, Attacher, AttachmentStyle, KeyScheme
from .link import LinkSettings, open_session
from .nav_client import GoalHandle, NavClient
from .operator import Operator, offer_trial
from .streams import EventStream, LatestStream, PoseStream, declare_subscriber

POLL = 0.01
"""s between two checks of the trial loop (wall clock)."""
STALL_CLAUSES = frozenset({"obstacle_detection"})
"""Clauses whose trial ends ``stopped`` once the robot rests away from its goal for
``timeouts.stall`` (clause 6: stopping is the reaction measured). Elsewhere a resting robot
may be replanning (clauses 7, 9; Nav2 recoveries) and is waited for until the goal timeout
or the time limit."""
HEAVY_EVERY = 0.05
"""s (wall clock) between two standstill evaluations of the trial loop."""
GOAL_MATCH_WAIT = 3.0
"""s to wait for the robot's goal subscriber before a goal is published."""
PROMPT_MARGIN = 2.0
"""s before the wall-clock deadline at which a silent robot is reported to the operator."""
MAP_WAIT = 10.0
"""s (wall clock) to wait after a mapping trial for a map newer than the robot's arrival."""
ARRIVAL_MARGIN = 0.1
"""s of trial clock recorded beyond standstill + averaging time, so the average is complete."""
RESULT_GRACE = 0.8
"""s (wall clock) to wait, after a terminal status, for the result with the robot's error
(the outcome is recorded within 1 s of the robot's status; on loopback the result follows
within milliseconds, benchmarks/zenoh_link.py)."""


def duration_of(ground_truth: np.ndarray) -> float:
    """Trial clock (s) of the last ground-truth sample (0 without any)."""
    return float(ground_truth[-1, 0]) if ground_truth.shape[0] else 0.0


def _warm_up() -> None:
    """Build rosbags' decoders and import the standstill detector before the first trial,
    so that the first samples are not queued behind one-off work (1 kHz motion capture)."""
    from isoplan.spec.standstill import standstill_intervals

    for msg in (
        rosio.pose_stamped(1, 0.0, 0.0, 0.0, "map"),
        rosio.odometry(1, 0.0, 0.0, 0.0),
        rosio.string_msg("{}"),
        *(sensor.message(1.0, 1) for sensor in rosio.CONDITION_TOPICS),
    ):
        rosio.deserialize(rosio.serialize(msg), msg.__msgtype__)
    t = np.linspace(0.0, 1.0, 11)
    standstill_intervals(np.column_stack([t, t * 0, t * 0, t * 0]), 0.01, 0.5)


class ZenohBackend(Backend):
    """A ROS 2 robot behind zenoh-bridge-ros2dds or rmw_zenoh, measured by motion capture."""

    name: ClassVar[str] = "zenoh"
    version: ClassVar[str] = "1.0"
    capabilities: ClassVar[frozenset[Capability]] = frozenset(
        {
            Capability.POSE,
            Capability.OBSTACLE_DETECTION,
            Capability.OBSTACLE_AVOIDANCE,
            Capability.PATH_DEVIATION,
            Capability.NARROW_PASSAGE,
            Capability.MAPPING,
            Capability.GROUND_TRUTH,
            Capability.ODOMETRY,
            Capability.MAP,
            Capability.CONDITIONS,
            Capability.CONTACT,
        }
    )
    parallel: ClassVar[bool] = False
    operator: ClassVar[bool] = True

    def __init__(self, options: BackendOptions) -> None:
        super().__init__(options)
        self.profile = resolve_profile(options)
        self.link = LinkSettings.from_settings(options.settings)
        self.keys = KeyScheme.from_profile(self.profile)
        self.X_MF = Planar.of(self.profile.map_from_facility)
        self.X_FG = Planar.of(self.profile.ground_truth_from_facility).inverse()
        self._operator = Operator(options.settings, options.operator)
        self._session: Any = None
        self._entities: list[Any] = []
        self._goal_pub: Any = None
        self.attachment = AttachmentStyle(self.profile.attachment)
        self._goal_attacher = Attacher(style=self.attachment)
        self._stop_pub: Any = None
        self.nav: dict[str, NavClient] = {}
        """Action clients by action type (``goal: action``)."""
        self.graph_tokens: list[str] = []
        self.watch: NavClient | None = None
        """``goal: topic``: the navigator's status, read for the robot's own goals."""
        self.ground_truth: PoseStream | None = None
        self.odom: PoseStream | None = None
        self.map: LatestStream | None = None
        self.sensors: dict[str, LatestStream] = {}
        self.observer: EventStream | None = None
        self._prepared: _TrialRun | None = None

    @classmethod
    def preflight(cls, options: BackendOptions, trials: Any, *, window: float | None = None) -> Any:
        """The pre-flight check of the robot for ``trials`` (``isoplan check``, and ``run``
        before its first trial): ``backends/zenoh/preflight.py``."""
        from isoplan.spec.errors import UsageError

        from .preflight import WINDOW, Needs, check_robot

        trials = list(trials)
        given = options.settings.get("check_window", WINDOW)
        try:
            window = window or float(given)
        except ValueError:
            raise UsageError(f"-o check_window expects seconds, got {given!r}") from None
        if not 0 < window < math.inf:
            raise UsageError(f"-o check_window expects a positive number of seconds, got {given!r}")
        return check_robot(
            LinkSettings.from_settings(options.settings),
            resolve_profile(options),
            needs=Needs.of(options.plan, trials),
            window=window,
            offer=trials[0] if trials else None,
        )

    # --- lifecycle --------------------------------------------------------------------

    def open(self) -> None:
        """Open the session and declare the goal publisher and the subscribers."""
        if self._session is not None:
            return
        self._session = open_session(self.link)
        topics = self.profile.topics
        attached = self.keys.attached
        self.ground_truth = self._subscribe(
            PoseStream(topics.ground_truth, "", rosio.POSE_STAMPED, attached)
        )
        if topics.odom:
            self.odom = self._subscribe(PoseStream(topics.odom, "", rosio.ODOMETRY, attached))
        if topics.map:
            self.map = self._subscribe(
                LatestStream(topics.map, "", rosio.OCCUPANCY_GRID, attached, rosio.decode_grid),
                latched=True,
            )
        for sensor in rosio.CONDITION_TOPICS:
            topic = getattr(topics, sensor.profile_key)
            if topic:
                self.sensors[sensor.condition] = self._subscribe(
                    LatestStream(topic, "", sensor.msgtype, attached, sensor.value)
                )
        key = self.keys.isoplan_key(EVENT_CHANNEL)
        self.observer = EventStream(EVENT_CHANNEL, key)
        self._entities.append(self._session.declare_subscriber(key, self.observer))
        if self.profile.goal == "topic":
            self._goal_pub = self._session.declare_publisher(
                self.keys.publish_key(topics.goal, rosio.POSE_STAMPED)
            )
            # bt_navigator turns a goal_pose into its own NavigateToPose goal: its status
            # (when the robot has the action) still tells an abort
            self.watch = NavClient(
                self._session,
                self.keys,
                self.profile.actions.navigate_to_pose,
                NAVIGATE_TO_POSE,
                self.profile.ros_distro,
                self.attachment,
            )
        else:
            actions = self.profile.actions
            names = {NAVIGATE_TO_POSE: actions.navigate_to_pose}
            if actions.navigate_through_poses:
                names[NAVIGATE_THROUGH_POSES] = actions.navigate_through_poses
            self.nav = {
                kind: NavClient(
                    self._session, self.keys, name, kind, self.profile.ros_distro, self.attachment
                )  # fmt: skip
                for kind, name in names.items()
            }
        if topics.cmd_vel:
            self._stop_pub = self._session.declare_publisher(
                self.keys.publish_key(topics.cmd_vel, rosio.TWIST)
            )
        if self.keys.attached:
            self._declare_graph()
        _warm_up()

    def _declare_graph(self) -> None:
        """rmw_zenoh: liveliness tokens for isoplan's node and every entity it declared, so
        that it appears in ``ros2 node list`` / ``ros2 topic info`` and robot code that
        publishes only to subscribers sends (``backends/zenoh/graph.py``)."""
        from .graph import Entity, action_entities, tokens

        topics = self.profile.topics
        entities = [Entity("MS", topics.ground_truth, rosio.POSE_STAMPED)]
        if self.odom is not None:
            entities.append(Entity("MS", self.odom.topic, rosio.ODOMETRY))
        if self.map is not None:
            entities.append(Entity("MS", self.map.topic, rosio.OCCUPANCY_GRID, latched=True))
        entities += [Entity("MS", s.topic, s.msgtype) for s in self.sensors.values()]
        for kind, client in self.nav.items():
            entities += action_entities(client.action, kind, server=False)
        if self._goal_pub is not None:
            entities.append(Entity("MP", topics.goal, rosio.POSE_STAMPED))
        if self._stop_pub is not None:
            entities.append(Entity("MP", topics.cmd_vel, rosio.TWIST))
        zid = str(self._session.info.zid())
        liveliness = self._session.liveliness()
        self.graph_tokens = tokens(self.keys, zid, entities)
        self._entities += [liveliness.declare_token(key) for key in self.graph_tokens]

    def _subscribe(self, stream: Any, *, latched: bool = False) -> Any:
        """Subscribe ``stream``; ``latched``: a transient-local topic (Nav2's ``map``), whose
        last sample, published once, lives in the bridge's or rmw_zenoh's publication
        cache: a zenoh-ext advanced subscriber with history fetches it, also from
        publishers that appear later."""
        stream.key = self.keys.subscribe_key(stream.topic, stream.msgtype)
        stream.style = self.attachment
        self._entities.append(
            declare_subscriber(self._session, stream.key, stream, latched=latched)
        )
        return stream

    def close(self) -> None:
        """Undeclare everything and close the session (idempotent)."""
        for entity in self._entities:
            with contextlib.suppress(Exception):  # already gone with the session
                entity.undeclare()
        self._entities.clear()
        for client in [*self.nav.values(), *([self.watch] if self.watch else [])]:
            client.close()
        self.nav, self.watch = {}, None
        for pub in (self._goal_pub, self._stop_pub):
            if pub is not None:
                with contextlib.suppress(Exception):
                    pub.undeclare()
        self._goal_pub = self._stop_pub = None
        if self._session is not None:
            self._session.close()
            self._session = None

    # --- wire -------------------------------------------------------------------------

    def _send_goal(self, poses_F: list[Pose2]) -> GoalHandle | None:
        """Send the robot to ``poses_F`` (given in F) in its map frame (``map_from_facility``).

        ``goal: action``: one NavigateToPose goal, or one NavigateThroughPoses goal for
        several poses; returns its handle (``accepted`` False if the robot rejected it).
        ``goal: topic``: publishes the single pose on the goal topic, once the robot's goal
        subscriber is known (``GOAL_MATCH_WAIT``), and returns None. Raises ``TrialAborted``
        when nobody serves the action or subscribes to the goal topic.
        """
        frame = self.profile.frame_id
        stamped = [rosio.pose_stamped(0, *self.X_MF.apply(pose), frame) for pose in poses_F]
        if self.nav:
            kind = NAVIGATE_THROUGH_POSES if len(poses_F) > 1 else NAVIGATE_TO_POSE
            client = self.nav[kind]
            goal = (
                client.codec.new(f"{kind}_Goal", poses=stamped, behavior_tree="")
                if kind == NAVIGATE_THROUGH_POSES
                else client.codec.new(f"{kind}_Goal", pose=stamped[0], behavior_tree="")
            )
            handle = client.send(goal)
            if handle is None:
                raise TrialAborted(
                    f"no {kind} action server answered on {client.key['send_goal']}: "
                    f"is the robot's navigation running?{self._hash_hint()}"
                )
            return handle
        end = time.monotonic() + GOAL_MATCH_WAIT
        while not self._goal_pub.matching_status.matching:
            if time.monotonic() > end:
                raise TrialAborted(
                    f"nobody subscribes to the goal key {self._goal_pub.key_expr} "
                    f"({self.profile.topics.goal}): is the robot's navigation running?"
                    f"{self._hash_hint()}"
                )
            time.sleep(POLL)
        raw = rosio.serialize(stamped[-1])
        attachment = self._goal_attacher.next(time.time_ns()) if self.keys.attached else None
        self._goal_pub.put(raw, attachment=attachment)
        return None

    def _hash_hint(self) -> str:
        """In the rmw_zenoh convention: the robot's own type hashes, heard on its topics,
        against the ones of the profile's ``ros_distro`` (the likely cause of silence)."""
        if not self.keys.attached:
            return ""
        for stream in (self.ground_truth, self.odom):
            heard = getattr(stream, "last_key", None)
            if stream is None or heard is None:
                continue
            expected = self.keys.publish_key(stream.topic, stream.msgtype)
            theirs, ours = heard.rsplit("/", 1)[-1], expected.rsplit("/", 1)[-1]
            if theirs != ours:
                return (
                    f" The robot's {stream.topic} carries type hash {theirs}, isoplan expects "
                    f"{ours} for ros_distro {self.profile.ros_distro!r}: the profile's "
                    "ros_distro is the likely cause."
                )
        return f" (rmw_zenoh keys carry the type hashes of ros_distro {self.profile.ros_distro!r})"

    def stop_robot(self, handle: GoalHandle | None) -> list[str]:
        """Cancel ``handle`` if it is still running and publish a zero Twist on cmd_vel
        when the profile names one; returns what was done (for the record)."""
        done: list[str] = []
        if handle is not None and handle.accepted and not handle.done:
            client = self.nav.get(handle.action) or self.watch
            try:
                answered = client.cancel(handle)
            except Exception as exc:  # the link may be the reason the trial ended
                answered = False
                done.append(f"cancel of the {handle.action} goal failed: {exc}")
            if answered:
                done.append(f"{handle.action} goal canceled")
        if self._stop_pub is not None:
            raw = rosio.serialize(rosio.twist())
            attachment = self._goal_attacher.next(time.time_ns()) if self.keys.attached else None
            with contextlib.suppress(Exception):
                self._stop_pub.put(raw, attachment=attachment)
                done.append(f"zero Twist on {self.profile.topics.cmd_vel}")
        return done

    def _offer_trial(self, trial: Trial) -> str | None:
        """Query the emulated operator channel (:func:`.operator.offer_trial`), waiting as
        long as a silent robot is waited for (``timeouts.reconnect``)."""
        key = self.keys.isoplan_key(TRIAL_CHANNEL)
        return offer_trial(self._session, key, trial, self.profile.timeouts.reconnect)

    def _check_protocol(self) -> None:
        streams = [self.ground_truth, self.odom, self.map, self.observer, *self.sensors.values(), *self.nav.values(), self.watch]  # fmt: skip
        for stream in streams:
            if stream is not None and stream.error is not None:
                error, stream.error = stream.error, None
                raise error

    def _pose_F(self) -> tuple[float, float, float, float] | None:
        """Newest ground truth ``(stamp_s, x, y, theta)`` in F."""
        latest = self.ground_truth.latest()
        if latest is None:
            return None
        stamp, *pose = latest
        x, y, th = self.X_FG.apply(tuple(pose))
        return stamp / 1e9, x, y, th

    # --- trial ------------------------------------------------------------------------

    def prepare(self, trial: Trial) -> None:
        """Optional set-up phase of ``trial``, outside the runner's deadline: offer the trial
        on the operator channel, wait for the link (pausing for the operator if the robot
        stays silent) and bring the robot to P0 (steps 1-3 of the module docstring).

        A runner may call it after the set-up steps and before ``execute(trial)``; without
        it, ``execute`` does the same within its deadline.
        """
        if self._session is None:
            self.open()
        run = _TrialRun(self, trial, math.inf)
        run.prepare()
        self._prepared = run

    def execute(self, trial: Trial, *, deadline: float) -> TrialRecord:
        """Run one trial (ISO 18646-2 clauses 5-10, procedure) and return the observations."""
        if self._session is None:
            self.open()
        run, self._prepared = self._prepared, None
        wall_deadline = time.monotonic() + max(deadline - 0.5, 0.9 * deadline)
        if run is None or run.trial.trial_id != trial.trial_id:
            run = _TrialRun(self, trial, wall_deadline)
            run.prepare()
        run.wall_deadline = wall_deadline
        return run.execute()


class _TrialRun:
    """The state of one trial's execution (one instance per ``execute`` call)."""

    def __init__(self, backend: ZenohBackend, trial: Trial, wall_deadline: float) -> None:
        self.b = backend
        self.trial = trial
        self.wall_deadline = wall_deadline
        self.profile = backend.profile
        ev = trial.evaluation
        from isoplan.spec import standstill as ss

        self.still_speed = float(
            ev.get("standstill_speed", ss.DEFAULT_STANDSTILL_RATIO * trial.speed)
        )
        self.hold = float(ev.get("standstill_time", ss.DEFAULT_STANDSTILL_TIME))
        self.average = float(ev.get("averaging_time", ss.DEFAULT_AVERAGING_TIME))
        self.radius = self.profile.pass_through_radius or trial.pass_through_radius
        self.turn_radius = ss.turn_radius(trial)
        self.active: GoalHandle | None = None
        """The goal the robot is pursuing (``goal: action``), cancelled if the trial ends
        other than by success."""
        self.start_pose: tuple[float, float, float] | None = None
        self.start_finding: str | None = None
        self.outcome_latency: list[float] = []
        self.events: list[Event] = []
        self.pre_events: list[str] = []
        self.t0_ns: int | None = None
        self.world: str | None = None

    # checks --------------------------------------------------------------------------

    def _now(self) -> float:
        """Trial clock (s): newest ground-truth stamp minus the stamp at trial start."""
        latest = self.b.ground_truth.latest()
        if latest is None or self.t0_ns is None:
            return 0.0
        return (latest[0] - self.t0_ns) / 1e9

    def _check(self, during_trial: bool = True) -> None:
        """Raise on a protocol error, a measurement gap, a silent robot or the deadline."""
        self.b._check_protocol()
        timeouts = self.profile.timeouts
        if time.monotonic() > self.wall_deadline:
            self._abort("the runner's deadline for this trial passed")
        if not during_trial:
            return
        gt = self.b.ground_truth
        gap = gt.largest_gap_ns / 1e9 if self.t0_ns is not None else 0.0  # the trial's own
        if gap > timeouts.ground_truth_gap:
            self._abort(
                f"ground truth ({gt.topic}) silent for {gap:.2f} s of its capture clock "
                f"> ground_truth_gap {timeouts.ground_truth_gap} s"
            )
        for stream, what in ((gt, "ground truth"), (self.b.odom, "odometry")):
            silent = stream.silent_for() if stream is not None else 0.0
            if silent > timeouts.robot_silence:
                self._abort(
                    f"robot silent: no {what} ({stream.topic}) for {silent:.2f} s "
                    f"(wall clock) > robot_silence {timeouts.robot_silence} s"
                )

    def _abort(self, reason: str) -> None:
        """Raise ``TrialAborted``; what was measured so far rides along as ``exc.record``
        (termination ``aborted``), so a runner can keep it."""
        record = self._record("aborted") if self.t0_ns is not None else None
        raise TrialAborted(f"trial {self.trial.trial_id}: {reason}", record=record)

    def _sleep(self) -> None:
        time.sleep(POLL)

    def _window_F(self, seconds: float, since_ns: int) -> np.ndarray:
        """(N, 4) ground truth ``t_abs_s, x, y, theta`` in F over the newest ``seconds``."""
        latest = self.b.ground_truth.latest()
        if latest is None:
            return np.empty((0, 4))
        win = self.b.ground_truth.window(max(since_ns, latest[0] - int(seconds * 1e9)))
        if win.shape[0]:
            win[:, 1:4] = self.b.X_FG.apply_array(win[:, 1:4])
        return win

    def _settled(self, since_ns: int) -> float | None:
        """Start (abs s) of the rest in progress, once it is long enough for the attained
        pose (``standstill_time + averaging_time``): ``spec.standstill.settled_since``, the
        detector of the attained poses (position and heading, footprint radius included)."""
        from isoplan.spec.standstill import settled_since

        win = self._window_F(self.hold + self.average + 2.0, since_ns)
        return settled_since(
            win, self.still_speed, self.hold + self.average + ARRIVAL_MARGIN, radius=self.turn_radius
        )  # fmt: skip

    def _at_rest(self, target: Pose2, tolerance: float, since_ns: int) -> float | None:
        """Start (abs s) of a settle (``_settled``) whose mean position is within
        ``tolerance`` of the target (``goal: topic``: the robot reports no arrival)."""
        rest = self._settled(since_ns)
        if rest is None:
            return None
        win = self._window_F(self.hold + self.average + 2.0, since_ns)
        sel = win[:, 0] >= rest
        x, y = win[sel, 1].mean(), win[sel, 2].mean()
        return rest if math.hypot(x - target[0], y - target[1]) <= tolerance else None

    def _stalled_for(self, seconds: float, since_ns: int) -> float | None:
        """Start (abs s) of the last ``seconds`` if the robot made no progress during them:
        the mean poses of their first and last ``SPEED_WINDOW`` s are closer than
        ``standstill_speed * seconds``, a turn counting at the footprint radius (robust to
        measurement noise)."""
        from isoplan.spec.standstill import SPEED_WINDOW

        win = self._window_F(seconds, since_ns)
        if win.shape[0] < 4 or win[-1, 0] - win[0, 0] < seconds - 2 * POLL:
            return None
        head = win[:, 0] <= win[0, 0] + SPEED_WINDOW
        tail = win[:, 0] >= win[-1, 0] - SPEED_WINDOW
        moved = math.hypot(*(win[tail, 1:3].mean(axis=0) - win[head, 1:3].mean(axis=0)))
        heading = np.unwrap(win[:, 3], period=360.0)
        turned = abs(heading[tail].mean() - heading[head].mean())
        if moved + math.radians(turned) * self.turn_radius < self.still_speed * seconds:
            return float(win[0, 0])
        return None

    # link and start --------------------------------------------------------------------

    def _await_link(self) -> None:
        """Wait for ground truth (and odometry) to flow - a sample of each received after
        the wait began, whatever the robot's rates - and pause for the operator if not."""
        timeouts = self.profile.timeouts
        needed = [s for s in (self.b.ground_truth, self.b.odom) if s is not None]
        since_ns = time.time_ns()
        asked = False
        while True:
            # ask the operator before the runner's deadline could pass unnoticed
            began = time.monotonic()
            end = min(began + timeouts.reconnect, self.wall_deadline - PROMPT_MARGIN)
            next_offer = 0.0
            while time.monotonic() < end:
                self._check(during_trial=False)
                if all((s.last_receive_ns or 0) >= since_ns for s in needed):
                    return
                if self.world is None and time.monotonic() >= next_offer:
                    self.world = self.b._offer_trial(self.trial)
                    next_offer = time.monotonic() + 0.25
                self._sleep()
            silent = ", ".join(s.topic for s in needed if (s.last_receive_ns or 0) < since_ns)
            if asked:
                raise TrialAborted(
                    f"trial {self.trial.trial_id}: robot unreachable: no data on {silent} "
                    f"after the operator's confirmation ({self.b.link.describe()})"
                )
            step = (
                f"robot or motion capture silent ({silent}) for {time.monotonic() - began:.0f} s "
                f"on {self.b.link.describe()}: check the robot and the link"
            )
            self._operator(step)
            asked = True

    def _operator(self, step: str) -> None:
        began = time.monotonic()
        how = self.b._operator.confirm(step)
        # time with the operator is not the trial's: the runner pauses its deadline too
        self.wall_deadline += time.monotonic() - began
        self.pre_events.append(f"{how}: {step}")

    def _distance_to(self, pose: Pose2) -> float:
        now = self.b._pose_F()
        if now is None:
            return math.inf
        return math.hypot(now[1] - pose[0], now[2] - pose[1])

    def _off_start(self) -> tuple[float, float]:
        """(m, deg) between the robot's ground-truth pose and P0."""
        now, start = self.b._pose_F(), self.trial.start
        if now is None:
            return math.inf, math.inf
        turn = abs((now[3] - start[2] + 180.0) % 360.0 - 180.0)
        return math.hypot(now[1] - start[0], now[2] - start[1]), turn

    def _at_start(self) -> bool:
        metres, degrees = self._off_start()
        p = self.profile
        return metres <= p.start_tolerance and degrees <= p.start_heading_tolerance

    def _ensure_at_start(self) -> None:
        """The robot at P0 within ``start_tolerance`` and ``start_heading_tolerance``.

        ``return: drive`` sends the P0 goal up to ``drive_attempts`` times (waiting for the
        robot's outcome and its settle each time); then, or with ``return: operator``, the
        operator is asked to place the robot. A robot still outside the tolerance after the
        operator's confirmation starts anyway: its actual start pose is recorded and the
        record carries the finding (ISO 18646-2 clause 4: test conditions), the trial is
        not aborted.
        """
        start, p = self.trial.start, self.profile
        if self._at_start() or self.start_finding is not None:  # asked once per trial
            return
        if p.return_mode == "drive":
            for _ in range(p.drive_attempts):
                self._drive_to_start()
                if self._at_start():
                    return
        metres, degrees = self._off_start()
        self._operator(
            f"place the robot at P0 ({start[0]:.3f} m, {start[1]:.3f} m, {start[2]:.1f} deg) "
            f"with load {self.trial.load!r}; it is {metres:.3f} m and {degrees:.1f} deg away"
        )
        settle = time.monotonic() + 2.0
        while time.monotonic() < settle:
            self._check(during_trial=False)
            if self._at_start():
                return
            self._sleep()
        metres, degrees = self._off_start()
        self.start_finding = (
            f"start {metres:.3f} m / {degrees:.1f} deg from P0, outside start_tolerance "
            f"{p.start_tolerance} m / start_heading_tolerance {p.start_heading_tolerance} deg "
            "(clause 4)"
        )

    def _drive_to_start(self) -> None:
        """One P0 goal: wait for the robot's outcome (action) and its settle, a stall, or
        the goal timeout; a rejected or aborted goal just ends the attempt."""
        handle = self.b._send_goal([self.trial.start])
        self.active = handle
        begin = self._now_abs()
        since = self.b.ground_truth.latest()[0]
        timeouts = self.profile.timeouts
        try:
            while self._now_abs() - begin < timeouts.goal:
                self._check()
                if handle is not None and (not handle.accepted or handle.done and handle.status != SUCCEEDED):  # fmt: skip
                    return
                reported = handle is None or handle.status == SUCCEEDED
                if reported and self._at_start() and self._settled(since) is not None:
                    return
                if self._stalled_for(timeouts.stall, since) and not self._at_start():
                    return
                self._sleep()
        finally:
            if handle is not None and not handle.done:
                self.b.stop_robot(handle)
            self.active = None

    def _trial_t(self, t_abs: float) -> float:
        return round(t_abs - self.t0_ns / 1e9, 6)

    def _now_abs(self) -> float:
        latest = self.b.ground_truth.latest()
        return latest[0] / 1e9 if latest is not None else 0.0

    # goals ---------------------------------------------------------------------------

    def prepare(self) -> None:
        """Steps 1-3: offer the trial, wait for the link, bring the robot to P0."""
        b = self.b
        self.world = b._offer_trial(self.trial)
        if self.world is not None:  # a simulated world was (re)built: forget the old one
            for stream in (b.ground_truth, b.odom):
                if stream is not None:
                    stream.clear(forget_link=True)
        self._await_link()
        self._ensure_at_start()

    def execute(self) -> TrialRecord:
        """Steps 4-5 (after ``prepare``): the goals, then the record."""
        b, trial = self.b, self.trial
        self._await_link()  # quick when prepared just before; the robot may have moved since
        self._ensure_at_start()
        for stream in (b.ground_truth, b.odom):
            if stream is not None:
                stream.clear()
        settle = time.monotonic() + 1.0
        while b.ground_truth.latest() is None:
            self._check(during_trial=time.monotonic() > settle)
            self._sleep()
        latest = b.ground_truth.latest()
        self.t0_ns = latest[0]
        self.start_pose = b._pose_F()[1:]
        termination = self._drive()
        if trial.clause == "mapping" and b.map is not None:
            self._await_fresh_map()
        return self._record(termination)

    def _await_fresh_map(self) -> None:
        """Clause 10: wait up to ``MAP_WAIT`` s for a map published after the robot stopped,
        so the exported map includes the end of the loop (else the newest one is taken)."""
        since = time.time_ns()
        end = min(time.monotonic() + MAP_WAIT, self.wall_deadline)
        while time.monotonic() < end:
            self.b._check_protocol()
            last = self.b.map.last_receive_ns
            if last is not None and last > since:
                return
            self._sleep()

    def _refused(self) -> bool:
        """The robot reported on the events channel that it gave up this trial (e.g. the
        simulated robot refusing a passage too narrow for it)."""
        observer = self.b.observer
        return observer is not None and any(
            kind == "aborted_by_robot" for _, kind, _ in observer.since(self.t0_ns)
        )

    def _legs(self) -> list[list[int]]:
        """Goal indices sent together: with NavigateThroughPoses, each run of pass-through
        goals with the stop goal that ends it (clause 8); otherwise one goal at a time."""
        trial, n = self.trial, len(self.trial.command_poses)
        if NAVIGATE_THROUGH_POSES not in self.b.nav:
            return [[i] for i in range(n)]
        legs: list[list[int]] = [[]]
        for i in range(n):
            legs[-1].append(i)
            if (trial.stops[i] or i == n - 1) and i < n - 1:
                legs.append([])
        return legs

    def _drive(self) -> str:
        """Send the goals in order; return the termination (``TrialRecord.termination``).

        Whenever the trial ends other than by reaching its last goal (robot outcome, time
        limit, fault, deadline, Ctrl-C), the active goal is cancelled and the robot stopped
        (``ZenohBackend.stop_robot``): it never keeps driving after its trial.
        """
        termination = "aborted"
        try:
            for leg in self._legs():
                termination = self._leg(leg)
                if termination != "goal_reached":
                    break
            return termination
        finally:
            if termination != "goal_reached":
                t = self._now()
                for what in self.b.stop_robot(self.active):
                    self.events.append(Event(t, "robot_stopped", what))
            self.active = None

    def _robot_outcome(self, handle: GoalHandle, last: int) -> str | None:
        """``aborted_by_robot`` when the robot rejected, aborted or cancelled the goal (its
        error code and message recorded as the event), else None."""
        if handle.accepted and (not handle.done or handle.status == SUCCEEDED):
            return None
        t = self._now()
        if not handle.accepted:
            self.events.append(Event(t, "aborted_by_robot", f"goal {last} rejected by the robot"))
            return "aborted_by_robot"
        grace = handle.terminal_at + RESULT_GRACE
        while handle.result_at is None and time.monotonic() < grace:
            self._sleep()  # the result, with the robot's error, follows the status
        self.outcome_latency.append(time.monotonic() - handle.terminal_at)
        who = "the robot" if handle.status != CANCELED else "the robot (not isoplan)"
        self.events.append(Event(t, "aborted_by_robot", f"goal {last}: {handle.describe()} by {who}"))  # fmt: skip
        return "aborted_by_robot"

    def _leg(self, leg: list[int]) -> str:
        """Drive one leg (goal indices sent together); ``goal_reached`` to go on."""
        trial, timeouts = self.trial, self.profile.timeouts
        goals = trial.command_poses
        last = leg[-1]
        goal = goals[last]
        sent_at = time.monotonic()
        handle = self.b._send_goal([goals[i] for i in leg])
        self.active = handle
        sent = self._now()
        sent_ns = self.b.ground_truth.latest()[0]
        stop = trial.stops[last] or last == len(goals) - 1
        passed = 0
        next_heavy = 0.0
        while True:
            self._check()
            if self._refused():
                return "aborted_by_robot"  # its reason is an observed event (_record)
            t = self._now()
            if t > trial.time_limit:
                self.events.append(Event(t, "aborted_by_robot", f"time limit at goal {last}"))
                return "time_limit"
            if t - sent > timeouts.goal:
                self.events.append(Event(t, "aborted_by_robot", f"goal {last} timeout"))
                return "time_limit"
            if handle is None and self.b.watch is not None:  # goal: topic
                self.active = self.b.watch.newest_foreign(sent_at)
            watched = handle or self.active
            if watched is not None:
                outcome = self._robot_outcome(watched, last)
                if outcome is not None:
                    return outcome
            while passed < len(leg) - 1 and self._distance_to(goals[leg[passed]]) <= self.radius:
                self.events.append(Event(t, "goal_reached", str(leg[passed])))
                passed += 1
            reported = handle is not None and handle.status == SUCCEEDED
            d = self._distance_to(goal)
            if not stop:
                if d <= self.radius or reported:
                    self.events.append(Event(t, "goal_reached", str(last)))
                    return "goal_reached"
                self._sleep()
                continue
            if time.monotonic() < next_heavy:
                self._sleep()
                continue
            next_heavy = time.monotonic() + HEAVY_EVERY
            if handle is not None:  # the robot says when it arrived; then it must settle
                rest = self._settled(sent_ns) if reported else None
            else:
                rest = self._at_rest(goal, trial.goal_tolerance, sent_ns)
                if rest is None and d <= trial.goal_tolerance:  # noisy mocap: no clean rest
                    rest = self._stalled_for(self.hold + self.average + 2.0, sent_ns)
            if rest is not None:
                self.events.append(Event(self._trial_t(rest), "goal_reached", str(last)))
                return "goal_reached"
            stalled = (
                self._stalled_for(timeouts.stall, sent_ns)
                if trial.clause in STALL_CLAUSES
                else None
            )
            if stalled is not None and d > trial.goal_tolerance and not reported:
                self.events.append(Event(self._trial_t(stalled), "stopped", str(last)))
                return "stopped"
            self._sleep()

    # record --------------------------------------------------------------------------

    def _record(self, termination: str) -> TrialRecord:
        from isoplan.spec.standstill import attained_poses

        b, trial = self.b, self.trial
        gt_stamps, gt_rows = b.ground_truth.since(self.t0_ns)
        t = (gt_stamps - self.t0_ns) / 1e9
        xyt = b.X_FG.apply_array(gt_rows[:, 1:4]) if gt_rows.size else np.empty((0, 3))
        ground_truth = np.column_stack([t, xyt]) if t.size else np.empty((0, 4))
        latency = (gt_rows[:, 0] - gt_stamps) / 1e9 if t.size else np.empty(0)
        extras: dict[str, Any] = {
            "link": b.link.describe(),
            "convention": b.keys.convention,
            "ground_truth_key": b.ground_truth.key,
            "ground_truth_samples": int(t.size),
            "ground_truth_out_of_order": int(b.ground_truth.out_of_order),
            "ground_truth_unstamped": int(b.ground_truth.unstamped),
            "ground_truth_receive_offset_us": np.round(latency * 1e6).astype(np.int64).tolist(),
        }
        if t.size:
            recv_gaps = np.diff(gt_rows[:, 0]) / 1e9 if t.size > 1 else np.zeros(1)
            extras.update(
                ground_truth_latency_median_s=float(np.median(latency)),
                ground_truth_latency_p99_s=float(np.percentile(latency, 99)),
                ground_truth_latency_max_s=float(latency.max()),
                ground_truth_max_gap_s=float(recv_gaps.max()),
                ground_truth_rate_hz=float((t.size - 1) / t[-1]) if t[-1] > 0 else 0.0,
            )
        if b.keys.attached:
            extras["ground_truth_lost"] = int(b.ground_truth.lost)
        if self.world is not None:
            extras["world"] = self.world
        extras["goal_mode"] = self.profile.goal
        if self.start_pose is not None:
            extras["start_pose"] = [round(float(v), 6) for v in self.start_pose]
        if self.start_finding is not None:
            extras["start_finding"] = self.start_finding
        if self.outcome_latency:
            extras["outcome_after_status_s"] = [round(v, 6) for v in self.outcome_latency]
        odometry = None
        if b.odom is not None:
            od_stamps, od_rows = b.odom.since(self.t0_ns)
            if od_stamps.size:
                odometry = np.column_stack([(od_stamps - self.t0_ns) / 1e9, od_rows[:, 1:4]])
        observed = [
            Event((stamp - self.t0_ns) / 1e9, kind, detail)
            for stamp, kind, detail in b.observer.since(self.t0_ns)
        ]
        attained = attained_poses(ground_truth, trial)
        events = [Event(0.0, "operator", text) for text in self.pre_events]
        if self.start_finding is not None:
            events.append(Event(0.0, "start_outside_tolerance", self.start_finding))
        events += sorted(self.events + observed, key=lambda e: e.t)
        duration = float(t[-1]) if t.size else 0.0
        return TrialRecord(
            trial_id=trial.trial_id,
            ground_truth=ground_truth,
            attained=attained,
            termination=termination,
            duration=duration,
            odometry=odometry,
            events=tuple(events),
            occupancy_map=self._map(),
            conditions={
                key: float(s.value)
                for key, s in b.sensors.items()
                if s.value is not None and math.isfinite(s.value)  # BatteryState: NaN = unknown
            },
            extras=extras,
        )

    def _map(self) -> OccupancyGrid | None:
        """The newest map (clause 10), its origin carried into F by ``map_from_facility``."""
        if self.b.map is None or self.b.map.value is None or self.trial.clause != "mapping":
            return None
        grid: OccupancyGrid = self.b.map.value
        return OccupancyGrid(
            data=grid.data,
            resolution=grid.resolution,
            origin=self.b.X_MF.inverse().apply(grid.origin),
        )
