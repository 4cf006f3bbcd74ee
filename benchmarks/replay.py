"""Replay benchmark: read and segment a 1-hour, 1 kHz ground-truth bag (3.6 M PoseStamped).

Generates once, into a temporary directory, an isoplan-style run bag (MCAP, zstd chunks):
``/isoplan/ground_truth`` at 1 kHz for an hour of back-to-back straight-path trials (rest
at P0, 5 m at 0.25 m/s, rest at P1, return), with ``/isoplan/trial`` start/end markers,
written with the ``mcap`` package from CDR records built with numpy (``rosio.pose_stamped_records``). Then prints:

- read + segment by the trial markers (``ReplayBackend.open``), target <= 1 s;
- building every trial's record (slices, gap checks, attained poses);
- read + automatic segmentation of the same recording without markers, target <= 2 s;
- the same trajectory as a TF tree (``/tf`` odom -> base_footprint at 1 kHz and map -> odom
  at 10 Hz, ``/tf_static`` base_footprint -> base_link), composed map -> base_link and
  segmented by the markers, target <= 3 s;
- with ``--db3``: the same recording as a sqlite3 bag (written by rosbags, slow), read and
  segmented automatically;
- with ``--rosbags``: reading the ground truth with rosbags message by message instead.

Each read is repeated ``--repeat`` times (3) with a new backend; printed are the median wall
clock, the median CPU time of the process in brackets (on a machine shared with other jobs
the wall clock grows with the load, printed first) and every repetition's wall clock (the
first also imports rosbags and mcap).

Run: ``python benchmarks/replay.py [--minutes 60] [--keep DIR] [--repeat 3] [--db3] [--rosbags]``
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import statistics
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


TF_PARENT, TF_ODOM = "map", "odom"
MAP_FROM_ODOM = (0.2, -0.1, 3.0)  # x m, y m, theta deg: a fixed amcl correction


def _tf_records(stamps: np.ndarray, rows: np.ndarray, parent: str, child: str) -> np.ndarray:
    """(n, size) uint8: ``tf2_msgs/msg/TFMessage`` CDR holding one transform each, rows
    ``x, y, z, theta_deg``; the layout is checked against rosbags' serialiser below."""

    def string(text: str, offset: int) -> tuple[bytes, int]:
        raw = text.encode() + b"\x00"
        return len(raw).to_bytes(4, "little") + raw, offset + 4 + len(raw)

    frame, end = string(parent, 12)
    pad = b"\x00" * (-end % 4)
    child_b, end = string(child, end + len(pad))
    middle = frame + pad + child_b + b"\x00" * (-end % 8)
    n = len(stamps)
    dtype = np.dtype([("enc", "V4"), ("count", "<u4"), ("sec", "<i4"), ("nsec", "<u4"), ("mid", f"V{len(middle)}"), ("val", "<f8", (7,))])  # fmt: skip
    arr = np.zeros(n, dtype=dtype)
    arr["enc"] = np.frombuffer(b"\x00\x01\x00\x00", dtype="V4")[0]
    arr["count"] = 1
    arr["sec"], arr["nsec"] = stamps // 1_000_000_000, stamps % 1_000_000_000
    arr["mid"] = np.frombuffer(middle, dtype=f"V{len(middle)}")[0]
    half = np.radians(rows[:, 3]) / 2
    arr["val"] = np.column_stack([rows[:, 0], rows[:, 1], rows[:, 2], 0 * half, 0 * half, np.sin(half), np.cos(half)])  # fmt: skip
    out = arr.view(np.uint8).reshape(n, dtype.itemsize)
    ts = rosio.typestore()
    msg = ts.deserialize_cdr(out[0].tobytes(), "tf2_msgs/msg/TFMessage")
    assert ts.serialize_cdr(msg, "tf2_msgs/msg/TFMessage") == out[0].tobytes()
    assert (msg.transforms[0].header.frame_id, msg.transforms[0].child_frame_id) == (parent, child)
    return out


def generate_tf(path: Path, minutes: float) -> int:
    """The same recording as a TF tree: /tf odom -> base_footprint at 1 kHz and map -> odom
    at 10 Hz, /tf_static base_footprint -> base_link, and the trial markers."""
    from mcap.writer import CompressionType, Writer

    n = int(minutes * 60 * RATE)
    t, x, theta = _trajectory(n)
    t_ns = T0_NS + np.arange(n, dtype=np.int64) * (1_000_000_000 // RATE)
    c, s_ = math.cos(math.radians(MAP_FROM_ODOM[2])), math.sin(math.radians(MAP_FROM_ODOM[2]))
    dx, dy = x - MAP_FROM_ODOM[0], -MAP_FROM_ODOM[1]  # the facility pose (x, 0) seen from odom
    odom = np.column_stack([c * dx + s_ * dy, -s_ * dx + c * dy, np.zeros(n), theta - MAP_FROM_ODOM[2]])  # fmt: skip
    fast = _tf_records(t_ns, odom, TF_ODOM, "base_footprint")
    slow_i = np.arange(0, n, RATE // 10)
    slow = _tf_records(t_ns[slow_i], np.tile([*MAP_FROM_ODOM[:2], 0.0, MAP_FROM_ODOM[2]], (slow_i.size, 1)), TF_PARENT, TF_ODOM)  # fmt: skip
    static = rosio.typestore().types["tf2_msgs/msg/TFMessage"]
    trials = _trial_count(n)
    with path.open("wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="isoplan-benchmark")
        ids = {}
        for typename in ("tf2_msgs/msg/TFMessage", rosio.STRING):
            msgdef = rosio.typestore().generate_msgdef(typename, ros_version=2)[0]
            ids[typename] = w.register_schema(name=typename, encoding="ros2msg", data=msgdef.encode())  # fmt: skip
        tf = w.register_channel(topic="/tf", message_encoding="cdr", schema_id=ids["tf2_msgs/msg/TFMessage"])  # fmt: skip
        tf_static = w.register_channel(topic="/tf_static", message_encoding="cdr", schema_id=ids["tf2_msgs/msg/TFMessage"])  # fmt: skip
        tr = w.register_channel(topic="/isoplan/trial", message_encoding="cdr", schema_id=ids[rosio.STRING])  # fmt: skip
        ts = rosio.typestore()
        link = ts.types["geometry_msgs/msg/TransformStamped"](
            header=ts.types["std_msgs/msg/Header"](stamp=ts.types["builtin_interfaces/msg/Time"](sec=int(t_ns[0] // 10**9), nanosec=0), frame_id="base_footprint"),
            child_frame_id="base_link",
            transform=ts.types["geometry_msgs/msg/Transform"](translation=ts.types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.01), rotation=ts.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
        )  # fmt: skip
        w.add_message(tf_static, log_time=int(t_ns[0]), publish_time=int(t_ns[0]), data=ts.serialize_cdr(static(transforms=[link]), "tf2_msgs/msg/TFMessage"))  # fmt: skip
        marks = []
        for k in range(trials):
            start = T0_NS + round(k * CYCLE_S * 1e9)
            info = {"trial_id": _trial(k).trial_id, "clause": "pose", "configuration_key": "path=straight,load=none", "repetition": k, "outcome": "completed"}  # fmt: skip
            marks += [(start, json.dumps({"event": "start", **info})), (start + round(TRIAL_S * 1e9), json.dumps({"event": "end", **info}))]  # fmt: skip
        fast_raw, slow_raw, size, slow_size = fast.tobytes(), slow.tobytes(), fast.shape[1], slow.shape[1]  # fmt: skip
        stamps, m, j = t_ns.tolist(), 0, 0
        slow_set = slow_i.tolist()
        for i in range(n):
            while m < len(marks) and marks[m][0] <= stamps[i]:
                w.add_message(tr, log_time=marks[m][0], data=rosio.serialize(rosio.string_msg(marks[m][1])), publish_time=marks[m][0])  # fmt: skip
                m += 1
            if j < len(slow_set) and slow_set[j] == i:
                w.add_message(tf, log_time=stamps[i], data=slow_raw[j * slow_size : (j + 1) * slow_size], publish_time=stamps[i])  # fmt: skip
                j += 1
            w.add_message(tf, log_time=stamps[i], data=fast_raw[i * size : (i + 1) * size], publish_time=stamps[i])  # fmt: skip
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


def _open(log: Path, trials: list[Trial] | None, repeat: int, **settings: str) -> tuple[ReplayBackend, str]:  # fmt: skip
    """The backend opened on ``log`` ``repeat`` times (a new backend each time, so the log is
    read again), and the wall-clock and CPU times of ``open``: the median of the repetitions,
    then every repetition (the first one also imports rosbags and mcap)."""
    settings = {"log": str(log), **settings} | ({"schedule": trials} if trials else {})
    walls, cpus = [], []
    for _ in range(repeat):
        backend = ReplayBackend(BackendOptions(plan=None, settings=settings))
        t, cpu = time.perf_counter(), time.process_time()
        with contextlib.redirect_stderr(io.StringIO()):  # the printed split
            backend.open()
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - cpu)
    each = " ".join(f"{w:.2f}" for w in walls)
    return backend, f"{statistics.median(walls):6.2f} s ({statistics.median(cpus):.2f})  [{each}]"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--keep", type=Path, help="directory to keep (and reuse) the generated bags in")
    ap.add_argument("--db3", action="store_true", help="also time a sqlite3 bag of the recording")
    ap.add_argument("--rosbags", action="store_true", help="also time rosbags message by message")
    ap.add_argument("--repeat", type=int, default=3, help="repetitions of each timed read (median printed)")  # fmt: skip
    args = ap.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="isoplan-replay-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    marked, plain, tf_bag = work / "run.mcap", work / "plain.mcap", work / "tf.mcap"
    n = int(args.minutes * 60 * RATE)
    trials_n = _trial_count(n)
    for path, make in ((marked, lambda p: generate(p, args.minutes, True)), (plain, lambda p: generate(p, args.minutes, False)), (tf_bag, lambda p: generate_tf(p, args.minutes))):  # fmt: skip
        if not path.exists():
            t = time.perf_counter()
            make(path)
            print(f"generated {path.name}: {n:,} poses, {path.stat().st_size / 1e6:.0f} MB in {time.perf_counter() - t:.1f} s")  # fmt: skip
    trials = [_trial(k) for k in range(trials_n)]
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; times: median wall clock (CPU) of {args.repeat} reads [each read's wall clock]")  # fmt: skip

    backend, dt = _open(marked, None, args.repeat)
    print(f"read + segment by markers:         {dt}  ({n:,} poses, {len(backend.segments)} trials; target <= 1 s)")  # fmt: skip
    t = time.perf_counter()
    records = [backend.execute(tr, deadline=60.0) for tr in trials]
    print(f"build {len(records)} trial records:         {time.perf_counter() - t:6.2f} s")
    err = np.nanmax([abs(r.attained[0, 0] - LEG) for r in records])
    assert math.isfinite(err) and err < 1e-3, f"attained poses off by {err}"

    backend, dt = _open(plain, trials, args.repeat)
    print(f"read + automatic segmentation:     {dt}  ({len(backend.segments)} trials; target <= 2 s)")  # fmt: skip

    backend, dt = _open(tf_bag, None, args.repeat, ground_truth=f"tf:{TF_PARENT}:base_link")
    print(f"TF chain map -> base_link, markers: {dt}  ({len(backend.load(tf_bag).ground_truth):,} poses, {len(backend.segments)} trials; target <= 3 s)")  # fmt: skip
    tf_records = [backend.execute(tr, deadline=60.0) for tr in trials]
    err = np.nanmax([abs(r.attained[0, 0] - LEG) + abs(r.attained[0, 1]) for r in tf_records])
    assert math.isfinite(err) and err < 1e-3, f"TF attained poses off by {err}"

    if args.db3:
        db3 = work / "plain_db3"
        if not db3.exists():
            t = time.perf_counter()
            _copy_to_db3(plain, db3)
            print(f"generated {db3.name} (rosbags writer) in {time.perf_counter() - t:.1f} s")
        backend, dt = _open(db3, trials, args.repeat)
        print(f"db3: read + automatic segm.:       {dt}  ({len(backend.segments)} trials)")  # fmt: skip

    if args.rosbags:
        from rosbags.highlevel import AnyReader

        t = time.perf_counter()
        with AnyReader([plain]) as reader:
            rows = [rosio.decode_pose(reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages(reader.connections)]  # fmt: skip
        print(f"rosbags, message by message:   {time.perf_counter() - t:6.2f} s  ({len(rows):,} poses)")  # fmt: skip
    print(f"files in {work}")


if __name__ == "__main__":
    main()
