"""The backend contract (docs/design.md, "Backend protocol").

A backend observes; it never computes ISO results. The runner owns sequencing, retries,
timeouts and storage. Lifecycle: ``open()`` once; per trial attempt ``prepare(trial)`` (no
deadline) then ``execute(trial, deadline=...)``; ``close()`` once (idempotent);
``with backend:`` calls open/close. A backend that needs a person mid-trial asks through
``options.operator`` (never ``input()`` of its own when the runner gave one).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, ClassVar

from isoplan.spec.trial import Trial, TrialRecord


class Capability(StrEnum):
    """What a backend can do: the six clauses and the observations they need."""

    POSE = "pose"
    OBSTACLE_DETECTION = "obstacle_detection"
    OBSTACLE_AVOIDANCE = "obstacle_avoidance"
    PATH_DEVIATION = "path_deviation"
    NARROW_PASSAGE = "narrow_passage"
    MAPPING = "mapping"
    GROUND_TRUTH = "ground_truth"
    ODOMETRY = "odometry"
    MAP = "map"
    CONTACT = "contact"
    CONDITIONS = "conditions"


@dataclass(frozen=True)
class BackendOptions:
    """Everything a backend is configured with: the compiled plan's sections plus the CLI.

    ``plan`` is the validated ``isoplan.spec.plan.Plan``; ``settings`` carries backend
    options given on the command line (e.g. ``connect``, ``profile``, ``log``);
    ``run_dir`` is where the backend may write files that belong to the run (e.g. maps).
    """

    plan: Any
    settings: Mapping[str, Any] = field(default_factory=dict)
    run_dir: str | None = None
    operator: Callable[[str], bool] | None = None
    """The runner's operator channel (ISO 18646-2 clause 4, preparations), or None.

    ``operator(text)`` asks the person in the loop to do ``text`` (e.g. "place the robot at
    P0") and returns True once it is confirmed, False when declined (the backend then
    raises ``TrialAborted``). The runner pauses its progress display and the attempt's
    wall-clock deadline while asking, confirms at once under ``--yes`` (recorded ``yes``) or
    for a backend without an operator (``auto``), and stores every confirmation with its
    time beside the set-up steps. Call it only inside ``prepare`` or ``execute``; it is None
    when the backend is built outside a run. Only backends without an operator run in
    ``--jobs N`` workers (others are refused); there it confirms at once (``auto``).
    """


class Backend(ABC):
    """Base class of every backend."""

    name: ClassVar[str]
    version: ClassVar[str]
    capabilities: ClassVar[frozenset[Capability]]
    parallel: ClassVar[bool] = False
    """True when several worker processes may each run their own instance (``--jobs N``)."""
    ships: ClassVar[bool] = False
    """True when the world is where the run is started (a log file): in ``--jobs N`` and
    ``--executor ray`` runs the driver opens the one instance and a worker gets, per trial,
    only :meth:`detach` of it (docs/scale.md, "What is shipped to the workers")."""
    operator: ClassVar[bool] = True
    """True when a person performs the set-up steps (prompted); False for simulators."""
    world: ClassVar[str] = "physical"
    """What the trials observe: ``physical`` (a real robot in a real facility), ``simulation``
    or ``recording`` (logs of an earlier test). Stored with the run; the report of a
    simulated or replayed run says so on every page and carries no conformity statement."""

    def __init__(self, options: BackendOptions) -> None:
        """Take and check the configuration; connect to nothing, read no large file.

        Subclasses raise here (``UsageError``, ``PlanError``, ``BackendUnavailable``) for
        settings that cannot work, e.g. an unknown profile or a missing log: the runner
        builds the backend once before it records the run, so such errors leave nothing in
        the store. Connecting and reading belong in :meth:`open`.
        """
        self.options = options

    def open(self) -> None:  # noqa: B027 - optional hook
        """Connect or launch. Raises ``BackendUnavailable``."""

    def prepare(self, trial: Trial) -> None:  # noqa: B027 - optional hook
        """Bring the world to the start of ``trial`` (e.g. drive back to P0, wait for the link).

        Called by the runner before every attempt, after the set-up steps are confirmed and
        before ``execute``; its time does not count against the attempt's deadline
        (``time_limit`` + grace), so it may wait for the operator. Raises ``TrialAborted``
        (an infrastructure error, retried) like ``execute``; default: nothing.
        """

    @abstractmethod
    def execute(self, trial: Trial, *, deadline: float) -> TrialRecord:
        """Run one trial and return what was observed.

        Blocking; must return or raise within ``deadline`` seconds (wall clock). Must not
        write to the store or mutate ``trial``. Raises ``TrialAborted`` (infrastructure),
        ``RobotFailure`` (the robot failed) or ``BackendProtocolError``; any of them may
        carry what was observed so far as ``exc.record`` (a ``TrialRecord``), which the
        runner keeps with the attempt (never in the results unless it is a robot failure).
        """

    def detach(self, trial: Trial) -> Backend:
        """(``ships`` backends, after ``open``) A small picklable backend that executes
        ``trial`` on a worker without this one's world: what the trial needs, nothing more."""
        raise NotImplementedError(f"backend '{self.name}' does not ship its trials")

    @classmethod
    def preflight(cls, options: BackendOptions, trials: Any, *, window: float | None = None) -> Any:  # fmt: skip
        """(optional) Check the world before the first trial of ``trials`` (one per
        configuration): a report with ``ok``, ``summary()`` and ``problems``, or None for a
        backend with nothing to check (``isoplan check``, and ``run`` before its first trial)."""
        return None

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release everything ``open`` acquired. Idempotent."""

    def __enter__(self) -> Backend:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
