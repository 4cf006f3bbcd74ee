"""What the robot pre-flight (``preflight.py``) reports: what the plan needs, what was
observed per key of the lab profile, and each problem with its fix (docs/zenoh.md,
"Pre-flight")."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Needs:
    """What the plan's trials need of the robot."""

    ground_truth_hz: float | None = None
    """Least ground-truth rate (clause 8 ``min_sampling_rate``), None when no trial needs one."""
    declared_hz: float | None = None
    """The plan's ``facility.measurement.rate`` (reported with the results)."""
    map: bool = False
    """Clause 10 trials: the robot's map is exported."""
    through_poses: bool = False
    """Continuous paths (clause 8): several poses per NavigateThroughPoses goal."""
    plan: bool = False
    """Derived from a plan (else only what every trial needs)."""

    def describe(self) -> str:
        """One line: what fails the check beyond ground truth, odometry and goals."""
        if not self.plan:
            return (
                "no plan given: ground truth, odometry (if named) and the goal interface are needed"
            )
        extra = [f"ground truth >= {self.ground_truth_hz:g} Hz (clause 8)"] if self.ground_truth_hz else []  # fmt: skip
        extra += ["the map (clause 10)"] if self.map else []
        extra += ["NavigateThroughPoses (continuous paths)"] if self.through_poses else []
        return "the plan needs ground truth, odometry (if named) and the goal interface" + (
            f"; also {', '.join(extra)}" if extra else ""
        )

    @classmethod
    def of(cls, plan: Any, trials: Iterable[Any]) -> Needs:
        """The needs of ``trials`` of ``plan`` (either may be None)."""
        trials = list(trials)
        clauses = {t.clause for t in trials}
        section = getattr(getattr(plan, "tests", None), "path_deviation", None)
        measurement = getattr(getattr(plan, "facility", None), "measurement", None)
        rate = getattr(measurement, "rate", None)
        return cls(
            ground_truth_hz=float(section.min_sampling_rate)
            if section is not None and "path_deviation" in clauses
            else None,
            declared_hz=float(rate) if rate is not None else None,
            map="mapping" in clauses,
            through_poses=any(len(t.command_poses) > 1 and not all(t.stops[:-1]) for t in trials),
            plan=plan is not None,
        )


@dataclass
class Problem:
    """One thing that would make a trial fail or mislead, with its fix."""

    key: str
    """The profile key it concerns (``topics.ground_truth``, ``actions.navigate_to_pose``)."""
    level: str
    """``error`` (the check fails) or ``warning``."""
    what: str
    fix: str

    def to_json(self) -> dict[str, str]:
        return {"key": self.key, "level": self.level, "what": self.what, "fix": self.fix}


@dataclass
class KeyResult:
    """What was observed on one key of the profile."""

    key: str
    """Profile key: ``topics.odom``, ``actions.navigate_to_pose``, ``topics.goal``."""
    name: str
    """Topic or action name."""
    zenoh_key: str
    direction: str
    """``in`` (the robot publishes), ``out`` (isoplan publishes), ``action``."""
    expected_type: str
    needed: bool
    alive: bool = False
    samples: int = 0
    rate_hz: float | None = None
    """On the publisher's clock when stamped, else on the receive clock."""
    rate_clock: str = ""
    """``stamp`` or ``receive``."""
    rate_resolution_hz: float | None = None
    """One sample more or less over the measured span: the resolution of ``rate_hz``."""
    receive_rate_hz: float | None = None
    max_gap_s: float | None = None
    """Largest step between two consecutive samples (on the rate's clock)."""
    latency_ms: float | None = None
    """Median receive time minus header stamp."""
    latency_p95_ms: float | None = None
    frames: list[str] = field(default_factory=list)
    child_frames: list[str] = field(default_factory=list)
    types: list[str] = field(default_factory=list)
    """ROS types seen: from the keys (rmw_zenoh), the graph, or the payload that decodes."""
    type_source: str = ""
    hashes: list[str] = field(default_factory=list)
    publishers: int = 0
    """Distinct publishers (rmw attachment GIDs) or graph entities."""
    detail: str = ""

    def to_json(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass
class PreflightReport:
    """The result of one pre-flight check."""

    link: str
    convention: str
    window_s: float
    keys: list[KeyResult]
    problems: list[Problem]
    needs: Needs
    graph: int = 0
    """ROS graph entities seen (liveliness tokens)."""

    @property
    def ok(self) -> bool:
        return not self.errors

    @property
    def errors(self) -> list[Problem]:
        return [p for p in self.problems if p.level == "error"]

    def summary(self) -> str:
        alive = sum(k.alive for k in self.keys)
        warnings = len(self.problems) - len(self.errors)
        head = f"pre-flight {'OK' if self.ok else 'FAILED'}: {alive} of {len(self.keys)} keys alive"
        counts = (
            [f"{len(self.errors)} error{'s' if len(self.errors) != 1 else ''}"]
            if self.errors
            else []
        )
        if warnings:
            counts.append(f"{warnings} warning{'s' if warnings != 1 else ''}")
        if counts:
            head += ", " + ", ".join(counts)
        if self.errors:
            head += " (" + "; ".join(f"{p.key}: {p.what}" for p in self.errors) + ")"
        return head

    def to_json(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "link": self.link,
            "convention": self.convention,
            "window_s": self.window_s,
            "needs": self.needs.__dict__,
            "graph_entities": self.graph,
            "keys": [k.to_json() for k in self.keys],
            "problems": [p.to_json() for p in self.problems],
        }
