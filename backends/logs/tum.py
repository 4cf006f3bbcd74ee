"""TUM trajectory files: ``t x y z qx qy qz qw`` per line, space separated, ``#`` comments.

The format of the TUM RGB-D benchmark (Sturm et al., IROS 2012) and of evo. The pose is
projected onto the floor plane: x, y and the yaw of the quaternion; z is ignored.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from isoplan.backends.logs.clean import poses_from_quaternions
from isoplan.backends.logs.model import Track, seconds_to_ns
from isoplan.spec.errors import BackendProtocolError, BackendUnavailable


def read_tum(path: Path) -> Track:
    """Read a TUM file into a :class:`Track` (file order, not yet cleaned)."""
    try:
        table = np.loadtxt(path, comments="#", dtype=np.float64, ndmin=2)
    except OSError as exc:
        raise BackendUnavailable(f"cannot read TUM file {path}: {exc}") from exc
    except ValueError as exc:
        raise BackendProtocolError(
            f"{path}: not a TUM trajectory (t x y z qx qy qz qw): {exc}"
        ) from exc
    if table.size == 0:
        raise BackendProtocolError(f"{path}: TUM file holds no poses")
    if table.shape[1] != 8:
        raise BackendProtocolError(
            f"{path}: TUM lines need 8 columns (t x y z qx qy qz qw), found {table.shape[1]}"
        )
    t, x, y, _z, qx, qy, qz, qw = table.T
    return Track(seconds_to_ns(t), poses_from_quaternions(x, y, qx, qy, qz, qw))
