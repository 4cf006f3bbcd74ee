"""Log readers of the replay backend: TUM, CSV, ROS 2 bags (MCAP fast path, db3), cleaning."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from fakes import shared_data
from isoplan.backends import rosio
from isoplan.backends.logs import BagTopics, db3_poses, read_log
from isoplan.backends.logs.cdr_poses import FastPathUnavailable
from isoplan.backends.logs.clean import clean_track
from isoplan.backends.logs.mcap_poses import read_pose_topic
from isoplan.backends.logs.model import Track
from isoplan.spec.errors import BackendProtocolError, BackendUnavailable

TUM_FR2 = "tum_fr2_desk_groundtruth.txt"
GT = "/vrpn_mocap/robot/pose"
TOPICS = BagTopics(ground_truth=(GT,), odom=("/odom",), map=("/map",))


def _yaw_zyx(qx: float, qy: float, qz: float, qw: float) -> float:
    """Textbook yaw of the z-y-x decomposition of a unit quaternion, degrees."""
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
    return math.degrees(math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz)))


# --- TUM ------------------------------------------------------------------------------


def test_tum_reader_on_real_fr2_desk_ground_truth() -> None:
    path = shared_data(TUM_FR2)
    rec = read_log(path, TOPICS)
    gt = rec.ground_truth
    raw = np.loadtxt(path, comments="#")
    # The file has one duplicated time stamp; the reader keeps the first and says so.
    assert len(gt) == raw.shape[0] - 1
    assert any("duplicate time stamp" in n for n in rec.notes)
    assert (np.diff(gt.t_ns) > 0).all()
    assert abs(int(gt.t_ns[0]) - 1_311_868_163_869_700_000) < 1000  # first stamp, to < 1 us
    # Floor-plane projection: x, y as recorded, heading = yaw of the 3-D orientation.
    for i in (0, 5000, 20000):
        row = raw[i]
        j = int(np.argmin(np.abs(gt.t_ns / 1e9 - row[0])))
        assert gt.poses[j, :2] == pytest.approx(row[1:3])
        assert gt.poses[j, 2] == pytest.approx(_yaw_zyx(*row[4:8]), abs=1e-9)


def test_tum_errors_are_clear(tmp_path: Path) -> None:
    bad = tmp_path / "bad.txt"
    bad.write_text("# t x y\n1 2 3\n")
    with pytest.raises(BackendProtocolError, match="8 columns"):
        read_log(bad, TOPICS)
    garbage = tmp_path / "garbage.txt"
    garbage.write_text("1 2 3 4 5 6 7 x\n")
    with pytest.raises(BackendProtocolError, match="not a TUM trajectory"):
        read_log(garbage, TOPICS)
    with pytest.raises(BackendUnavailable, match="does not exist"):
        read_log(tmp_path / "missing.txt", TOPICS)
    with pytest.raises(BackendUnavailable, match="unknown log format"):
        read_log(tmp_path, TOPICS)


# --- CSV ------------------------------------------------------------------------------


def test_csv_theta_and_quaternion_layouts(tmp_path: Path) -> None:
    a = tmp_path / "a.csv"
    a.write_text("# exported by a lab tool\nt,x,y,theta_deg\n0.0,1,2,30\n0.5,1.5,2,45\n")
    gt = read_log(a, TOPICS).ground_truth
    np.testing.assert_array_equal(gt.t_ns, [0, 500_000_000])
    np.testing.assert_allclose(gt.poses, [[1, 2, 30], [1.5, 2, 45]])
    b = tmp_path / "b.csv"
    qz, qw = math.sin(math.radians(60)), math.cos(math.radians(60))  # 120 deg, scaled below
    b.write_text(f"qw,extra,t,x,y,qz\n{2 * qw},9,1.0,3,4,{2 * qz}\n")
    gt = read_log(b, TOPICS).ground_truth
    assert gt.poses[0] == pytest.approx([3, 4, 120])


def test_csv_errors_name_file_and_problem(tmp_path: Path) -> None:
    header = tmp_path / "h.csv"
    header.write_text("time,x,y\n0,1,2\n")
    with pytest.raises(BackendProtocolError, match="lacks the columns"):
        read_log(header, TOPICS)
    text = tmp_path / "text.csv"
    text.write_text("t,x,y,theta_deg\n0,1,2,3\n1,1,abc,4\n")
    with pytest.raises(BackendProtocolError, match="text.csv: bad CSV data in data row 1"):
        read_log(text, TOPICS)
    # An empty cell is a lost frame (motion-capture exports leave them empty): dropped, noted.
    hole = tmp_path / "hole.csv"
    hole.write_text("t,x,y,theta_deg\n0,1,2,3\n1,1,,4\n2,1,2,5\n")
    rec = read_log(hole, TOPICS)
    np.testing.assert_array_equal(rec.ground_truth.t_ns, [0, 2_000_000_000])
    assert rec.notes == ["ground truth: dropped 1 samples without a valid pose"]


# --- cleaning -------------------------------------------------------------------------


def test_clean_sorts_drops_duplicates_and_invalid_rows() -> None:
    t = np.array([0, 20, 10, 10, 30, 40], np.int64)
    poses = np.array([[0, 0, 0], [2, 0, 0], [1, 0, 0], [9, 9, 9], [np.nan, 0, 0], [4, 0, 0.0]])
    track, notes = clean_track(Track(t, poses), "gt")
    np.testing.assert_array_equal(track.t_ns, [0, 10, 20, 40])
    np.testing.assert_array_equal(track.poses[:, 0], [0, 1, 2, 4])  # first of t=10 kept
    assert len(notes) == 3
    assert "dropped 1 samples without a valid pose" in notes[0]
    assert "sorted 1 out-of-order" in notes[1]
    assert "1 of them with a different pose" in notes[2]


# --- bags -----------------------------------------------------------------------------


def _write_rosbags(path: Path, storage: str, n: int = 3000, frame: str = "world") -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """A bag written by rosbags' own writer: ground truth at 100 Hz, odometry at 10 Hz, a map."""
    from isoplan.spec.trial import OccupancyGrid
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    ts = rosio.typestore()
    rows = []
    with Writer(path, version=9, storage_plugin=plugin) as w:
        gt = w.add_connection(GT, rosio.POSE_STAMPED, typestore=ts)
        od = w.add_connection("/odom", rosio.ODOMETRY, typestore=ts)
        mp = w.add_connection("/map", rosio.OCCUPANCY_GRID, typestore=ts)
        for i in range(n):
            t = 1_700_000_000_000_000_000 + i * 10_000_000
            row = (t, 0.001 * i, math.sin(i / 100), (i * 0.7) % 360 - 180)
            rows.append(row)
            w.write(gt, t, rosio.serialize(rosio.pose_stamped(t, *row[1:], frame)))
            if i % 10 == 0:
                w.write(od, t, rosio.serialize(rosio.odometry(t, *row[1:])))
        grid = OccupancyGrid(np.eye(4, dtype=np.int8) * 100, 0.05, (0.0, 0.0, 0.0))
        w.write(mp, rows[-1][0], rosio.serialize(rosio.occupancy_grid(grid, rows[-1][0])))
    return np.asarray([r[0] for r in rows], np.int64), np.asarray(rows, dtype=np.float64)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_rosbags_written_bag_reads_back(tmp_path: Path, storage: str) -> None:
    stamps, rows = _write_rosbags(tmp_path / "bag", storage)
    rec = read_log(tmp_path / "bag", TOPICS)
    assert rec.topics == {"ground_truth": GT, "odom": "/odom", "map": "/map"}
    assert rec.ground_truth.frame_id == "world"
    np.testing.assert_array_equal(rec.ground_truth.t_ns, stamps)
    np.testing.assert_allclose(rec.ground_truth.poses[:, :2], rows[:, 1:3])
    np.testing.assert_allclose(rec.ground_truth.poses[:, 2], rows[:, 3], atol=1e-9)
    assert len(rec.odometry) == 300
    assert rec.maps[0].value.data[0, 0] == 100
    assert not any("read with rosbags" in n for n in rec.notes)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_directories_take_the_fast_path(tmp_path: Path, storage: str, monkeypatch) -> None:
    """rosbags only lists the topics: the ground truth never goes through its messages()."""
    from isoplan.backends.logs import bag

    stamps, _ = _write_rosbags(tmp_path / "bag", storage, n=500)
    slow = bag._messages

    def no_slow_ground_truth(reader, topic):
        assert topic != GT, "ground truth read message by message"
        assert storage == "sqlite3", "MCAP read message by message"
        yield from slow(reader, topic)

    monkeypatch.setattr(bag, "_messages", no_slow_ground_truth)
    rec = read_log(tmp_path / "bag", TOPICS)
    np.testing.assert_array_equal(rec.ground_truth.t_ns, stamps)
    assert len(rec.odometry) == 50 and len(rec.maps) == 1


def test_bare_mcap_and_db3_files(tmp_path: Path) -> None:
    for storage, suffix in (("mcap", ".mcap"), ("sqlite3", ".db3")):
        _write_rosbags(tmp_path / storage, storage, n=50)
        bare = next((tmp_path / storage).glob(f"*{suffix}"))
        assert len(read_log(bare, TOPICS).ground_truth) == 50


@pytest.mark.parametrize("mixed", [True, False])
def test_fast_path_equals_rosbags_on_a_zstd_mcap_from_the_mcap_package(tmp_path: Path, mixed: bool) -> None:  # fmt: skip
    """Mixed chunks (two topics) or uniform ones, two frame_id lengths, mcap's own writer."""
    from mcap.writer import CompressionType, Writer

    path = tmp_path / "third_party.mcap"
    rng = np.random.default_rng(1)
    expected, stamps = [], []
    with path.open("wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, chunk_size=4096)
        w.start(profile="ros2", library="test")
        msgdef = rosio.typestore().generate_msgdef(rosio.POSE_STAMPED, ros_version=2)[0]
        sid = w.register_schema(name=rosio.POSE_STAMPED, encoding="ros2msg", data=msgdef.encode())
        gt = w.register_channel(topic=GT, message_encoding="cdr", schema_id=sid)
        other = w.register_channel(topic="/other", message_encoding="cdr", schema_id=sid)
        for i in range(2000):
            t = 5_000_000_000 + i * 1_000_000
            x, y, th = rng.normal(size=3) * [3, 3, 90]
            frame = "mocap" if i < 1000 else "facility_frame"
            expected.append((t, x, y, th))
            stamps.append(t)
            data = rosio.serialize(rosio.pose_stamped(t, x, y, th, frame))
            w.add_message(gt, log_time=t, data=data, publish_time=t)
            if mixed:
                w.add_message(other, log_time=t, data=data, publish_time=t)
        w.finish()
    cols = read_pose_topic([path], GT)
    exp = np.asarray(expected)
    np.testing.assert_array_equal(cols.stamp_ns, stamps)
    np.testing.assert_array_equal(cols.poses[:, :2], exp[:, 1:3])
    rec = read_log(path, BagTopics(ground_truth=(GT,)))
    wrapped = (rec.ground_truth.poses[:, 2] - exp[:, 3] + 180.0) % 360.0 - 180.0
    np.testing.assert_allclose(wrapped, 0.0, atol=1e-9)
    # ... and equal, value for value, to rosbags deserialising every message.
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == GT]
        slow = [rosio.decode_pose(reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages(conns)]  # fmt: skip
    np.testing.assert_array_equal(rec.ground_truth.t_ns, [s[0] for s in slow])
    np.testing.assert_array_equal(rec.ground_truth.poses, np.asarray([s[1:] for s in slow]))


def test_db3_fast_path_equals_rosbags_with_mixed_frame_ids(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    rng = np.random.default_rng(7)
    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        gt = w.add_connection(GT, rosio.POSE_STAMPED, typestore=rosio.typestore())
        other = w.add_connection("/other", rosio.POSE_STAMPED, typestore=rosio.typestore())
        for i in range(3000):
            x, y, th = rng.normal(size=3) * [2, 2, 90]
            frame = "m" if i % 3 else "a_much_longer_frame"
            w.write(gt, 10 + i, rosio.serialize(rosio.pose_stamped(1000 + i, x, y, th, frame)))
            w.write(other, 10 + i, rosio.serialize(rosio.pose_stamped(i, -x, y, th, frame)))
    db3 = next((tmp_path / "bag").glob("*.db3"))
    fast = db3_poses.read_pose_topic([db3], GT)
    with AnyReader([tmp_path / "bag"]) as reader:
        conns = [c for c in reader.connections if c.topic == GT]
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    np.testing.assert_array_equal(fast.stamp_ns, [rosio.stamp_ns(m) for m in msgs])
    np.testing.assert_array_equal(fast.log_ns, 10 + np.arange(3000))
    expected = [rosio.decode_pose(m)[1:] for m in msgs]  # the general decoder, message by message
    np.testing.assert_array_equal(fast.poses, expected)
    _write_rosbags(tmp_path / "odom", "sqlite3", n=20)
    with pytest.raises(FastPathUnavailable, match="not cdr"):
        db3_poses.read_pose_topic(list((tmp_path / "odom").glob("*.db3")), "/odom")


def test_fast_path_refuses_other_types(tmp_path: Path) -> None:
    _, rows = _write_rosbags(tmp_path / "bag", "mcap", n=20)
    mcap = next((tmp_path / "bag").glob("*.mcap"))
    with pytest.raises(FastPathUnavailable, match="Odometry"):
        read_pose_topic([mcap], "/odom")
    # An Odometry topic works as ground truth through rosbags.
    rec = read_log(tmp_path / "bag", BagTopics(ground_truth=("/odom",)))
    np.testing.assert_allclose(rec.ground_truth.poses[:, 0], rows[::10, 1])


def test_missing_ground_truth_topic_lists_what_the_bag_has(tmp_path: Path) -> None:
    _write_rosbags(tmp_path / "bag", "mcap", n=10)
    with pytest.raises(BackendUnavailable, match=r"no ground-truth topic /nope.*/odom \(nav_msgs/msg/Odometry\)"):  # fmt: skip
        read_log(tmp_path / "bag", BagTopics(ground_truth=("/nope",)))


def test_zero_header_stamps_fall_back_to_log_time(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection(GT, rosio.POSE_STAMPED, typestore=rosio.typestore())
        for i in range(5):
            w.write(c, 1000 + i, rosio.serialize(rosio.pose_stamped(0, i, 0, 0, "f")))
    rec = read_log(tmp_path / "bag", TOPICS)
    np.testing.assert_array_equal(rec.ground_truth.t_ns, 1000 + np.arange(5))
    assert any("header stamps are all zero" in n for n in rec.notes)


# --- map_server maps ------------------------------------------------------------------


def test_map_server_trinary_pgm_with_comment_and_flip(tmp_path: Path) -> None:
    from isoplan.backends.logs.map_server import read_map_server

    # 3 x 2 image, row 0 = top: black = occupied, white = free, 205 = unknown.
    (tmp_path / "m.pgm").write_bytes(
        b"P5\n# made by hand\n3 2\n255\n" + bytes([0, 254, 205, 254, 254, 0])
    )
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\norigin: [-1.0, 2.0, 1.5707963267948966]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")  # fmt: skip
    grid = read_map_server(tmp_path / "m.yaml")
    np.testing.assert_array_equal(grid.data, [[0, 0, 100], [100, 0, -1]])  # bottom row first
    assert grid.resolution == 0.05
    assert grid.origin == pytest.approx((-1.0, 2.0, 90.0))


def test_map_server_negate_scale_and_ascii_pgm(tmp_path: Path) -> None:
    from isoplan.backends.logs.map_server import read_map_server

    (tmp_path / "a.pgm").write_text("P2\n2 1\n255\n255 128\n")
    (tmp_path / "a.yaml").write_text("image: a.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 1\nmode: scale\n")  # fmt: skip
    grid = read_map_server(tmp_path / "a.yaml")
    # negate: p = v / 255 -> 1.0 occupied; 128/255 = 0.502 scaled between the thresholds.
    assert grid.data[0, 0] == 100
    assert grid.data[0, 1] == round(1 + 98 * (128 / 255 - 0.196) / (0.65 - 0.196))


def test_map_server_errors(tmp_path: Path) -> None:
    from isoplan.backends.logs.map_server import read_map_server

    (tmp_path / "bad.yaml").write_text("image: x.pgm\n")
    with pytest.raises(BackendProtocolError, match="not a map_server YAML"):
        read_map_server(tmp_path / "bad.yaml")
    (tmp_path / "x.pgm").write_bytes(b"P6\n1 1\n255\n\x00\x00\x00")
    (tmp_path / "c.yaml").write_text("image: x.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n")
    with pytest.raises(BackendProtocolError, match="not a PGM image"):
        read_map_server(tmp_path / "c.yaml")


def test_map_server_reads_what_the_drake_backend_exports(tmp_path: Path) -> None:
    from isoplan.backends.logs.map_server import read_map_server, write_map_server
    from isoplan.spec.trial import OccupancyGrid

    data = np.array([[0, 100, -1, 0], [100, 100, 0, -1]], np.int8)
    yaml_path, _ = write_map_server(OccupancyGrid(data, 0.05, (1.0, -2.0, 0.0)), str(tmp_path / "map"))  # fmt: skip
    grid = read_map_server(Path(yaml_path))
    np.testing.assert_array_equal(grid.data, data)
    assert grid.origin == pytest.approx((1.0, -2.0, 0.0))


def test_undecodable_messages_name_topic_and_time(tmp_path: Path) -> None:
    from mcap.writer import Writer

    def bag(name: str, marker: bytes) -> Path:
        path = tmp_path / name
        with path.open("wb") as f:
            w = Writer(f)
            w.start(profile="ros2", library="test")
            ids = {}
            for typename in (rosio.POSE_STAMPED, rosio.STRING):
                msgdef = rosio.typestore().generate_msgdef(typename, ros_version=2)[0]
                ids[typename] = w.register_schema(name=typename, encoding="ros2msg", data=msgdef.encode())  # fmt: skip
            gt = w.register_channel(topic=GT, message_encoding="cdr", schema_id=ids[rosio.POSE_STAMPED])  # fmt: skip
            tr = w.register_channel(topic="/isoplan/trial", message_encoding="cdr", schema_id=ids[rosio.STRING])  # fmt: skip
            for i in range(3):
                w.add_message(gt, log_time=i, publish_time=i, data=rosio.serialize(rosio.pose_stamped(i, 0.0, 0.0, 0.0, "f")))  # fmt: skip
            w.add_message(tr, log_time=7, publish_time=7, data=marker)
            w.finish()
        return path

    with pytest.raises(BackendProtocolError, match=r"/isoplan/trial at 7 ns: not JSON"):
        read_log(bag("text.mcap", rosio.serialize(rosio.string_msg("start trial 1"))), TOPICS)
    with pytest.raises(
        BackendProtocolError, match=r"/isoplan/trial at 7 ns: cannot decode 3 bytes"
    ):
        read_log(bag("garbage.mcap", b"\x00\x01\x00"), TOPICS)


def test_missing_shared_data_skips_locally_and_fails_in_ci(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="shared/data"):
        shared_data("no-such-recording.txt")
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="CI must provide it"):
        shared_data("no-such-recording.txt")


def test_csv_column_map_of_a_motion_capture_export(tmp_path: Path) -> None:
    """An OptiTrack-Motive-like export: preamble lines, repeated header names (so columns
    by index), millimetres, quaternion columns before the position, empty cells for lost
    frames; and a header-less file with times in milliseconds and the heading in radians."""
    from isoplan.spec.pose_source import CsvColumns

    export = tmp_path / "take.csv"
    qz, qw = math.sin(math.radians(15)), math.cos(math.radians(15))  # 30 deg
    export.write_text(
        "Format Version,1.23,Take Name,take 1\n"
        "\n"
        ",,Rotation,Rotation,Rotation,Rotation,Position,Position,Position\n"
        "Frame,Time (Seconds),X,Y,Z,W,X,Y,Z\n"
        f"0,0.000,0,0,{qz},{qw},1000.0,2000.0,50\n"
        "1,0.010,,,,,,,\n"
        f"2,0.020,0,0,{qz},{qw},1001.5,2000.5,50\n"
    )
    cmap = CsvColumns(t="time (seconds)", x=6, y=7, qx=2, qy=3, qz=4, qw=5, length_unit="mm", skip_rows=3)  # fmt: skip
    rec = read_log(export, BagTopics(ground_truth=(), csv=cmap))
    np.testing.assert_array_equal(rec.ground_truth.t_ns, [0, 20_000_000])
    np.testing.assert_allclose(rec.ground_truth.poses, [[1.0, 2.0, 30.0], [1.0015, 2.0005, 30.0]])  # fmt: skip
    assert rec.notes == ["ground truth: dropped 1 samples without a valid pose"]
    bare = tmp_path / "bare.csv"
    bare.write_text("1500;0.5;0.25;1.5707963267948966\n1510;0.6;0.25;3.141592653589793\n")
    cmap = CsvColumns(t=0, x=1, y=2, theta=3, time_unit="ms", angle_unit="rad", delimiter=";", header=False)  # fmt: skip
    gt = read_log(bare, BagTopics(ground_truth=(), csv=cmap)).ground_truth
    np.testing.assert_array_equal(gt.t_ns, [1_500_000_000, 1_510_000_000])
    np.testing.assert_allclose(gt.poses, [[0.5, 0.25, 90.0], [0.6, 0.25, 180.0]])
    with pytest.raises(BackendProtocolError, match=r"take.csv:4: no column 'stamp' in the header \(frame, time \(seconds\), x, y"):  # fmt: skip
        read_log(export, BagTopics(ground_truth=(), csv=CsvColumns(t="stamp", x=6, y=7, theta=2, skip_rows=3)))  # fmt: skip
    with pytest.raises(ValueError, match="theta column or the qz and qw"):
        CsvColumns(t=0, x=1, y=2)


def test_csv_of_a_y_up_motion_capture_system() -> None:
    """Motive's default frame is Y-up: the floor is (x, -z), the heading a turn about +y."""
    import tempfile

    from isoplan.spec.pose_source import CsvColumns
    from scipy.spatial.transform import Rotation

    path = Path(tempfile.mkdtemp()) / "yup.csv"
    q = Rotation.from_euler("y", 30.0, degrees=True).as_quat()  # x, y, z, w in the Y-up frame
    path.write_text(f"t,qx,qy,qz,qw,x,y,z\n0.0,{q[0]},{q[1]},{q[2]},{q[3]},1000,50,-2000\n")
    cmap = CsvColumns(t="t", x="x", y="z", qx="qx", qy="qy", qz="qz", qw="qw", length_unit="mm", up_axis="y")  # fmt: skip
    gt = read_log(path, BagTopics(ground_truth=(), csv=cmap)).ground_truth
    to_zup = Rotation.from_euler("x", 90.0, degrees=True)  # Y-up axes -> Z-up axes
    yaw = (to_zup * Rotation.from_quat(q) * to_zup.inv()).as_euler("ZYX", degrees=True)[0]
    assert gt.poses[0] == pytest.approx([1.0, 2.0, yaw], abs=1e-9)
    assert yaw == pytest.approx(30.0)
