"""Clause results 5–10 of a run: group the eligible trials and call each clause's formulas.

The runner passes the ``completed`` and ``failed_by_robot`` trials only; every other
outcome is excluded before this point (docs/architecture.md, "Outcomes").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from importlib import import_module
from types import ModuleType

from isoplan.spec.errors import MetricError
from isoplan.spec.metrics.common import Metric
from isoplan.spec.trial import Trial, TrialRecord

Pairs = Sequence[tuple[Trial, TrialRecord]]

MODULES: dict[str, str] = {
    "pose": "pose",
    "obstacle_detection": "detection",
    "obstacle_avoidance": "avoidance",
    "path_deviation": "path",
    "narrow_passage": "passage",
    "mapping": "mapping",
}
"""Clause name -> module of isoplan.spec.metrics (a closed registry: the standard fixes it)."""


def _module(clause: str) -> ModuleType:
    if clause not in MODULES:
        raise MetricError(f"no result formulas for clause {clause!r}")
    return import_module(f"isoplan.spec.metrics.{MODULES[clause]}")


def evaluate(pairs: Pairs) -> list[Metric]:
    """Every clause result of the given (trial, record) pairs, in a stable order.

    Groups by clause, then by ``configuration_key`` (both in first-seen order), calls the
    clause's ``evaluate(configuration, pairs)`` and, where a clause has results across
    configurations (clause 9: narrowest width passed), its ``evaluate_clause(pairs)``.
    Metrics undefined for the data (e.g. repeatability with one trial) are omitted.
    """
    groups: dict[str, dict[str, list[tuple[Trial, TrialRecord]]]] = {}
    for trial, record in pairs:
        if record.trial_id != trial.trial_id:
            raise MetricError(f"record {record.trial_id!r} paired with trial {trial.trial_id!r}")
        groups.setdefault(trial.clause, {}).setdefault(trial.configuration_key, []).append(
            (trial, record)
        )
    out: list[Metric] = []
    for clause, configs in groups.items():
        module = _module(clause)
        per_config: Callable[[str, Pairs], list[Metric]] = module.evaluate
        for key, group in configs.items():
            out += per_config(key, group)
        clause_level = getattr(module, "evaluate_clause", None)
        if clause_level is not None:
            out += clause_level([p for group in configs.values() for p in group])
    return out
