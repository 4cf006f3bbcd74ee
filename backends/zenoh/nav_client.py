"""The backend's client of Nav2's navigation actions over Zenoh (``goal: action``).

One :class:`NavClient` per action (``navigate_to_pose``, ``navigate_through_poses``): a goal
is a ``get`` on ``send_goal`` (the reply says whether the robot accepted it), then a ``get``
on ``get_result`` held open until the goal ends, with subscriptions to ``status`` and
``feedback``; ``cancel`` is a ``get`` on ``cancel_goal``. The outcome is taken from
whichever arrives first, the status array or the result, so an aborted goal is known within
one status message of the robot's decision; the result's ``error_code`` and ``error_msg``
(Jazzy and later) follow. In the rmw_zenoh convention queries carry the 33-byte attachment
(sequence number, time stamp, client GID) as rmw_zenoh clients do.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from isoplan.spec.errors import BackendProtocolError, TrialAborted

from .action import ACCEPTED, STATUS_NAMES, TERMINAL, UNKNOWN, Codec, goal_id_of, result_error
from .keys import Attacher, AttachmentStyle, KeyScheme
from .link import reply_error

SEND_TIMEOUT = 5.0
"""s (wall clock) to wait for the reply to ``send_goal`` or ``cancel_goal``."""
RESULT_TIMEOUT = 3600.0
"""s the ``get_result`` query stays open (the bridge's own limit is 300 s by default)."""


@dataclass
class GoalHandle:
    """One goal sent to the robot and what is known of it so far."""

    goal_id: bytes
    action: str
    """The action type (``nav2_msgs/action/NavigateToPose``)."""
    accepted: bool = False
    status: int = 0
    terminal_at: float | None = None
    """``time.monotonic()`` when a terminal status was first seen (status or result)."""
    error_code: int | None = None
    error_msg: str = ""
    result_at: float | None = None
    feedback: dict[str, float] = field(default_factory=dict)
    first_seen: float = 0.0
    """``time.monotonic()`` when the handle was made (sent, or first seen in the status)."""

    @property
    def done(self) -> bool:
        return self.status in TERMINAL

    def describe(self) -> str:
        text = f"{self.action.rsplit('/', 1)[-1]} goal {STATUS_NAMES[self.status]}"
        if self.error_code is not None and (self.error_code or self.error_msg):
            text += f" (error_code {self.error_code}: {self.error_msg or 'no message'})"
        return text


class NavClient:
    """Client of one navigation action (``action_type``) served as ``action``."""

    def __init__(
        self,
        session: Any,
        keys: KeyScheme,
        action: str,
        action_type: str,
        distro: str,
        style: AttachmentStyle | None = None,
    ) -> None:
        self.session, self.keys, self.action, self.action_type = session, keys, action, action_type
        self.codec = Codec(distro)
        self.key = {p: keys.action_key(action, p, action_type, query=True) for p in ("send_goal", "get_result", "cancel_goal")}  # fmt: skip
        self._attacher = Attacher(style=style) if keys.attached else None
        self._lock = threading.Lock()
        self._goals: dict[bytes, GoalHandle] = {}
        self._foreign: dict[bytes, GoalHandle] = {}
        """Goals isoplan did not send, seen in the status array (``goal: topic``: the ones
        ``bt_navigator`` makes of a ``goal_pose``)."""
        self.error: BackendProtocolError | None = None
        self._entities = [
            session.declare_subscriber(
                keys.action_key(action, "status", action_type, any_hash=True), self._on_status
            ),
            session.declare_subscriber(
                keys.action_key(action, "feedback", action_type, any_hash=True), self._on_feedback
            ),
        ]

    def close(self) -> None:
        for entity in self._entities:
            with contextlib.suppress(Exception):  # already gone with the session
                entity.undeclare()
        self._entities.clear()

    # --- requests ---------------------------------------------------------------------

    def _attachment(self) -> bytes | None:
        return self._attacher.next(time.time_ns()) if self._attacher is not None else None

    def _call(self, part: str, request: Any, response_type: str) -> Any:
        """One service round trip; the decoded response, or None when nobody answered in time
        (no server, or Zenoh's timeout: :func:`.link.reply_error`)."""
        key = self.key[part]
        replies = self.session.get(
            key,
            payload=self.codec.encode(request),
            attachment=self._attachment(),
            timeout=SEND_TIMEOUT,
        )
        for reply in replies:
            if reply.ok is None:
                why = reply_error(reply)
                if why is None:
                    return None
                raise TrialAborted(f"{key}: the robot's action server replied with an error: {why}")
            return self.codec.decode(reply.ok.payload.to_bytes(), response_type)
        return None

    def send(self, goal: Any) -> GoalHandle | None:
        """Send ``goal`` (a ``<action_type>_Goal``); the handle (``accepted`` False when the
        robot rejected it), or None when no action server answered within SEND_TIMEOUT."""
        goal_id = os.urandom(16)
        request = self.codec.new(
            f"{self.action_type}_SendGoal_Request", goal_id=self.codec.uuid(goal_id), goal=goal
        )
        response = self._call("send_goal", request, f"{self.action_type}_SendGoal_Response")
        if response is None:
            return None
        handle = GoalHandle(goal_id, self.action_type, accepted=bool(response.accepted))
        handle.status = ACCEPTED if handle.accepted else UNKNOWN
        handle.first_seen = time.monotonic()
        if not handle.accepted:
            return handle
        with self._lock:
            self._goals[goal_id] = handle
        self._ask_result(handle)
        return handle

    def newest_foreign(self, since: float) -> GoalHandle | None:
        """The newest goal isoplan did not send, first seen at or after ``since``
        (monotonic s): the robot's own goal for the pose isoplan published."""
        with self._lock:
            fresh = [h for h in self._foreign.values() if h.first_seen >= since]
        return max(fresh, key=lambda h: h.first_seen) if fresh else None

    def _ask_result(self, handle: GoalHandle) -> None:
        """Hold a ``get_result`` query open for ``handle`` (the robot's error code)."""
        goal_id = handle.goal_id
        self.session.get(
            self.key["get_result"],
            lambda reply: self._on_result(handle, reply),
            payload=self.codec.encode(
                self.codec.new(
                    f"{self.action_type}_GetResult_Request", goal_id=self.codec.uuid(goal_id)
                )
            ),
            attachment=self._attachment(),
            timeout=RESULT_TIMEOUT,
        )

    def cancel(self, handle: GoalHandle) -> bool:
        """Ask the robot to cancel ``handle``; True when it answered."""
        request = self.codec.new(
            "action_msgs/srv/CancelGoal_Request", goal_info=self.codec.goal_info(handle.goal_id)
        )
        return self._call("cancel_goal", request, "action_msgs/srv/CancelGoal_Response") is not None

    # --- callbacks (Zenoh threads) ----------------------------------------------------

    def _protocol_error(self, what: str, key: Any, exc: Exception) -> None:
        with self._lock:
            if self.error is None:
                self.error = BackendProtocolError(
                    f"action {self.action} {what} (key {key}): {exc}; the navigators' result "
                    f"differs between Humble and Jazzy: ros_distro {self.codec.distro!r} in the "
                    "lab profile is the likely cause"
                )

    def _set_status(self, handle: GoalHandle, status: int) -> None:
        if handle.done:
            return
        handle.status = status
        if status in TERMINAL:
            handle.terminal_at = time.monotonic()

    def _on_status(self, sample: Any) -> None:
        try:
            msg = self.codec.decode(sample.payload.to_bytes(), "action_msgs/msg/GoalStatusArray")
        except BackendProtocolError as exc:
            self._protocol_error("status", sample.key_expr, exc)
            return
        new: list[GoalHandle] = []
        with self._lock:
            for st in msg.status_list:
                goal_id = goal_id_of(st.goal_info.goal_id)
                handle = self._goals.get(goal_id) or self._foreign.get(goal_id)
                if handle is None:
                    handle = GoalHandle(goal_id, self.action_type, accepted=True)
                    handle.first_seen = time.monotonic()
                    self._foreign[goal_id] = handle
                    new.append(handle)
                self._set_status(handle, int(st.status))
        for handle in new:
            if not handle.done:
                self._ask_result(handle)

    def _on_feedback(self, sample: Any) -> None:
        try:
            msg = self.codec.decode(
                sample.payload.to_bytes(), f"{self.action_type}_FeedbackMessage"
            )
        except BackendProtocolError as exc:
            self._protocol_error("feedback", sample.key_expr, exc)
            return
        with self._lock:
            handle = self._goals.get(goal_id_of(msg.goal_id))
            if handle is not None:
                fb = msg.feedback
                handle.feedback = {
                    "distance_remaining": float(fb.distance_remaining),
                    "number_of_recoveries": float(fb.number_of_recoveries),
                }

    def _on_result(self, handle: GoalHandle, reply: Any) -> None:
        if reply.ok is None:
            return  # the query timed out or the server went away: the status array tells
        try:
            msg = self.codec.decode(
                reply.ok.payload.to_bytes(), f"{self.action_type}_GetResult_Response"
            )
        except BackendProtocolError as exc:
            self._protocol_error("get_result", reply.ok.key_expr, exc)
            return
        code, text = result_error(msg.result)
        with self._lock:
            handle.error_code, handle.error_msg = code, text
            handle.result_at = time.monotonic()
            self._set_status(handle, int(msg.status))
