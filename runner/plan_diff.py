"""What changed between two resolved plans (``--resume`` refuses a changed plan)."""

from __future__ import annotations

import json
from typing import Any

_MISSING = object()


def _flatten(value: Any, prefix: str, out: dict[str, Any]) -> None:
    if isinstance(value, dict) and value:
        for key in sorted(value):
            _flatten(value[key], f"{prefix}.{key}" if prefix else str(key), out)
    elif isinstance(value, list) and value and any(isinstance(v, (dict, list)) for v in value):
        for i, item in enumerate(value):
            _flatten(item, f"{prefix}[{i}]", out)
    else:
        out[prefix or "(plan)"] = value


def plan_changes(
    old: str | dict[str, Any], new: str | dict[str, Any], limit: int = 20
) -> list[str]:
    """One line per changed field, ``path: old -> new``, in path order (at most ``limit``)."""
    a: dict[str, Any] = {}
    b: dict[str, Any] = {}
    _flatten(json.loads(old) if isinstance(old, str) else old, "", a)
    _flatten(json.loads(new) if isinstance(new, str) else new, "", b)
    lines = []
    for path in sorted(set(a) | set(b)):
        va, vb = a.get(path, _MISSING), b.get(path, _MISSING)
        if va == vb:
            continue
        if va is _MISSING:
            lines.append(f"{path}: added {json.dumps(vb)}")
        elif vb is _MISSING:
            lines.append(f"{path}: removed (was {json.dumps(va)})")
        else:
            lines.append(f"{path}: {json.dumps(va)} -> {json.dumps(vb)}")
    if len(lines) > limit:
        lines = lines[:limit] + [f"... and {len(lines) - limit} more"]
    return lines
