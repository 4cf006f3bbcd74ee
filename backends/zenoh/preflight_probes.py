"""The listeners of the robot pre-flight (``preflight.py``): every sample of a topic (receive
time, stamp, frames, key, publisher, TF edges), the keys heard, and the probe of a navigation
action that starts no goal."""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from isoplan.backends import rosio
from isoplan.spec.errors import BackendProtocolError, TrialAborted
from isoplan.spec.lab_profile import LabProfile

from .keys import KeyScheme, attachment_style, decode_attachment
from .preflight_report import KeyResult
from .ros_graph import ros_type_name


class Probe:
    """Every sample heard on one topic's key: receive time, stamp, frames, key, publisher."""

    def __init__(self, result: KeyResult, attached: bool) -> None:
        self.result, self.attached = result, attached
        self.lock = threading.Lock()
        self.recv: list[int] = []
        self.stamps: list[int] = []
        self.frames: dict[str, int] = {}
        self.child_frames: dict[str, int] = {}
        self.keys: dict[str, int] = {}
        self.gids: set[bytes] = set()
        self.edges: set[tuple[str, str]] = set()
        self.styles: set[str] = set()
        self.undecodable = 0
        self.first_error = ""
        self.missing_attachment = 0
        self.bad_attachment = 0
        self.attachment_error = ""

    def __call__(self, sample: Any) -> None:
        recv = time.time_ns()
        key = str(sample.key_expr)
        with self.lock:
            self.keys[key] = self.keys.get(key, 0) + 1
        attachment = sample.attachment
        gid = None
        if self.attached:
            if attachment is None:
                with self.lock:
                    self.missing_attachment += 1
            else:
                raw = attachment.to_bytes()
                try:
                    gid = decode_attachment(raw, key=key)[2]
                except BackendProtocolError as exc:  # a run refuses such samples
                    with self.lock:
                        self.bad_attachment += 1
                        self.attachment_error = self.attachment_error or str(exc)
                else:
                    with self.lock:
                        self.styles.add(attachment_style(raw) or "")
        msgtype = self.result.expected_type
        if self.attached:
            seen = ros_type_name(key.rsplit("/", 2)[-2]) if key.count("/") >= 2 else None
            if seen != msgtype:
                return  # another type on this topic: named from the key alone
        try:
            msg = rosio.deserialize(sample.payload.to_bytes(), msgtype)
        except Exception as exc:
            with self.lock:
                self.undecodable += 1
                self.first_error = self.first_error or str(exc)
            return
        transforms = getattr(msg, "transforms", None)
        edges = {(t.header.frame_id, t.child_frame_id) for t in transforms or ()}
        if transforms is not None:  # a TFMessage: the edges of the robot's TF tree
            msg = transforms[0] if len(transforms) else None
        header = getattr(msg, "header", None)
        stamp = rosio.stamp_ns(msg) if header is not None else 0
        with self.lock:
            self.edges |= edges
            self.recv.append(recv)
            self.stamps.append(stamp)
            if header is not None:
                self.frames[header.frame_id] = self.frames.get(header.frame_id, 0) + 1
            child = getattr(msg, "child_frame_id", None)
            if child is not None:
                self.child_frames[child] = self.child_frames.get(child, 0) + 1
            if gid is not None:
                self.gids.add(gid)


class KeyLog:
    """Counts the samples of every key on the network during the window."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.keys: dict[str, int] = {}

    def __call__(self, sample: Any) -> None:
        key = str(sample.key_expr)
        with self.lock:
            self.keys[key] = self.keys.get(key, 0) + 1


def sample_rate(times_ns: Sequence[int]) -> tuple[float | None, float | None, float | None]:
    """(rate Hz, resolution Hz, largest step s) of sorted sample times."""
    t = np.asarray(times_ns, dtype=np.int64)
    if t.size < 2:
        return None, None, None
    span = (int(t[-1]) - int(t[0])) / 1e9
    if span <= 0:
        return None, None, None
    rate = (t.size - 1) / span
    return rate, rate / (t.size - 1), float(np.diff(t).max()) / 1e9


class ActionProbe(threading.Thread):
    """Probes one navigation action without starting a goal.

    ``get_result`` for a random goal id: a server answers an unknown goal at once (status
    UNKNOWN). ``send_goal`` and ``cancel_goal``: a queryable on their key (Zenoh matching
    status). rmw_zenoh keys end in the service's type and hash, which a querier's matching
    status cannot see through a wildcard: there ``cancel_goal`` is asked to cancel a random,
    unknown goal id with a zero stamp (which cancels nothing: ERROR_UNKNOWN_GOAL_ID), and
    ``send_goal`` is looked up in the ROS graph (liveliness tokens)."""

    def __init__(
        self, session: Any, keys: KeyScheme, name: str, kind: str, profile: LabProfile
    ) -> None:
        super().__init__(name=f"preflight-{name}", daemon=True)
        import zenoh

        from .keys import AttachmentStyle
        from .nav_client import NavClient

        self.client = NavClient(
            session, keys, name, kind, profile.ros_distro, AttachmentStyle(profile.attachment)
        )
        self.kind, self.attached = kind, keys.attached
        parts = ("send_goal",) if keys.attached else ("send_goal", "cancel_goal")
        remote = zenoh.Locality.REMOTE
        self.queriers = {
            part: session.declare_querier(self.client.key[part], allowed_destination=remote)
            for part in parts
        }
        self.matching: dict[str, bool | None] = {}
        self.answered = False
        self.round_trip_ms: float | None = None
        self.error = ""
        self.undecodable = False
        """The error is a reply that does not decode (another distribution's types)."""

    def _ask(self, part: str, request: Any, response: str) -> bool:
        try:
            return self.client._call(part, request, response) is not None
        except (BackendProtocolError, TrialAborted) as exc:
            if not self.error:
                self.error = str(exc)
                self.undecodable = isinstance(exc, BackendProtocolError)
            return False

    def run(self) -> None:
        codec = self.client.codec
        unknown = bytes([os.urandom(1)[0] | 1]) + os.urandom(15)  # never the zero UUID
        began = time.monotonic()
        request = codec.new(f"{self.kind}_GetResult_Request", goal_id=codec.uuid(unknown))
        self.answered = self._ask("get_result", request, f"{self.kind}_GetResult_Response")
        if self.answered:
            self.round_trip_ms = (time.monotonic() - began) * 1e3
        self.matching = {"get_result": self.answered}
        for part, q in self.queriers.items():
            self.matching[part] = bool(q.matching_status.matching)
        if self.attached:
            cancel = codec.new(
                "action_msgs/srv/CancelGoal_Request", goal_info=codec.goal_info(unknown, 0)
            )
            self.matching["cancel_goal"] = self._ask(
                "cancel_goal", cancel, "action_msgs/srv/CancelGoal_Response"
            )

    def close(self) -> None:
        self.client.close()
        for q in self.queriers.values():
            with contextlib.suppress(Exception):
                q.undeclare()
