"""Metric names as plans may write them: the ISO symbol or its spelled-out name.

Plans' ``tests.<clause>.accept`` and ``diff.thresholds`` may say ``position_accuracy`` for
the clause-5 symbol ``A_p`` (ISO 18646-2 5); results are stored under the symbols.
"""

from __future__ import annotations

ALIASES: dict[str, str] = {
    "position_accuracy": "A_p",
    "orientation_accuracy": "A_o",
    "position_repeatability": "R_p",
    "orientation_repeatability": "R_o",
    "path_accuracy": "AT_p",
    "path_repeatability": "RT_p",
}
"""Spelled-out name -> the stored metric name (clause 5 pose, clause 8 path)."""


def canonical(name: str) -> str:
    """The stored metric name for ``name``; a ``clause.`` prefix is kept."""
    clause, dot, metric = name.rpartition(".")
    return f"{clause}{dot}{ALIASES.get(metric, metric)}"
