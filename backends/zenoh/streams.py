"""Receive buffers of the subscribed topics, filled from Zenoh callback threads.

Every sample is decoded on arrival (rosbags CDR); a payload that does not decode is kept as
a ``BackendProtocolError`` naming the topic and the key, raised by the backend at its next
check, so a bad publisher never goes unnoticed and never crashes the callback thread.
Pose samples keep the capture stamp (``header.stamp``) and the receive time side by side;
samples whose stamp goes backwards are dropped and counted (ISO 18646-2 5.3: the
measurement is a time series of one system); an unstamped sample (stamp 0) takes its
receive time, and is counted too.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from isoplan.backends import rosio
from isoplan.spec.errors import BackendProtocolError

from .keys import decode_attachment


def declare_subscriber(session: Any, key: str, callback: Any, *, latched: bool = False) -> Any:
    """Subscribe ``callback`` to ``key``; ``latched``: a transient-local topic (Nav2's map),
    whose last sample lives in the bridge's or rmw_zenoh's publication cache: a zenoh-ext
    advanced subscriber with history fetches it, also from publishers that appear later."""
    if not latched:
        return session.declare_subscriber(key, callback)
    import zenoh.ext

    history = zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=1)
    return zenoh.ext.declare_advanced_subscriber(session, key, callback, history=history)


class _Base:
    def __init__(self, topic: str, key: str, msgtype: str, attached: bool) -> None:
        self.topic, self.key, self.msgtype, self.attached = topic, key, msgtype, attached
        self.lock = threading.Lock()
        self.error: BackendProtocolError | None = None
        self.last_receive_ns: int | None = None
        self.last_key: str | None = None
        """Key of the newest good sample (rmw_zenoh: carries the publisher's type hash)."""
        self.received = 0
        self._seq: dict[bytes, int] = {}
        self.lost = 0
        self.style: Any = None
        """The backend's ``AttachmentStyle``, told which attachment the robot sends."""

    def __call__(self, sample: Any) -> None:
        """Zenoh subscriber callback."""
        recv = time.time_ns()
        key = str(sample.key_expr)
        try:
            attachment = sample.attachment
            if self.attached and attachment is not None:
                raw = attachment.to_bytes()
                seq, _, gid = decode_attachment(raw, key=key)
                if self.style is not None:
                    self.style.saw(raw)
                previous = self._seq.get(gid)
                if previous is not None and seq > previous + 1:
                    self.lost += seq - previous - 1
                self._seq[gid] = seq
            msg = rosio.deserialize(sample.payload.to_bytes(), self.msgtype)
            self._take(msg, recv)
        except BackendProtocolError as exc:
            with self.lock:
                if self.error is None:
                    self.error = BackendProtocolError(f"topic {self.topic} (key {key}): {exc}")
            return
        except Exception as exc:  # a decoded message lacking the fields of its type
            with self.lock:
                if self.error is None:
                    self.error = BackendProtocolError(
                        f"topic {self.topic} (key {key}): not a {self.msgtype}: {exc}"
                    )
            return
        with self.lock:
            self.last_receive_ns = recv
            self.last_key = key
            self.received += 1

    def _take(self, msg: Any, recv_ns: int) -> None:
        raise NotImplementedError

    def silent_for(self, now_ns: int | None = None) -> float:
        """Seconds since the last good sample (inf if none yet)."""
        if self.last_receive_ns is None:
            return float("inf")
        return ((now_ns or time.time_ns()) - self.last_receive_ns) / 1e9


class PoseStream(_Base):
    """``PoseStamped`` or ``Odometry`` samples: stamp, receive time and planar pose.

    Kept in growing numpy buffers so that the trial loop's windows are cheap copies and the
    callback thread (1 kHz motion capture) is never starved by the main thread.
    """

    def __init__(self, topic: str, key: str, msgtype: str, attached: bool) -> None:
        super().__init__(topic, key, msgtype, attached)
        self._decode: Callable[[Any], tuple[int, float, float, float]] = (
            rosio.decode_odometry if msgtype == rosio.ODOMETRY else rosio.decode_pose
        )
        self._alloc(4096)
        self.out_of_order = 0
        self.unstamped = 0
        self.largest_gap_ns = 0
        """Largest step between two consecutive capture stamps since ``clear`` (a measurement
        gap on the robot's own clock, independent of delivery delays on a busy host)."""

    def _alloc(self, capacity: int) -> None:
        self._stamps = np.zeros(capacity, dtype=np.int64)
        self._rows = np.zeros((capacity, 4))
        """``recv_ns, x, y, theta_deg`` per sample."""
        self.n = 0

    def _take(self, msg: Any, recv_ns: int) -> None:
        stamp, x, y, th = self._decode(msg)
        with self.lock:
            if stamp == 0:  # an unstamped publisher: the receive time is all there is
                stamp = recv_ns
                self.unstamped += 1
            n = self.n
            if n and stamp <= self._stamps[n - 1]:
                self.out_of_order += 1
                return
            if n:
                self.largest_gap_ns = max(self.largest_gap_ns, stamp - int(self._stamps[n - 1]))
            if n == self._stamps.size:
                self._stamps = np.concatenate([self._stamps, np.zeros_like(self._stamps)])
                self._rows = np.concatenate([self._rows, np.zeros_like(self._rows)])
            self._stamps[n] = stamp
            self._rows[n] = (recv_ns, x, y, th)
            self.n = n + 1

    def clear(self, *, forget_link: bool = False) -> None:
        """Forget the buffered samples (a new trial starts); counters restart too.

        ``forget_link`` also forgets when the last sample came, so the link counts as silent
        until a new one arrives.
        """
        with self.lock:
            if forget_link:
                self.last_receive_ns = None
            self.n = 0
            self.out_of_order = 0
            self.unstamped = 0
            self.lost = 0
            self.largest_gap_ns = 0

    def latest(self) -> tuple[int, float, float, float] | None:
        """``(stamp_ns, x, y, theta_deg)`` of the newest sample, or None."""
        with self.lock:
            if not self.n:
                return None
            _, x, y, th = self._rows[self.n - 1]
            return int(self._stamps[self.n - 1]), float(x), float(y), float(th)

    def since(self, since_ns: int) -> tuple[np.ndarray, np.ndarray]:
        """(stamps_ns int64, rows (N, 4) ``recv_ns, x, y, theta``) from ``since_ns`` on (copies)."""
        with self.lock:
            i = int(np.searchsorted(self._stamps[: self.n], since_ns, side="left"))
            return self._stamps[i : self.n].copy(), self._rows[i : self.n].copy()

    def window(self, since_ns: int) -> np.ndarray:
        """(N, 4) ``stamp_s, x, y, theta`` of the samples stamped at or after ``since_ns``."""
        stamps, rows = self.since(since_ns)
        out = rows
        out[:, 0] = stamps / 1e9
        return out


class LatestStream(_Base):
    """Keeps the newest decoded value of a slow topic (map, conditions)."""

    def __init__(
        self, topic: str, key: str, msgtype: str, attached: bool, convert: Callable[[Any], Any]
    ) -> None:
        super().__init__(topic, key, msgtype, attached)
        self._convert = convert
        self.value: Any = None

    def _take(self, msg: Any, recv_ns: int) -> None:
        value = self._convert(msg)
        with self.lock:
            self.value = value


class EventStream(_Base):
    """``std_msgs/String`` JSON events ``{"stamp_ns", "kind", "detail"}`` of the lab's
    observer channel (contacts seen by a bumper, a light curtain or the operator)."""

    def __init__(self, topic: str, key: str) -> None:
        super().__init__(topic, key, rosio.STRING, False)
        self.events: list[tuple[int, str, str]] = []

    def _take(self, msg: Any, recv_ns: int) -> None:
        import json

        try:
            data = json.loads(rosio.decode_string(msg))
            event = (
                int(data.get("stamp_ns", recv_ns)),
                str(data["kind"]),
                str(data.get("detail", "")),
            )
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            raise BackendProtocolError(f"not an isoplan event (JSON with kind): {exc}") from exc
        with self.lock:
            self.events.append(event)

    def since(self, since_ns: int) -> list[tuple[int, str, str]]:
        with self.lock:
            return [e for e in self.events if e[0] >= since_ns]
