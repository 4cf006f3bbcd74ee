"""The bulk (numpy) decoders of MCAP and sqlite3 bags against the general decoder (rosbags,
message by message), on the real TUM fr2/desk motion-capture trajectory and on fixtures
whose layouts exercise every branch: records of one size with different frame_id lengths,
TF messages of one size with different frame pairs, several transforms per message,
chunks read through their message indexes, walked without them, and poses preallocated
from the indexes or not."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fakes import shared_data
from isoplan.backends import rosio
from isoplan.backends.logs import BagTopics, mcap_poses, read_log
from isoplan.backends.logs.cdr_poses import TF_MESSAGE, FastPathUnavailable
from isoplan.backends.logs.model import Recording
from isoplan.backends.logs.tum import read_tum
from isoplan.spec.pose_source import TfChain

POSE = "/mocap/kinect/pose"


def _transform(ts, t_ns: int, parent: str, child: str, row: np.ndarray):  # type: ignore[no-untyped-def]
    T = ts.types
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return T["geometry_msgs/msg/TransformStamped"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=parent
        ),  # fmt: skip
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=row[0], y=row[1], z=row[2]),
            rotation=T["geometry_msgs/msg/Quaternion"](x=row[3], y=row[4], z=row[5], w=row[6]),
        ),
    )


def _pose(ts, t_ns: int, frame: str, row: np.ndarray):  # type: ignore[no-untyped-def]
    T = ts.types
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return T[rosio.POSE_STAMPED](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame
        ),  # fmt: skip
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=row[0], y=row[1], z=row[2]),
            orientation=T["geometry_msgs/msg/Quaternion"](x=row[3], y=row[4], z=row[5], w=row[6]),
        ),
    )


@pytest.fixture(scope="module")
def fr2_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The real fr2/desk ground truth (3-D orientations) as rosbag2 bags written by rosbags:
    a PoseStamped topic whose frame_id alternates between names of 1 to 3 characters (one
    record size, three layouts), and a TF tree world -> mocap -> kinect (one transform per
    message, every 40th message also carrying a second, other-size transform) with a static
    kinect -> rgb_optical."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    raw = np.loadtxt(shared_data("tum_fr2_desk_groundtruth.txt"), comments="#")
    t_ns = read_tum(shared_data("tum_fr2_desk_groundtruth.txt")).t_ns
    rows = raw[: t_ns.size, 1:8]  # x y z qx qy qz qw
    ts = rosio.typestore()
    out = {}
    for storage in ("mcap", "sqlite3"):
        path = tmp_path_factory.mktemp("fr2") / storage
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        with Writer(path, version=9, storage_plugin=plugin) as w:
            pose = w.add_connection(POSE, rosio.POSE_STAMPED, typestore=ts)
            tf = w.add_connection("/tf", TF_MESSAGE, typestore=ts)
            static = w.add_connection("/tf_static", TF_MESSAGE, typestore=ts)
            link = _transform(ts, int(t_ns[0]), "kinect", "rgb_optical", np.array([0.01, -0.02, 0.03, 0.5, -0.5, 0.5, -0.5]))  # fmt: skip
            tf_msg = ts.types[TF_MESSAGE]
            w.write(static, int(t_ns[0]), ts.serialize_cdr(tf_msg(transforms=[link]), TF_MESSAGE))
            offset = np.array([0.3, -0.2, 0.0, 0.0, 0.0, 0.0998334166, 0.9950041653])
            for i, (t, row) in enumerate(zip(t_ns.tolist(), rows, strict=True)):
                frame = ("w", "wo", "wor")[i % 3]
                w.write(pose, t, ts.serialize_cdr(_pose(ts, t, frame, row), rosio.POSE_STAMPED))
                if storage == "sqlite3":  # the db3 fast path reads pose topics only
                    continue
                transforms = [_transform(ts, t, "mocap", "kinect", row)]
                if i % 10 == 0:
                    transforms.append(_transform(ts, t, "world", "mocap", offset))
                if i % 40 == 0:  # a second transform in the message: rosbags decodes it
                    transforms.append(_transform(ts, t, "kinect", "imu_link", row * 0.5))
                for tr in transforms if i % 40 else [None]:
                    msg = tf_msg(transforms=[tr] if tr is not None else transforms)
                    w.write(tf, t, ts.serialize_cdr(msg, TF_MESSAGE))
        out[storage] = path
    return out


def _general(path: Path, topics: BagTopics, monkeypatch: pytest.MonkeyPatch) -> Recording:
    """``path`` read with the bulk decoders switched off: rosbags message by message."""

    def unavailable(*args: object, **kwargs: object) -> None:
        raise FastPathUnavailable("forced by the test")

    with monkeypatch.context() as m:
        m.setattr(mcap_poses, "scan", unavailable)
        m.setattr("isoplan.backends.logs.db3_poses.read_pose_topic", unavailable)
        rec = read_log(path, topics)
    assert any("forced by the test" in n for n in rec.notes), rec.notes
    return rec


def _same(fast: Recording, general: Recording) -> None:
    assert not any("read with rosbags" in n for n in fast.notes), fast.notes
    np.testing.assert_array_equal(fast.ground_truth.t_ns, general.ground_truth.t_ns)
    np.testing.assert_allclose(fast.ground_truth.poses, general.ground_truth.poses, rtol=0, atol=1e-12)  # fmt: skip
    assert fast.ground_truth.frames == general.ground_truth.frames


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_real_motion_capture_poses_equal_the_general_decoder(fr2_bags: dict[str, Path], storage: str, monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    topics = BagTopics(ground_truth=(POSE,))
    fast = read_log(fr2_bags[storage], topics)
    _same(fast, _general(fr2_bags[storage], topics, monkeypatch))
    assert len(fast.ground_truth) > 20_000 and fast.ground_truth.frame_id == "w"


def test_every_mcap_path_gives_the_same_poses(fr2_bags: dict[str, Path], monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    """Message indexes + preallocated arrays (the default), indexes without preallocation,
    and chunks walked record by record: identical, and equal to rosbags."""
    topics = BagTopics(ground_truth=(POSE,))
    default = read_log(fr2_bags["mcap"], topics)
    with monkeypatch.context() as m:
        m.setattr(mcap_poses._Channels, "preallocate", lambda self, steps: None)
        parts = read_log(fr2_bags["mcap"], topics)
    with monkeypatch.context() as m:
        m.setattr(mcap_poses, "OP_MESSAGE_INDEX", 0xFF)  # as if the chunks had no index
        walked = read_log(fr2_bags["mcap"], topics)
    for other in (parts, walked):
        np.testing.assert_array_equal(other.ground_truth.t_ns, default.ground_truth.t_ns)
        np.testing.assert_array_equal(other.ground_truth.poses, default.ground_truth.poses)
    _same(default, _general(fr2_bags["mcap"], topics, monkeypatch))


@pytest.mark.parametrize("child", ["kinect", "rgb_optical"])
def test_real_tf_chain_in_3d_equals_the_general_decoder(fr2_bags: dict[str, Path], child: str, monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    topics = BagTopics(ground_truth=(), tf=TfChain(parent="world", child=child))
    fast = read_log(fr2_bags["mcap"], topics)
    _same(fast, _general(fr2_bags["mcap"], topics, monkeypatch))
    assert fast.ground_truth.frames[:3] == ("world", "mocap", "kinect")
    with monkeypatch.context() as m:
        m.setattr(mcap_poses, "OP_MESSAGE_INDEX", 0xFF)
        walked = read_log(fr2_bags["mcap"], topics)
    np.testing.assert_array_equal(walked.ground_truth.poses, fast.ground_truth.poses)


def test_tf_blocks_do_not_change_the_composition(fr2_bags: dict[str, Path], monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    """Composing in blocks of 1000 sample times on threads equals one block."""
    from isoplan.backends.logs import tf as tfmod

    topics = BagTopics(ground_truth=(), tf=TfChain(parent="world", child="rgb_optical"))
    default = read_log(fr2_bags["mcap"], topics)
    with monkeypatch.context() as m:
        m.setattr(tfmod, "BLOCK", 10**9)
        whole = read_log(fr2_bags["mcap"], topics)
    with monkeypatch.context() as m:
        m.setattr(tfmod, "BLOCK", 1000)
        small = read_log(fr2_bags["mcap"], topics)
    np.testing.assert_array_equal(whole.ground_truth.poses, default.ground_truth.poses)
    np.testing.assert_array_equal(small.ground_truth.poses, default.ground_truth.poses)


def test_tf_records_of_one_size_with_different_frame_pairs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    """Two edges whose one-transform messages have the same size and string lengths
    (``odom -> base`` and ``map_ -> odom``): told apart by their names, equal to rosbags."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = rosio.typestore()
    rng = np.random.default_rng(3)
    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        tf = w.add_connection("/tf", TF_MESSAGE, typestore=ts)
        for i in range(3000):
            t = 1_700_000_000_000_000_000 + i * 10_000_000
            yaw = rng.uniform(-3, 3, 2)
            for (parent, child), th in zip((("odom", "base"), ("map_", "odom")), yaw, strict=True):
                row = np.array([*rng.normal(size=2), 0.0, 0.0, 0.0, np.sin(th / 2), np.cos(th / 2)])
                msg = ts.types[TF_MESSAGE](transforms=[_transform(ts, t, parent, child, row)])
                w.write(tf, t, ts.serialize_cdr(msg, TF_MESSAGE))
    topics = BagTopics(ground_truth=(), tf=TfChain(parent="map_", child="base"))
    fast = read_log(tmp_path / "bag", topics)
    _same(fast, _general(tmp_path / "bag", topics, monkeypatch))
    assert fast.ground_truth.frames == ("map_", "odom", "base") and len(fast.ground_truth) == 3000


def test_an_unknown_layout_falls_back_to_rosbags_with_a_note(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    """A big-endian PoseStamped topic: the bulk decoder refuses it, rosbags reads it."""
    from mcap.writer import CompressionType, Writer

    path = tmp_path / "big_endian.mcap"
    ts = rosio.typestore()
    with path.open("wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="test")
        msgdef = ts.generate_msgdef(rosio.POSE_STAMPED, ros_version=2)[0]
        sid = w.register_schema(name=rosio.POSE_STAMPED, encoding="ros2msg", data=msgdef.encode())
        ch = w.register_channel(topic=POSE, message_encoding="cdr", schema_id=sid)
        for i in range(500):
            t = 1_700_000_000_000_000_000 + i * 10_000_000
            row = np.array([0.01 * i, 1.0, 0.0, 0.0, 0.0, np.sin(i / 200), np.cos(i / 200)])
            data = ts.serialize_cdr(_pose(ts, t, "w", row), rosio.POSE_STAMPED, little_endian=False)  # fmt: skip
            w.add_message(ch, log_time=t, data=data, publish_time=t)
        w.finish()
    rec = read_log(path, BagTopics(ground_truth=(POSE,)))
    assert any("read with rosbags" in n and "not little-endian" in n for n in rec.notes), rec.notes
    np.testing.assert_allclose(rec.ground_truth.poses[:, 0], 0.01 * np.arange(500), atol=1e-12)
    wrapped = (
        rec.ground_truth.poses[:, 2] - np.degrees(np.arange(500) / 100) + 180.0
    ) % 360.0 - 180.0
    np.testing.assert_allclose(wrapped, 0.0, atol=1e-9)


def test_lost_tracking_frames_are_dropped_alike(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    """All-zero quaternions (a motion-capture system that lost the body), a 180° yaw (qw
    exactly 0, a valid pose) and a non-unit quaternion: the bulk decoder and rosbags agree
    on what is dropped and on every heading."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = rosio.typestore()
    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        pose = w.add_connection(POSE, rosio.POSE_STAMPED, typestore=ts)
        for i in range(2000):
            t = 1_700_000_000_000_000_000 + i * 10_000_000
            q = [(0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.6, 1.6)][i % 3] if i % 7 == 0 else (0.0, 0.0, np.sin(i / 300), np.cos(i / 300))  # fmt: skip
            w.write(pose, t, ts.serialize_cdr(_pose(ts, t, "w", np.array([0.01 * i, 0.5, 0.0, *q])), rosio.POSE_STAMPED))  # fmt: skip
    topics = BagTopics(ground_truth=(POSE,))
    fast = read_log(tmp_path / "bag", topics)
    _same(fast, _general(tmp_path / "bag", topics, monkeypatch))
    lost = len([i for i in range(2000) if i % 7 == 0 and i % 3 == 0])
    assert len(fast.ground_truth) == 2000 - lost
    assert any(f"dropped {lost} samples without a valid pose" in n for n in fast.notes)
    assert 180.0 in np.abs(fast.ground_truth.poses[:, 2])
