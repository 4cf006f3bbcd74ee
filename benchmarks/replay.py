"""Replay benchmark: read and segment a 1-hour, 1 kHz ground-truth bag (3.6 M PoseStamped).

Generates once, into a temporary directory, an isoplan-style run bag (MCAP, zstd chunks):
``/isoplan/ground_truth`` at 1 kHz for an hour of back-to-back straight-path trials (rest
at P0, 5 m at 0.25 m/s, rest at P1, return), with ``/isoplan/trial`` start/end markers,
written with the ``mcap`` package from CDR records built with numpy (``rosio.pose_stamped_records``). Then prints:

- read + segment by the trial markers (``ReplayBackend.open``), target < 60 s;
- read + automatic segmentation by standstills of the same recording without markers;
- building every trial's record (slices, gap checks, attained poses);
- with ``--db3``: the same recording as a sqlite3 bag (written by rosbags, slow), read and
  segmented automatically;
- with ``--rosbags``: reading the ground truth with rosbags message by message instead.

Run: ``/work/venv/bin/python benchmarks/replay.py [--minutes 60] [--keep DIR] [--db3] [--rosbags]``
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np
from isoplan.backends import rosio
from isoplan.backends.base import BackendOptions
from isoplan.backends.replay import ReplayBackend
from isoplan.spec.trial import Trial

RATE = 1000
LEG, SPEED, REST = 5.0, 0.25, 5.0
TRIAL_S = REST + LEG / SPEED + REST  # 30 s: rest at P0, drive, rest at P1
CYCLE_S = TRIAL_S + LEG / SPEED  # then drive back to P0
T0_NS = 1_733_050_000_000_000_000
FRAME = "facility"


def _trial(k: int) -> Trial:
    return Trial(
        trial_id=f"pose-straight-{k:03d}", clause="pose", configuration_key="path=straight,load=none",
        configuration={"path": "straight"}, repetition=k, seed=k, order=k, length_unit=1.0,
        load="none", load_kg=0.0, speed=SPEED, footprint=(0.78, 0.62), start=(0.0, 0.0, 0.0),
        command_poses=((LEG, 0.0, 0.0),), stops=(True,), measured=(True,), pass_through_radius=0.5,
        goal_tolerance=0.5, time_limit=60.0,
        evaluation={"standstill_speed": 0.01, "standstill_time": 1.0, "averaging_time": 0.5},
    )  # fmt: skip


def _trajectory(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """t (s), x, theta_deg of n samples at 1 kHz: the straight trial cycle, repeated."""
    t = np.arange(n) / RATE
    c = t % CYCLE_S
    out = np.clip((c - REST) * SPEED, 0.0, LEG)
    back = np.clip((c - TRIAL_S) * SPEED, 0.0, LEG)
    x = np.where(c < TRIAL_S, out, LEG - back)
    theta = np.where(c < TRIAL_S, 0.0, 180.0)
    return t, x + np.random.default_rng(0).normal(0.0, 1e-4, n), theta


def _trial_count(n: int) -> int:
    """Trials whose outbound leg and final rest fit in n samples."""
    return int((n / RATE - TRIAL_S) // CYCLE_S) + 1


def generate(path: Path, minutes: float, markers: bool) -> int:
    from mcap.writer import CompressionType, Writer

    n = int(minutes * 60 * RATE)
    t, x, theta = _trajectory(n)
    t_ns = T0_NS + np.arange(n, dtype=np.int64) * (1_000_000_000 // RATE)
    zeros = np.zeros(n)
    cdr = rosio.pose_stamped_records(t_ns, np.column_stack([zeros, x, zeros, theta]), FRAME)
    size = cdr.shape[1]
    trials = _trial_count(n)
    marks: list[tuple[int, str]] = []
    for k in range(trials if markers else 0):
        start = T0_NS + round(k * CYCLE_S * 1e9)
        info = {"trial_id": _trial(k).trial_id, "clause": "pose", "configuration_key": "path=straight,load=none", "repetition": k, "outcome": "completed"}  # fmt: skip
        marks += [(start, json.dumps({"event": "start", **info})), (start + round(TRIAL_S * 1e9), json.dumps({"event": "end", **info}))]  # fmt: skip
    with path.open("wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="isoplan-benchmark")
        ids = {}
        for typename in (rosio.POSE_STAMPED, rosio.STRING):
            msgdef = rosio.typestore().generate_msgdef(typename, ros_version=2)[0]
            ids[typename] = w.register_schema(
                name=typename, encoding="ros2msg", data=msgdef.encode()
            )
        gt = w.register_channel(topic="/isoplan/ground_truth", message_encoding="cdr", schema_id=ids[rosio.POSE_STAMPED])  # fmt: skip
        tr = w.register_channel(topic="/isoplan/trial", message_encoding="cdr", schema_id=ids[rosio.STRING])  # fmt: skip
        m = 0
        raw = cdr.tobytes()
        stamps = t_ns.tolist()
        for i in range(n):
            while m < len(marks) and marks[m][0] <= stamps[i]:
                data = rosio.serialize(rosio.string_msg(marks[m][1]))
                w.add_message(tr, log_time=marks[m][0], data=data, publish_time=marks[m][0])
                m += 1
            w.add_message(gt, log_time=stamps[i], data=raw[i * size : (i + 1) * size], publish_time=stamps[i])  # fmt: skip
        for stamp, text in marks[m:]:
            w.add_message(tr, log_time=stamp, data=rosio.serialize(rosio.string_msg(text)), publish_time=stamp)  # fmt: skip
        w.finish()
    return trials


def _copy_to_db3(mcap: Path, out: Path) -> None:
    """The ground truth of an MCAP file rewritten by rosbags' sqlite3 writer."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    with AnyReader([mcap]) as reader, Writer(out, version=9, storage_plugin=StoragePlugin.SQLITE3) as w:  # fmt: skip
        conn = w.add_connection("/isoplan/ground_truth", rosio.POSE_STAMPED, typestore=rosio.typestore())  # fmt: skip
        for _, t_ns, raw in reader.messages(reader.connections):
            w.write(conn, t_ns, raw)


def _open(log: Path, trials: list[Trial] | None) -> tuple[ReplayBackend, float]:
    settings = {"log": str(log)} | ({"schedule": trials} if trials else {})
    backend = ReplayBackend(BackendOptions(plan=None, settings=settings))
    t = time.perf_counter()
    backend.open()
    return backend, time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--keep", type=Path, help="directory to keep (and reuse) the generated bags in")
    ap.add_argument("--db3", action="store_true", help="also time a sqlite3 bag of the recording")
    ap.add_argument("--rosbags", action="store_true", help="also time rosbags message by message")
    args = ap.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="isoplan-replay-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    marked, plain = work / "run.mcap", work / "plain.mcap"
    n = int(args.minutes * 60 * RATE)
    trials_n = _trial_count(n)
    for path, with_markers in ((marked, True), (plain, False)):
        if not path.exists():
            t = time.perf_counter()
            generate(path, args.minutes, with_markers)
            print(f"generated {path.name}: {n:,} PoseStamped, {path.stat().st_size / 1e6:.0f} MB in {time.perf_counter() - t:.1f} s")  # fmt: skip
    trials = [_trial(k) for k in range(trials_n)]

    backend, dt = _open(marked, None)
    print(f"read + segment by markers:     {dt:6.2f} s  ({n:,} poses, {len(backend.segments)} trials)")  # fmt: skip
    t = time.perf_counter()
    records = [backend.execute(tr, deadline=60.0) for tr in trials]
    print(f"build {len(records)} trial records:       {time.perf_counter() - t:6.2f} s")
    err = np.nanmax([abs(r.attained[0, 0] - LEG) for r in records])
    assert math.isfinite(err) and err < 1e-3, f"attained poses off by {err}"

    backend, dt = _open(plain, trials)
    print(f"read + automatic segmentation: {dt:6.2f} s  ({len(backend.segments)} trials)")

    if args.db3:
        db3 = work / "plain_db3"
        if not db3.exists():
            t = time.perf_counter()
            _copy_to_db3(plain, db3)
            print(f"generated {db3.name} (rosbags writer) in {time.perf_counter() - t:.1f} s")
        backend, dt = _open(db3, trials)
        print(f"db3: read + automatic segm.:   {dt:6.2f} s  ({len(backend.segments)} trials)")

    if args.rosbags:
        from rosbags.highlevel import AnyReader

        t = time.perf_counter()
        with AnyReader([plain]) as reader:
            rows = [rosio.decode_pose(reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages(reader.connections)]  # fmt: skip
        print(f"rosbags, message by message:   {time.perf_counter() - t:6.2f} s  ({len(rows):,} poses)")  # fmt: skip
    print(f"target: read + segment < 60 s (files in {work})")


if __name__ == "__main__":
    main()
