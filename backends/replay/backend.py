"""``ReplayBackend``: recompute results from recorded logs (docs/replay.md).

``open()`` reads the log given as ``settings["log"]`` once and segments it into the plan's
trials: by isoplan's trial markers when the bag has them, by a manifest when the log is a
``.yaml`` file, otherwise automatically by standstills (which needs the schedule:
``settings["schedule"]``, else the plan is compiled). ``execute(trial)`` only slices and
returns; a trial the log does not hold raises ``TrialAborted`` (infrastructure error). In
``--jobs N`` and ``--executor ray`` runs the driver opens it once and ships each worker the
trial's slice of the log (``detach``, :mod:`isoplan.backends.replay.ship`).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from typing import ClassVar

from isoplan.backends.base import Backend, BackendOptions, Capability
from isoplan.backends.logs import Recording, read_log
from isoplan.backends.logs.bag import is_bag
from isoplan.backends.replay.frames import to_facility
from isoplan.backends.replay.markers import marker_segments
from isoplan.backends.replay.record import build_record
from isoplan.backends.replay.segment import Segment, Segmentation
from isoplan.backends.replay.source import bag_topics, replay_profile
from isoplan.spec.errors import BackendUnavailable, PlanError, TrialAborted
from isoplan.spec.trial import Trial, TrialRecord


class ReplayBackend(Backend):
    """Replays ROS 2 bags (MCAP, sqlite3) and TUM/CSV trajectories as trial records."""

    name: ClassVar[str] = "replay"
    version: ClassVar[str] = "0.1.0"
    capabilities: ClassVar[frozenset[Capability]] = frozenset(Capability)
    """Every clause and observation a log can carry; what a given log lacks is reported per
    trial (e.g. a mapping trial without a map is an infrastructure error)."""
    parallel: ClassVar[bool] = True
    ships: ClassVar[bool] = True
    operator: ClassVar[bool] = False
    world: ClassVar[str] = "recording"

    def __init__(self, options: BackendOptions) -> None:
        super().__init__(options)
        self.profile = replay_profile(options)
        self.log = _log_path(options)
        self.segments: Segmentation = {}
        self.split: list[str] = []
        self._cache: dict[Path, Recording] = {}

    def load(self, path: Path) -> Recording:
        """Read (once) and clean one log file or bag; its warnings (a recovered bag) are
        printed on stderr when it is read."""
        key = path.resolve()
        if key not in self._cache:
            rec = read_log(key, bag_topics(self.profile))
            for text in rec.warnings:
                print(f"warning: {text}", file=sys.stderr)
            self._cache[key] = to_facility(rec, self.profile.ground_truth_from_facility)
        return self._cache[key]

    def open(self) -> None:
        """Read and segment the log. Raises ``BackendUnavailable`` / ``PlanError`` / ``BackendError``."""
        path = self.log
        from isoplan.backends.replay.manifest import is_manifest, manifest_segments

        if is_manifest(path):
            schedule = self._schedule(required=False)
            known = {t.trial_id for t in schedule} if schedule is not None else None
            self.segments = manifest_segments(path, self.load, known)
            return
        recordings = [self.load(p) for p in _logs_in(path)]
        marked = [r for r in recordings if r.isoplan_bag]
        if marked:
            self.segments = marker_segments(marked)
            return
        if len(recordings) != 1:
            raise BackendUnavailable(
                f"{path} holds {len(recordings)} logs without isoplan trial markers; "
                "give one continuous recording or a manifest (--log manifest.yaml)"
            )
        from isoplan.backends.replay.auto import auto_segments

        self.segments, self.split = auto_segments(recordings[0], self._schedule(required=True), self.profile.start_tolerance, self.profile.timeouts.ground_truth_gap)  # fmt: skip
        print("\n".join(self.split), file=sys.stderr)

    def _schedule(self, *, required: bool) -> Sequence[Trial] | None:
        trials = self.options.settings.get("schedule")
        if trials is None and self.options.plan is None:
            if required:
                raise BackendUnavailable("automatic segmentation needs the plan's schedule, and no plan was given")  # fmt: skip
            return None
        if trials is None:
            from isoplan.spec.compiler import compile_plan

            try:
                trials = compile_plan(self.options.plan).trials
            except PlanError as exc:
                if required:
                    raise BackendUnavailable(f"automatic segmentation needs the plan's schedule: {exc}") from exc  # fmt: skip
                return None
        trials = sorted(trials, key=lambda t: t.order)
        if required and not trials:
            raise BackendUnavailable("automatic segmentation needs a non-empty schedule")
        return trials

    def _segment(self, trial: Trial) -> Segment:
        """The segment of ``trial``; ``TrialAborted`` if the log lacks it."""
        seg = self.segments.get(trial.trial_id)
        if seg is None:
            raise TrialAborted(f"trial {trial.trial_id} is not in the log {self.options.settings.get('log')} (it holds {len(self.segments)} trials)")  # fmt: skip
        if not isinstance(seg, Segment):
            raise TrialAborted(f"trial {trial.trial_id}: {seg}")
        return seg

    def execute(self, trial: Trial, *, deadline: float) -> TrialRecord:
        """The record of ``trial`` from its segment; ``TrialAborted`` if the log lacks it."""
        return build_record(trial, self._segment(trial), self.profile)

    def detach(self, trial: Trial) -> Backend:
        """What a worker needs to execute ``trial``: its slice of the log (or why none)."""
        from isoplan.backends.replay.ship import ShippedTrial

        return ShippedTrial.of(trial, self._segment, self.profile)

    def close(self) -> None:
        self._cache.clear()


def _logs_in(path: Path) -> list[Path]:
    """The log itself, or every bag / .mcap / .db3 / .txt / .tum / .csv in a directory."""
    if not path.is_dir() or is_bag(path):
        return [path]
    found = sorted(p for p in path.iterdir() if is_bag(p) or p.suffix.lower() in {".txt", ".tum", ".csv"})  # fmt: skip
    if not found:
        raise BackendUnavailable(f"{path}: no bag, .mcap, .db3, TUM or CSV file in this directory")
    return found


def _log_path(options: BackendOptions) -> Path:
    """The ``--log`` path, checked before the run is recorded: given, and existing."""
    given = options.settings.get("log")
    if not given:
        raise BackendUnavailable("the replay backend needs a log: isoplan run PLAN --backend replay --log PATH")  # fmt: skip
    path = Path(str(given)).expanduser()
    if not path.exists():
        raise BackendUnavailable(f"log {path} does not exist")
    return path
