"""CSV trajectories with a header: ``t,x,y,theta_deg`` or ``t,x,y,qz,qw``.

``t`` in seconds, x and y in metres, theta in degrees; ``qx``/``qy`` columns are used when
present (full yaw projection), otherwise the quaternion is taken as a rotation about z.
Column order is free, extra columns are ignored, ``#`` lines are comments.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from isoplan.backends.logs.clean import poses_from_quaternions
from isoplan.backends.logs.model import Track, seconds_to_ns
from isoplan.spec.errors import BackendProtocolError, BackendUnavailable

LAYOUTS = (("t", "x", "y", "theta_deg"), ("t", "x", "y", "qz", "qw"))


def read_csv(path: Path) -> Track:
    """Read a CSV trajectory into a :class:`Track` (file order, not yet cleaned)."""
    skip = 0
    try:
        with path.open(encoding="utf-8") as f:
            header, skip = _header(f, path)
            table = np.loadtxt(f, delimiter=",", comments="#", dtype=np.float64, ndmin=2)
    except OSError as exc:
        raise BackendUnavailable(f"cannot read CSV file {path}: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise BackendProtocolError(
            f"{path}: not a CSV text file (t,x,y,theta_deg or t,x,y,qz,qw): {exc.reason}"
        ) from exc
    except ValueError as exc:
        raise BackendProtocolError(
            f"{path}: bad CSV data (rows counted from 0 after the header on line {skip}): {exc}"
        ) from exc
    if table.size == 0:
        raise BackendProtocolError(f"{path}: CSV file holds no rows")
    if table.shape[1] != len(header):
        raise BackendProtocolError(
            f"{path}: header has {len(header)} columns, rows have {table.shape[1]}"
        )
    col = {name: table[:, i] for i, name in enumerate(header)}
    t = seconds_to_ns(col["t"])
    if "theta_deg" in col:
        poses = np.column_stack([col["x"], col["y"], col["theta_deg"]])
        return Track(t, poses)
    zero = np.zeros_like(col["t"])
    poses = poses_from_quaternions(
        col["x"], col["y"], col.get("qx", zero), col.get("qy", zero), col["qz"], col["qw"]
    )
    return Track(t, poses)


def _header(f, path: Path) -> tuple[list[str], int]:
    """Column names of the first non-comment line and the number of lines consumed."""
    for number, line in enumerate(f, start=1):
        if line.strip() and not line.lstrip().startswith("#"):
            names = [n.strip().lower() for n in line.split(",")]
            if any(set(layout) <= set(names) for layout in LAYOUTS):
                return names, number
            raise BackendProtocolError(
                f"{path}:{number}: CSV header {line.strip()!r} lacks the columns "
                "t,x,y,theta_deg or t,x,y,qz,qw"
            )
    raise BackendProtocolError(
        f"{path}: CSV file has no header line (t,x,y,theta_deg or t,x,y,qz,qw)"
    )
    raise BackendProtocolError(f"{path}: CSV file is empty")
