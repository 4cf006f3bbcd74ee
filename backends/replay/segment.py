"""A trial's slice of a recording: where it starts (t = 0), where it ends, how it was found."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from isoplan.backends.logs.model import Recording
from isoplan.spec.trial import OccupancyGrid


@dataclass(frozen=True)
class Segment:
    """``[start_ns, end_ns]`` of ``recording`` holds one trial; ``start_ns`` is its t = 0.

    ``mode`` is how it was found: ``markers`` (isoplan's trial markers), ``manifest`` or
    ``auto`` (standstill detection). ``marker`` holds what the log declares about the trial:
    the end marker of an isoplan run bag (``outcome`` and, when the writer recorded them,
    ``termination``, ``duration``, ``conditions``) or the same keys of a manifest entry.
    """

    trial_id: str
    recording: Recording
    start_ns: int
    end_ns: int
    mode: str
    marker: dict[str, Any] = field(default_factory=dict)
    occupancy_map: OccupancyGrid | None = None
    """A map given beside the log (manifest ``map``); wins over the recording's maps."""

    @property
    def duration(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9

    def describe(self) -> str:
        return (
            f"{self.trial_id}: {self.recording.source} [{self.start_ns / 1e9:.3f}, "
            f"{self.end_ns / 1e9:.3f}] s ({self.duration:.2f} s, {self.mode})"
        )


Unavailable = str
"""Why a trial has no segment (the reason of its ``TrialAborted``)."""

Segmentation = dict[str, "Segment | Unavailable"]
"""Trial id -> its segment, or the reason it has none."""
