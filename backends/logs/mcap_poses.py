"""Fast path: PoseStamped and TFMessage topics of MCAP files read straight from the chunks
with numpy (docs/replay.md, "Fast paths for large logs").

The top-level records are listed first; chunks are decompressed (zstd, lz4 or none) in
other threads a few ahead of the one decoded. A chunk's messages of the bulk topics are
found through its message indexes, else as a table of equal-size messages, else by a walk
over the record headers; their CDR fields are decoded in bulk per chunk by
:mod:`isoplan.backends.logs.cdr_poses` (verified against rosbags), the poses into arrays
allocated once from the indexes' counts. Any surprise raises ``FastPathUnavailable`` and
the caller falls back to rosbags. Measured by benchmarks/replay.py.
"""

from __future__ import annotations

import mmap
import struct
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import closing
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np
from isoplan.backends import rosio
from isoplan.backends.logs.cdr_poses import (
    TF_MESSAGE,
    FastPathUnavailable,
    PoseColumns,
    TfColumns,
    decode,
    decode_tf,
    gather,
)

MAGIC = b"\x89MCAP0\r\n"
OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX, OP_DATA_END, OP_FOOTER = (
    0x03,
    0x04,
    0x05,
    0x06,
    0x07,
    0x0F,
    0x02,
)
_HEAD = struct.Struct("<BQ")
_MSG_HEAD = 9 + 22  # opcode + length, channel id + sequence + log time + publish time


RawMessages = dict[str, list[tuple[int, bytes]]]
"""Topic -> its messages as (log time ns, CDR bytes), in file order."""


def read_pose_topic(files: list[Path], topic: str) -> PoseColumns:
    """Every PoseStamped message of ``topic`` in ``files`` (in file order)."""
    return scan(files, topic, ())[0]


def scan(files: list[Path], pose_topic: str | None, others: tuple[str, ...] | list[str], tf_topics: tuple[str, ...] | list[str] = ()) -> tuple[PoseColumns, RawMessages, dict[str, TfColumns]]:  # fmt: skip
    """One pass over ``files``: the PoseStamped ``pose_topic`` and the TFMessage
    ``tf_topics`` decoded in bulk, plus the raw messages of the ``others`` topics (for the
    caller to deserialise; they are few).

    Raises ``FastPathUnavailable`` when a file or a bulk topic's layout is unexpected.
    """
    parts: list[PoseColumns] = []
    raw: RawMessages = {t: [] for t in others}
    tf = {t: TfColumns({}) for t in tf_topics}
    for path in files:
        if path.stat().st_size < len(MAGIC):
            raise FastPathUnavailable(f"{path}: too short for MCAP")
        with (
            path.open("rb") as fh,
            mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm,
            memoryview(mm) as view,
        ):
            parts += _read_file(view, _Channels(pose_topic, raw, tf), path)
    return PoseColumns.concatenate(parts), raw, tf


def _summary(buf: memoryview, state: _Channels) -> None:
    """Register the schemas and channels of the summary section (MCAP writers repeat them
    there), so that chunks read through their message indexes need no walk."""
    foot = len(buf) - len(MAGIC) - 29  # footer: opcode, length, 2 x uint64, uint32 crc
    if foot < 8:
        return
    op, length = _HEAD.unpack_from(buf, foot)
    if op != OP_FOOTER or length != 20:
        return
    (pos,) = struct.unpack_from("<Q", buf, foot + 9)
    while pos >= 8 and pos + 9 <= foot:
        op, length = _HEAD.unpack_from(buf, pos)
        if op in (OP_SCHEMA, OP_CHANNEL):
            state.register(op, bytes(buf[pos + 9 : pos + 9 + length]))
        pos += 9 + length


def _read_file(buf: memoryview, state: _Channels, path: Path) -> list[PoseColumns]:
    """The bulk topics of one file: the top-level records are listed first, then the chunks
    are decompressed in other threads, a few ahead of the one being decoded (zstd and numpy
    release the GIL), and handled in file order."""
    if bytes(buf[:8]) != MAGIC:
        raise FastPathUnavailable(f"{path}: not an MCAP file")
    _summary(buf, state)
    steps: list[tuple[int, Any]] = []  # (opcode, record body or chunk body + its indexes)
    loose: list[int] = []  # offsets of bulk message records outside chunks
    pos, end = 8, len(buf)
    while pos + 9 <= end:
        op, length = _HEAD.unpack_from(buf, pos)
        body = pos + 9
        if op == OP_MESSAGE_INDEX and steps and steps[-1][0] == OP_CHUNK:
            channel, size = struct.unpack_from("<HI", buf, body)
            # (log time, offset) pairs, copied: nothing may keep a view of the mapped file
            steps[-1][1][1][channel] = np.frombuffer(buf, "<u8", size // 8, body + 6)[1::2].astype(np.int64)  # fmt: skip
        elif op in (OP_DATA_END, OP_FOOTER):
            break
        elif op in (OP_SCHEMA, OP_CHANNEL):
            steps.append((op, bytes(buf[body : body + length])))
        elif op == OP_CHUNK:
            steps.append((op, (bytes(buf[body : body + length]), {})))
        elif op == OP_MESSAGE:
            steps.append((op, pos))
        pos = body + length
    parts: list[PoseColumns] = []
    state.preallocate(steps)
    chunks = _prefetched(_decompress, [item[0] for op, item in steps if op == OP_CHUNK])
    with closing(chunks):
        for op, item in steps:
            if op in (OP_SCHEMA, OP_CHANNEL):
                state.register(op, item)
            elif op == OP_CHUNK:
                parts += _read_chunk(next(chunks), state, item[1])
            else:
                channel = struct.unpack_from("<H", buf, item + 9)[0]
                if channel in state.bulk:
                    loose.append(item)
                elif channel in state.others:
                    (length,) = struct.unpack_from("<Q", buf, item + 1)
                    state.keep(channel, bytes(buf[item : item + 9 + length]))
    if loose:
        u8 = np.frombuffer(bytes(buf), np.uint8)
        parts += state.extract(u8, state.by_channel(u8, np.asarray(loose, np.int64)))
    return [*state.filled(), *parts]


PREFETCH = 4
"""Chunks decompressed ahead of the one being decoded (about 1 MiB each in rosbag2 bags)."""
THREADS = 2
"""Threads decompressing chunks: zstd is most of the work for a pose topic (measured with
valgrind on benchmarks/replay.py's bag: 60 % of the instructions), so on a 2-core machine
both cores decompress while the main thread decodes."""


def _prefetched(work: Callable[[Any], Any], items: list[Any]) -> Iterator[Any]:
    """``work(item)`` for every item, in order, computed in ``THREADS`` other threads up to
    ``PREFETCH`` items ahead."""
    if len(items) < 2:
        yield from map(work, items)
        return
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(THREADS, thread_name_prefix="isoplan-mcap") as pool:
        pending = deque(pool.submit(work, item) for item in items[:PREFETCH])
        following = iter(items[PREFETCH:])
        try:
            while pending:
                done = pending.popleft().result()
                if (item := next(following, None)) is not None:
                    pending.append(pool.submit(work, item))
                yield done
        finally:
            for future in pending:
                future.cancel()


class _Channels:
    """Schemas and channels seen so far: ``targets`` are the channel ids of the pose topic,
    ``tf`` those of the TFMessage topics (decoded in bulk into ``tf_parts``), ``others``
    those of the topics whose raw messages are kept in ``raw``."""

    def __init__(self, topic: str | None, raw: RawMessages, tf_parts: dict[str, TfColumns]) -> None:  # fmt: skip
        self.topic = topic
        self.raw = raw
        self.tf_parts = tf_parts
        self.schemas: dict[int, str] = {}
        self.channels: set[int] = set()
        self.targets: set[int] = set()
        self.tf: dict[int, str] = {}
        self.others: dict[int, str] = {}
        self.bulk: set[int] = set()
        """Channel ids decoded in bulk: the pose topic's and the TF topics'."""
        self.wanted = np.zeros(0, np.uint16)
        """``bulk``, sorted, for numpy membership tests."""
        self.verified: set[tuple[object, ...]] = set()
        """Record layouts already compared with rosbags (first and last record)."""
        self.out: PoseColumns | None = None
        self.cursor = 0

    def register(self, op: int, body: bytes) -> None:
        from mcap.records import Channel, Schema
        from mcap.stream_reader import ReadDataStream

        stream = ReadDataStream(BytesIO(body))
        if op == OP_SCHEMA:
            schema = Schema.read(stream)
            self.schemas[schema.id] = schema.name
            return
        channel = Channel.read(stream)
        self.channels.add(channel.id)
        expected = {self.topic: rosio.POSE_STAMPED} | dict.fromkeys(self.tf_parts, TF_MESSAGE)
        if (channel.topic in self.raw or channel.topic in expected) and channel.message_encoding != "cdr":  # fmt: skip
            raise FastPathUnavailable(f"{channel.topic}: {channel.message_encoding} encoding")
        if channel.topic in self.raw:
            self.others[channel.id] = channel.topic
        if channel.topic not in expected:
            return
        if self.schemas.get(channel.schema_id) != expected[channel.topic]:
            raise FastPathUnavailable(f"{channel.topic}: {self.schemas.get(channel.schema_id)}")
        if channel.topic in self.tf_parts:
            self.tf[channel.id] = channel.topic
        else:
            self.targets.add(channel.id)
        self.bulk.add(channel.id)
        self.wanted = np.asarray(sorted(self.bulk), np.uint16)

    def keep(self, channel: int, record: bytes) -> None:
        """Keep a message record (opcode onwards) of one of the ``others`` topics."""
        (log_ns,) = struct.unpack_from("<Q", record, 15)
        self.raw[self.others[channel]].append((log_ns, record[_MSG_HEAD:]))

    def by_channel(self, u8: np.ndarray, starts: np.ndarray) -> dict[int, np.ndarray]:
        """The message records at ``starts`` (bulk channels only) by channel id."""
        if len(self.bulk) == 1:
            return {next(iter(self.bulk)): starts}
        channel = gather(u8, starts + 9, "<u2")
        return {ch: mine for ch in self.bulk if (mine := starts[channel == ch]).size}

    def extract(self, u8: np.ndarray, found: dict[int, np.ndarray]) -> list[PoseColumns]:
        """Decode the message records found per bulk channel (offsets in file order): TF
        channels into ``tf_parts``; the pose topic's records are returned."""
        for ch, starts in found.items():
            if ch in self.tf:
                _extract(u8, starts, decode_tf, self.tf_parts[self.tf[ch]], self.verified)
        mine = [found[ch] for ch in found if ch in self.targets]
        if not mine:
            return []
        starts = mine[0] if len(mine) == 1 else np.sort(np.concatenate(mine))
        if self.out is None:
            return [_extract(u8, starts, decode, self.verified)]
        at, n = self.cursor, starts.size
        if at + n > self.out.stamp_ns.size:
            raise FastPathUnavailable("the message indexes list fewer poses than the chunks hold")
        view = PoseColumns(self.out.stamp_ns[at : at + n], self.out.log_ns[at : at + n], self.out.poses[at : at + n])  # fmt: skip
        frame_id = _extract(u8, starts, decode, self.verified, view).frame_id
        self.out.frame_id = self.out.frame_id if at else frame_id
        self.cursor += n
        return []

    def preallocate(self, steps: list[tuple[int, Any]]) -> None:
        """When every chunk of a file is read through message indexes that list all its
        channels (known from the summary) and no pose lies outside chunks, the pose topic's
        arrays are allocated once, at the size the indexes give, and filled chunk by chunk."""
        chunks = [item[1] for op, item in steps if op == OP_CHUNK]
        if not self.targets or not chunks or any(op == OP_MESSAGE for op, _ in steps):
            return
        if not all(index and set(index) <= self.channels for index in chunks):
            return
        n = sum(index[ch].size for index in chunks for ch in self.targets if ch in index)
        self.out = PoseColumns(np.empty(n, np.int64), np.empty(n, np.int64), np.empty((n, 3)))
        self.cursor = 0

    def filled(self) -> list[PoseColumns]:
        """The preallocated pose arrays (none if not used), checked to be full."""
        out, self.out = self.out, None
        if out is None:
            return []
        if self.cursor != out.stamp_ns.size:
            raise FastPathUnavailable("the message indexes list more poses than the chunks hold")
        return [out]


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


def _read_chunk(buf: bytes, state: _Channels, index: dict[int, np.ndarray]) -> list[PoseColumns]:  # fmt: skip
    """A decompressed chunk's bulk messages, found through its message indexes when every
    channel they list is known, else as a table of equal records, else by walking its
    records."""
    u8 = np.frombuffer(buf, np.uint8)
    if index and set(index) <= state.channels:
        found = {}
        for ch, offsets in index.items():
            if ch in state.others:
                for off in offsets.tolist():
                    (length,) = struct.unpack_from("<Q", buf, off + 1)
                    state.keep(ch, buf[off : off + 9 + length])
            elif ch in state.bulk and offsets.size:
                # message indexes are sorted by log time: back to file order if need be
                found[ch] = offsets if (np.diff(offsets) > 0).all() else np.sort(offsets)
        return state.extract(u8, found)
    starts = None if state.tf else _uniform_starts(buf, u8, state.targets)
    if starts is None:
        starts = _walk(buf, state)
    if starts.size == 0:
        return []
    return state.extract(u8, state.by_channel(u8, starts))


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
    """Record offsets of the bulk topics' messages (pose, TF) in a chunk without message
    indexes; messages of the other topics are kept raw. The headers are walked in Python
    only between runs: from a bulk record on, the following records of the same size are
    checked in one numpy pass (the fields of each are verified, so a run ends at the first
    record that differs)."""
    found: list[np.ndarray] = []
    unpack, pos, end = _HEAD.unpack_from, 0, len(buf)
    u8 = np.frombuffer(buf, np.uint8)
    while pos + 9 <= end:
        op, length = unpack(buf, pos)
        if op == OP_MESSAGE:
            channel = buf[pos + 9] | buf[pos + 10] << 8
            if channel in state.bulk:
                rec = 9 + length
                offs = pos + np.arange((end - pos) // rec, dtype=np.int64) * rec
                table = u8[offs[:, None] + np.arange(11)]
                ok = (table[:, 0] == OP_MESSAGE) & (table[:, 1:9].copy().view("<u8")[:, 0] == length)  # fmt: skip
                ok &= np.isin(table[:, 9:11].copy().view("<u2")[:, 0], state.wanted)
                run = int(np.argmin(ok)) if not ok.all() else ok.size
                found.append(offs[:run])
                pos += run * rec
                continue
            if channel in state.others:
                state.keep(channel, buf[pos : pos + 9 + length])
        elif op in (OP_SCHEMA, OP_CHANNEL):
            state.register(op, buf[pos + 9 : pos + 9 + length])
        pos += 9 + length
    return np.concatenate(found) if found else np.zeros(0, np.int64)


def _extract(u8: np.ndarray, starts: np.ndarray, decoder: Callable[..., Any], *args: Any) -> Any:  # fmt: skip
    """``decoder`` applied to the message records starting at ``starts``."""
    lengths = gather(u8, starts + 1, "<u8").astype(np.int64)
    log_ns = gather(u8, starts + 15, "<u8").astype(np.int64)
    return decoder(u8, starts + _MSG_HEAD, lengths - 22, log_ns, *args)
