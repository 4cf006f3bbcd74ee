"""What a replay trial needs on a worker (``--jobs N``, ``--executor ray``; docs/scale.md).

The driver reads and segments the log once (``ReplayBackend.open``); a worker gets, per
trial, a :class:`ShippedTrial`: the trial's segment cut down to what
:func:`~isoplan.backends.replay.record.build_record` reads of the recording (the ground truth
inside the segment and the sample either side of it, the odometry and events inside it, the
latest map inside it, the latest sample of each condition topic up to its end), or the
reason the log has no usable segment. A worker thus needs neither the log file nor its
reader, and builds the record the driver would (tests/test_ray_replay.py compares them).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import ClassVar

import numpy as np
from isoplan.backends.base import Backend, BackendOptions
from isoplan.backends.logs.model import Recording, Stamped, Track
from isoplan.backends.replay.record import build_record
from isoplan.backends.replay.segment import Segment
from isoplan.spec.errors import TrialAborted
from isoplan.spec.lab_profile import LabProfile
from isoplan.spec.trial import Trial, TrialRecord


def _cut(track: Track, seg: Segment, around: int) -> Track:
    """The samples of ``track`` inside the segment and ``around`` more on either side."""
    lo = int(np.searchsorted(track.t_ns, seg.start_ns, side="left"))
    hi = int(np.searchsorted(track.t_ns, seg.end_ns, side="right"))
    lo, hi = max(lo - around, 0), hi + around
    return track.with_samples(track.t_ns[lo:hi].copy(), track.poses[lo:hi].copy())


def _inside(samples: list[Stamped], seg: Segment) -> list[Stamped]:
    return [s for s in samples if seg.start_ns <= s.t_ns <= seg.end_ns]


def _latest(samples: list[Stamped]) -> list[Stamped]:
    return [max(samples, key=lambda s: s.t_ns)] if samples else []


def trial_slice(seg: Segment) -> Segment:
    """``seg`` over a recording that holds only what its trial's record is built from."""
    rec: Recording = seg.recording
    part = replace(
        rec,
        ground_truth=_cut(rec.ground_truth, seg, 1),
        odometry=None if rec.odometry is None else _cut(rec.odometry, seg, 0),
        markers=[],  # the segment's own marker travels in seg.marker
        events=_inside(rec.events, seg),
        maps=_latest(_inside(rec.maps, seg)),
        conditions={
            k: _latest([s for s in v if s.t_ns <= seg.end_ns]) for k, v in rec.conditions.items()
        },  # fmt: skip
        topics=dict(rec.topics),
        notes=list(rec.notes),
    )
    return replace(seg, recording=part)


class ShippedTrial(Backend):
    """One replay trial on a worker: its slice of the log, or why the log has none."""

    name: ClassVar[str] = "replay"
    parallel: ClassVar[bool] = True
    operator: ClassVar[bool] = False
    world: ClassVar[str] = "recording"

    def __init__(self, trial_id: str, profile: LabProfile, segment: Segment | None, reason: str = "") -> None:  # fmt: skip
        super().__init__(BackendOptions(plan=None))
        self.trial_id = trial_id
        self.profile = profile
        self.segment = segment
        self.reason = reason

    @classmethod
    def of(
        cls, trial: Trial, find: Callable[[Trial], Segment], profile: LabProfile
    ) -> ShippedTrial:
        """``trial`` with the slice of the segment ``find`` gives (it raises ``TrialAborted``
        for a trial the log lacks: that reason is shipped instead)."""
        try:
            return cls(trial.trial_id, profile, trial_slice(find(trial)))
        except TrialAborted as exc:
            return cls(trial.trial_id, profile, None, str(exc))

    def execute(self, trial: Trial, *, deadline: float) -> TrialRecord:
        if trial.trial_id != self.trial_id:
            raise TrialAborted(f"the worker got the slice of trial {self.trial_id}, not of {trial.trial_id}")  # fmt: skip
        if self.segment is None:
            raise TrialAborted(self.reason)
        return build_record(trial, self.segment, self.profile)
