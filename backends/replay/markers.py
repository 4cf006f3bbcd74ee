"""Segmentation by isoplan's own trial markers (``/isoplan/trial``, docs/architecture.md).

A run bag holds a ``start`` and an ``end`` marker per trial: t = 0 of the trial is the
start marker's stamp, its end the end marker's. When a trial appears more than once (a
resumed run, several bags of one campaign) the last complete pair wins; a start without an
end (the run was cut) makes the trial unavailable unless a complete pair exists.
"""

from __future__ import annotations

from isoplan.backends.logs.model import Recording
from isoplan.backends.replay.segment import Segment, Segmentation


def marker_segments(recordings: list[Recording]) -> Segmentation:
    """Segments of every trial marked in ``recordings`` (in the order given)."""
    found: Segmentation = {}
    for rec in recordings:
        open_at: dict[str, int] = {}
        for m in sorted(rec.markers, key=lambda s: s.t_ns):
            trial_id, event = str(m.value.get("trial_id", "")), m.value.get("event")
            if not trial_id:
                continue
            if event == "start":
                open_at[trial_id] = m.t_ns
            elif event == "end" and trial_id in open_at:
                found[trial_id] = Segment(trial_id, rec, open_at.pop(trial_id), m.t_ns, "markers", dict(m.value))  # fmt: skip
        for trial_id, t_ns in open_at.items():
            if not isinstance(found.get(trial_id), Segment):
                found[trial_id] = f"start marker at {t_ns / 1e9:.3f} s in {rec.source} has no end marker (run cut short)"  # fmt: skip
    return found
