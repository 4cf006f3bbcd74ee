"""What a log reader returns: time-stamped planar tracks and stamped messages.

Times are integer nanoseconds in the log's own time base (ROS ``header.stamp`` for bags,
the first column times 1e9 for TUM/CSV files), so that subtracting a segment start is
exact. Poses are ``(x_m, y_m, theta_deg)`` in the frame the log was recorded in; the
replay backend maps them into the facility frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Track:
    """A planar trajectory: ``t_ns`` (N,) int64 and ``poses`` (N, 3) float64 x, y, theta_deg.

    Readers return tracks in file order; :func:`isoplan.backends.logs.clean.clean_track`
    sorts them and removes duplicate stamps and invalid rows.
    """

    t_ns: np.ndarray
    poses: np.ndarray
    frame_id: str = ""
    frames: tuple[str, ...] = ()
    """The frame chain the poses were read through, parent first (``("map", "odom",
    "base_link")`` for a TF chain, ``(header.frame_id, child_frame_id)`` for a topic)."""
    event_driven: bool = False
    """The source publishes only when the pose changes (amcl): its last value holds."""

    def __post_init__(self) -> None:
        if self.t_ns.ndim != 1 or self.poses.shape != (self.t_ns.shape[0], 3):
            raise ValueError(
                f"track shapes disagree: t {self.t_ns.shape}, poses {self.poses.shape}"
            )

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    @classmethod
    def empty(cls, frame_id: str = "") -> Track:
        return cls(np.zeros(0, np.int64), np.zeros((0, 3)), frame_id)

    def with_samples(self, t_ns: np.ndarray, poses: np.ndarray) -> Track:
        """The same source (frames, event-driven flag) with other samples."""
        return replace(self, t_ns=t_ns, poses=poses)


@dataclass(frozen=True)
class Stamped:
    """One decoded non-pose message at ``t_ns`` (log time for String topics)."""

    t_ns: int
    value: Any


@dataclass
class Recording:
    """Everything read from one log file or bag.

    ``markers`` are isoplan trial markers (decoded JSON dicts of ``/isoplan/trial``),
    ``events`` decoded JSON dicts of ``/isoplan/events``, ``maps`` :class:`OccupancyGrid`
    messages, ``conditions`` clause-4 sensor samples in isoplan's units. ``topics`` says which log topic fed each field, ``notes`` what the reader
    had to fix (see ``clean_track``).
    """

    source: str
    ground_truth: Track
    odometry: Track | None = None
    markers: list[Stamped] = field(default_factory=list)
    events: list[Stamped] = field(default_factory=list)
    maps: list[Stamped] = field(default_factory=list)
    conditions: dict[str, list[Stamped]] = field(default_factory=dict)
    """Condition key (``temperature_degC``, ...) -> its samples."""
    topics: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    """Notes the user must also see on the terminal when the log is read (a bag recovered
    from a file cut short)."""

    @property
    def isoplan_bag(self) -> bool:
        """True when the log carries isoplan's own trial markers."""
        return bool(self.markers)


def seconds_to_ns(t_s: np.ndarray) -> np.ndarray:
    """Float seconds -> int64 nanoseconds, rounding the fractional part separately."""
    t_s = np.asarray(t_s, dtype=np.float64)
    whole = np.floor(t_s)
    return whole.astype(np.int64) * 1_000_000_000 + np.round((t_s - whole) * 1e9).astype(np.int64)
