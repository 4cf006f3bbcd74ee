"""Documented handling of real-world trajectory defects (docs/replay.md, "Real-world logs").

- rows with a non-finite coordinate or an all-zero quaternion (tracking lost) are dropped;
- out-of-order stamps are sorted (stable, so equal stamps keep file order);
- duplicate stamps keep the first sample in file order and drop the rest;
- non-normalised quaternions need no handling: the yaw formula is scale invariant.

Every fix is counted in a note so the report shows what was done to the data.
"""

from __future__ import annotations

import numpy as np
from isoplan.backends.logs.model import Track
from isoplan.backends.rosio import yaw_from_quaternion


def clean_track(track: Track, label: str) -> tuple[Track, list[str]]:
    """Return ``track`` sorted by time without invalid rows or duplicate stamps, plus notes."""
    notes: list[str] = []
    t, poses = track.t_ns, track.poses
    if not np.isfinite(poses).all():
        valid = np.isfinite(poses).all(axis=1)
        notes.append(f"{label}: dropped {int((~valid).sum())} samples without a valid pose")
        t, poses = t[valid], poses[valid]
    if t.size > 1 and (back := t[1:] < t[:-1]).any():
        notes.append(f"{label}: sorted {int(back.sum())} out-of-order time stamps")
        order = np.argsort(t, kind="stable")
        t, poses = t[order], poses[order]
    if t.size > 1 and (t[1:] == t[:-1]).any():
        dup = np.concatenate(([False], t[1:] == t[:-1]))
        differing = int((np.abs(poses[dup] - poses[np.flatnonzero(dup) - 1]) > 0).any(axis=1).sum())  # fmt: skip
        notes.append(
            f"{label}: dropped {int(dup.sum())} samples with a duplicate time stamp "
            f"({differing} of them with a different pose; the first one is kept)"
        )
        t, poses = t[~dup], poses[~dup]
    return track.with_samples(t, poses), notes


def poses_from_quaternions(
    x: np.ndarray,
    y: np.ndarray,
    qx: np.ndarray,
    qy: np.ndarray,
    qz: np.ndarray,
    qw: np.ndarray,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """(N, 3) x, y, theta_deg (into ``out`` when given); NaN heading where the quaternion
    is all zero (dropped later)."""
    theta = np.asarray(yaw_from_quaternion(qx, qy, qz, qw), dtype=np.float64)
    if out is None:
        out = np.empty((np.shape(theta)[0], 3))
    out[:, 0], out[:, 1], out[:, 2] = x, y, theta
    if not (qw != 0).all():  # only then can a quaternion be all zero
        zero = (qx == 0) & (qy == 0) & (qz == 0) & (qw == 0)
        out[zero, 2] = np.nan
    return out
