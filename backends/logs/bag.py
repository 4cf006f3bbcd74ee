"""ROS 2 bags: MCAP and sqlite3 (.db3) bag directories, bare ``.mcap`` and ``.db3`` files.

Read with rosbags' ``AnyReader`` (embedded message definitions, else the ROS 2 Jazzy
typestore); a ``PoseStamped`` trajectory topic goes through the numpy fast paths of
:mod:`isoplan.backends.logs.mcap_poses` (MCAP) and :mod:`isoplan.backends.logs.db3_poses`
(sqlite3). Poses, odometry and maps are stamped with
``header.stamp`` (capture time), unless every stamp of a topic is zero (a driver that does
not fill it), then with the log time; trial markers and events (``std_msgs/String`` JSON)
carry the log time.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from isoplan.backends import rosio
from isoplan.backends.logs import db3_poses, mcap_poses, mcap_recover
from isoplan.backends.logs.cdr_poses import FastPathUnavailable, PoseColumns, TfColumns
from isoplan.backends.logs.clean import poses_from_quaternions
from isoplan.backends.logs.mcap_poses import RawMessages
from isoplan.backends.logs.model import Recording, Stamped, Track
from isoplan.backends.logs.tf import TF_MESSAGE, TfTree, compose
from isoplan.spec.errors import BackendProtocolError, BackendUnavailable
from isoplan.spec.pose_source import CsvColumns, TfChain

POSE_WITH_COVARIANCE = "geometry_msgs/msg/PoseWithCovarianceStamped"
TRANSFORM_STAMPED = "geometry_msgs/msg/TransformStamped"


def _pose_fields(p: Any) -> tuple[float, ...]:
    return (p.position.x, p.position.y, p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w)  # fmt: skip


def _transform_fields(tf: Any) -> tuple[float, ...]:
    t, q = tf.translation, tf.rotation
    return (t.x, t.y, q.x, q.y, q.z, q.w)


POSE_TYPES = {
    rosio.POSE_STAMPED: lambda m: _pose_fields(m.pose),
    POSE_WITH_COVARIANCE: lambda m: _pose_fields(m.pose.pose),
    rosio.ODOMETRY: lambda m: _pose_fields(m.pose.pose),
    TRANSFORM_STAMPED: lambda m: _transform_fields(m.transform),
}
"""Message types a trajectory topic may have -> x, y, qx, qy, qz, qw of their pose."""
EVENT_DRIVEN = frozenset({POSE_WITH_COVARIANCE})
"""Types published only when the estimate changes (amcl): ``hold: auto`` holds them."""


@dataclass(frozen=True)
class BagTopics:
    """Candidate topic names per field, first match wins (leading slash optional).

    ``conditions``: condition key (``temperature_degC``, ...) -> candidate topics.
    """

    ground_truth: tuple[str, ...]
    odom: tuple[str, ...] = ()
    map: tuple[str, ...] = ()
    markers: tuple[str, ...] = ("/isoplan/trial",)
    events: tuple[str, ...] = ("/isoplan/events",)
    conditions: tuple[tuple[str, tuple[str, ...]], ...] = ()
    tf: TfChain | None = None
    """Compose the ground truth from this TF chain instead of a pose topic."""
    hold: str = "auto"
    """``auto`` (event-driven types hold their last value), ``always`` or ``never``."""
    csv: CsvColumns | None = None
    """The column map of CSV files (None: a t,x,y,theta_deg or t,x,y,qz,qw header)."""


def is_bag(path: Path) -> bool:
    """A bag directory (``metadata.yaml``) or a bare ``.mcap`` / ``.db3`` file."""
    return (path / "metadata.yaml").is_file() or path.suffix in {".mcap", ".db3"}


def read_bag(path: Path, topics: BagTopics) -> Recording:
    """Read the selected topics of one bag into a :class:`Recording` (not yet cleaned)."""
    from rosbags.highlevel import AnyReader

    try:
        reader = AnyReader([path], default_typestore=rosio.typestore())
        reader.open()
    except Exception as exc:  # rosbags raises its own errors, FileNotFoundError, yaml errors
        if path.suffix != ".mcap" or not path.is_file():
            raise BackendUnavailable(f"cannot open bag {path}: {exc}") from exc
        with mcap_recover.recovered_copy(path, exc) as (copy, recovery):  # a killed writer's bag
            rec = read_bag(copy, topics)
        rec.source = str(path)
        rec.notes.append(recovery.describe())
        rec.warnings.append(f"{recovery.describe()}; replaying what was recovered")
        return rec
    try:
        return _read(reader, path, topics)
    finally:
        reader.close()


def _read(reader: Any, path: Path, topics: BagTopics) -> Recording:
    present = {name: info.msgtype for name, info in reader.topics.items()}
    chosen = {
        field: _choose(present, getattr(topics, field))
        for field in ("ground_truth", "odom", "map", "markers", "events")
    }
    listing = ", ".join(f"{n} ({t})" for n, t in sorted(present.items())) or "none"
    tf_topics: list[str] = []
    if topics.tf is not None:
        chosen["ground_truth"] = None
        tf_topics = [t for t in (_choose(present, (c,)) for c in topics.tf.topics) if t is not None]  # fmt: skip
        if not tf_topics:
            raise BackendUnavailable(f"{path}: no TF topic {' or '.join(topics.tf.topics)}; topics in the bag: {listing}")  # fmt: skip
        for t in tf_topics:
            _expect(present, t, TF_MESSAGE)
    gt_topic = chosen["ground_truth"]
    if gt_topic is None and topics.tf is None:
        raise BackendUnavailable(
            f"{path}: no ground-truth topic {' or '.join(topics.ground_truth)}; "
            f"topics in the bag: {listing}. Set topics.ground_truth (or pose_source.tf) in the lab profile."  # fmt: skip
        )
    for field, msgtype in (("map", rosio.OCCUPANCY_GRID), ("markers", rosio.STRING), ("events", rosio.STRING)):  # fmt: skip
        if chosen[field]:
            _expect(present, chosen[field], msgtype)
    sensors = {c.condition: c for c in rosio.CONDITION_TOPICS}
    for key, candidates in topics.conditions:
        if (topic := _choose(present, candidates)) is not None:
            _expect(present, topic, sensors[key].msgtype)
            chosen[key] = topic
    rec = Recording(source=str(path), ground_truth=Track.empty())
    rec.topics = {f: t for f, t in chosen.items() if t is not None}
    wanted = list(dict.fromkeys([*rec.topics.values(), *tf_topics]))
    source = _Source(reader, path, present, gt_topic, wanted, rec.notes, tf_topics)
    if topics.tf is not None:
        rec.ground_truth = _tf_track(source, path, tf_topics, topics.tf, rec.notes)
        rec.topics["ground_truth"] = " + ".join(tf_topics)
    else:
        rec.ground_truth = source.track(gt_topic)
    if topics.hold != "auto":
        rec.ground_truth = replace(rec.ground_truth, event_driven=topics.hold == "always")
    if chosen["odom"]:
        rec.odometry = source.track(chosen["odom"])
    if chosen["map"]:
        rec.maps = [Stamped(_stamp(m, t), rosio.decode_grid(m)) for t, m in source.messages(chosen["map"])]  # fmt: skip
    for field in ("markers", "events"):
        if chosen[field]:
            setattr(rec, field, [Stamped(t, _json(m, chosen[field], t)) for t, m in source.messages(chosen[field])])  # fmt: skip
    for key, sensor in sensors.items():
        if chosen.get(key):
            rec.conditions[key] = [Stamped(_stamp(m, t), sensor.value(m)) for t, m in source.messages(chosen[key])]  # fmt: skip
    return rec


class _Source:
    """Messages of the chosen topics: one fast pass over MCAP files (pose topic decoded in
    bulk, the other topics kept raw), the sqlite3 fast path for a pose topic, else rosbags."""

    def __init__(self, reader: Any, path: Path, present: dict[str, str], gt_topic: str | None, wanted: list[str], notes: list[str], tf_topics: list[str] = ()) -> None:  # fmt: skip
        self.reader, self.path, self.present, self.notes = reader, path, present, notes
        self.poses: dict[str, PoseColumns] = {}
        self.tf: dict[str, TfColumns] = {}
        self.raw: RawMessages | None = None
        fast, self.files = _storage_files(path)
        pose_topic = (
            gt_topic if gt_topic is not None and present[gt_topic] == rosio.POSE_STAMPED else None
        )
        try:
            if fast is mcap_poses:
                others = [t for t in wanted if t != pose_topic and t not in tf_topics]
                cols, self.raw, self.tf = mcap_poses.scan(self.files, pose_topic, others, tf_topics)  # fmt: skip
            elif fast is db3_poses and pose_topic is not None:
                cols = db3_poses.read_pose_topic(self.files, pose_topic)
            else:
                return
        except FastPathUnavailable as why:
            notes.append(f"{path}: read with rosbags ({why})")
            self.raw, self.tf = None, {}
            return
        if pose_topic is not None:
            self.poses[pose_topic] = cols

    def messages(self, topic: str) -> Iterator[tuple[int, Any]]:
        """(log time ns, message) of one topic, in file order."""
        if self.raw is None:
            yield from _messages(self.reader, topic)
            return
        for t_ns, data in self.raw[topic]:
            try:
                msg = rosio.deserialize(data, self.present[topic])
            except BackendProtocolError as exc:
                raise BackendProtocolError(f"{self.path}: {topic} at {t_ns} ns: {exc}") from exc
            yield t_ns, msg

    def track(self, topic: str) -> Track:
        """A trajectory topic (PoseStamped, PoseWithCovarianceStamped, TransformStamped or
        Odometry); its frames are ``(header.frame_id, child_frame_id or the topic)``."""
        msgtype = self.present[topic]
        if msgtype not in POSE_TYPES:
            raise BackendProtocolError(
                f"{self.path}: topic {topic} has type {msgtype}; a trajectory must be one of {', '.join(POSE_TYPES)}"  # fmt: skip
            )
        event_driven = msgtype in EVENT_DRIVEN
        if topic in self.poses:
            c = self.poses[topic]
            track = _track(c.stamp_ns, c.log_ns, c.poses, c.frame_id, topic, self.notes)
            return replace(track, frames=(c.frame_id, topic))
        fields_of = POSE_TYPES[msgtype]
        stamps, logs, rows, frame_id, child = [], [], [], "", ""
        for t_ns, msg in self.messages(topic):
            frame_id = frame_id or msg.header.frame_id
            child = child or getattr(msg, "child_frame_id", "")
            stamps.append(rosio.stamp_ns(msg))
            logs.append(t_ns)
            rows.append(fields_of(msg))
        v = np.asarray(rows, dtype=np.float64).reshape(-1, 6)
        poses = poses_from_quaternions(v[:, 0], v[:, 1], v[:, 2], v[:, 3], v[:, 4], v[:, 5])
        track = _track(np.asarray(stamps, np.int64), np.asarray(logs, np.int64), poses, frame_id, topic, self.notes)  # fmt: skip
        return replace(track, frames=(frame_id, child or topic), event_driven=event_driven)


def _tf_track(source: _Source, path: Path, tf_topics: list[str], chain: TfChain, notes: list[str]) -> Track:  # fmt: skip
    """The ground truth composed from the TF topics (static ones: name ends in tf_static),
    decoded in bulk by the MCAP fast path, else message by message."""
    tree = TfTree(str(path))
    for topic in tf_topics:
        static = topic.rstrip("/").endswith("tf_static")
        if topic in source.tf:
            for (parent, child), parts in source.tf[topic].edges.items():
                for stamps, logs, values in parts:
                    tree.add(parent, child, static, stamps if stamps.all() else np.where(stamps != 0, stamps, logs), values)  # fmt: skip
            continue
        samples: dict[tuple[str, str], tuple[list[int], list[tuple[float, ...]]]] = {}
        for log_ns, msg in source.messages(topic):
            for tf in msg.transforms:
                tr, q = tf.transform.translation, tf.transform.rotation
                stamps_, rows_ = samples.setdefault((tf.header.frame_id, tf.child_frame_id), ([], []))  # fmt: skip
                stamps_.append(rosio.stamp_ns(tf) or log_ns)
                rows_.append((tr.x, tr.y, tr.z, q.x, q.y, q.z, q.w))
        for (parent, child), (stamps_, rows_) in samples.items():
            tree.add(parent, child, static, np.asarray(stamps_, np.int64), np.asarray(rows_))
    return compose(tree, chain.parent, chain.child, notes)


def _choose(present: dict[str, str], candidates: tuple[str, ...]) -> str | None:
    for name in candidates:
        for form in (name, "/" + name.lstrip("/")):
            if form in present:
                return form
    return None


def _expect(present: dict[str, str], topic: str, msgtype: str) -> None:
    if present[topic] != msgtype:
        raise BackendProtocolError(f"topic {topic} has type {present[topic]}, expected {msgtype}")


def _messages(reader: Any, topic: str) -> Iterator[tuple[int, Any]]:
    conns = [c for c in reader.connections if c.topic == topic]
    for conn, t_ns, raw in reader.messages(connections=conns):
        try:
            yield t_ns, reader.deserialize(raw, conn.msgtype)
        except Exception as exc:
            raise BackendProtocolError(
                f"{topic} at {t_ns} ns: cannot decode {conn.msgtype}: {exc}"
            ) from exc


def _stamp(msg: Any, log_ns: int) -> int:
    stamp = rosio.stamp_ns(msg)
    return stamp if stamp else log_ns


def _json(msg: Any, topic: str, t_ns: int) -> dict[str, Any]:
    try:
        value = json.loads(rosio.decode_string(msg))
    except json.JSONDecodeError as exc:
        raise BackendProtocolError(f"{topic} at {t_ns} ns: not JSON: {exc}") from exc
    if not isinstance(value, dict):
        raise BackendProtocolError(f"{topic} at {t_ns} ns: expected a JSON object, got {value!r}")
    return value


def _storage_files(path: Path) -> tuple[Any, list[Path]]:
    """The fast-path reader and the storage files of a bag (MCAP or sqlite3), from the bag's
    ``metadata.yaml`` when it has one; (None, []) for compressed bags (rosbags reads those)."""
    modules = {".mcap": mcap_poses, ".db3": db3_poses}
    if path.suffix in modules:
        return modules[path.suffix], [path]
    import yaml

    try:
        info = yaml.safe_load((path / "metadata.yaml").read_text(encoding="utf-8"))["rosbag2_bagfile_information"]  # fmt: skip
        files = [path / str(p) for p in info["relative_file_paths"]]
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError):
        return None, []
    if info.get("compression_mode") or not files or len({f.suffix for f in files}) != 1:
        return None, []
    return modules.get(files[0].suffix), files


def _track(stamp_ns: np.ndarray, log_ns: np.ndarray, poses: np.ndarray, frame_id: str, topic: str, notes: list[str]) -> Track:  # fmt: skip
    t = stamp_ns
    if t.size and not t.any():
        notes.append(f"{topic}: header stamps are all zero; using the log time")
        t = log_ns
    return Track(t, poses, frame_id)
