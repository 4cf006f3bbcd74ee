"""The one exception tree of isoplan.

::

    IsoplanError                      every error isoplan raises on purpose
    ├── PlanError                     a plan cannot be read, is invalid, or cannot be compiled
    │                                 (carries one or more located ``Finding``-like issues)
    ├── MetricError                   a clause result is undefined for the data (e.g. n < 2)
    ├── BackendError                  anything a backend reports
    │   ├── BackendUnavailable        cannot open / connect / import the backend
    │   │   └── PreflightFailed       the robot's pre-flight check found problems (isoplan check)
    │   ├── MissingCapability         the plan asks for a clause or observation the backend lacks
    │   ├── TrialAborted              the trial could not be carried out (infrastructure error)
    │   ├── RobotFailure              the robot failed the trial (counts in the results)
    │   └── BackendProtocolError      the world answered with something undecodable
    ├── StoreError                    the result store is unreadable, read-only, or lacks a run
    └── UsageError                    bad command-line input that click cannot catch itself

The CLI prints an ``IsoplanError`` as one line (or one line per located issue) and exits
with ``exit_code`` (2 for bad input). Anything else is an internal bug: traceback + a
request to report it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from isoplan.spec.trial import TrialRecord


class IsoplanError(Exception):
    """Base of every error isoplan raises on purpose."""

    exit_code: int = 2


@dataclass(frozen=True)
class Issue:
    """One located problem in a plan: ``file:line:column: field: message``."""

    message: str
    file: str | None = None
    line: int | None = None
    column: int | None = None
    field: str | None = None

    def __str__(self) -> str:
        where = ":".join(str(p) for p in (self.file, self.line, self.column) if p is not None)
        parts = [p for p in (where, self.field) if p]
        return ": ".join([*parts, self.message])


class PlanError(IsoplanError):
    """A plan is unreadable, invalid or cannot be compiled; holds every issue found."""

    def __init__(self, issues: list[Issue] | Issue | str):
        if isinstance(issues, str):
            issues = [Issue(issues)]
        elif isinstance(issues, Issue):
            issues = [issues]
        self.issues: list[Issue] = list(issues)
        super().__init__("\n".join(str(i) for i in self.issues))


class MetricError(IsoplanError):
    """A clause result is undefined for the given data (e.g. repeatability with n < 2)."""


class BackendError(IsoplanError):
    """Base of the errors a backend raises.

    ``record`` (keyword, optional) is what the backend observed before the error, e.g. the
    ground truth of a trial aborted mid-way (``TrialAborted``) or of a robot that failed
    (``RobotFailure``); the runner stores it with the attempt, so nothing recorded is lost.
    """

    record: TrialRecord | None = None

    def __init__(self, *args: object, record: TrialRecord | None = None) -> None:
        super().__init__(*args)
        if record is not None:
            self.record = record


class BackendUnavailable(BackendError):
    """The backend cannot be imported, opened or connected."""


class PreflightFailed(BackendUnavailable):
    """The pre-flight check of the robot found problems: the run does not start."""


class MissingCapability(BackendError):
    """The plan needs clauses or observations the backend does not provide."""


class TrialAborted(BackendError):
    """The trial could not be carried out for a reason outside the robot (infrastructure)."""


class RobotFailure(BackendError):
    """The robot failed the trial; the runner records ``failed_by_robot``."""


class BackendProtocolError(BackendError):
    """The world answered with something undecodable or of the wrong type."""


class StoreError(IsoplanError):
    """The result store cannot be opened, written, or does not hold what was asked."""


class UsageError(IsoplanError):
    """Bad command-line input that the argument parser cannot catch itself."""
