"""Round trips of the shared ROS 2 message helpers (backends/rosio.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from isoplan.backends import rosio
from isoplan.spec.errors import BackendProtocolError
from isoplan.spec.trial import OccupancyGrid


def _roundtrip(msg, msgtype):
    return rosio.deserialize(rosio.serialize(msg), msgtype)


@pytest.mark.parametrize("theta", [0.0, 45.0, 90.0, 179.0, -179.0, -90.0])
def test_pose_stamped_round_trip(theta: float) -> None:
    t_ns = 1_700_000_000_123_456_789
    msg = _roundtrip(rosio.pose_stamped(t_ns, 1.25, -2.5, theta, "facility"), rosio.POSE_STAMPED)
    assert msg.header.frame_id == "facility"
    t, x, y, yaw = rosio.decode_pose(msg)
    assert (t, x, y) == (t_ns, 1.25, -2.5)
    assert yaw == pytest.approx(theta, abs=1e-9)


def test_odometry_round_trip_with_twist() -> None:
    msg = _roundtrip(
        rosio.odometry(42, 3.0, 4.0, -30.0, vx=0.5, wz_deg=10.0, child_frame_id="base"),
        rosio.ODOMETRY,
    )
    t, x, y, yaw = rosio.decode_odometry(msg)
    assert (t, x, y) == (42, 3.0, 4.0)
    assert yaw == pytest.approx(-30.0)
    assert msg.child_frame_id == "base"
    assert msg.twist.twist.linear.x == 0.5
    assert msg.twist.twist.angular.z == pytest.approx(math.radians(10.0))


def test_occupancy_grid_round_trip_keeps_row_order() -> None:
    data = np.array([[0, 100, -1, 0], [0, 0, 50, 100], [-1, -1, -1, 0]], dtype=np.int8)
    grid = OccupancyGrid(data=data, resolution=0.05, origin=(-1.0, 2.0, 0.0))
    msg = _roundtrip(rosio.occupancy_grid(grid, 7, "map"), rosio.OCCUPANCY_GRID)
    assert (msg.info.width, msg.info.height) == (4, 3)
    back = rosio.decode_grid(msg)
    np.testing.assert_array_equal(back.data, data)
    assert back.resolution == 0.05  # float32 on the wire, restored to the decimal meant
    assert back.origin == pytest.approx((-1.0, 2.0, 0.0))


def test_string_round_trip() -> None:
    text = '{"event": "start", "trial_id": "pose-A-1"}'
    assert rosio.decode_string(_roundtrip(rosio.string_msg(text), rosio.STRING)) == text


def test_yaw_is_scale_invariant_and_vectorised() -> None:
    qx, qy, qz, qw = rosio.quaternion_from_yaw(120.0)
    assert rosio.yaw_from_quaternion(qx, qy, 3 * qz, 3 * qw) == pytest.approx(120.0)
    q = np.array([rosio.quaternion_from_yaw(a) for a in (-90.0, 0.0, 30.0)]).T * 0.7
    np.testing.assert_allclose(rosio.yaw_from_quaternion(*q), [-90.0, 0.0, 30.0], atol=1e-12)


def test_yaw_projects_a_tilted_orientation_onto_the_floor() -> None:
    # 30 deg yaw followed by a 20 deg pitch: the heading on the floor stays 30 deg.
    cy, sy = math.cos(math.radians(15)), math.sin(math.radians(15))
    cp, sp = math.cos(math.radians(10)), math.sin(math.radians(10))
    qw, qx, qy, qz = cy * cp, -sy * sp, cy * sp, sy * cp  # q_yaw * q_pitch
    assert rosio.yaw_from_quaternion(qx, qy, qz, qw) == pytest.approx(30.0)


def test_malformed_bytes_and_zero_quaternion_are_protocol_errors() -> None:
    with pytest.raises(BackendProtocolError, match="PoseStamped"):
        rosio.deserialize(b"abc", rosio.POSE_STAMPED)
    msg = rosio.pose_stamped(0, 0.0, 0.0, 0.0, "f")
    msg.pose.orientation.w = 0.0
    with pytest.raises(BackendProtocolError, match="all-zero quaternion"):
        rosio.decode_pose(msg)


def test_negative_stamp_is_rejected() -> None:
    with pytest.raises(ValueError, match="negative"):
        rosio.pose_stamped(-1, 0.0, 0.0, 0.0, "f")


@pytest.mark.parametrize("sensor", rosio.CONDITION_TOPICS, ids=lambda c: c.condition)
def test_condition_messages_round_trip_in_isoplan_units(sensor: rosio.ConditionTopic) -> None:
    msg = _roundtrip(sensor.message(42.5, 3_000_000_000), sensor.msgtype)
    assert rosio.stamp_ns(msg) == 3_000_000_000
    # BatteryState.percentage is float32 on the wire.
    assert sensor.value(msg) == pytest.approx(42.5, rel=1e-6)
