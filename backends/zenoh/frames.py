"""Planar rigid transforms between the facility frame F, the robot's map frame M and the
motion-capture topic's frame G (lab profile ``map_from_facility``,
``ground_truth_from_facility``). Poses are ``(x_m, y_m, theta_deg)``.
"""

from __future__ import annotations

import math

import numpy as np
from isoplan.spec.lab_profile import StaticTransform
from isoplan.spec.metrics.common import recast_deg
from isoplan.spec.trial import Pose2


class Planar:
    """X_AB: the pose of frame B in frame A; ``apply`` maps poses given in B into A."""

    def __init__(self, x: float = 0.0, y: float = 0.0, theta_deg: float = 0.0) -> None:
        self.x, self.y, self.theta_deg = float(x), float(y), float(theta_deg)

    @classmethod
    def of(cls, st: StaticTransform) -> Planar:
        return cls(st.x, st.y, st.theta)

    @property
    def identity(self) -> bool:
        return self.x == 0.0 and self.y == 0.0 and self.theta_deg == 0.0

    def inverse(self) -> Planar:
        c, s = math.cos(math.radians(self.theta_deg)), math.sin(math.radians(self.theta_deg))
        return Planar(-(c * self.x + s * self.y), s * self.x - c * self.y, -self.theta_deg)

    def apply(self, pose: Pose2) -> Pose2:
        """One pose of B expressed in A."""
        x, y, th = self.apply_array(np.asarray([pose], dtype=float))[0]
        return float(x), float(y), float(th)

    def apply_array(self, xyt: np.ndarray) -> np.ndarray:
        """(N, 3) poses ``x, y, theta_deg`` of B expressed in A (a new array)."""
        out = np.array(xyt, dtype=float, copy=True)
        if self.identity or out.size == 0:
            return out
        c, s = math.cos(math.radians(self.theta_deg)), math.sin(math.radians(self.theta_deg))
        x, y = xyt[:, 0], xyt[:, 1]
        out[:, 0] = self.x + c * x - s * y
        out[:, 1] = self.y + s * x + c * y
        out[:, 2] = recast_deg(xyt[:, 2] + self.theta_deg)
        return out
