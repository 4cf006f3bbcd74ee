"""Pre-flight check of a robot over Zenoh (``isoplan check``; ``isoplan run`` before its first
trial): is every key of the lab profile alive, at what rate, latency, frame and type, and does
the goal interface answer - with the fix for each problem found (docs/zenoh.md, "Pre-flight").

For a sampling window (``window`` s, as ``ros2 topic hz`` measures) it listens on every topic
the profile names, in any type and type hash (``<domain>/<topic>/*/*`` with rmw_zenoh, the
topic's key through zenoh-bridge-ros2dds), on the same topic names under any namespace or
domain and on every topic of the expected types (to name the key that was meant, without
pulling the robot's other traffic over the link), on ``tf``/``tf_static`` (the goal frame in
the robot's TF tree), and reads the ROS graph from the liveliness tokens of rmw_zenoh and of
the bridge (``ros_graph.py``). Rates are taken on the publisher's clock (``header.stamp``) when
the samples are stamped, else on the receive clock; latency is receive time minus stamp, and
a clock that runs ahead, far behind or at another pace than this PC's is a warning.

The goal interface is probed without moving the robot (``preflight_probes.ActionProbe``):
``goal: action`` asks each navigation action's ``get_result`` for a random goal id (a server
answers an unknown goal at once with status UNKNOWN; rclcpp does) and checks ``send_goal`` and
``cancel_goal``; ``goal: topic`` and ``cmd_vel`` check that a subscriber
matches the key isoplan would publish on. Nothing is ever published to the robot.

What the plan needs decides whether a problem fails the check (``error``) or is reported
(``warning``): ground truth, odometry (when named) and the goal interface always; ground truth
at ``min_sampling_rate`` for clause 8 (ISO 18646-2 8.2, 10 Hz by default) and with gaps below
``timeouts.ground_truth_gap``; the map for clause 10 trials; NavigateThroughPoses for
continuous paths.
"""

from __future__ import annotations

import contextlib
import re
import time
from collections.abc import Iterable
from typing import Any

import numpy as np
from isoplan.backends import rosio
from isoplan.spec.errors import BackendUnavailable, TrialAborted
from isoplan.spec.lab_profile import LabProfile

from .keys import (
    HUMBLE_HASH,
    TRIAL_CHANNEL,
    KeyScheme,
    dds_type_name,
    strip_slashes,
    type_hash,
)
from .link import LinkSettings, open_session, zenoh_reason
from .operator import offer_trial
from .preflight_probes import ActionProbe, KeyLog, Probe, sample_rate
from .preflight_report import KeyResult, Needs, PreflightReport, Problem
from .ros_graph import GraphEntity, parse_token, ros_type_name
from .streams import declare_subscriber

__all__ = ["WINDOW", "KeyResult", "Needs", "PreflightReport", "Problem", "check_robot"]

WINDOW = 3.0
"""s of sampling by default (wall clock)."""
FUTURE_LIMIT = 0.005
"""s: stamps further ahead of the receive time than this mean the robot's clock is ahead."""
STALE_LIMIT = 1.0
"""s: a median latency above this means clocks differ (or the publisher sends old data)."""
PACE_LIMIT = 0.05
"""Relative difference between the publisher's clock and this PC's over the window above
which the clocks run at different paces (simulated time, a drifting clock)."""
ROS_NAME = re.compile(r"[A-Za-z0-9_]+(/[A-Za-z0-9_]+)*")
"""A topic or action name as isoplan puts it in a key (no leading slash)."""
SETTLE = 1.0
"""s (wall clock) between a simulated robot's reply to the trial offer and the window: the
world was built while its loop stood still, and its clock catches up (up to 0.5 s;
``simrobot.py`` re-anchors beyond) before its rates and latency are its own."""


def check_robot(
    link: LinkSettings,
    profile: LabProfile,
    *,
    needs: Needs | None = None,
    window: float = WINDOW,
    offer: Any = None,
) -> PreflightReport:
    """Run the pre-flight check; ``offer``: a Trial offered on the emulated operator channel
    first, so that a simulated robot builds its world and publishes (a real robot has no such
    channel). Raises ``BackendUnavailable`` when the Zenoh session cannot be opened."""
    needs = needs or Needs()
    try:
        session = open_session(link)
    except BackendUnavailable as exc:
        raise BackendUnavailable(
            f"{exc}\nno Zenoh router or robot answers there: start the router (zenohd, "
            "rmw_zenohd, or zenoh-bridge-ros2dds with -l), or fix --connect"
        ) from exc
    import zenoh

    try:
        return _Check(session, link, profile, needs, window).run(offer)
    except zenoh.ZError as exc:
        raise BackendUnavailable(
            f"Zenoh refused the pre-flight check: {zenoh_reason(exc)}"
        ) from exc
    finally:
        session.close()


class _Check:
    """One pre-flight check on an open session (``check_robot``)."""

    def __init__(
        self, session: Any, link: LinkSettings, profile: LabProfile, needs: Needs, window: float
    ) -> None:
        self.session, self.link, self.profile, self.needs = session, link, profile, needs
        self.window = float(window)
        self.keys = KeyScheme.from_profile(profile)
        self.problems: list[Problem] = []
        self.entities: list[Any] = []
        self.graph: list[GraphEntity] = []
        self._attachment_named = False
        self.offer_unanswered = False
        """A trial was offered and no simulated robot answered (a real robot never does)."""

    # wire --------------------------------------------------------------------------------

    def _topic_key(self, topic: str) -> str:
        """The key expression of ``topic`` in any type and hash."""
        base = self.keys._topic(topic)
        return f"{self.keys.domain_id}/{base}/*/*" if self.keys.attached else base

    def _listen(self, result: KeyResult, latched: bool, probe: Probe | None = None) -> Probe:
        probe = probe or Probe(result, self.keys.attached)
        self.entities.append(declare_subscriber(self.session, result.zenoh_key, probe, latched=latched))  # fmt: skip
        return probe

    def _valid(self, key: str, name: str) -> bool:
        """Whether ``name`` (the profile's ``key``) is a ROS name isoplan can put in a Zenoh
        key; if not, the problem is named and the key is not listened on."""
        if ROS_NAME.fullmatch(strip_slashes(name)):
            return True
        self.problems.append(
            Problem(
                key,
                "error",
                f"{name!r} is not a ROS name (letters, digits, _ and / only)",
                f"fix {key} in the lab profile ('ros2 topic list' / 'ros2 action list' on the robot)",
            )
        )
        return False

    def _hint_keys(self, topics: list[tuple[str, str]]) -> list[str]:
        """Key expressions that hear the profile's topics under any namespace (and, with
        rmw_zenoh, on any domain) and every topic of their types: what names the key that was
        meant, without pulling the robot's other traffic (images, scans) over the link."""
        exprs: dict[str, None] = {}
        for topic, msgtype in topics:
            last = strip_slashes(topic).rsplit("/", 1)[-1]
            if self.keys.attached:
                exprs[f"*/**/{last}/*/*"] = None
                exprs[f"{self.keys.domain_id}/**/{dds_type_name(msgtype)}/*"] = None
            else:
                exprs[f"**/{last}"] = None
        return list(exprs)

    def _read_graph(self) -> list[GraphEntity]:
        with contextlib.suppress(Exception):  # a session without liveliness: no graph
            replies = self.session.liveliness().get("@ros2_lv/**", timeout=min(self.window, 2.0))
            found = (parse_token(str(r.ok.key_expr)) for r in replies if r.ok is not None)
            # another ROS domain's entities are not this robot's (its keys hint at them)
            return [e for e in found if e is not None and e.domain in (None, self.keys.domain_id)]
        return []

    def _offer(self, trial: Any) -> None:
        """The emulated operator channel: a simulated robot sets the trial's world up."""
        key = self.keys.isoplan_key(TRIAL_CHANNEL)
        try:
            answer = offer_trial(self.session, key, trial, self.profile.timeouts.reconnect)
        except TrialAborted as exc:
            self.problems.append(
                Problem(
                    "isoplan/trial",
                    "error",
                    str(exc),
                    "check the plan against the simulated robot (isoplan sim-robot --plan PLAN)",
                )
            )
            return
        self.offer_unanswered = answer is None
        if answer is not None:
            time.sleep(SETTLE)

    # the check ----------------------------------------------------------------------------

    def run(self, offer: Any) -> PreflightReport:
        """Listen for the window, probe the goal interface, then judge every key."""
        if offer is not None:
            self._offer(offer)
        wide = KeyLog()
        inbound = self._inbound(wide)
        tf = KeyResult("tf", "tf", self._topic_key("tf"), "in", rosio.TF_MESSAGE, False)
        tf_probe = self._listen(tf, False)
        static = KeyResult("tf", "tf_static", self._topic_key("tf_static"), "in", tf.expected_type, False)  # fmt: skip
        self._listen(static, True, tf_probe)  # transient local: both fill one tree
        outbound = [(r, self._publisher(r.zenoh_key)) for r in self._outbound()]
        actions = self._actions()
        began = time.monotonic()
        for _, probe in actions:
            probe.start()
        self.graph = self._read_graph()
        time.sleep(max(0.0, self.window - (time.monotonic() - began)))
        if not self.graph:
            self.graph = self._read_graph()
        for _, probe in actions:
            probe.join()
        matched = [bool(pub.matching_status.matching) for _, pub in outbound]
        for entity in self.entities:
            with contextlib.suppress(Exception):
                entity.undeclare()
        heard = dict(wide.keys)
        results: list[KeyResult] = []
        for result, probe in inbound:
            self._judge_inbound(result, probe, heard)
            results.append(result)
        results.append(self._judge_tf(tf, tf_probe, results))
        for (result, _), matching in zip(outbound, matched, strict=True):
            self._judge_outbound(result, matching)
            results.append(result)
        for result, probe in actions:
            self._judge_action(result, probe)
            probe.close()
            results.append(result)
        if not heard and not self.graph:
            self._nothing_at_all()
        return PreflightReport(
            self.link.describe(), self.keys.convention, self.window, results, self.problems,
            self.needs, len(self.graph),
        )  # fmt: skip

    def _inbound(self, wide: KeyLog) -> list[tuple[KeyResult, Probe]]:
        """Listen on the topics the robot publishes (and, into ``wide``, on their names
        elsewhere); the map is needed for clause 10 only."""
        import zenoh

        topics = self.profile.topics
        named = [
            ("topics.ground_truth", topics.ground_truth, rosio.POSE_STAMPED, True),
            ("topics.odom", topics.odom, rosio.ODOMETRY, True),
            ("topics.map", topics.map, rosio.OCCUPANCY_GRID, self.needs.map),
            *((f"topics.{s.profile_key}", getattr(topics, s.profile_key), s.msgtype, False) for s in rosio.CONDITION_TOPICS),
        ]  # fmt: skip
        if self.needs.map and not topics.map:
            self.problems.append(
                Problem(
                    "topics.map",
                    "error",
                    "the plan's mapping trials (clause 10) need the robot's map; topics.map is null",
                    "set topics.map to the robot's map topic (Nav2: map)",
                )
            )
        named = [n for n in named if n[1] and self._valid(n[0], n[1])]
        for expr in self._hint_keys([(t, m) for _, t, m, _ in named]):
            sub = self.session.declare_subscriber(expr, wide, allowed_origin=zenoh.Locality.REMOTE)
            self.entities.append(sub)
        inbound = []
        for key, topic, msgtype, needed in named:
            r = KeyResult(key, strip_slashes(topic), self._topic_key(topic), "in", msgtype, needed)
            inbound.append((r, self._listen(r, latched=msgtype == rosio.OCCUPANCY_GRID)))
        return inbound

    def _outbound(self) -> list[KeyResult]:
        """The keys isoplan publishes on: the goal topic (``goal: topic``) and ``cmd_vel``."""
        topics, out = self.profile.topics, []
        if self.profile.goal == "topic" and self._valid("topics.goal", topics.goal):
            key = self.keys.publish_key(topics.goal, rosio.POSE_STAMPED)
            out.append(KeyResult("topics.goal", strip_slashes(topics.goal), key, "out", rosio.POSE_STAMPED, True))  # fmt: skip
        if topics.cmd_vel and self._valid("topics.cmd_vel", topics.cmd_vel):
            key = self.keys.publish_key(topics.cmd_vel, rosio.TWIST)
            out.append(KeyResult("topics.cmd_vel", strip_slashes(topics.cmd_vel), key, "out", rosio.TWIST, False))  # fmt: skip
        return out

    def _actions(self) -> list[tuple[KeyResult, ActionProbe]]:
        """``goal: action``: a probe per navigation action; NavigateThroughPoses is needed
        for continuous paths only."""
        from .action import NAVIGATE_THROUGH_POSES, NAVIGATE_TO_POSE

        p = self.profile
        if p.goal != "action":
            return []
        todo = [("actions.navigate_to_pose", p.actions.navigate_to_pose, NAVIGATE_TO_POSE, True)]
        if p.actions.navigate_through_poses:
            todo.append(("actions.navigate_through_poses", p.actions.navigate_through_poses, NAVIGATE_THROUGH_POSES, self.needs.through_poses))  # fmt: skip
        out = []
        for key, name, kind, needed in todo:
            if not self._valid(key, name):
                continue
            probe = ActionProbe(self.session, self.keys, name, kind, p)
            key_expr = probe.client.key["get_result"]
            out.append((KeyResult(key, strip_slashes(name), key_expr, "action", kind, needed), probe))  # fmt: skip
        return out

    def _publisher(self, key: str) -> Any:
        import zenoh

        # never put on; REMOTE: this session's own subscribers do not count as a match
        pub = self.session.declare_publisher(key, allowed_destination=zenoh.Locality.REMOTE)
        self.entities.append(pub)
        return pub

    def _problem(self, result: KeyResult, what: str, fix: str, *, level: str | None = None) -> None:
        self.problems.append(
            Problem(result.key, level or ("error" if result.needed else "warning"), what, fix)
        )

    # judging ------------------------------------------------------------------------------

    def _judge_inbound(self, r: KeyResult, probe: Probe, heard: dict[str, int]) -> None:
        with probe.lock:
            recv, stamps = list(probe.recv), list(probe.stamps)
            frames, children, keys = dict(probe.frames), dict(probe.child_frames), dict(probe.keys)
            gids, undecodable, error = set(probe.gids), probe.undecodable, probe.first_error
        r.samples = len(recv)
        r.alive = r.samples > 0
        r.frames, r.child_frames = sorted(frames), sorted(children)
        publishers = [
            e for e in self.graph if e.kind == "MP" and e.name == self.keys._topic(r.name)
        ]
        self._judge_types(r, keys, publishers)
        r.publishers = len(gids) or len({(e.node, e.source) for e in publishers})
        if undecodable and not r.samples:
            self._problem(
                r,
                f"{undecodable} samples on {r.zenoh_key} are not a {r.expected_type} ({error})",
                f"point {r.key} at a {r.expected_type} topic, or publish that type",
            )
            return
        if not r.alive and not keys:
            self._dead(r, heard, publishers)
            return
        if not r.alive:
            return  # a wrong type, already named
        self._judge_timing(r, recv, stamps)
        self._judge_frames(r, frames)
        if probe.missing_attachment:
            self._problem(
                r,
                f"{probe.missing_attachment} samples without the rmw_zenoh attachment",
                "ROS drops them too: is this topic published by a bridge? then set convention: ros2dds",
                level="warning",
            )
        if probe.bad_attachment:
            self._problem(
                r,
                f"{probe.bad_attachment} samples with an attachment isoplan cannot read, and a "
                f"run refuses them ({probe.attachment_error})",
                "check the robot's rmw_zenoh release against docs/zenoh.md; a bridge's topics "
                "need convention: ros2dds",
            )
        self._judge_attachment(r, probe)

    def _judge_attachment(self, r: KeyResult, probe: Probe) -> None:
        """rmw_zenoh: the attachment isoplan emits (``attachment``) against the robot's."""
        with probe.lock:
            styles = sorted(probe.styles - {""})
        setting = self.profile.attachment
        if setting == "auto" or not styles or setting in styles or self._attachment_named:
            return
        self._attachment_named = True
        self.problems.append(
            Problem(
                "attachment",
                "error",
                f"the robot sends the {styles[0]} rmw_zenoh attachment on {r.name}, the profile "
                f"has isoplan send the {setting} one: its goals and queries would be dropped",
                f"set attachment: {styles[0]} (or auto) in the lab profile",
            )
        )

    def _judge_tf(self, r: KeyResult, probe: Probe, inbound: list[KeyResult]) -> KeyResult:
        """The goal frame (``frame_id``) and the odometry's frame in the robot's TF tree."""
        with probe.lock:
            edges, r.samples = set(probe.edges), len(probe.recv)
        r.alive = bool(edges)
        frames = {f for edge in edges for f in edge}
        roots = sorted({p for p, _ in edges} - {c for _, c in edges})
        r.frames = roots
        r.types = [r.expected_type] if r.alive else []
        r.detail = ", ".join(f"{p} -> {c}" for p, c in sorted(edges))
        if not r.alive:
            r.detail = "no TF heard: the goal frame is not checked against the robot's TF tree"
            return r
        goal = self.profile.frame_id
        if goal not in frames:
            self.problems.append(
                Problem(
                    "frame_id",
                    "error",
                    f"the goal frame {goal!r} is not a frame of the robot's TF tree ({', '.join(sorted(frames))}): goals would go to the wrong frame",
                    f"set frame_id: {roots[0] if roots else 'map'} in the lab profile (the robot's global frame, Nav2's global_frame)",
                )
            )
        for k in inbound:
            if k.key == "topics.odom" and k.frames and k.frames[0] not in frames:
                self._problem(
                    k,
                    f"odometry in frame {k.frames[0]!r}, not in the robot's TF tree ({', '.join(sorted(frames))})",
                    "check the robot's odom_frame_id / the topic named in topics.odom",
                    level="warning",
                )
        return r

    def _judge_types(
        self, r: KeyResult, keys: dict[str, int], publishers: list[GraphEntity]
    ) -> None:
        """Types and hashes from the keys (rmw_zenoh), the bridge's graph or the payload."""
        if self.keys.attached:
            seen = {k.rsplit("/", 2)[-2]: k.rsplit("/", 1)[-1] for k in keys if k.count("/") >= 2}
            r.types = sorted({ros_type_name(t) or t for t in seen})
            r.hashes = sorted(set(seen.values()))
            r.type_source = "key"
        elif publishers:
            r.types = sorted({e.msgtype for e in publishers if e.msgtype})
            r.type_source = "graph"
        elif r.samples:
            r.types, r.type_source = [r.expected_type], "payload decodes"
        others = [t for t in r.types if t != r.expected_type]
        if others:
            self._problem(
                r,
                f"{r.name} carries {', '.join(others)}; isoplan reads {r.expected_type}",
                f"point {r.key} at a {r.expected_type} topic (or publish one, e.g. with a relay node)",
            )
        if self.keys.attached and r.expected_type in r.types:
            self._judge_hash(r, r.hashes)

    def _judge_hash(self, r: KeyResult, hashes: Iterable[str]) -> None:
        ours = type_hash(r.expected_type, self.profile.ros_distro)
        theirs = [h for h in hashes if h != ours and h != "*"]
        if not theirs:
            return
        if theirs[0] == HUMBLE_HASH:
            fix = "the robot runs ROS 2 Humble: set ros_distro: humble in the lab profile"
        elif ours == HUMBLE_HASH:
            fix = "the robot's keys carry RIHS01 hashes (Jazzy or later): set ros_distro: jazzy (or its distribution)"
        else:
            fix = (
                "the robot's message definitions differ from ros_distro "
                f"{self.profile.ros_distro!r}: set the robot's distribution in ros_distro"
            )
        self._problem(
            r,
            f"type hash {theirs[0]} of {r.name}, expected {ours} for ros_distro {self.profile.ros_distro!r}",
            fix,
        )

    def _dead(self, r: KeyResult, heard: dict[str, int], publishers: list[GraphEntity]) -> None:
        """Nothing on the key: name a publisher that sends nothing, or the key that was meant."""
        if publishers:
            who = ", ".join(
                sorted(
                    {
                        e.node
                        if e.source == "rmw_zenoh"
                        else "a ROS node behind zenoh-bridge-ros2dds"
                        for e in publishers
                    }
                )
            )
            if r.key == "topics.map":  # a SLAM node publishes once it maps; trials wait
                self._problem(
                    r,
                    f"{who} declares {r.name} but sent no map yet (none in its cache either)",
                    "fine for a SLAM node that publishes once it maps (mapping trials wait "
                    "for a fresh map); a map_server's map would be here: check it",
                    level="warning",
                )
                return
            self._problem(
                r,
                f"dead publisher: {who} declares {r.name} but sent nothing in {self.window:g} s",
                f"the publishing node is stuck or publishes only on change: check it with "
                f"'ros2 topic hz /{r.name}' on the robot",
            )
            return
        wanted = strip_slashes(r.name)
        similar = sorted(k for k in heard if self._same_topic(k, wanted))
        if similar:
            hint = similar[0]
            self._problem(
                r,
                f"nothing on {r.zenoh_key}; heard the same topic on {hint}",
                self._key_fix(r, hint),
            )
            return
        where = (
            "the bridge (zenoh-bridge-ros2dds)"
            if not self.keys.attached
            else "the robot (rmw_zenoh)"
        )
        fix = (
            f"wrong topic name or namespace in {r.key}, or its publisher is down; "
            f"'ros2 topic list' on the robot shows the names {where} serves"
        )
        others = self._published_as(r.expected_type, heard)
        if others:
            ns = self.keys.namespace
            rel = [t[len(ns) + 1 :] if ns and t.startswith(ns + "/") else t for t in others]
            fix = (
                f"{r.expected_type.rsplit('/', 1)[-1]} is published on {', '.join(others[:3])}: "
                f"set {r.key}: {rel[0]} if that is the one"
            )
        self._problem(r, f"nothing published on {r.zenoh_key} in {self.window:g} s", fix)

    def _published_as(self, msgtype: str, heard: dict[str, int]) -> list[str]:
        """Topics of this domain published in ``msgtype``: from the keys (rmw_zenoh), else
        from the graph (the bridge's or rmw_zenoh's publishers)."""
        topics = {e.name for e in self.graph if e.kind == "MP" and e.msgtype == msgtype}
        for key in heard:
            domain, topic = self._split(key)
            if (
                domain == str(self.keys.domain_id)
                and ros_type_name(key.rsplit("/", 2)[-2]) == msgtype
            ):
                topics.add(topic)
        return sorted(topics)

    def _split(self, key: str) -> tuple[str | None, str]:
        """(ROS domain or None, topic) of a data key (rmw_zenoh: domain/topic/type/hash)."""
        parts = key.split("/")
        if self.keys.attached and len(parts) >= 4 and "::" in parts[-2]:
            return parts[0], "/".join(parts[1:-2])
        return None, key

    def _same_topic(self, key: str, wanted: str) -> bool:
        """``key`` carries ``wanted`` (or its last two segments) on another domain or under
        another namespace than the profile's."""
        domain, topic = self._split(key)
        own = self.keys._topic(wanted)
        if domain is not None and domain != str(self.keys.domain_id):
            return topic in (own, wanted)
        tail = "/".join(wanted.split("/")[-2:])
        return topic != own and (
            topic in (wanted, tail) or topic.endswith(("/" + wanted, "/" + tail))
        )

    def _key_fix(self, r: KeyResult, heard: str) -> str:
        domain, topic = self._split(heard)
        if domain is not None and domain != str(self.keys.domain_id):
            return f"the robot is on ROS domain {domain}: set domain_id: {domain}"
        wanted = strip_slashes(r.name)
        if topic.endswith("/" + wanted):
            ns = topic[: -len(wanted) - 1]
            return f"the robot's namespace is {ns!r}: set namespace: {ns} (now {self.keys.namespace!r})"
        if topic == wanted:
            return "the topic is not under the namespace: set namespace: '' (or fix the bridge's namespace)"
        rel = (
            topic[len(self.keys.namespace) + 1 :]
            if self.keys.namespace and topic.startswith(self.keys.namespace + "/")
            else topic
        )
        return f"set {r.key}: {rel}"

    def _judge_timing(self, r: KeyResult, recv: list[int], stamps: list[int]) -> None:
        p = self.profile
        stamped = [s for s in stamps if s]
        recv_rate, _, recv_gap = sample_rate(recv)
        r.receive_rate_hz = recv_rate
        if len(stamped) == len(stamps) and len(stamps) >= 2 and all(np.diff(stamps) > 0):
            r.rate_hz, r.rate_resolution_hz, r.max_gap_s = sample_rate(stamps)
            r.rate_clock = "stamp"
            latency = (np.asarray(recv, dtype=np.int64) - np.asarray(stamps, dtype=np.int64)) / 1e9
            r.latency_ms = float(np.median(latency)) * 1e3
            r.latency_p95_ms = float(np.percentile(latency, 95)) * 1e3
            self._judge_clock(r, latency, recv, stamps)
        else:
            r.rate_hz, r.rate_resolution_hz, r.max_gap_s = sample_rate(recv)
            r.rate_clock = "receive"
            if stamps and len(stamped) < len(stamps) and r.key == "topics.ground_truth":
                self._problem(
                    r,
                    f"{len(stamps) - len(stamped)} of {len(stamps)} samples unstamped (header.stamp 0)",
                    "stamp the motion capture at capture time (vrpn_mocap does): the receive time stands in, "
                    "and its delays become measurement error",
                    level="warning",
                )
        if r.key == "topics.map":
            return  # latched or periodic: no rate to reach
        if r.samples == 1:
            self._problem(
                r,
                f"one sample in {self.window:g} s: no rate measured",
                "lengthen the window (--window) or check the publisher's rate",
                level="warning",
            )
        if r.key == "topics.ground_truth":
            need = self.needs.ground_truth_hz
            if (
                need is not None
                and r.rate_hz is not None
                and r.rate_hz + (r.rate_resolution_hz or 0) < need
            ):
                self._problem(
                    r,
                    f"ground truth at {r.rate_hz:.1f} Hz, below the {need:g} Hz clause 8 needs (min_sampling_rate)",
                    "raise the motion-capture rate (vrpn_mocap update_frequency, the tracker's frame rate)",
                )
            declared = self.needs.declared_hz
            if (
                declared is not None
                and r.rate_hz is not None
                and abs(r.rate_hz - declared)
                > max(0.05 * declared, 2 * (r.rate_resolution_hz or 0))
            ):
                self._problem(
                    r,
                    f"ground truth at {r.rate_hz:.1f} Hz, the plan declares facility.measurement.rate {declared:g} Hz",
                    "set facility.measurement.rate to the rate delivered (the report states it), or fix the tracker",
                    level="warning",
                )
            gap = r.max_gap_s
            if gap is not None and gap > p.timeouts.ground_truth_gap:
                self._problem(
                    r,
                    f"ground-truth gap of {gap:.2f} s > timeouts.ground_truth_gap {p.timeouts.ground_truth_gap:g} s: trials would abort",
                    "fix the tracking (markers occluded? rate?) or raise timeouts.ground_truth_gap",
                )
        elif (
            r.key == "topics.odom" and recv_gap is not None and recv_gap > p.timeouts.robot_silence
        ):
            self._problem(
                r,
                f"odometry silent for {recv_gap:.2f} s > timeouts.robot_silence {p.timeouts.robot_silence:g} s",
                "check the robot's odometry publisher or raise timeouts.robot_silence",
            )

    def _judge_clock(
        self, r: KeyResult, latency: np.ndarray, recv: list[int], stamps: list[int]
    ) -> None:
        median = float(np.median(latency))
        span_recv = (recv[-1] - recv[0]) / 1e9
        pace = 1.0
        if span_recv > 0.5:  # least-squares slope: robust to the delivery jitter at both ends
            r_s = (np.asarray(recv, dtype=np.int64) - recv[0]) / 1e9
            pace = float(
                np.polyfit(r_s, (np.asarray(stamps, dtype=np.int64) - stamps[0]) / 1e9, 1)[0]
            )
        if abs(pace - 1.0) > PACE_LIMIT:
            r.latency_ms = r.latency_p95_ms = None  # not a delay: two clocks apart
            r.detail = f"stamp clock at {pace:.2f}x this PC's"
            self._problem(
                r,
                f"{r.name} stamps advance {pace:.2f} s per s of this PC's clock",
                "a simulated clock (use_sim_time) or a drifting clock: latency is not measurable; "
                "trial times follow the stamps",
                level="warning",
            )
        elif median < -FUTURE_LIMIT:
            self._problem(
                r,
                f"{r.name} stamps are {-median * 1e3:.1f} ms ahead of this PC's clock",
                "synchronise the robot's and this PC's clocks (chrony/NTP); latency is then measurable",
                level="warning",
            )
        elif median > STALE_LIMIT:
            self._problem(
                r,
                f"{r.name} stamps are {median:.2f} s behind this PC's clock",
                "synchronise the clocks (chrony/NTP), or the publisher sends old data",
                level="warning",
            )

    def _judge_frames(self, r: KeyResult, frames: dict[str, int]) -> None:
        if len(frames) > 1:
            self._problem(
                r,
                f"{r.name} arrives in several frames: {', '.join(sorted(frames))}",
                "two publishers share the topic: stop one, or give each its own topic",
            )
        if r.key == "topics.map" and frames:
            frame = max(frames, key=frames.get)
            if frame != self.profile.frame_id:
                self._problem(
                    r,
                    f"map in frame {frame!r}, the profile's frame_id is {self.profile.frame_id!r}: goals would go to the wrong frame",
                    f"set frame_id: {frame} in the lab profile (the robot's map frame)",
                    level="error",
                )
        if r.key == "topics.ground_truth" and "" in frames:
            self._problem(
                r,
                "ground truth with an empty frame_id",
                "set the motion-capture frame_id (vrpn_mocap frame_id)",
                level="warning",
            )

    def _judge_outbound(self, r: KeyResult, matching: bool) -> None:
        r.alive = matching
        subs = [e for e in self.graph if e.kind == "MS" and e.name == self.keys._topic(r.name)]
        r.types = sorted({e.msgtype for e in subs if e.msgtype})
        r.type_source = "graph" if subs else ""
        r.hashes = sorted({e.type_hash for e in subs if e.type_hash})
        r.publishers = len(subs)
        r.detail = "subscriber matched" if r.alive else "no subscriber"
        if r.alive:
            return
        if self.keys.attached and r.hashes:
            self._judge_hash(r, r.hashes)
            return
        what = "goals" if r.key == "topics.goal" else "the zero Twist that stops the robot"
        self._problem(
            r,
            f"nobody subscribes to {r.zenoh_key}: {what} would reach no one",
            f"check {r.key} and the namespace against 'ros2 topic list' on the robot"
            + (
                "; with goal: action Nav2 takes goals on its action"
                if r.key == "topics.goal"
                else ""
            ),
        )

    def _judge_action(self, r: KeyResult, probe: ActionProbe) -> None:
        r.alive = probe.answered
        r.latency_ms = probe.round_trip_ms
        served = dict(probe.matching)
        name = self.keys._topic(r.name)
        servers = [
            e for e in self.graph
            if e.kind in ("SS", "AS") and (e.name == name or e.name.startswith(name + "/"))
        ]  # fmt: skip
        if self.keys.attached:  # send_goal: from the graph, when the robot declares one
            ros_graph = any(e.source == "rmw_zenoh" for e in self.graph)
            served["send_goal"] = (
                any(e.name == f"{name}/_action/send_goal" for e in servers) if ros_graph else None
            )
        r.detail = ", ".join(f"{part} {_served(ok)}" for part, ok in served.items())
        r.types = sorted(
            {
                (e.msgtype or "").replace("_SendGoal", "")
                for e in servers
                if e.kind == "AS" or e.name.endswith("send_goal")
            }
            - {""}
        )
        r.type_source = "graph" if r.types else ""
        r.publishers = len({e.node or e.source for e in servers})
        if probe.error and probe.undecodable:
            self._problem(
                r,
                f"{r.name}: {probe.error}",
                f"the robot's navigator speaks another distribution: set ros_distro (now {self.profile.ros_distro!r})",
            )
            return
        if probe.error:
            self._problem(r, f"{r.name}: {probe.error}", "check the navigator's log on the robot")
            return
        missing = [part for part, ok in served.items() if ok is False]
        if not probe.answered or missing:
            parts = ", ".join(missing) if missing else "get_result"
            self._problem(
                r,
                f"no {r.expected_type} server on {r.name} ({parts} not answering)",
                "start the robot's navigation (Nav2's bt_navigator) or fix actions."
                f"{r.key.split('.')[-1]} / namespace; robots without actions: goal: topic",
            )

    def _nothing_at_all(self) -> None:
        if self.keys.attached:
            fix = (
                f"no ROS 2 node is on {self.link.describe()}: start the robot with "
                "RMW_IMPLEMENTATION=rmw_zenoh_cpp and its router (rmw_zenohd), or connect to the robot's router"
            )
        else:
            fix = (
                f"zenoh-bridge-ros2dds is not running or not connected to {self.link.describe()}: "
                "start it on the robot (zenoh-bridge-ros2dds -e tcp/<this PC>:7447, or -l)"
            )
        if self.offer_unanswered:
            fix += (
                "; a simulated robot (isoplan sim-robot) still starting answers no trial offer: "
                "start the run once it prints its 'sim-robot:' line"
            )
        self.problems.append(
            Problem("link", "error", "nothing at all was published on the Zenoh network", fix)
        )


def _served(ok: bool | None) -> str:
    return "unverified (no ROS graph)" if ok is None else "served" if ok else "MISSING"
