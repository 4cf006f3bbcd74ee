"""The robot's pose estimate (ISO 18646-2 5.3: landmarks as external equipment).

An EKF over (x, y, theta): predicted from wheel-inertial odometry increments (encoder
distance, gyro heading), corrected by range-bearing observations of known landmarks, with
a 5-sigma innovation gate. Plain-float arithmetic: it runs every plant step.
"""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def wrap(a: float) -> float:
    """Angle wrapped into (-pi, pi]."""
    a = math.fmod(a + math.pi, TWO_PI)
    if a <= 0.0:
        a += TWO_PI
    return a - math.pi


class PoseEKF:
    """Estimate ``x``, ``y`` (m), ``th`` (rad) with covariance packed (xx, xy, xt, yy, yt, tt)."""

    def __init__(
        self, x: float, y: float, th: float, sd_xy: float, sd_th: float, gyro_step_sd: float
    ) -> None:
        self.x, self.y, self.th = x, y, th
        self.P = [sd_xy**2, 0.0, 0.0, sd_xy**2, 0.0, sd_th**2]
        self._q_gyro = gyro_step_sd**2

    def predict(self, ds: float, dth: float) -> None:
        """Move by ``ds`` m along the mid heading and turn by ``dth`` rad."""
        mid = self.th + 0.5 * dth
        c, s = math.cos(mid), math.sin(mid)
        self.x += ds * c
        self.y += ds * s
        self.th = wrap(self.th + dth)
        if ds == 0.0 and dth == 0.0:
            return
        # P = F P F' + Q with F = [[1, 0, -ds s], [0, 1, ds c], [0, 0, 1]].
        pxx, pxy, pxt, pyy, pyt, ptt = self.P
        a, b = -ds * s, ds * c
        qd = (0.01 * ds) ** 2 + 1e-9
        qt = (0.002 * dth) ** 2 + self._q_gyro
        self.P = [
            pxx + 2 * a * pxt + a * a * ptt + qd * c * c,
            pxy + a * pyt + b * pxt + a * b * ptt + qd * c * s,
            pxt + a * ptt,
            pyy + 2 * b * pyt + b * b * ptt + qd * s * s,
            pyt + b * ptt,
            ptt + qt,
        ]

    def update_range_bearing(
        self, lx: float, ly: float, z_r: float, z_b: float, sr: float, sb: float
    ) -> bool:
        """Fuse one observation (range m, bearing rad) of the landmark at (lx, ly).

        Returns False when the observation is gated out (innovation beyond 5 sigma).
        """
        dx, dy = lx - self.x, ly - self.y
        q = dx * dx + dy * dy
        r = math.sqrt(q)
        if r < 1e-6:
            return False
        hr = (-dx / r, -dy / r, 0.0)
        hb = (dy / q, -dx / q, -1.0)
        pxx, pxy, pxt, pyy, pyt, ptt = self.P
        P = ((pxx, pxy, pxt), (pxy, pyy, pyt), (pxt, pyt, ptt))
        ph_r = [P[i][0] * hr[0] + P[i][1] * hr[1] + P[i][2] * hr[2] for i in range(3)]
        ph_b = [P[i][0] * hb[0] + P[i][1] * hb[1] + P[i][2] * hb[2] for i in range(3)]
        s11 = hr[0] * ph_r[0] + hr[1] * ph_r[1] + hr[2] * ph_r[2] + max(sr, 1e-4) ** 2
        s12 = hr[0] * ph_b[0] + hr[1] * ph_b[1] + hr[2] * ph_b[2]
        s22 = hb[0] * ph_b[0] + hb[1] * ph_b[1] + hb[2] * ph_b[2] + max(sb, 1e-5) ** 2
        det = s11 * s22 - s12 * s12
        if det <= 0:
            return False
        i11, i12, i22 = s22 / det, -s12 / det, s11 / det
        innov_r = z_r - r
        innov_b = wrap(z_b - wrap(math.atan2(dy, dx) - self.th))
        if innov_r * innov_r * i11 + 2 * innov_r * innov_b * i12 + innov_b * innov_b * i22 > 25.0:
            return False
        K = [(ph_r[i] * i11 + ph_b[i] * i12, ph_r[i] * i12 + ph_b[i] * i22) for i in range(3)]
        self.x += K[0][0] * innov_r + K[0][1] * innov_b
        self.y += K[1][0] * innov_r + K[1][1] * innov_b
        self.th = wrap(self.th + K[2][0] * innov_r + K[2][1] * innov_b)
        new = [
            [P[i][j] - K[i][0] * ph_r[j] - K[i][1] * ph_b[j] for j in range(3)] for i in range(3)
        ]
        self.P = [new[0][0], new[0][1], new[0][2], new[1][1], new[1][2], new[2][2]]
        return True
