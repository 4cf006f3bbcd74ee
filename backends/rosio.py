"""ROS 2 message helpers on rosbags' typestore (ROS 2 Jazzy), shared by every backend.

Builds and decodes the standard messages isoplan exchanges with robots and writes into run
bags (docs/architecture.md, "Run bag"): ``geometry_msgs/msg/PoseStamped``,
``nav_msgs/msg/Odometry``, ``nav_msgs/msg/OccupancyGrid`` and ``std_msgs/msg/String``.
Poses are planar ``(x_m, y_m, theta_deg)`` as in :mod:`isoplan.spec.trial`; times are
integer nanoseconds (``header.stamp``). rosbags is imported on first use only, so importing
this module is cheap.

Example::

    from isoplan.backends import rosio
    raw = rosio.serialize(rosio.pose_stamped(1_500_000_000, 1.0, 2.0, 90.0, "facility"))
    t_ns, x, y, theta_deg = rosio.decode_pose(rosio.deserialize(raw, rosio.POSE_STAMPED))
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from isoplan.spec.errors import BackendProtocolError
from isoplan.spec.trial import OccupancyGrid, Pose2

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
STRING = "std_msgs/msg/String"
TWIST = "geometry_msgs/msg/Twist"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"

__all__ = [
    "CONDITION_TOPICS",
    "ODOMETRY",
    "OCCUPANCY_GRID",
    "POSE_STAMPED",
    "STRING",
    "TF_MESSAGE",
    "TWIST",
    "ConditionTopic",
    "decode_grid",
    "decode_odometry",
    "decode_pose",
    "decode_string",
    "deserialize",
    "occupancy_grid",
    "odometry",
    "odometry_cdr",
    "pose_stamped",
    "pose_stamped_cdr",
    "pose_stamped_records",
    "quaternion_from_yaw",
    "serialize",
    "stamp_ns",
    "string_msg",
    "tf_message",
    "twist",
    "typestore",
    "yaw_from_quaternion",
]


@functools.cache
def typestore() -> Any:
    """The ROS 2 Jazzy typestore of rosbags (built once per process)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _type(name: str) -> Any:
    return typestore().types[name]


# --- angles ---------------------------------------------------------------------------


def quaternion_from_yaw(theta_deg: float) -> tuple[float, float, float, float]:
    """Unit quaternion ``(qx, qy, qz, qw)`` of a rotation by ``theta_deg`` about +z."""
    half = math.radians(theta_deg) / 2.0
    return 0.0, 0.0, math.sin(half), math.cos(half)


def yaw_from_quaternion(qx: Any, qy: Any, qz: Any, qw: Any) -> Any:
    """Heading in degrees (-180, 180] of a quaternion projected onto the floor plane.

    The yaw of the z-y-x (yaw-pitch-roll) decomposition, i.e. the direction of the rotated
    x axis in the x-y plane. Works on scalars and numpy arrays; a non-normalised quaternion
    gives the same yaw as its normalised form (the formula is scale invariant).
    """
    num = 2.0 * (np.multiply(qw, qz) + np.multiply(qx, qy))
    den = np.square(qw) + np.square(qx) - np.square(qy) - np.square(qz)
    yaw = np.degrees(np.arctan2(num, den))
    return float(yaw) if np.ndim(yaw) == 0 else yaw


# --- time -----------------------------------------------------------------------------


def _stamp(t_ns: int) -> Any:
    t_ns = int(t_ns)
    if t_ns < 0:
        raise ValueError(f"ROS time stamps cannot be negative: {t_ns} ns")
    return _type("builtin_interfaces/msg/Time")(
        sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000
    )


def _header(t_ns: int, frame_id: str) -> Any:
    return _type("std_msgs/msg/Header")(stamp=_stamp(t_ns), frame_id=frame_id)


def stamp_ns(msg: Any) -> int:
    """``header.stamp`` of a stamped message in integer nanoseconds."""
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


# --- builders -------------------------------------------------------------------------


def _pose(x: float, y: float, theta_deg: float) -> Any:
    qx, qy, qz, qw = quaternion_from_yaw(theta_deg)
    return _type("geometry_msgs/msg/Pose")(
        position=_type("geometry_msgs/msg/Point")(x=float(x), y=float(y), z=0.0),
        orientation=_type("geometry_msgs/msg/Quaternion")(x=qx, y=qy, z=qz, w=qw),
    )


def pose_stamped(t_ns: int, x: float, y: float, theta_deg: float, frame_id: str) -> Any:
    """A ``geometry_msgs/msg/PoseStamped`` of the planar pose at ``t_ns``."""
    return _type(POSE_STAMPED)(header=_header(t_ns, frame_id), pose=_pose(x, y, theta_deg))


def odometry(
    t_ns: int,
    x: float,
    y: float,
    theta_deg: float,
    frame_id: str = "odom",
    child_frame_id: str = "base_link",
    vx: float = 0.0,
    vy: float = 0.0,
    wz_deg: float = 0.0,
) -> Any:
    """A ``nav_msgs/msg/Odometry``: planar pose in ``frame_id``, twist in ``child_frame_id``.

    ``vx``, ``vy`` in m/s and ``wz_deg`` in deg/s; covariances are zero (unknown).
    """
    vec = _type("geometry_msgs/msg/Vector3")
    twist = _type("geometry_msgs/msg/Twist")(
        linear=vec(x=float(vx), y=float(vy), z=0.0),
        angular=vec(x=0.0, y=0.0, z=math.radians(wz_deg)),
    )
    return _type(ODOMETRY)(
        header=_header(t_ns, frame_id),
        child_frame_id=child_frame_id,
        pose=_type("geometry_msgs/msg/PoseWithCovariance")(
            pose=_pose(x, y, theta_deg), covariance=np.zeros(36)
        ),
        twist=_type("geometry_msgs/msg/TwistWithCovariance")(twist=twist, covariance=np.zeros(36)),
    )


def occupancy_grid(grid: OccupancyGrid, t_ns: int, frame_id: str = "map") -> Any:
    """A ``nav_msgs/msg/OccupancyGrid`` of ``grid`` (same row order: row 0 at the origin)."""
    data = np.asarray(grid.data)
    if data.ndim != 2:
        raise ValueError(f"occupancy grid data must be 2-D (rows, cols), got shape {data.shape}")
    rows, cols = data.shape
    info = _type("nav_msgs/msg/MapMetaData")(
        map_load_time=_stamp(t_ns),
        resolution=float(grid.resolution),
        width=cols,
        height=rows,
        origin=_pose(*grid.origin),
    )
    flat = np.ascontiguousarray(data, dtype=np.int8).reshape(-1)
    return _type(OCCUPANCY_GRID)(header=_header(t_ns, frame_id), info=info, data=flat)


def string_msg(text: str) -> Any:
    """A ``std_msgs/msg/String``."""
    return _type(STRING)(data=text)


def tf_message(t_ns: int, edges: list[tuple[str, str, float, float, float]]) -> Any:
    """A ``tf2_msgs/msg/TFMessage`` of planar transforms ``(parent, child, x, y, theta_deg)``."""
    vec, q = _type("geometry_msgs/msg/Vector3"), _type("geometry_msgs/msg/Quaternion")
    return _type(TF_MESSAGE)(
        transforms=[
            _type("geometry_msgs/msg/TransformStamped")(
                header=_header(t_ns, parent),
                child_frame_id=child,
                transform=_type("geometry_msgs/msg/Transform")(
                    translation=vec(x=float(x), y=float(y), z=0.0),
                    rotation=q(*quaternion_from_yaw(theta)),
                ),
            )
            for parent, child, x, y, theta in edges
        ]
    )


def twist(vx: float = 0.0, wz_deg: float = 0.0) -> Any:
    """A ``geometry_msgs/msg/Twist`` (planar: forward m/s, yaw rate deg/s); zero = stop."""
    vec = _type("geometry_msgs/msg/Vector3")
    return _type(TWIST)(
        linear=vec(x=float(vx), y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=math.radians(wz_deg))
    )


# --- wire format ----------------------------------------------------------------------


def serialize(msg: Any) -> bytes:
    """CDR bytes (little endian, with the 4-byte encapsulation header) of a message."""
    return bytes(typestore().serialize_cdr(msg, msg.__msgtype__))


def deserialize(data: bytes | memoryview, msgtype: str) -> Any:
    """Decode CDR bytes of ``msgtype``; raises ``BackendProtocolError`` when they do not parse."""
    try:
        return typestore().deserialize_cdr(bytes(data), msgtype)
    except Exception as exc:  # rosbags raises assorted errors on malformed CDR
        raise BackendProtocolError(f"cannot decode {len(data)} bytes as {msgtype}: {exc}") from exc


# --- decoders -------------------------------------------------------------------------


def _planar(pose: Any) -> tuple[float, float, float]:
    q = pose.orientation
    if q.x == q.y == q.z == q.w == 0.0:
        raise BackendProtocolError("pose has an all-zero quaternion (no orientation)")
    return float(pose.position.x), float(pose.position.y), yaw_from_quaternion(q.x, q.y, q.z, q.w)


def decode_pose(msg: Any) -> tuple[int, float, float, float]:
    """``(t_ns, x, y, theta_deg)`` of a ``PoseStamped`` (header stamp, planar projection)."""
    return (stamp_ns(msg), *_planar(msg.pose))


def decode_odometry(msg: Any) -> tuple[int, float, float, float]:
    """``(t_ns, x, y, theta_deg)`` of an ``Odometry`` message's pose."""
    return (stamp_ns(msg), *_planar(msg.pose.pose))


def decode_grid(msg: Any) -> OccupancyGrid:
    """The :class:`OccupancyGrid` of a ``nav_msgs/msg/OccupancyGrid`` message."""
    info = msg.info
    data = np.asarray(msg.data, dtype=np.int8)
    if data.size != int(info.width) * int(info.height):
        raise BackendProtocolError(
            f"occupancy grid has {data.size} cells, header says {info.width} x {info.height}"
        )
    origin: Pose2 = _planar(info.origin)
    return OccupancyGrid(
        data=data.reshape(int(info.height), int(info.width)).copy(),
        resolution=_shortest_float32(info.resolution),
        origin=origin,
    )


def _shortest_float32(value: float) -> float:
    """``MapMetaData.resolution`` is float32: 0.05 arrives as 0.0500000007. Take the shortest
    decimal that rounds to the same float32 (0.05), i.e. the value the writer most likely
    meant, so that a map round-trips through a bag unchanged."""
    return float(str(np.float32(value)))


def decode_string(msg: Any) -> str:
    """The text of a ``std_msgs/msg/String``."""
    return str(msg.data)


# --- test conditions (ISO 18646-2 clause 4) -------------------------------------------


@dataclass(frozen=True)
class ConditionTopic:
    """A lab-profile condition topic: its ROS type and the ``TrialRecord.conditions`` key.

    ``RelativeHumidity`` and ``BatteryState`` carry fractions 0..1; isoplan records percent.
    """

    profile_key: str
    """Attribute of ``LabProfile.topics``."""
    msgtype: str
    condition: str
    field: str
    scale: float

    def value(self, msg: Any) -> float:
        """The condition in isoplan's unit (degC, %, lx, %)."""
        return float(getattr(msg, self.field)) * self.scale

    def message(self, value: float, t_ns: int, frame_id: str = "lab") -> Any:
        """A message carrying ``value`` (in isoplan's unit) at ``t_ns``; unknown fields NaN."""
        header = _header(t_ns, frame_id)
        raw = value / self.scale
        if self.msgtype != "sensor_msgs/msg/BatteryState":
            return _type(self.msgtype)(header=header, variance=0.0, **{self.field: raw})
        nan = math.nan
        return _type(self.msgtype)(
            header=header, voltage=nan, temperature=nan, current=nan, charge=nan, capacity=nan,
            design_capacity=nan, percentage=raw, power_supply_status=0, power_supply_health=0,
            power_supply_technology=0, present=True, cell_voltage=np.zeros(0, np.float32),
            cell_temperature=np.zeros(0, np.float32), location="", serial_number="",
        )  # fmt: skip


CONDITION_TOPICS: tuple[ConditionTopic, ...] = (
    ConditionTopic(
        "temperature", "sensor_msgs/msg/Temperature", "temperature_degC", "temperature", 1.0
    ),  # fmt: skip
    ConditionTopic(
        "humidity", "sensor_msgs/msg/RelativeHumidity", "humidity_pct", "relative_humidity", 100.0
    ),  # fmt: skip
    ConditionTopic(
        "illuminance", "sensor_msgs/msg/Illuminance", "illuminance_lx", "illuminance", 1.0
    ),  # fmt: skip
    ConditionTopic("battery", "sensor_msgs/msg/BatteryState", "battery_pct", "percentage", 100.0),
)
"""The sensor_msgs topics of clause-4 conditions (shared by the zenoh and replay backends)."""


# --- vectorised CDR of fixed-size messages (run bags, benchmarks) ---------------------

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR little endian


def _cdr_string(text: str, offset: int) -> tuple[bytes, int]:
    """A CDR string (uint32 length with NUL, bytes, NUL) at body ``offset`` (4-aligned)."""
    raw = text.encode() + b"\x00"
    return len(raw).to_bytes(4, "little") + raw, offset + 4 + len(raw)


def _pad(offset: int, align: int) -> bytes:
    return b"\x00" * (-offset % align)


def _fixed_records(stamps: np.ndarray, middle: bytes, values: np.ndarray) -> np.ndarray:
    """(n, size) uint8 CDR messages of layout ``stamp.sec, stamp.nanosec, middle, float64
    values``, the encapsulation header first."""
    n, k = values.shape
    dtype = np.dtype([("sec", "<i4"), ("nsec", "<u4"), ("mid", f"V{len(middle)}"), ("val", "<f8", (k,))])  # fmt: skip
    arr = np.zeros(n, dtype=dtype)
    arr["sec"] = stamps // 1_000_000_000
    arr["nsec"] = stamps % 1_000_000_000
    arr["mid"] = np.frombuffer(middle, dtype=f"V{len(middle)}")[0]
    arr["val"] = values
    header = np.broadcast_to(np.frombuffer(_ENCAPSULATION, np.uint8), (n, len(_ENCAPSULATION)))
    return np.hstack([header, arr.view(np.uint8).reshape(n, dtype.itemsize)])


def _pose_values(rows: np.ndarray) -> np.ndarray:
    half = np.radians(rows[:, 3]) / 2.0
    zeros = np.zeros(len(rows))
    return np.column_stack([rows[:, 1], rows[:, 2], zeros, zeros, zeros, np.sin(half), np.cos(half)])  # fmt: skip


def pose_stamped_records(stamps: np.ndarray, rows: np.ndarray, frame_id: str = "facility") -> np.ndarray:  # fmt: skip
    """(n, size) uint8: ``geometry_msgs/msg/PoseStamped`` CDR of rows ``t, x, y, theta_deg``
    stamped ``stamps`` (int64 ns); vectorised, byte-identical to ``serialize(pose_stamped(...))``."""
    frame, end = _cdr_string(frame_id, 8)
    middle = frame + _pad(end, 8)
    return _fixed_records(stamps, middle, _pose_values(rows))


def pose_stamped_cdr(stamps: np.ndarray, rows: np.ndarray, frame_id: str = "facility") -> list[bytes]:  # fmt: skip
    """:func:`pose_stamped_records` as one ``bytes`` message per row."""
    return [r.tobytes() for r in pose_stamped_records(stamps, rows, frame_id)]


def odometry_cdr(stamps: np.ndarray, rows: np.ndarray, frame_id: str = "odom", child: str = "base_link") -> list[bytes]:  # fmt: skip
    """``nav_msgs/msg/Odometry`` CDR per row (zero twist and covariances), like ``odometry``."""
    frame, end = _cdr_string(frame_id, 8)
    middle = frame + _pad(end, 4)
    end += len(_pad(end, 4))
    child_b, end = _cdr_string(child, end)
    middle += child_b + _pad(end, 8)
    pose = _pose_values(rows)
    values = np.hstack([pose, np.zeros((len(rows), 36 + 6 + 36))])
    return [r.tobytes() for r in _fixed_records(stamps, middle, values)]
