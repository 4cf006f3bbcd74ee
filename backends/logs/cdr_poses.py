"""PoseStamped CDR records decoded in bulk with numpy (the fast paths for large logs).

A ``geometry_msgs/msg/PoseStamped`` CDR record (little endian) is: 4-byte encapsulation
header ``00 01 00 00``, ``stamp.sec`` int32 at 4, ``stamp.nanosec`` uint32 at 8, the
``frame_id`` length L (with its NUL) at 12, the characters, padding to 8 bytes (relative
to the end of the header), then seven float64: position x, y, z, orientation x, y, z, w.
The frame_id length is read per record, so records of different frame_ids mix freely.
The first and last record of every batch are checked against a real deserialise
(rosbags); any surprise raises :class:`FastPathUnavailable` and the caller falls back to
rosbags.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from isoplan.backends import rosio
from isoplan.backends.logs.clean import poses_from_quaternions


class FastPathUnavailable(Exception):
    """The fast path does not apply to this log; read it with rosbags instead."""


@dataclass
class PoseColumns:
    """One pose topic: header stamp and log time (ns), and the planar poses (N, 3) x, y,
    theta_deg (NaN heading where the quaternion is all zero, dropped when cleaned)."""

    stamp_ns: np.ndarray
    log_ns: np.ndarray
    poses: np.ndarray
    frame_id: str = ""
    """header.frame_id of the first message."""

    @classmethod
    def concatenate(cls, parts: list[PoseColumns]) -> PoseColumns:
        if not parts:
            return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)))
        if len(parts) == 1:
            return parts[0]
        return cls(
            np.concatenate([p.stamp_ns for p in parts]),
            np.concatenate([p.log_ns for p in parts]),
            np.concatenate([p.poses for p in parts]),
            parts[0].frame_id,
        )


MIN_PIECE = 16
"""Equally spaced pieces shorter than this on average are read by fancy indexing instead
(one numpy call beats many small strided copies)."""

Runs = list[tuple[int, int, int]]
"""Pieces ``(first, stop, step)`` of an offset array that are equally spaced."""


def runs(at: np.ndarray) -> Runs:
    """The equally spaced pieces of the byte offsets ``at`` (a table of equal-size records
    is one piece; a chunk with a few other messages in between, a few pieces). Neighbouring
    pieces share their end sample; irregular offsets are one fancy-indexed piece."""
    if at.size < 2:
        return [(0, at.size, 0)]
    d = np.diff(at)
    begin = [0, *(np.flatnonzero(d[1:] != d[:-1]) + 1).tolist()]
    if len(begin) > 1 + at.size // MIN_PIECE:
        return [(0, at.size, 0)]
    ends = [*begin[1:], d.size]
    return [(b, e + 1, int(d[b])) for b, e in zip(begin, ends, strict=True)]


def gather(u8: np.ndarray, at: np.ndarray, dtype: str, pieces: Runs | None = None) -> np.ndarray:
    """The little-endian scalars of ``dtype`` starting at byte offsets ``at`` of ``u8``.

    Equally spaced pieces of the offsets (``pieces``, from :func:`runs`) are read through
    strided views; the rest by fancy indexing.
    """
    size = np.dtype(dtype).itemsize
    out = np.empty(at.size, dtype)
    for first, stop, step in pieces if pieces is not None else runs(at):
        n = stop - first
        if n > 1 and step >= size:
            out[first:stop] = np.ndarray((n,), dtype=dtype, buffer=u8, offset=int(at[first]), strides=(step,))  # fmt: skip
        elif n:
            out[first:stop] = u8[at[first:stop, None] + np.arange(size)].view(dtype)[:, 0]
    return out


def decode(u8: np.ndarray, data: np.ndarray, size: np.ndarray, log_ns: np.ndarray) -> PoseColumns:
    """PoseStamped records at byte offsets ``data`` (lengths ``size``) of ``u8``, verified.

    Records of one size are viewed as a structured array (the fields at their offsets, no
    copy when they are equally spaced) per frame_id length; the planar pose is computed
    from those fields in one pass per layout.
    """
    stamp = np.empty(data.size, np.int64)
    poses = np.empty((data.size, 3))
    frame_id = ""
    for rows, table in size_groups(u8, data, size):
        for sub, rec in _layouts(table, rows, 12, _pose_dtype):
            if rec is None:
                raise FastPathUnavailable(f"PoseStamped records of unexpected size {table.shape[1]}")  # fmt: skip
            if not (rec["enc"] == CDR_LE).all():
                raise FastPathUnavailable("not little-endian CDR")
            sec, nsec = rec["sec"].astype(np.int64), rec["nsec"]
            stamp[sub] = sec * 1_000_000_000 + nsec
            poses[sub] = poses_from_quaternions(rec["x"], rec["y"], rec["qx"], rec["qy"], rec["qz"], rec["qw"])  # fmt: skip
            first = _verify(rec[0])
            _verify(rec[-1])
            if isinstance(sub, slice) or sub[0] == 0:  # the layout of the first record
                frame_id = first
    return PoseColumns(stamp, log_ns, poses, frame_id)


CDR_LE = 0x0100
"""The first two bytes of a little-endian CDR encapsulation header (``00 01``) as ``<u2``."""


def _pose_dtype(frame_len: int, size: int) -> np.dtype | None:
    """The PoseStamped layout of records of ``size`` bytes whose frame_id (with its NUL)
    has ``frame_len`` bytes; None when the sizes disagree."""
    base = 4 + (12 + frame_len + 7) // 8 * 8
    if base + 56 != size:
        return None
    names = ["enc", "sec", "nsec", "x", "y", "qx", "qy", "qz", "qw"]
    offsets = [0, 4, 8, base, base + 8, base + 24, base + 32, base + 40, base + 48]
    formats = ["<u2", "<i4", "<u4", *["<f8"] * 6]
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": size})


def size_groups(u8: np.ndarray, data: np.ndarray, size: np.ndarray) -> list[tuple[slice | np.ndarray, np.ndarray]]:  # fmt: skip
    """The records at ``data`` grouped by size: (their indexes, an (n, size) uint8 table of
    them, a strided view when they are equally spaced, else a copy)."""
    if size.size == 0:
        return []
    if (size == size[0]).all():
        return [(slice(None), record_table(u8, data, int(size[0])))]
    out: list[tuple[slice | np.ndarray, np.ndarray]] = []
    for n in np.unique(size).tolist():
        rows = np.flatnonzero(size == n)
        out.append((rows, record_table(u8, data[rows], n)))
    return out


Layouts = list[tuple[slice | np.ndarray, np.ndarray | None]]


def _layouts(table: np.ndarray, rows: slice | np.ndarray, at: int, dtype_of: Any) -> Layouts:
    """Split equal-size records (``table``, their indexes ``rows``) by the uint32 string
    length at byte ``at``: (indexes, structured view with ``dtype_of(length, size)``, None
    where that gives None: records of another layout)."""
    n, size = table.shape
    if n == 0:
        return []
    if size < at + 4:
        raise FastPathUnavailable(f"records of {size} bytes are too short")
    lengths = table[:, at : at + 4].view("<u4")[:, 0]
    values = [int(lengths[0])] if (lengths == lengths[0]).all() else np.unique(lengths).tolist()
    out: Layouts = []
    for length in values:
        dtype = dtype_of(length, size)
        if len(values) == 1:
            out.append((rows, None if dtype is None else table.view(dtype)[:, 0]))
            continue
        mine = np.flatnonzero(lengths == length)
        index = mine if isinstance(rows, slice) else rows[mine]
        out.append((index, None if dtype is None else np.ascontiguousarray(table[mine]).view(dtype)[:, 0]))  # fmt: skip
    return out


def _verify(rec: np.void) -> str:
    """Compare one decoded record with rosbags' deserialisation; returns its frame_id."""
    msg = rosio.deserialize(rec.tobytes(), rosio.POSE_STAMPED)
    p, q = msg.pose.position, msg.pose.orientation
    expected = (rosio.stamp_ns(msg), p.x, p.y, q.x, q.y, q.z, q.w)
    got = (int(rec["sec"]) * 1_000_000_000 + int(rec["nsec"]), *(float(rec[k]) for k in ("x", "y", "qx", "qy", "qz", "qw")))  # fmt: skip
    if expected != got:
        raise FastPathUnavailable(f"fast path disagrees with rosbags: {got} != {expected}")
    return str(msg.header.frame_id)


TfPart = tuple[np.ndarray, np.ndarray, np.ndarray]
"""Samples of one TF edge: header stamps and log times (ns), values (n, 7) tx, ty, tz, qx,
qy, qz, qw."""


@dataclass
class TfColumns:
    """Transforms of one topic's ``tf2_msgs/msg/TFMessage`` records, by (parent, child)
    frame pair, in file order."""

    edges: dict[tuple[str, str], list[TfPart]]

    def add(self, pair: tuple[str, str], part: TfPart) -> None:
        self.edges.setdefault(pair, []).append(part)


TF_MESSAGE = "tf2_msgs/msg/TFMessage"


def decode_tf(u8: np.ndarray, data: np.ndarray, size: np.ndarray, log_ns: np.ndarray, into: TfColumns) -> None:  # fmt: skip
    """Add the TFMessage records at byte offsets ``data`` (lengths ``size``) of ``u8`` to
    ``into``.

    A message with one transform (what odometry and localisation publish) is decoded with
    numpy: records of one size are viewed as a structured array per layout, the fields at
    their offsets: the sequence length at 4, ``header.stamp``, ``frame_id``,
    ``child_frame_id`` aligned to 4 and the seven float64 aligned to 8 (relative to the end
    of the encapsulation header), every row checked to have that layout; frame names are
    compared as byte columns. Other messages (several transforms: static TF, joint states)
    are deserialised by rosbags. The first and last record of every layout are checked
    against rosbags.
    """
    rest: list[np.ndarray] = []
    for rows, table in size_groups(u8, data, size):
        index = np.arange(data.size)[rows]
        if table.shape[1] < 24:
            rest.append(index)
            continue
        one = table[:, 4:8].view("<u4")[:, 0] == 1
        if not one.all():
            rest.append(index[~one])
            table, index = np.ascontiguousarray(table[one]), index[one]
        for sub, rec in _layouts(table, index, 16, _tf_dtype_outer(table)):
            if rec is None:
                rest.append(sub)
                continue
            if not (rec["enc"] == CDR_LE).all():
                raise FastPathUnavailable("not little-endian CDR")
            stamps = rec["sec"].astype(np.int64) * 1_000_000_000 + rec["nsec"]
            values = np.column_stack([rec[k] for k in _TF_VALUES])
            for mine, pair in _pairs(rec):
                _verify_tf(rec[mine][0], pair)
                _verify_tf(rec[mine][-1], pair)
                into.add(pair, (stamps[mine], log_ns[sub][mine], values[mine]))
    _append_many(into, u8, data, size, log_ns, np.sort(np.concatenate(rest)) if rest else np.zeros(0, np.int64))  # fmt: skip


_TF_VALUES = ("tx", "ty", "tz", "qx", "qy", "qz", "qw")


def _tf_dtype_outer(table: np.ndarray) -> Any:
    """The layout of one-transform TFMessage records of ``table``'s size, given the
    frame_id length; the child_frame_id length is read from the first row and checked on
    every row (None: not this layout, deserialised by rosbags)."""

    def dtype_of(l1: int, size: int) -> np.dtype | None:
        o2 = 4 + (16 + l1 + 3) // 4 * 4
        if not l1 or o2 + 4 > size:
            return None
        rows = table[:, 16:20].view("<u4")[:, 0] == l1
        l2_all = table[rows, o2 : o2 + 4].view("<u4")[:, 0]
        l2 = int(l2_all[0])
        o3 = 4 + (o2 + l2 + 7) // 8 * 8
        if not l2 or not (l2_all == l2).all() or o3 + 56 != size:
            return None
        names = ["enc", "sec", "nsec", "l2", "parent", "child", *_TF_VALUES]
        offsets = [0, 8, 12, o2, 20, o2 + 4, *range(o3, o3 + 56, 8)]
        formats = ["<u2", "<i4", "<u4", "<u4", f"V{l1 - 1}", f"V{l2 - 1}", *["<f8"] * 7]
        return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": size})  # fmt: skip

    return dtype_of


def _pairs(rec: np.ndarray) -> list[tuple[slice | np.ndarray, tuple[str, str]]]:
    """The (parent, child) frame pairs of one-transform records: (their rows, the pair)."""
    parent, child = rec["parent"], rec["child"]
    if (parent == parent[0]).all() and (child == child[0]).all():
        return [(slice(None), (parent[0].tobytes().decode(), child[0].tobytes().decode()))]
    out: list[tuple[slice | np.ndarray, tuple[str, str]]] = []
    left = np.arange(rec.size)
    while left.size:
        same = (parent[left] == parent[left[0]]) & (child[left] == child[left[0]])
        k = left[0]
        out.append((left[same], (parent[k].tobytes().decode(), child[k].tobytes().decode())))
        left = left[~same]
    return out


def record_table(u8: np.ndarray, at: np.ndarray, size: int) -> np.ndarray:
    """(n, size) uint8: the records of ``size`` bytes at offsets ``at``, one per row; runs of
    equally spaced records are copied through strided views, the rest by fancy indexing."""
    views = []
    for first, stop, step in runs(at):
        n = stop - first
        if n > 1 and step >= size:
            views.append(np.ndarray((n, size), np.uint8, buffer=u8, offset=int(at[first]), strides=(step, 1)))  # fmt: skip
        else:
            views.append(u8[at[first:stop, None] + np.arange(size)])
    if len(views) == 1:
        return views[0]
    # neighbouring pieces share their end sample: drop the duplicate rows
    return np.concatenate([views[0], *(v[1:] for v in views[1:])])


def _verify_tf(rec: np.void, pair: tuple[str, str]) -> None:
    """Compare one decoded record with rosbags' deserialisation."""
    (tf,) = rosio.deserialize(rec.tobytes(), TF_MESSAGE).transforms
    t, q = tf.transform.translation, tf.transform.rotation
    expected = (rosio.stamp_ns(tf), tf.header.frame_id, tf.child_frame_id, t.x, t.y, t.z, q.x, q.y, q.z, q.w)  # fmt: skip
    got = (int(rec["sec"]) * 1_000_000_000 + int(rec["nsec"]), *pair, *(float(rec[k]) for k in _TF_VALUES))  # fmt: skip
    if expected != got:
        raise FastPathUnavailable(f"TF fast path disagrees with rosbags: {got} != {expected}")


def _append_many(into: TfColumns, u8: np.ndarray, data: np.ndarray, size: np.ndarray, log_ns: np.ndarray, which: np.ndarray) -> None:  # fmt: skip
    """Add the messages ``which`` (not one transform each) deserialised by rosbags."""
    found: dict[tuple[str, str], tuple[list[int], list[int], list[tuple[float, ...]]]] = {}
    for k in which.tolist():
        msg = rosio.deserialize(bytes(u8[data[k] : data[k] + size[k]]), TF_MESSAGE)
        for tf in msg.transforms:
            t, q = tf.transform.translation, tf.transform.rotation
            stamps, logs, rows = found.setdefault((tf.header.frame_id, tf.child_frame_id), ([], [], []))  # fmt: skip
            stamps.append(rosio.stamp_ns(tf))
            logs.append(int(log_ns[k]))
            rows.append((t.x, t.y, t.z, q.x, q.y, q.z, q.w))
    for pair, (stamps, logs, rows) in found.items():
        into.add(pair, (np.asarray(stamps, np.int64), np.asarray(logs, np.int64), np.asarray(rows).reshape(-1, 7)))  # fmt: skip
