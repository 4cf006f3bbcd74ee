"""PoseStamped and TFMessage CDR records decoded in bulk with numpy (the fast paths for
large logs).

A ``geometry_msgs/msg/PoseStamped`` CDR record (little endian) is: 4-byte encapsulation
header ``00 01 00 00``, ``stamp.sec`` int32 at 4, ``stamp.nanosec`` uint32 at 8, the
``frame_id`` length L (with its NUL) at 12, the characters, padding to 8 bytes (relative
to the end of the header), then seven float64: position x, y, z, orientation x, y, z, w.

Records are grouped by size and, within a size, by their string lengths (the layout);
each layout is a numpy structured dtype laid over the records (a strided view when they
are equally spaced, else one gather into a table), so every field is read in one pass and
no Python object is made per record. Every row is checked to have the layout; the first
and last record of each layout are compared with rosbags' deserialiser (once per layout
and log when the caller passes a ``verified`` set); any surprise raises
:class:`FastPathUnavailable` and the caller falls back to rosbags.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from isoplan.backends import rosio
from isoplan.backends.logs.clean import poses_from_quaternions
from isoplan.spec.errors import BackendProtocolError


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


CDR_LE = 0x0100
"""The first two bytes of a little-endian CDR encapsulation header (``00 01``) as ``<u2``."""


def sliding(u8: np.ndarray, dtype: np.dtype | str) -> np.ndarray:
    """A view of the bytes ``u8`` whose element i is the ``dtype`` value starting at byte i
    (indexing it with byte offsets gathers values at arbitrary, unaligned offsets)."""
    dtype = np.dtype(dtype)
    return np.ndarray((max(u8.size - dtype.itemsize + 1, 0),), dtype, buffer=u8, strides=(1,))


def gather(u8: np.ndarray, at: np.ndarray, dtype: str) -> np.ndarray:
    """The little-endian scalars of ``dtype`` starting at byte offsets ``at`` of ``u8``."""
    return sliding(u8, dtype)[at]


def record_table(u8: np.ndarray, at: np.ndarray, size: int) -> np.ndarray:
    """(n, size) uint8: the records of ``size`` bytes at offsets ``at``, one per row; a
    strided view of ``u8`` when they are equally spaced, else a gathered copy."""
    if at.size > 1:
        step = int(at[1] - at[0])
        if step >= size and (np.diff(at) == step).all():
            return np.ndarray((at.size, size), np.uint8, buffer=u8, offset=int(at[0]), strides=(step, 1))  # fmt: skip
    return sliding(u8, f"V{size}")[at].view(np.uint8).reshape(at.size, size)


Rows = slice | np.ndarray
"""Which of the records given a group holds: all of them (a slice) or their indexes."""


def size_groups(u8: np.ndarray, data: np.ndarray, size: np.ndarray) -> list[tuple[Rows, np.ndarray]]:  # fmt: skip
    """The records at ``data`` grouped by size: (their rows, their :func:`record_table`)."""
    if size.size == 0:
        return []
    if (size == size[0]).all():
        return [(slice(None), record_table(u8, data, int(size[0])))]
    out: list[tuple[Rows, np.ndarray]] = []
    for n in np.unique(size).tolist():
        rows = np.flatnonzero(size == n)
        out.append((rows, record_table(u8, data[rows], n)))
    return out


Layouts = list[tuple[Rows, np.ndarray | None]]
DtypeOf = Callable[[np.ndarray, int, int], "np.dtype | None"]


def layouts(table: np.ndarray, rows: Rows, at: int, dtype_of: DtypeOf) -> Layouts:
    """Equal-size records (``table``, their rows) split by the uint32 string length at byte
    ``at``: (rows, a structured view with ``dtype_of(records, length, size)``, None where
    that is None: records of another layout)."""
    n, size = table.shape
    if n == 0:
        return []
    if size < at + 4:
        return [(rows, None)]
    lengths = table[:, at : at + 4].view("<u4")[:, 0]
    values = [int(lengths[0])] if (lengths == lengths[0]).all() else np.unique(lengths).tolist()
    out: Layouts = []
    for length in values:
        if len(values) == 1:
            sub, mine = rows, table
        else:
            pick = np.flatnonzero(lengths == length)
            sub = pick if isinstance(rows, slice) else rows[pick]
            mine = np.ascontiguousarray(table[pick])
        dtype = dtype_of(mine, length, size)
        out.append((sub, None if dtype is None else mine.view(dtype)[:, 0]))
    return out


def _little_endian(u8: np.ndarray, data: np.ndarray) -> None:
    """The first record's encapsulation (every row is checked with its layout)."""
    if data.size and gather(u8, data[:1], "<u2")[0] != CDR_LE:
        raise FastPathUnavailable("not little-endian CDR")


def _check(rec: np.ndarray, key: tuple[object, ...], verified: set[tuple[object, ...]] | None, verify: Callable[[np.void], object], pick: Rows = slice(None)) -> None:  # fmt: skip
    """Encapsulation of every row ``pick`` of ``rec``, and rosbags on the first and last of
    them for the layout ``key`` (unless ``verified`` holds it already). ``rec`` is a view
    of the records (a copy would not keep the bytes between its fields)."""
    if not (rec["enc"][pick] == CDR_LE).all():
        raise FastPathUnavailable("not little-endian CDR")
    if verified is not None and key in verified:
        return
    index = np.arange(rec.size)[pick]
    for i in {int(index[0]), int(index[-1])}:
        try:
            verify(rec[i])
        except BackendProtocolError as exc:
            raise FastPathUnavailable(f"rosbags cannot read a record the fast path decoded: {exc}") from exc  # fmt: skip
    if verified is not None:
        verified.add(key)


# --- PoseStamped ----------------------------------------------------------------------


def decode(u8: np.ndarray, data: np.ndarray, size: np.ndarray, log_ns: np.ndarray, verified: set[tuple[object, ...]] | None = None, out: PoseColumns | None = None) -> PoseColumns:  # fmt: skip
    """PoseStamped records at byte offsets ``data`` (lengths ``size``) of ``u8``, verified;
    written into ``out`` (arrays of ``data.size`` rows) when given."""
    _little_endian(u8, data)
    if out is None:
        out = PoseColumns(np.empty(data.size, np.int64), log_ns, np.empty((data.size, 3)))
    else:
        out.log_ns[:] = log_ns
    for rows, table in size_groups(u8, data, size):
        for sub, rec in layouts(table, rows, 12, _pose_dtype):
            if rec is None:
                raise FastPathUnavailable(f"PoseStamped records of unexpected size {table.shape[1]}")  # fmt: skip
            _check(rec, ("pose", *table.shape[1:], rec.dtype), verified, _verify)
            out.stamp_ns[sub] = rec["sec"].astype(np.int64) * 1_000_000_000 + rec["nsec"]
            v = np.array(rec["v"])  # aligned: x, y, z, qx, qy, qz, qw
            planar = (v[:, 0], v[:, 1], v[:, 3], v[:, 4], v[:, 5], v[:, 6])
            if isinstance(sub, slice):  # in place
                poses_from_quaternions(*planar, out=out.poses[sub])
            else:
                out.poses[sub] = poses_from_quaternions(*planar)
    out.frame_id = _frame_id(u8, int(data[0])) if data.size else ""
    return out


def _frame_id(u8: np.ndarray, at: int) -> str:
    """header.frame_id of the (checked) PoseStamped record at byte ``at``."""
    (length,) = gather(u8, np.asarray([at + 12]), "<u4").tolist()
    return bytes(u8[at + 16 : at + 15 + length]).decode()


def _pose_dtype(_: np.ndarray, frame_len: int, size: int) -> np.dtype | None:
    """The PoseStamped layout of records of ``size`` bytes whose frame_id (with its NUL)
    has ``frame_len`` bytes; None when the sizes disagree."""
    base = 4 + (12 + frame_len + 7) // 8 * 8
    if base + 56 != size:
        return None
    return np.dtype({"names": ["enc", "sec", "nsec", "v"], "formats": ["<u2", "<i4", "<u4", ("<f8", (7,))], "offsets": [0, 4, 8, base], "itemsize": size})  # fmt: skip


def _verify(rec: np.void) -> None:
    """Compare one decoded record with rosbags' deserialisation."""
    msg = rosio.deserialize(rec.tobytes(), rosio.POSE_STAMPED)
    p, q = msg.pose.position, msg.pose.orientation
    expected = (rosio.stamp_ns(msg), p.x, p.y, p.z, q.x, q.y, q.z, q.w)
    got = (int(rec["sec"]) * 1_000_000_000 + int(rec["nsec"]), *rec["v"].tolist())
    if expected != got:
        raise FastPathUnavailable(f"fast path disagrees with rosbags: {got} != {expected}")


# --- TFMessage ------------------------------------------------------------------------

TF_MESSAGE = rosio.TF_MESSAGE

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


def decode_tf(u8: np.ndarray, data: np.ndarray, size: np.ndarray, log_ns: np.ndarray, into: TfColumns, verified: set[tuple[object, ...]] | None = None) -> None:  # fmt: skip
    """Add the TFMessage records at byte offsets ``data`` (lengths ``size``) of ``u8`` to
    ``into``.

    A message with one transform (what odometry and localisation publish) is decoded with
    numpy: the sequence length at 4 (1), ``header.stamp``, ``frame_id``, ``child_frame_id``
    aligned to 4 and the seven float64 aligned to 8 (relative to the end of the
    encapsulation header); frame names are compared as byte columns. Other messages
    (several transforms: static TF) are deserialised by rosbags, after the others of the
    same call.
    """
    _little_endian(u8, data)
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
        for sub, rec in layouts(table, index, 16, _tf_dtype):
            if rec is None:
                rest.append(sub)
                continue
            stamps = rec["sec"].astype(np.int64) * 1_000_000_000 + rec["nsec"]
            values = np.array(rec["v"])
            for mine, pair in _pairs(rec):
                _check(rec, ("tf", rec.dtype, pair), verified, lambda r, p=pair: _verify_tf(r, p), mine)  # fmt: skip
                into.add(pair, (stamps[mine], log_ns[sub][mine], values[mine]))
    if rest:
        _append_many(into, u8, data, size, log_ns, np.sort(np.concatenate(rest)))


def _tf_dtype(records: np.ndarray, l1: int, size: int) -> np.dtype | None:
    """The layout of one-transform TFMessage ``records`` of ``size`` bytes whose frame_id
    has ``l1`` bytes; the child_frame_id length is read from the first row and checked on
    every row (None: not this layout)."""
    o2 = 4 + (16 + l1 + 3) // 4 * 4
    if not l1 or o2 + 4 > size:
        return None
    l2_all = records[:, o2 : o2 + 4].view("<u4")[:, 0]
    l2 = int(l2_all[0])
    o3 = 4 + (o2 + l2 + 7) // 8 * 8
    if not l2 or o3 + 56 != size or not (l2_all == l2).all():
        return None
    names = ["enc", "sec", "nsec", "parent", "child", "v"]
    formats = ["<u2", "<i4", "<u4", f"V{l1 - 1}", f"V{l2 - 1}", ("<f8", (7,))]
    return np.dtype({"names": names, "formats": formats, "offsets": [0, 8, 12, 20, o2 + 4, o3], "itemsize": size})  # fmt: skip


def _pairs(rec: np.ndarray) -> list[tuple[Rows, tuple[str, str]]]:
    """The (parent, child) frame pairs of one-transform records: (their rows, the pair)."""
    parent, child = rec["parent"], rec["child"]

    def name(k: int) -> tuple[str, str]:
        return parent[k].tobytes().decode(), child[k].tobytes().decode()

    if (parent == parent[0]).all() and (child == child[0]).all():
        return [(slice(None), name(0))]
    out: list[tuple[Rows, tuple[str, str]]] = []
    left = np.arange(rec.size)
    while left.size:
        same = (parent[left] == parent[left[0]]) & (child[left] == child[left[0]])
        out.append((left[same], name(int(left[0]))))
        left = left[~same]
    return out


def _verify_tf(rec: np.void, pair: tuple[str, str]) -> None:
    """Compare one decoded record with rosbags' deserialisation."""
    (tf,) = rosio.deserialize(rec.tobytes(), TF_MESSAGE).transforms
    t, q = tf.transform.translation, tf.transform.rotation
    expected = (rosio.stamp_ns(tf), tf.header.frame_id, tf.child_frame_id, t.x, t.y, t.z, q.x, q.y, q.z, q.w)  # fmt: skip
    got = (int(rec["sec"]) * 1_000_000_000 + int(rec["nsec"]), *pair, *rec["v"].tolist())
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
