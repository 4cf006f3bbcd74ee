"""The six test clauses of ISO 18646-2 (5-10): one module each, a closed registry.

Each module defines its section model (``<Name>Test``, a ``TestSection``), its combination
model and ``configure(section, context, combination) -> Configuration``. The compiler
walks ``CLAUSES`` in clause order.
"""

from __future__ import annotations

from types import ModuleType

from isoplan.spec.clauses import (
    mapping,
    narrow_passage,
    obstacle_avoidance,
    obstacle_detection,
    path_deviation,
    pose,
)

CLAUSES: dict[str, ModuleType] = {
    "pose": pose,
    "obstacle_detection": obstacle_detection,
    "obstacle_avoidance": obstacle_avoidance,
    "path_deviation": path_deviation,
    "narrow_passage": narrow_passage,
    "mapping": mapping,
}
"""Clause name -> its module, in the order of the standard (5, 6, 7, 8, 9, 10)."""

__all__ = ["CLAUSES"]
