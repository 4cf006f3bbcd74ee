"""The lab profile's ``ground_truth_from_facility``: logs recorded in another frame than F."""

from __future__ import annotations

import math

import numpy as np
from isoplan.spec.lab_profile import StaticTransform
from isoplan.spec.metrics.common import recast_deg


def facility_from_log(poses_G: np.ndarray, X_GF: StaticTransform) -> np.ndarray:
    """(N, 3) poses of the log frame G expressed in F, given X_GF (pose of F in G).

    p_F = R(-theta) (p_G - t), theta_F = theta_G - theta, recast into (-180, 180].
    """
    if X_GF.x == X_GF.y == X_GF.theta == 0.0:
        return poses_G
    c, s = math.cos(math.radians(X_GF.theta)), math.sin(math.radians(X_GF.theta))
    dx, dy = poses_G[:, 0] - X_GF.x, poses_G[:, 1] - X_GF.y
    return np.column_stack(
        [c * dx + s * dy, -s * dx + c * dy, recast_deg(poses_G[:, 2] - X_GF.theta)]
    )
