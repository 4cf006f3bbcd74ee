"""Trial outcomes and what the execution loop hands to the store (docs/design.md, Outcomes).

Only ``completed`` and ``failed_by_robot`` trials are eligible for the clause results of
ISO 18646-2 clauses 5-10; the others are listed in the report with their reason.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

from isoplan.spec.trial import Trial, TrialRecord


class Outcome(StrEnum):
    """How one trial ended, after retries."""

    COMPLETED = "completed"
    FAILED_BY_ROBOT = "failed_by_robot"
    INFRASTRUCTURE_ERROR = "infrastructure_error"
    INVALID_CONDITIONS = "invalid_conditions"
    SKIPPED = "skipped"


ELIGIBLE: frozenset[Outcome] = frozenset({Outcome.COMPLETED, Outcome.FAILED_BY_ROBOT})
"""Outcomes whose records enter the statistics."""

OUTCOME_DESCRIPTIONS: dict[Outcome, str] = {
    Outcome.COMPLETED: "the trial ran to its end; counts in the results",
    Outcome.FAILED_BY_ROBOT: "the robot failed (collision, missed goal, time limit); counts in the results",
    Outcome.INFRASTRUCTURE_ERROR: "link lost, measurement gap, backend fault; excluded, retried",
    Outcome.INVALID_CONDITIONS: "clause-4 test conditions violated during the trial; excluded",
    Outcome.SKIPPED: "not run (operator skip or fail-fast); rerun on resume",
}


@dataclass(frozen=True)
class Confirmation:
    """One operator set-up step confirmed before an attempt (``by``: operator, yes, auto)."""

    step_index: int
    step: str
    confirmed_at: str
    by: str
    attempt: int = 1


@dataclass(frozen=True)
class Attempt:
    """One execution attempt of a trial (a trial has 1 + retries attempts at most)."""

    attempt: int
    outcome: Outcome
    reason: str
    started: str
    ended: str
    partial: TrialRecord | None = None
    """What an attempt that ended without a result observed (e.g. ``TrialAborted.record``
    after a measurement gap, or a record rejected as malformed); stored per attempt in
    ``attempt_records``, never in the results."""


@dataclass
class TrialResult:
    """The final state of one trial, stored in one transaction."""

    trial: Trial
    outcome: Outcome
    reason: str
    started: str
    ended: str
    record: TrialRecord | None = None
    attempts: list[Attempt] = field(default_factory=list)
    confirmations: list[Confirmation] = field(default_factory=list)
    findings: list[dict[str, str]] = field(default_factory=list)
    """Findings of the conditions check on the record (rule, clause, level, message)."""
