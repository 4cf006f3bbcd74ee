"""Key conventions, the rmw_zenoh attachment, link settings and frames of the zenoh backend."""

from __future__ import annotations

import pytest
from isoplan.backends.zenoh.frames import Planar
from isoplan.backends.zenoh.keys import (
    HUMBLE_HASH,
    KeyScheme,
    dds_type_name,
    decode_attachment,
    encode_attachment,
)
from isoplan.backends.zenoh.link import LinkSettings
from isoplan.spec.errors import BackendProtocolError, PlanError, UsageError
from isoplan.spec.lab_profile import LabProfile, load_lab_profile

POSE = "geometry_msgs/msg/PoseStamped"


def test_ros2dds_keys_strip_the_slash_and_prefix_the_namespace() -> None:
    assert KeyScheme("ros2dds").publish_key("/goal_pose", POSE) == "goal_pose"
    keys = KeyScheme("ros2dds", namespace="/bot1/")
    assert keys.subscribe_key("/vrpn_mocap/robot/pose", POSE) == "bot1/vrpn_mocap/robot/pose"
    assert keys.isoplan_key("isoplan/trial") == "bot1/isoplan/trial"


def test_rmw_zenoh_keys_carry_domain_type_and_hash() -> None:
    keys = KeyScheme("rmw_zenoh", domain_id=3)
    key = keys.publish_key("/goal_pose", POSE)
    domain, topic, type_, hash_ = key.split("/")
    assert (domain, topic, type_) == ("3", "goal_pose", "geometry_msgs::msg::dds_::PoseStamped_")
    assert hash_.startswith("RIHS01_") and len(hash_) == 7 + 64
    assert keys.subscribe_key("goal_pose", POSE).endswith("PoseStamped_/*")
    humble = KeyScheme("rmw_zenoh", ros_distro="humble")
    assert humble.publish_key("odom", "nav_msgs/msg/Odometry").endswith("/" + HUMBLE_HASH)


def test_dds_type_name_rejects_garbage() -> None:
    assert dds_type_name("nav_msgs/msg/Odometry") == "nav_msgs::msg::dds_::Odometry_"
    with pytest.raises(ValueError):
        dds_type_name("Odometry")


def test_attachment_is_33_bytes_and_round_trips() -> None:
    gid = bytes(range(16))
    raw = encode_attachment(42, 1_700_000_000_123_456_789, gid)
    assert len(raw) == 33 and raw[16] == 16
    assert decode_attachment(raw, key="k") == (42, 1_700_000_000_123_456_789, gid)
    with pytest.raises(BackendProtocolError, match="key k/x"):
        decode_attachment(raw[:-1], key="k/x")


def test_link_settings_pass_tls_and_auth_through() -> None:
    link = LinkSettings.from_settings(
        {
            "connect": "tls/robot.lab:7447,tcp/127.0.0.1:7447",
            "mode": "peer",
            "tls.root_ca_certificate": "/etc/lab/ca.pem",
            "user": "isoplan",
            "password": "secret",
        }
    )
    assert link.connect == ("tls/robot.lab:7447", "tcp/127.0.0.1:7447")
    cfg = link.config()
    assert '"/etc/lab/ca.pem"' in cfg.get_json("transport/link/tls/root_ca_certificate")
    assert cfg.get_json("transport/auth/usrpwd/user") == '"isoplan"'
    assert cfg.get_json("scouting/multicast/enabled") == "false"
    assert cfg.get_json("mode") == '"peer"'


@pytest.mark.parametrize(
    "settings, message",
    [
        ({"connect": "127.0.0.1:7447"}, "tcp/HOST:PORT"),
        ({"mode": "broker"}, "--mode"),
        ({"user": "u"}, "both a user and a password"),
        ({"tls": {"ca": "x"}}, "unknown TLS"),
    ],
)
def test_link_settings_reject_bad_input(settings: dict, message: str) -> None:
    with pytest.raises(UsageError, match=message):
        LinkSettings.from_settings(settings)


def test_lab_profile_file(tmp_path) -> None:
    path = tmp_path / "lab.yaml"
    path.write_text("zenoh:\n  namespace: bot\n  topics: {ground_truth: vrpn_mocap/rb1/pose}\n")
    profile = load_lab_profile(str(path))
    assert profile.namespace == "bot" and profile.topics.ground_truth == "vrpn_mocap/rb1/pose"
    path.write_text("topics: {gt: x}\n")
    with pytest.raises(PlanError, match="topics.gt"):
        load_lab_profile(str(path))
    assert LabProfile().topics.goal == "goal_pose"


def test_planar_transform_inverse() -> None:
    X = Planar(1.0, 2.0, 90.0)
    p = X.apply((1.0, 0.0, 10.0))
    assert p == pytest.approx((1.0, 3.0, 100.0))
    assert X.inverse().apply(p) == pytest.approx((1.0, 0.0, 10.0))
