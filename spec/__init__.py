"""What ISO 18646-2 and the plan say: models, units, compiler, validator, clause results.

Pure: no network, no simulator, no disk beyond reading the plan. The public result API is
re-exported lazily (module ``__getattr__``), so ``import isoplan.spec`` stays cheap and
``isoplan validate`` never imports scipy. The run-level entry point is
``isoplan.spec.evaluate.evaluate`` (not re-exported: the submodule of that name would
shadow it).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

_EXPORTS: dict[str, str] = {
    "pose_characteristics": "isoplan.spec.metrics.pose",
    "PoseCharacteristics": "isoplan.spec.metrics.pose",
    "path_deviation": "isoplan.spec.metrics.path",
    "PathDeviation": "isoplan.spec.metrics.path",
    "map_alignment": "isoplan.spec.metrics.mapping",
    "MapAlignment": "isoplan.spec.metrics.mapping",
    "Metric": "isoplan.spec.metrics.common",
    "attained_poses": "isoplan.spec.standstill",
    "standstill_intervals": "isoplan.spec.standstill",
}

__all__ = [
    "MapAlignment",
    "Metric",
    "PathDeviation",
    "PoseCharacteristics",
    "attained_poses",
    "map_alignment",
    "path_deviation",
    "pose_characteristics",
    "standstill_intervals",
]

if TYPE_CHECKING:  # pragma: no cover
    from isoplan.spec.metrics.common import Metric
    from isoplan.spec.metrics.mapping import MapAlignment, map_alignment
    from isoplan.spec.metrics.path import PathDeviation, path_deviation
    from isoplan.spec.metrics.pose import PoseCharacteristics, pose_characteristics
    from isoplan.spec.standstill import attained_poses, standstill_intervals


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'isoplan.spec' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
