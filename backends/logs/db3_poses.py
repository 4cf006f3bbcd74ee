"""Fast path: PoseStamped topics of sqlite3 (.db3) bags read in bulk with numpy.

rosbags deserialises about 50k messages/s from a .db3; here the raw blobs of the topic
are fetched in batches straight from the ``messages`` table, joined, and decoded by
:mod:`isoplan.backends.logs.cdr_poses` (verified against rosbags).
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
from isoplan.backends import rosio
from isoplan.backends.logs.cdr_poses import FastPathUnavailable, PoseColumns, decode

BATCH = 200_000


def read_pose_topic(files: list[Path], topic: str) -> PoseColumns:
    """Every PoseStamped message of ``topic`` in the .db3 ``files`` (in file order)."""
    parts: list[PoseColumns] = []
    for path in files:
        try:
            con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        except sqlite3.Error as exc:
            raise FastPathUnavailable(f"{path}: {exc}") from exc
        try:
            parts += _read(con, topic, path)
        except sqlite3.Error as exc:
            raise FastPathUnavailable(f"{path}: {exc}") from exc
        finally:
            con.close()
    return PoseColumns.concatenate(parts)


def _read(con: sqlite3.Connection, topic: str, path: Path) -> list[PoseColumns]:
    rows = con.execute("SELECT id, type, serialization_format FROM topics WHERE name = ?", (topic,)).fetchall()  # fmt: skip
    if not rows:
        return []
    if any(r[1] != rosio.POSE_STAMPED or r[2] != "cdr" for r in rows):
        raise FastPathUnavailable(f"{path}: {topic} is not cdr {rosio.POSE_STAMPED}")
    ids = tuple(r[0] for r in rows)
    cursor = con.execute(
        f"SELECT timestamp, data FROM messages WHERE topic_id IN ({','.join('?' * len(ids))}) ORDER BY id",  # noqa: S608 - placeholders only
        ids,
    )
    parts = []
    verified: set[tuple[object, ...]] = set()  # each layout compared with rosbags once
    while batch := cursor.fetchmany(BATCH):
        log_ns = np.fromiter((r[0] for r in batch), np.int64, len(batch))
        blobs = [r[1] for r in batch]
        size = np.fromiter((len(b) for b in blobs), np.int64, len(blobs))
        data = np.concatenate(([0], np.cumsum(size)[:-1]))
        parts.append(decode(np.frombuffer(b"".join(blobs), np.uint8), data, size, log_ns, verified))
    return parts
