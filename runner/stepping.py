"""Clause 9 stepping down: stop after a width fails (ISO 18646-2 clause 9, ``stop_after_failure``).

A *staircase* is the widths of one passage type and load of a plan with
``tests.narrow_passage.stop_after_failure`` (the compiler puts them widest first). A width
*fails* when one of its eligible trials did not reach the goal (clause 9 success: within
the goal tolerance, no contact, in time); every narrower width of the staircase is then
not run: its trials are stored as ``skipped`` with a reason starting
:data:`~isoplan.spec.accounting.STEPPED_OVER`, and their results read ``not run``.

The decision depends only on stored trials, never on timing: the execution loop runs the
schedule in :func:`segments` (a narrower width starts only after every trial of the wider
ones is stored), so ``--jobs N`` and ``--resume`` decide exactly as a serial run does.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator

from isoplan.runner.outcomes import ELIGIBLE, Outcome
from isoplan.spec.accounting import STEPPED_OVER
from isoplan.spec.trial import Trial, TrialRecord

Staircase = tuple[str, str]
SEGMENT = 5000
"""Most trials in one segment (what the execution loop holds in memory at a time)."""


def staircase(trial: Trial) -> Staircase | None:
    """(passage type, load) of a clause-9 trial that steps down, else None."""
    if trial.clause != "narrow_passage" or not trial.evaluation.get("stop_after_failure"):
        return None
    return (str(trial.configuration.get("passage", "")), trial.load)


def _width(trial: Trial) -> float:
    from isoplan.spec.metrics.passage import width_of

    return width_of(trial)


class Staircases:
    """The schedule's staircases, indexed once: the trial ids of each width (ids only, so a
    schedule of 10^6 trials costs little)."""

    def __init__(self, schedule: Iterable[Trial]) -> None:
        self.by_stair: dict[Staircase, dict[float, list[str]]] = {}
        for t in schedule:
            stair = staircase(t)
            if stair is not None:
                self.by_stair.setdefault(stair, {}).setdefault(_width(t), []).append(t.trial_id)

    def wider(self, trial: Trial) -> list[tuple[float, list[str]]]:
        """(width, trial ids) of the wider widths of ``trial``'s staircase, widest first."""
        stair = staircase(trial)
        if stair is None:
            return []
        w = _width(trial)
        return sorted(((width, ids) for width, ids in self.by_stair.get(stair, {}).items() if width > w), reverse=True)  # fmt: skip


def segments(pending: Iterable[Trial], limit: int = SEGMENT) -> Iterator[list[Trial]]:
    """``pending`` in order, cut so that no trial shares a segment with a wider width of its
    staircase (within a segment trials may run in parallel), and after ``limit`` trials (a
    schedule is never held whole in memory)."""
    current: list[Trial] = []
    widest: dict[Staircase, float] = {}  # per staircase, the widest width in ``current``
    for trial in pending:
        stair = staircase(trial)
        width = _width(trial) if stair is not None else 0.0
        if len(current) >= limit or (stair is not None and widest.get(stair, width) > width):
            yield current
            current, widest = [], {}
        current.append(trial)
        if stair is not None:
            widest[stair] = max(widest.get(stair, width), width)
    if current:
        yield current


Lookup = Callable[[str], tuple[Trial, str | None, str, TrialRecord | None]]
"""trial id -> (the trial, its stored outcome, reason, record)."""


class StepDown:
    """Which trials clause-9 stepping down leaves out, for one segment: each width's verdict
    is worked out once from the stored trials (``lookup``)."""

    def __init__(self, stairs: Staircases, lookup: Lookup) -> None:
        self.stairs = stairs
        self.lookup = lookup
        self._verdicts: dict[tuple[Staircase, float], str | None] = {}

    def reason(self, trial: Trial) -> str | None:
        """Why ``trial`` is not run (a wider width of its staircase failed), or None."""
        stair = staircase(trial)
        for width, ids in self.stairs.wider(trial):
            key = (stair, width)  # type: ignore[assignment]
            if key not in self._verdicts:
                self._verdicts[key] = self._verdict(width, ids)
            if self._verdicts[key] is not None:
                return self._verdicts[key]
        return None

    def _verdict(self, width: float, ids: list[str]) -> str | None:
        """The reason every narrower width is not run, if this width failed or was itself
        stepped over; else None."""
        from isoplan.spec.metrics.trajectory import reached_goal

        eligible = {o.value for o in ELIGIBLE}
        ran = failed = 0
        for trial_id in ids:
            trial, outcome, reason, record = self.lookup(trial_id)
            if outcome == Outcome.SKIPPED.value and reason.startswith(STEPPED_OVER):
                return reason
            if outcome in eligible:
                ran += 1
                failed += record is None or not reached_goal(trial, record)
        if not failed:
            return None
        return (
            f"{STEPPED_OVER}: stepping down stopped after width {width * 1000:.0f} mm "
            f"failed ({failed} of {ran} eligible trials did not pass; "
            f"tests.narrow_passage.stop_after_failure)"
        )


def is_stepped_over(outcome: str | None, reason: str | None) -> bool:
    """A stored trial the plan itself did not run (clause-9 stepping down)."""
    return outcome == Outcome.SKIPPED.value and (reason or "").startswith(STEPPED_OVER)
