"""The backend contract (docs/design.md, "Backend protocol").

A backend observes; it never computes ISO results. The runner owns sequencing, retries,
timeouts and storage. Lifecycle: ``open()`` once, ``execute()`` per trial, ``close()``
once (idempotent); ``with backend:`` calls open/close.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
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


class Backend(ABC):
    """Base class of every backend."""

    name: ClassVar[str]
    version: ClassVar[str]
    capabilities: ClassVar[frozenset[Capability]]
    parallel: ClassVar[bool] = False
    """True when several worker processes may each run their own instance (``--jobs N``)."""
    operator: ClassVar[bool] = True
    """True when a person performs the set-up steps (prompted); False for simulators."""

    def __init__(self, options: BackendOptions) -> None:
        self.options = options

    def open(self) -> None:  # noqa: B027 - optional hook
        """Connect or launch. Raises ``BackendUnavailable``."""

    @abstractmethod
    def execute(self, trial: Trial, *, deadline: float) -> TrialRecord:
        """Run one trial and return what was observed.

        Blocking; must return or raise within ``deadline`` seconds (wall clock). Must not
        write to the store or mutate ``trial``. Raises ``TrialAborted`` (infrastructure),
        ``RobotFailure`` (the robot failed) or ``BackendProtocolError``.
        """

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release everything ``open`` acquired. Idempotent."""

    def __enter__(self) -> Backend:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
