"""The closed catalogue of result names per clause (ISO 18646-2 clauses 5–10).

Plans name results in ``tests.<clause>.accept`` and ``diff.thresholds``; both are checked
against this catalogue when the plan is loaded, so a misspelled name is an error instead
of a silently unchecked criterion. docs/metrics.md defines each name; a test keeps the
catalogue equal to what ``isoplan.spec.evaluate.evaluate`` produces.
"""

from __future__ import annotations

import difflib

FEW_TRIALS = 10
"""Fewer trials than this carry a warning into the report (clause 5 [default] lower bound);
here, apart from the metrics, so that the validator checks it without importing numpy."""

_STATS = ("mean", "min", "max", "std")

METRICS: dict[str, dict[str, str]] = {
    "pose": {"A_p": "m", "A_o": "deg", "R_p": "m", "R_o": "deg"},
    "obstacle_detection": {
        "detection_rate": "1",
        **{f"detection_distance_{s}": "m" for s in _STATS},
        **{f"stopping_clearance_{s}": "m" for s in _STATS},
        "contact_count": "1",
    },
    "obstacle_avoidance": {
        "success_rate": "1",
        "clearance_min": "m",
        "clearance_mean": "m",
        "path_length_ratio_mean": "1",
        "travel_time_mean": "s",
        "final_position_error_mean": "m",
        "final_position_error_max": "m",
        "final_orientation_error_mean": "deg",
        "final_orientation_error_max": "deg",
        "contact_count": "1",
    },
    "path_deviation": {
        **{
            f"{part}deviation_{s}": "m"
            for part in ("", "straight_", "corner_")
            for s in ("max", "mean", "rms")
        },
        **{f"heading_deviation_{s}": "deg" for s in ("max", "mean", "rms")},
        "AT_p": "m",
        "RT_p": "m",
    },
    "narrow_passage": {
        "success_rate": "1",
        "lateral_clearance_min": "m",
        "lateral_clearance_mean": "m",
        "traversal_time_mean": "s",
        "contact_count": "1",
        "narrowest_width_passed": "m",
    },
    "mapping": {
        "pair_error_mean": "m",
        "pair_error_max": "m",
        "pair_error_relative": "%",
        "alignment_rms": "m",
        "alignment_max": "m",
        "alignment_rotation": "deg",
        "alignment_translation": "m",
        "cell_distance_mean": "m",
        "cell_distance_p95": "m",
        "cell_distance_max": "m",
        "coverage": "1",
        "features_found": "1",
    },
}
"""clause -> result name -> unit of the stored value."""

ALIASES: dict[str, str] = {
    "position_accuracy": "A_p",
    "orientation_accuracy": "A_o",
    "position_repeatability": "R_p",
    "orientation_repeatability": "R_o",
    "path_accuracy": "AT_p",
    "path_repeatability": "RT_p",
}
"""Spelled-out names plans may use -> the ISO symbol the result is stored under (5, 8)."""


def canonical(name: str) -> str:
    """The stored result name for ``name`` (an alias resolved; a ``clause.`` prefix kept)."""
    clause, dot, metric = name.rpartition(".")
    return f"{clause}{dot}{ALIASES.get(metric, metric)}"


def check_name(name: str, clause: str | None = None) -> str:
    """The stored name of ``name`` in ``clause`` (or in any clause, where ``name`` may carry a
    ``clause.`` prefix); raises ``ValueError`` naming the allowed names and a close match."""
    prefix, _, metric = canonical(name).rpartition(".")
    if prefix:
        if clause is not None and prefix != clause:
            raise ValueError(f"'{name}' names clause {prefix!r}, not {clause!r}")
        if prefix not in METRICS:
            raise ValueError(f"'{name}': unknown clause {prefix!r}; allowed: {', '.join(METRICS)}")
        clause = prefix
    allowed = list(METRICS[clause]) if clause else sorted({n for c in METRICS.values() for n in c})
    if metric in allowed:
        return metric
    close = difflib.get_close_matches(metric, allowed + list(ALIASES), n=1, cutoff=0.6)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    where = f"of {clause}" if clause else "of any clause"
    raise ValueError(f"unknown result name '{name}'{hint}; results {where}: {', '.join(allowed)}")
