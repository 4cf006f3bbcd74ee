"""Fast path: PoseStamped topics of MCAP files read straight from the chunks with numpy.

A ``geometry_msgs/msg/PoseStamped`` CDR record (little endian) is: 4-byte encapsulation
header ``00 01 00 00``, ``stamp.sec`` int32 at 4, ``stamp.nanosec`` uint32 at 8, the
``frame_id`` length L (with its NUL) at 12, the characters, padding to 8 bytes (relative
to the end of the header), then seven float64: position x, y, z, orientation x, y, z, w.
With a constant frame_id the records have a constant size, so a chunk is a table.

The walk below touches only record headers in Python; the fields are gathered with numpy
per chunk. Every chunk's first and last message is checked against a real deserialise
(rosbags); any surprise (other encoding, big endian, odd sizes, a mismatch) returns None
and the caller falls back to rosbags. Measured: 3.6 M poses in about a second
(benchmarks/replay.py).
"""

from __future__ import annotations

import mmap
import struct
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path

import numpy as np
from isoplan.backends import rosio

MAGIC = b"\x89MCAP0\r\n"
OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_DATA_END, OP_FOOTER = (
    0x03,
    0x04,
    0x05,
    0x06,
    0x0F,
    0x02,
)
_HEAD = struct.Struct("<BQ")
_MSG_HEAD = 9 + 22  # opcode + length, channel id + sequence + log time + publish time


class FastPathUnavailable(Exception):
    """The fast path does not apply to this file; read it with rosbags instead."""


@dataclass
class PoseColumns:
    """Raw columns of one topic: header stamp and log time (ns), x, y, qx, qy, qz, qw."""

    stamp_ns: np.ndarray
    log_ns: np.ndarray
    values: np.ndarray  # (N, 6)


def read_pose_topic(files: list[Path], topic: str) -> PoseColumns:
    """Read every PoseStamped message of ``topic`` in ``files`` (in file order).

    Raises ``FastPathUnavailable`` when the layout is not the one described above.
    """
    parts: list[PoseColumns] = []
    for path in files:
        if path.stat().st_size < len(MAGIC):
            raise FastPathUnavailable(f"{path}: too short for MCAP")
        with (
            path.open("rb") as fh,
            mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm,
            memoryview(mm) as view,
        ):
            parts += _read_file(view, topic, path)
    if not parts:
        return PoseColumns(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 6)))
    return PoseColumns(
        np.concatenate([p.stamp_ns for p in parts]),
        np.concatenate([p.log_ns for p in parts]),
        np.concatenate([p.values for p in parts]),
    )


def _read_file(buf: memoryview, topic: str, path: Path) -> list[PoseColumns]:
    if bytes(buf[:8]) != MAGIC:
        raise FastPathUnavailable(f"{path}: not an MCAP file")
    state = _Channels(topic)
    parts: list[PoseColumns] = []
    loose: list[int] = []  # offsets of message records outside chunks
    pos, end = 8, len(buf)
    while pos + 9 <= end:
        op, length = _HEAD.unpack_from(buf, pos)
        body = pos + 9
        if op in (OP_DATA_END, OP_FOOTER):
            break
        if op in (OP_SCHEMA, OP_CHANNEL):
            state.register(op, bytes(buf[body : body + length]))
        elif op == OP_CHUNK:
            part = _read_chunk(bytes(buf[body : body + length]), state)
            if part is not None:
                parts.append(part)
        elif op == OP_MESSAGE and struct.unpack_from("<H", buf, body)[0] in state.targets:
            loose.append(pos)
        pos = body + length
    if loose:
        raw = bytes(buf)
        parts.append(_extract(np.frombuffer(raw, np.uint8), np.asarray(loose, np.int64)))
    return parts


class _Channels:
    """Schemas and channels seen so far; ``targets`` are the channel ids of the topic."""

    def __init__(self, topic: str) -> None:
        self.topic = topic
        self.schemas: dict[int, str] = {}
        self.targets: set[int] = set()

    def register(self, op: int, body: bytes) -> None:
        from mcap.records import Channel, Schema
        from mcap.stream_reader import ReadDataStream

        stream = ReadDataStream(BytesIO(body))
        if op == OP_SCHEMA:
            schema = Schema.read(stream)
            self.schemas[schema.id] = schema.name
            return
        channel = Channel.read(stream)
        if channel.topic != self.topic:
            return
        if (
            channel.message_encoding != "cdr"
            or self.schemas.get(channel.schema_id) != rosio.POSE_STAMPED
        ):
            raise FastPathUnavailable(
                f"{self.topic}: {channel.message_encoding} {self.schemas.get(channel.schema_id)}"
            )
        self.targets.add(channel.id)


def _decompress(body: bytes) -> bytes:
    (size,) = struct.unpack_from("<Q", body, 16)
    (n,) = struct.unpack_from("<I", body, 28)
    compression = body[32 : 32 + n].decode()
    (records_len,) = struct.unpack_from("<Q", body, 32 + n)
    data = body[40 + n : 40 + n + records_len]
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        return zstandard.decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise FastPathUnavailable(f"chunk compression {compression!r}")


def _read_chunk(body: bytes, state: _Channels) -> PoseColumns | None:
    buf = _decompress(body)
    u8 = np.frombuffer(buf, np.uint8)
    starts = _uniform_starts(buf, u8, state.targets)
    if starts is None:
        starts = _walk(buf, state)
    if starts.size == 0:
        return None
    return _extract(u8, starts)


def _uniform_starts(buf: bytes, u8: np.ndarray, targets: set[int]) -> np.ndarray | None:
    """Record offsets when the chunk is nothing but equal-size messages of the topic."""
    if len(buf) < 9 or buf[0] != OP_MESSAGE:
        return None
    rec = 9 + _HEAD.unpack_from(buf, 0)[1]
    if len(buf) % rec:
        return None
    table = u8.reshape(-1, rec)
    lengths = table[:, 1:9].copy().view("<u8")[:, 0]
    channels = table[:, 9:11].copy().view("<u2")[:, 0]
    if not ((table[:, 0] == OP_MESSAGE).all() and (lengths == rec - 9).all()):
        return None
    if not np.isin(channels, list(targets)).all():
        return None
    return np.arange(table.shape[0], dtype=np.int64) * rec


def _walk(buf: bytes, state: _Channels) -> np.ndarray:
    """Record offsets of the topic's messages in a mixed chunk (Python walk of the headers)."""
    found: list[int] = []
    unpack, pos, end = _HEAD.unpack_from, 0, len(buf)
    while pos + 9 <= end:
        op, length = unpack(buf, pos)
        if op == OP_MESSAGE:
            if (buf[pos + 9] | buf[pos + 10] << 8) in state.targets:
                found.append(pos)
        elif op in (OP_SCHEMA, OP_CHANNEL):
            state.register(op, buf[pos + 9 : pos + 9 + length])
        pos += 9 + length
    return np.asarray(found, dtype=np.int64)


def _gather(u8: np.ndarray, at: np.ndarray, dtype: str) -> np.ndarray:
    size = np.dtype(dtype).itemsize
    return u8[at[:, None] + np.arange(size)].view(dtype)[:, 0]


def _extract(u8: np.ndarray, starts: np.ndarray) -> PoseColumns:
    """Fields of the PoseStamped records at ``starts``, verified against rosbags."""
    lengths = _gather(u8, starts + 1, "<u8").astype(np.int64)
    log_ns = _gather(u8, starts + 15, "<u8").astype(np.int64)
    data = starts + _MSG_HEAD
    size = lengths - 22
    if not ((u8[data] == 0) & (u8[data + 1] == 1)).all():
        raise FastPathUnavailable("not little-endian CDR")
    sec = _gather(u8, data + 4, "<i4").astype(np.int64)
    nsec = _gather(u8, data + 8, "<u4").astype(np.int64)
    str_len = _gather(u8, data + 12, "<u4").astype(np.int64)
    base = data + 4 + (12 + str_len + 7) // 8 * 8
    if not (base + 56 == data + size).all():
        raise FastPathUnavailable("PoseStamped records of unexpected size")
    cols = [0, 8, 24, 32, 40, 48]  # x, y, qx, qy, qz, qw (z at 16 is not needed)
    values = np.column_stack([_gather(u8, base + c, "<f8") for c in cols])
    columns = PoseColumns(sec * 1_000_000_000 + nsec, log_ns, values)
    for i in {0, len(starts) - 1}:
        _verify(bytes(u8[data[i] : data[i] + size[i]]), columns, i)
    return columns


def _verify(raw: bytes, columns: PoseColumns, i: int) -> None:
    msg = rosio.deserialize(raw, rosio.POSE_STAMPED)
    p, q = msg.pose.position, msg.pose.orientation
    expected = (rosio.stamp_ns(msg), p.x, p.y, q.x, q.y, q.z, q.w)
    got = (int(columns.stamp_ns[i]), *columns.values[i].tolist())
    if expected != got:
        raise FastPathUnavailable(f"fast path disagrees with rosbags: {got} != {expected}")
