"""Thresholds written with units, as plans and the command line give them.

``"< 20 mm"`` (an acceptance criterion, ``tests.<clause>.accept``) and ``"2 mm"`` / ``"5 %"``
(a diff threshold, ``diff.thresholds`` or ``--threshold``) are parsed with
:mod:`isoplan.spec.units` and expressed in a metric's stored unit (``m``, ``deg``, ``s``,
``1`` or ``%``). A bare number is in the metric's own unit; ``%`` on a metric of unit ``1``
(a rate in 0..1) is divided by 100.
"""

from __future__ import annotations

import re

from isoplan.spec.units import UnitError, parse_any, parse_quantity

_LIMIT = re.compile(r"^\s*(<=|>=|<|>|≤|≥)\s*(.+?)\s*$")
_OPS = {"≤": "<=", "≥": ">="}


def split_limit(text: str) -> tuple[str, str]:
    """``"< 20 mm"`` -> ``("<", "20 mm")``; raises UnitError without a comparison."""
    match = _LIMIT.match(str(text))
    if not match:
        raise UnitError(f"'{text}' is not a limit: write a comparison and a value, e.g. '< 20 mm'")
    op = _OPS.get(match.group(1), match.group(1))
    return op, match.group(2)


def amount_in(text: str | float | int, metric_unit: str) -> float:
    """A quantity expressed in ``metric_unit``; raises UnitError on a dimension mismatch."""
    if isinstance(text, bool):
        raise UnitError(f"{text!r} is not a quantity")
    if isinstance(text, (int, float)):
        return float(text)
    q = parse_quantity(str(text))
    if not q.unit or q.unit == metric_unit:
        return q.magnitude
    if q.unit == "%" and metric_unit == "1":
        return q.magnitude / 100.0
    if q.unit == "1" and metric_unit == "%":
        return q.magnitude * 100.0
    value, dim = parse_any(str(text))
    if dim.target != metric_unit:
        raise UnitError(
            f"'{text}' is a {dim.name} ({dim.target}), but the metric is in '{metric_unit}'"
        )
    return value


def is_relative(text: str | float | int, metric_unit: str) -> bool:
    """A diff threshold in ``%`` on a metric that is not itself a rate is relative to A."""
    if isinstance(text, (int, float)):
        return False
    q = parse_quantity(str(text))
    return q.unit == "%" and metric_unit not in {"%", "1"}
