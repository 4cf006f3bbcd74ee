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


PUBLISHED_HASHES = {
    # rmw_zenoh's docs/design.md (key expressions of demo_nodes_cpp)
    "std_msgs/msg/String": "df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    # published by other rmw_zenoh clients' key tests (Jazzy)
    POSE: "10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    "action_msgs/msg/GoalStatusArray": "6c1684b00f177d37438febe6e709fc4e2b0d4248dca4854946f9ed8b30cda83e",
    "action_msgs/srv/CancelGoal": "573d8b0a534451d7bc2ac8c5ffde8ac14b8593b7001175d0cd6516dcbeb8689a",
}  # fmt: skip
PUBLISHED_ELSEWHERE = {
    # rmw_zenoh's docs/design.md: the add_two_ints service
    "example_interfaces/srv/AddTwoInts": "e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a",
    # example_interfaces/action/Fibonacci on Jazzy, as other rmw_zenoh clients' tests list them
    "example_interfaces/action/Fibonacci_SendGoal": "d1a57fb2a4afe8c21e34fb10db206f16ce6729b28531141472df92277c55b557",
    "example_interfaces/action/Fibonacci_GetResult": "1b0de0d5d29dc955d92f546706568428632771db13ec84c15ec1c1a59f424a57",
    "example_interfaces/action/Fibonacci_FeedbackMessage": "c1de71afd52e49a89c53d8262366884185bc0a02f78ce051c4e46b0a7fe59bb2",
}  # fmt: skip


@pytest.mark.parametrize(("msgtype", "published"), sorted(PUBLISHED_HASHES.items()))
def test_type_hashes_are_the_published_ones(msgtype: str, published: str) -> None:
    """isoplan's rmw_zenoh hashes (messages and services) against published values."""
    from isoplan.backends.zenoh.keys import type_hash

    assert type_hash(msgtype, "jazzy") == f"RIHS01_{published}"


def test_navigators_service_hashes_match_a_second_implementation() -> None:
    """No published NavigateToPose hashes: a second RIHS01 implementation
    (tests/nav2_twin_types.py, checked here on the published service and action hashes)
    gives the navigators' service and topic hashes isoplan and sim-robot advertise."""
    import nav2_twin_types as twin
    from isoplan.backends.zenoh.keys import type_hash

    store = twin.typestore("jazzy")
    for msgtype, published in {**PUBLISHED_HASHES, **PUBLISHED_ELSEWHERE}.items():
        assert twin.rihs01(store, msgtype) == f"RIHS01_{published}", msgtype
    for part in ("SendGoal", "GetResult", "FeedbackMessage"):
        msgtype = f"nav2_msgs/action/NavigateToPose_{part}"
        assert type_hash(msgtype, "jazzy") == twin.rihs01(store, msgtype), msgtype
    assert type_hash("nav2_msgs/action/NavigateToPose_SendGoal", "humble") == HUMBLE_HASH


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
