"""An independent robot that behaves like Nav2 over Zenoh, for isoplan's end-to-end tests.

It shares no code with isoplan (nothing here imports it): eclipse-zenoh directly, rosbags'
CDR with the interface definitions of ``tests/nav2_twin_types.py``, and its own reading of
the two conventions:

- ``ros2dds`` (zenoh-bridge-ros2dds in front of ``bt_navigator``): queryables
  ``<ns>/navigate_to_pose/_action/{send_goal,get_result,cancel_goal}``, publications
  ``.../_action/{status,feedback}`` and the topics under the namespace, plain CDR;
- ``rmw_zenoh``: keys ``<domain>/<ns>/<name>/<pkg>::<kind>::dds_::<Type>_/<RIHS01 hash>``
  (``TypeHashNotSupported`` on Humble), the service type (``NavigateToPose_SendGoal_``) on the
  service keys, queryables declared complete, the 33-byte attachment (int64 sequence, int64
  time stamp, length 16, GID) required on every sample and query it takes and set on every
  sample and reply it sends (a reply carries the query's sequence number and client GID),
  and liveliness tokens for its node and entities; it records the graph tokens it sees.

The robot: a unicycle at ``--speed-factor`` times real time (fixed steps of the simulated
clock, so a busy host slows it down instead of leaving gaps in its measurements). A goal is
reached by turning towards it, driving at up to 1 m/s (1 m/s² both ways), then turning in
place at 0.5 rad/s to the goal heading. It has a known bias: it comes to rest 12 mm ahead of
the goal along the goal heading and 0.5 deg to the left of it. Nav2's stateful simple goal
checker (0.25 m, then 0.25 rad) reports SUCCEEDED, possibly while the robot still moves
towards its final pose, as a real one may. A new goal preempts the active one (ABORTED).
Cancel brakes to rest, then CANCELED. ``--abort-every k`` aborts every k-th goal one
simulated second after it was accepted (Jazzy: ``error_code`` 105, FollowPath's
FAILED_TO_MAKE_PROGRESS; Humble: an Empty result). ``--obstacle`` places a box the robot sees
ahead: it brakes (2 m/s²) once its front is 0.5 m from it and waits with the goal still
running; after 10 simulated seconds blocked it takes a detour (as Nav2 replans) - so a goal
isoplan forgot to cancel shows up as a robot that drives on. A zero Twist on ``cmd_vel``
brakes it to rest too (a velocity multiplexer's priority input); a goal still running
then drives on.

It publishes motion capture (``vrpn_mocap/robot/pose``, ``geometry_msgs/PoseStamped``, 50 Hz
simulated, 0.2 mm / 0.01 deg noise) and odometry (``odom``, 25 Hz), and writes what happened
to ``--log`` as JSON lines (``ready``, goals, statuses, cancels, stops, detours, tokens,
refused samples, ``exit`` with its final state).

Run: ``python tests/nav2_twin.py --connect tcp/127.0.0.1:7447 --convention rmw_zenoh
--distro jazzy --log twin.jsonl``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import struct
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import nav2_twin_types as types  # noqa: E402

NAV = types.NAVIGATE_TO_POSE
UNKNOWN, ACCEPTED, EXECUTING, CANCELING, SUCCEEDED, CANCELED, ABORTED = range(7)
XY_TOLERANCE, YAW_TOLERANCE = 0.25, 0.25  # m, rad: Nav2's shipped simple goal checker
BIAS = (0.012, 0.0, math.radians(0.5))  # m ahead, m left, rad: where the robot comes to rest
V_MAX, ACCEL, BRAKE, TURN_RATE = 1.0, 1.0, 2.0, 0.5  # m/s, m/s², m/s², rad/s
HALF_LENGTH, HALF_WIDTH = 0.39, 0.31  # m: the Courier X of the plans (780 x 620 mm)
DETECT = 0.5  # m between the robot's front and an obstacle at which it brakes
DETOUR_AFTER = 10.0  # s (simulated) blocked before it drives around the obstacle
ABORT_AFTER = 1.0  # s (simulated) after acceptance at which an aborted goal is aborted
FOLLOW_PATH_FAILED_TO_MAKE_PROGRESS = 105
KEEP = 10  # finished goals kept in the status array
ATTACHMENT = struct.Struct("<qqB16s")
DEFAULT_QOS, STATUS_QOS = "::,10:,:,:,,", ":1:,1:,:,:,,"


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


@dataclass
class Goal:
    goal_id: bytes
    number: int
    pose: tuple[float, float, float]
    accepted_ns: int
    accepted_t: float
    status: int = EXECUTING
    error_code: int = 0
    error_msg: str = ""
    xy_reached: bool = False
    waiters: list[Any] = field(default_factory=list)


class Wire:
    """Keys and attachments of one convention."""

    def __init__(self, convention: str, distro: str, namespace: str, domain: int) -> None:
        self.convention, self.distro, self.domain = convention, distro, domain
        self.ns = "/".join(p for p in namespace.split("/") if p)
        self.store = types.typestore(distro)
        self.gid = os.urandom(16)
        self.seq = 0
        self.lock = threading.Lock()

    @property
    def rmw(self) -> bool:
        return self.convention == "rmw_zenoh"

    def name(self, topic: str) -> str:
        topic = "/".join(p for p in topic.split("/") if p)
        return f"{self.ns}/{topic}" if self.ns else topic

    def type_hash(self, typename: str) -> str:
        return (
            "TypeHashNotSupported"
            if self.distro == "humble"
            else types.rihs01(self.store, typename)
        )

    @staticmethod
    def dds(typename: str) -> str:
        pkg, kind, name = typename.split("/")
        return f"{pkg}::{kind}::dds_::{name}_"

    def key(self, topic: str, typename: str) -> str:
        if not self.rmw:
            return self.name(topic)
        return f"{self.domain}/{self.name(topic)}/{self.dds(typename)}/{self.type_hash(typename)}"

    def attachment(self, seq: int | None = None, gid: bytes | None = None) -> bytes | None:
        if not self.rmw:
            return None
        with self.lock:
            if seq is None:
                self.seq += 1
                seq = self.seq
        return ATTACHMENT.pack(seq, time.time_ns(), 16, gid or self.gid)

    @staticmethod
    def read_attachment(att: Any) -> tuple[int, bytes] | None:
        """(sequence, gid) of a 33-byte rmw_zenoh attachment, None if absent or malformed."""
        if att is None:
            return None
        raw = att.to_bytes()
        if len(raw) != ATTACHMENT.size or raw[16] != 16:
            return None
        seq, _, _, gid = ATTACHMENT.unpack(raw)
        return seq, gid

    def encode(self, msg: Any) -> bytes:
        return bytes(self.store.serialize_cdr(msg, msg.__msgtype__))

    def decode(self, raw: bytes, typename: str) -> Any:
        return self.store.deserialize_cdr(raw, typename)

    def new(self, typename: str, **fields: Any) -> Any:
        return self.store.types[typename](**fields)


class Twin:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.wire = Wire(args.convention, args.distro, args.namespace, args.domain)
        self.log_file = open(args.log, "a", buffering=1)  # noqa: SIM115 - kept open for the run
        self.lock = threading.RLock()
        self.rng = random.Random(args.seed)
        self.x, self.y, self.th = 0.0, 0.0, 0.0
        self.v, self.w = 0.0, 0.0
        self.t = 0.0
        self.t0_ns = time.time_ns()
        self.goals: list[Goal] = []
        self.active: Goal | None = None
        self.target: Goal | None = None
        """The goal the controller drives to: after SUCCEEDED it goes on to its rest pose."""
        self.received = 0
        self.braking = False  # cancel, zero Twist or abort: brake to rest, no goal
        self.blocked_since: float | None = None
        self.detour: float = 0.0  # m of lateral offset still to drive around an obstacle
        self.obstacle = self._obstacle(args.obstacle)
        self.stop = threading.Event()
        self.session: Any = None
        self.entities: list[Any] = []
        self.pubs: dict[str, Any] = {}

    # --- log ------------------------------------------------------------------------

    def log(self, event: str, **data: Any) -> None:
        line = {"event": event, "t": round(self.t, 4), "wall": time.time(), **data}
        self.log_file.write(json.dumps(line) + "\n")

    @staticmethod
    def _obstacle(text: str | None) -> tuple[float, float, float, float] | None:
        """``x,y,length,width`` of an axis-aligned box (m, map frame), or None."""
        if not text:
            return None
        x, y, length, width = (float(v) for v in text.split(","))
        return x, y, length, width

    # --- zenoh ----------------------------------------------------------------------

    def open(self) -> None:
        import zenoh

        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps("peer"))
        conf.insert_json5("connect/endpoints", json.dumps([self.args.connect]))
        conf.insert_json5("listen/endpoints", json.dumps([]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        self.session = zenoh.open(conf)
        w = self.wire
        action = "navigate_to_pose/_action"
        services = {
            "send_goal": (f"{NAV}_SendGoal", self._on_send_goal),
            "get_result": (f"{NAV}_GetResult", self._on_get_result),
            "cancel_goal": (types.CANCEL_GOAL, self._on_cancel),
        }
        tokens: list[tuple[str, str, str, str]] = []
        for part, (typename, handler) in services.items():
            key = w.key(f"{action}/{part}", typename)
            self.entities.append(
                self.session.declare_queryable(
                    key, lambda q, h=handler, k=key: self._query(h, q, k), complete=True
                )
            )
            tokens.append(("SS", f"{action}/{part}", typename, DEFAULT_QOS))
        publications = {
            "status": (f"{action}/status", "action_msgs/msg/GoalStatusArray", STATUS_QOS),
            "feedback": (f"{action}/feedback", f"{NAV}_FeedbackMessage", DEFAULT_QOS),
            "mocap": (self.args.ground_truth, "geometry_msgs/msg/PoseStamped", DEFAULT_QOS),
            "odom": ("odom", "nav_msgs/msg/Odometry", DEFAULT_QOS),
        }
        for name, (topic, typename, qos) in publications.items():
            self.pubs[name] = self.session.declare_publisher(w.key(topic, typename))
            tokens.append(("MP", topic, typename, qos))
        for topic, typename, handler in (
            ("cmd_vel", "geometry_msgs/msg/Twist", self._on_cmd_vel),
            ("goal_pose", "geometry_msgs/msg/PoseStamped", self._on_goal_pose),
        ):
            self.entities.append(self.session.declare_subscriber(w.key(topic, typename), handler))
            tokens.append(("MS", topic, typename, DEFAULT_QOS))
        if w.rmw:
            self._declare_graph(tokens)

    def _declare_graph(self, entities: list[tuple[str, str, str, str]]) -> None:
        w = self.wire
        zid = str(self.session.info.zid())
        ns = "%" + w.ns.replace("/", "%") if w.ns else "%"
        head = f"@ros2_lv/{w.domain}/{zid}/0"
        node = "bt_navigator"
        liveliness = self.session.liveliness()
        keys = [f"{head}/0/NN/%/{ns}/{node}"]
        for eid, (kind, topic, typename, qos) in enumerate(entities, start=1):
            mangled = "%" + w.name(topic).replace("/", "%")
            keys.append(
                f"{head}/{eid}/{kind}/%/{ns}/{node}/{mangled}/{w.dds(typename)}/"
                f"{w.type_hash(typename)}/{qos}"
            )
        self.entities += [liveliness.declare_token(k) for k in keys]
        self.entities.append(
            liveliness.declare_subscriber(
                f"@ros2_lv/{w.domain}/**",
                lambda s: self.log("token", key=str(s.key_expr), kind=str(s.kind)),
                history=True,
            )
        )

    def _put(self, name: str, msg: Any) -> None:
        self.pubs[name].put(self.wire.encode(msg), attachment=self.wire.attachment())

    def _query(self, handler: Any, query: Any, key: str) -> None:
        """A service request: rmw_zenoh refuses one without its attachment."""
        meta = self.wire.read_attachment(query.attachment)
        if self.wire.rmw and meta is None:
            self.log("query_refused", key=str(query.key_expr), why="no 33-byte attachment")
            query.drop()
            return
        try:
            handler(_Request(self, query, key, meta))
        except Exception as exc:  # a request that does not decode: the error goes back
            self.log("bad_request", key=str(query.key_expr), error=str(exc))
            query.reply_err(f"nav2 twin: {exc}".encode())
            query.drop()

    def _accept_sample(self, sample: Any) -> bool:
        if self.wire.rmw and self.wire.read_attachment(sample.attachment) is None:
            self.log("sample_refused", key=str(sample.key_expr), why="no 33-byte attachment")
            return False
        return True

    # --- action server (Zenoh threads) ------------------------------------------------

    def _stamp(self, t_ns: int | None = None) -> Any:
        t_ns = time.time_ns() if t_ns is None else t_ns
        return self.wire.new("builtin_interfaces/msg/Time", sec=t_ns // 10**9, nanosec=t_ns % 10**9)

    def _uuid(self, goal_id: bytes) -> Any:
        return self.wire.new(
            "unique_identifier_msgs/msg/UUID", uuid=np.frombuffer(goal_id, np.uint8)
        )

    def _on_send_goal(self, req: _Request) -> None:
        msg = self.wire.decode(req.payload, f"{NAV}_SendGoal_Request")
        goal_id = bytes(bytearray(msg.goal_id.uuid))
        p = msg.goal.pose.pose
        pose = (float(p.position.x), float(p.position.y), 2 * math.atan2(float(p.orientation.z), float(p.orientation.w)))  # fmt: skip
        with self.lock:
            goal = self._accept(goal_id, pose, msg.goal.pose.header.frame_id)
        req.reply(
            self.wire.new(
                f"{NAV}_SendGoal_Response", accepted=goal is not None, stamp=self._stamp()
            )
        )

    def _accept(self, goal_id: bytes, pose: tuple[float, float, float], frame: str) -> Goal | None:
        if frame != "map":
            self.log("goal_rejected", goal=goal_id.hex(), why=f"frame {frame!r} is not map")
            return None
        self.received += 1
        goal = Goal(goal_id, self.received, pose, time.time_ns(), self.t)
        self.log("goal", goal=goal_id.hex(), number=goal.number, pose=list(pose))
        if self.active is not None:
            self._finish(self.active, ABORTED, 0, "preempted by a new goal")
        self.goals = [*self.goals[-KEEP:], goal]
        self.active, self.target, self.braking = goal, goal, False
        self.blocked_since, self.detour = None, 0.0
        self._publish_status()
        return goal

    def _result(self, goal: Goal | None, status: int) -> Any:
        if self.wire.distro == "humble":
            result = self.wire.new(f"{NAV}_Result", result=self.wire.new("std_msgs/msg/Empty"))
        else:
            code, text = (goal.error_code, goal.error_msg) if goal else (0, "")
            result = self.wire.new(f"{NAV}_Result", error_code=code, error_msg=text)
        return self.wire.new(f"{NAV}_GetResult_Response", status=status, result=result)

    def _on_get_result(self, req: _Request) -> None:
        msg = self.wire.decode(req.payload, f"{NAV}_GetResult_Request")
        goal_id = bytes(bytearray(msg.goal_id.uuid))
        with self.lock:
            goal = next((g for g in self.goals if g.goal_id == goal_id), None)
            if goal is not None and goal.status not in (SUCCEEDED, CANCELED, ABORTED):
                goal.waiters.append(req)  # answered when the goal ends
                return
        req.reply(self._result(goal, goal.status if goal else UNKNOWN))

    def _on_cancel(self, req: _Request) -> None:
        msg = self.wire.decode(req.payload, f"{types.CANCEL_GOAL}_Request")
        goal_id = bytes(bytearray(msg.goal_info.goal_id.uuid))
        infos, code = [], 2  # ERROR_UNKNOWN_GOAL_ID
        with self.lock:
            for goal in self.goals:
                if goal_id not in (goal.goal_id, bytes(16)):
                    continue
                if goal.status in (SUCCEEDED, CANCELED, ABORTED):
                    code = 3 if code == 2 else code  # ERROR_GOAL_TERMINATED
                    continue
                code = 0
                goal.status = CANCELING
                infos.append(
                    self.wire.new(
                        "action_msgs/msg/GoalInfo",
                        goal_id=self._uuid(goal.goal_id),
                        stamp=self._stamp(goal.accepted_ns),
                    )
                )
                self.braking = True
            self.log("cancel", goal=goal_id.hex(), return_code=code, moving=abs(self.v) > 1e-9 or abs(self.w) > 1e-9)  # fmt: skip
            if infos:
                self._publish_status()
        req.reply(
            self.wire.new(f"{types.CANCEL_GOAL}_Response", return_code=code, goals_canceling=infos)
        )

    def _on_cmd_vel(self, sample: Any) -> None:
        if not self._accept_sample(sample):
            return
        msg = self.wire.decode(sample.payload.to_bytes(), "geometry_msgs/msg/Twist")
        lin, ang = float(msg.linear.x), float(msg.angular.z)
        with self.lock:
            self.log("cmd_vel", linear=lin, angular=ang, active=self.active is not None)
            if lin == 0.0 and ang == 0.0:
                self.braking = True  # overrides the controller until the robot is at rest

    def _on_goal_pose(self, sample: Any) -> None:
        """``bt_navigator`` forwards a goal_pose to its own NavigateToPose action."""
        if not self._accept_sample(sample):
            return
        msg = self.wire.decode(sample.payload.to_bytes(), "geometry_msgs/msg/PoseStamped")
        p = msg.pose
        pose = (float(p.position.x), float(p.position.y), 2 * math.atan2(float(p.orientation.z), float(p.orientation.w)))  # fmt: skip
        with self.lock:
            self._accept(os.urandom(16), pose, msg.header.frame_id)

    def _publish_status(self) -> None:
        statuses = [
            self.wire.new(
                "action_msgs/msg/GoalStatus",
                goal_info=self.wire.new(
                    "action_msgs/msg/GoalInfo",
                    goal_id=self._uuid(g.goal_id),
                    stamp=self._stamp(g.accepted_ns),
                ),
                status=g.status,
            )
            for g in self.goals
        ]
        self._put("status", self.wire.new("action_msgs/msg/GoalStatusArray", status_list=statuses))

    def _finish(self, goal: Goal, status: int, code: int = 0, text: str = "") -> None:
        """End ``goal`` (lock held): status, pending results."""
        if goal.status in (SUCCEEDED, CANCELED, ABORTED):
            return
        goal.status, goal.error_code, goal.error_msg = status, code, text
        if self.active is goal:
            self.active = None
        if self.target is goal and status != SUCCEEDED:
            self.target, self.braking = None, True
        self.log("status", goal=goal.goal_id.hex(), number=goal.number, status=status, error_code=code, error_msg=text, pose=[self.x, self.y, self.th])  # fmt: skip
        self._publish_status()
        for req in goal.waiters:
            req.reply(self._result(goal, status))
        goal.waiters.clear()

    # --- robot ----------------------------------------------------------------------

    def _aim(self, goal: Goal) -> tuple[float, float, float]:
        gx, gy, gth = goal.pose
        c, s = math.cos(gth), math.sin(gth)
        return gx + BIAS[0] * c - BIAS[1] * s, gy + BIAS[0] * s + BIAS[1] * c, wrap(gth + BIAS[2])

    def _gap_ahead(self) -> float:
        """m between the robot's front and the obstacle, if it lies in the robot's lane."""
        if self.obstacle is None:
            return math.inf
        ox, oy, length, width = self.obstacle
        c, s = math.cos(self.th), math.sin(self.th)
        dx, dy = ox - self.x, oy - self.y
        along, lateral = c * dx + s * dy, -s * dx + c * dy
        reach = abs(c) * length / 2 + abs(s) * width / 2  # the box's half depth along the heading
        half = abs(s) * length / 2 + abs(c) * width / 2
        if abs(lateral) > HALF_WIDTH + half or along < 0:
            return math.inf
        return along - reach - HALF_LENGTH

    def step(self, dt: float) -> None:
        active = self.active
        if active is not None and self.args.abort_every and active.number % self.args.abort_every == 0 and self.t - active.accepted_t >= ABORT_AFTER:  # fmt: skip
            text = "Failed to make progress" if self.wire.distro != "humble" else ""
            self._finish(active, ABORTED, FOLLOW_PATH_FAILED_TO_MAKE_PROGRESS if text else 0, text)
        goal = self.target
        if goal is None or self.braking:
            self._brake(dt)
            if self.braking and self.v == 0.0:
                self.braking = False
                for g in self.goals:
                    if g.status == CANCELING:
                        self._finish(g, CANCELED)
            return
        ax, ay, ath = self._aim(goal)
        d = math.hypot(ax - self.x, ay - self.y)
        if self.detour > 0.0:  # sidestep, then go on
            step = min(self.detour, 0.3 * dt)
            self.y += step
            self.detour = self.detour - step if self.detour - step > 1e-9 else -1.0
            return
        if d <= 1e-4:
            self.v = 0.0
            self._turn(wrap(ath - self.th), dt)  # on the spot to the goal heading
            self._checker(goal)
            return
        bearing = math.atan2(ay - self.y, ax - self.x)
        err = wrap(bearing - self.th)
        if abs(err) > math.radians(5) and self.v == 0.0 and d > 0.05:
            self._turn(err, dt)  # on the spot towards the goal first
            self._checker(goal)
            return
        if self.detour == 0.0 and self._gap_ahead() <= DETECT:  # something in the way
            if self.blocked_since is None:
                self.blocked_since = self.t
                self.log("obstacle", gap=self._gap_ahead(), pose=[self.x, self.y, self.th])
            self._brake(dt, BRAKE)
            if self.v == 0.0 and self.t - self.blocked_since >= DETOUR_AFTER:
                self.detour = HALF_WIDTH + self.obstacle[3] / 2 + 0.3
                self.log("detour", goal=goal.goal_id.hex(), pose=[self.x, self.y, self.th])
            self._checker(goal)
            return
        self.th = wrap(self.th + max(-TURN_RATE * dt, min(TURN_RATE * dt, err)))
        self.v = min(V_MAX, math.sqrt(2 * ACCEL * d), self.v + ACCEL * dt)
        advance = min(self.v * dt, d)
        self.x += advance * math.cos(bearing)
        self.y += advance * math.sin(bearing)
        self.w = 0.0
        if advance >= d - 1e-9:
            self.x, self.y, self.v = ax, ay, 0.0
        self._checker(goal)

    def _turn(self, err: float, dt: float) -> None:
        turn = max(-TURN_RATE * dt, min(TURN_RATE * dt, err))
        self.th = wrap(self.th + turn)
        self.w = turn / dt if abs(turn) > 1e-12 else 0.0
        self.v = 0.0

    def _brake(self, dt: float, rate: float = BRAKE) -> None:
        self.w = 0.0
        if self.v <= 0.0:
            self.v = 0.0
            return
        v = max(0.0, self.v - rate * dt)
        advance = (self.v + v) / 2 * dt
        self.x += advance * math.cos(self.th)
        self.y += advance * math.sin(self.th)
        self.v = v

    def _checker(self, goal: Goal) -> None:
        """Nav2's stateful simple goal checker on the goal (not on where the robot aims)."""
        if goal is not self.active:
            return
        gx, gy, gth = goal.pose
        goal.xy_reached = goal.xy_reached or math.hypot(gx - self.x, gy - self.y) <= XY_TOLERANCE
        if goal.xy_reached and abs(wrap(gth - self.th)) <= YAW_TOLERANCE:
            self._finish(goal, SUCCEEDED)

    def _rest(self) -> None:
        """Log the true pose at which the robot came to rest (the tests' ground truth)."""
        goal = self.goals[-1] if self.goals else None
        at_aim = False
        if goal is not None:
            ax, ay, ath = self._aim(goal)
            at_aim = math.hypot(ax - self.x, ay - self.y) < 1e-6 and abs(wrap(ath - self.th)) < 1e-6
        self.log("rest", number=goal.number if goal else 0, at_aim=at_aim, blocked=self.blocked_since is not None, pose=[self.x, self.y, self.th])  # fmt: skip

    # --- publication ----------------------------------------------------------------

    def _pose(self, stamp_ns: int, x: float, y: float, th: float, frame: str) -> Any:
        w = self.wire
        header = w.new("std_msgs/msg/Header", stamp=self._stamp(stamp_ns), frame_id=frame)
        pose = w.new(
            "geometry_msgs/msg/Pose",
            position=w.new("geometry_msgs/msg/Point", x=x, y=y, z=0.0),
            orientation=w.new(
                "geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2)
            ),
        )
        return header, pose

    def publish(self, step: int) -> None:
        stamp = self.t0_ns + round(self.t * 1e9)
        noise = self.args.noise
        header, pose = self._pose(
            stamp,
            self.x + self.rng.gauss(0.0, noise),
            self.y + self.rng.gauss(0.0, noise),
            self.th + math.radians(self.rng.gauss(0.0, noise * 50)),
            "world",
        )
        self._put("mocap", self.wire.new("geometry_msgs/msg/PoseStamped", header=header, pose=pose))
        if step % 2 == 0:
            w = self.wire
            header, pose = self._pose(stamp, self.x, self.y, self.th, "odom")
            vec = lambda x=0.0, z=0.0: w.new("geometry_msgs/msg/Vector3", x=x, y=0.0, z=z)  # noqa: E731
            odom = w.new(
                "nav_msgs/msg/Odometry",
                header=header,
                child_frame_id="base_link",
                pose=w.new(
                    "geometry_msgs/msg/PoseWithCovariance", pose=pose, covariance=np.zeros(36)
                ),
                twist=w.new(
                    "geometry_msgs/msg/TwistWithCovariance",
                    twist=w.new(
                        "geometry_msgs/msg/Twist", linear=vec(x=self.v), angular=vec(z=self.w)
                    ),
                    covariance=np.zeros(36),
                ),
            )
            self._put("odom", odom)
        goal = self.active
        if goal is not None and step % 5 == 0:
            w = self.wire
            header, pose = self._pose(stamp, self.x, self.y, self.th, "map")
            duration = w.new("builtin_interfaces/msg/Duration", sec=0, nanosec=0)
            feedback = w.new(
                f"{NAV}_Feedback",
                current_pose=w.new("geometry_msgs/msg/PoseStamped", header=header, pose=pose),
                navigation_time=duration,
                estimated_time_remaining=duration,
                number_of_recoveries=0,
                distance_remaining=math.hypot(goal.pose[0] - self.x, goal.pose[1] - self.y),
            )
            self._put("feedback", w.new(f"{NAV}_FeedbackMessage", goal_id=self._uuid(goal.goal_id), feedback=feedback))  # fmt: skip

    # --- main loop ------------------------------------------------------------------

    def run(self) -> None:
        self.open()
        dt = 1.0 / self.args.rate
        self.log("ready", convention=self.wire.convention, distro=self.wire.distro)
        step, next_wall = 0, time.monotonic()
        moving = False
        while not self.stop.is_set():
            with self.lock:
                before = (self.x, self.y, self.th)
                self.step(dt)
                now_moving = (self.x, self.y, self.th) != before
                if moving and not now_moving:
                    self._rest()
                moving = now_moving
                self.t = round(self.t + dt, 9)
                self.publish(step)
            step += 1
            next_wall += dt / self.args.speed_factor
            lag = next_wall - time.monotonic()
            if lag > 0:
                time.sleep(lag)
            elif lag < -0.5:  # far behind (a busy host): slow the simulation, do not burst
                next_wall = time.monotonic()
        with self.lock:
            active = self.active.goal_id.hex() if self.active else None
            self.log("exit", active=active, moving=self.v != 0.0 or self.w != 0.0, pose=[self.x, self.y, self.th])  # fmt: skip
            for goal in self.goals:
                for req in goal.waiters:
                    req.drop()
        for entity in self.entities:
            entity.undeclare()
        self.session.close()
        self.log_file.close()


class _Request:
    """A service request; the reply goes on the server's own key with, in the rmw_zenoh
    convention, the request's sequence number and client GID as rmw_zenoh's replies do."""

    def __init__(self, twin: Twin, query: Any, key: str, meta: tuple[int, bytes] | None) -> None:
        self.twin, self.query, self.key, self.meta = twin, query, key, meta
        self.payload = query.payload.to_bytes() if query.payload is not None else b""

    def reply(self, msg: Any) -> None:
        wire = self.twin.wire
        seq, gid = self.meta if self.meta else (None, None)
        self.query.reply(self.key, wire.encode(msg), attachment=wire.attachment(seq, gid))
        self.query.drop()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--connect", required=True)
    parser.add_argument("--convention", choices=("ros2dds", "rmw_zenoh"), required=True)
    parser.add_argument("--distro", choices=("humble", "jazzy"), default="jazzy")
    parser.add_argument("--namespace", default="")
    parser.add_argument("--domain", type=int, default=0)
    parser.add_argument("--ground-truth", default="vrpn_mocap/robot/pose")
    parser.add_argument("--rate", type=float, default=50.0, help="Hz (simulated) of motion capture")
    parser.add_argument("--speed-factor", type=float, default=4.0)
    parser.add_argument("--noise", type=float, default=0.0002, help="m (deg: 50 x this)")
    parser.add_argument("--abort-every", type=int, default=0)
    parser.add_argument("--obstacle", default=None, help="x,y,length,width of a box (m)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--log", required=True)
    twin = Twin(parser.parse_args(argv))
    signal.signal(signal.SIGTERM, lambda *_: twin.stop.set())
    signal.signal(signal.SIGINT, lambda *_: twin.stop.set())
    twin.run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
