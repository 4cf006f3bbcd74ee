"""Nav2's navigation actions over Zenoh on 127.0.0.1: the backend's action client against
``isoplan sim-robot``'s navigators (the tests' kinematic robot), in both key conventions and
for Humble (Empty result) and Jazzy (error_code, error_msg) result types."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest
from fakes import serving
from isoplan.backends.zenoh.action import (
    ERROR_GOAL_OCCUPIED,
    ERROR_UNKNOWN,
    NAVIGATE_TO_POSE,
    Codec,
    typestore,
)
from isoplan.backends.zenoh.keys import KeyScheme
from isoplan.backends.zenoh.link import LinkSettings
from isoplan.backends.zenoh.nav_server import Misbehaviour
from isoplan.backends.zenoh.simrobot import SimRobotServer, SimSettings
from isoplan.spec.errors import TrialAborted
from isoplan.spec.lab_profile import LabProfile, Timeouts, Topics
from isoplan.spec.trial import Solid
from test_zenoh_backend import assert_attained, backend, path_trial
from test_zenoh_emulator import factory, pose_trial

pytestmark = pytest.mark.zenoh
SPEED = 6.0


def serve(endpoint: str, prof: LabProfile, **misbehave: object) -> SimRobotServer:
    settings = SimSettings(speed_factor=SPEED, misbehave=Misbehaviour(**misbehave))
    link = LinkSettings(connect=(endpoint,), mode="peer")
    return SimRobotServer(link, prof, factory=factory, settings=settings).start()


def _wait_for(condition, seconds: float = 10.0) -> None:
    """A put (the zero Twist) is delivered asynchronously: wait for its effect."""
    end = time.monotonic() + seconds
    while not condition() and time.monotonic() < end:
        time.sleep(0.01)


def profile(convention: str, distro: str = "jazzy", **kw: object) -> LabProfile:
    return LabProfile(
        convention=convention,
        ros_distro=distro,
        timeouts=Timeouts(reconnect=3.0, stall=2.0),
        topics=Topics(cmd_vel="cmd_vel"),
        **kw,
    )


def test_action_types_round_trip_in_both_result_flavours() -> None:
    for distro, fields in (("humble", {}), ("jazzy", {"error_code": 206, "error_msg": "x"})):
        codec = Codec(distro)
        result = codec.result(NAVIGATE_TO_POSE, 206, "x")
        msg = codec.new(f"{NAVIGATE_TO_POSE}_GetResult_Response", status=6, result=result)
        back = codec.decode(codec.encode(msg), f"{NAVIGATE_TO_POSE}_GetResult_Response")
        assert back.status == 6
        for name, value in fields.items():
            assert getattr(back.result, name) == value
    assert typestore("humble") is not typestore("jazzy")


def test_action_keys_in_both_conventions() -> None:
    bridge = KeyScheme("ros2dds", "robot1")
    assert bridge.action_key("/navigate_to_pose", "send_goal", NAVIGATE_TO_POSE) == (
        "robot1/navigate_to_pose/_action/send_goal"
    )
    rmw = KeyScheme("rmw_zenoh", "robot1", domain_id=3)
    key = rmw.action_key("navigate_to_pose", "get_result", NAVIGATE_TO_POSE)
    head, hash_ = key.rsplit("/", 1)
    assert head == "3/robot1/navigate_to_pose/_action/get_result/nav2_msgs::action::dds_::NavigateToPose_GetResult_"  # fmt: skip
    assert hash_.startswith("RIHS01_") and len(hash_) == 7 + 64
    assert rmw.action_key("navigate_to_pose", "cancel_goal", NAVIGATE_TO_POSE).split("/")[-2] == (
        "action_msgs::srv::dds_::CancelGoal_"
    )
    # clients ask on any type name and hash: releases differ in both
    assert rmw.action_key("navigate_to_pose", "send_goal", NAVIGATE_TO_POSE, query=True) == (
        "3/robot1/navigate_to_pose/_action/send_goal/*/*"
    )
    assert bridge.action_key("navigate_to_pose", "send_goal", NAVIGATE_TO_POSE, query=True) == (
        "robot1/navigate_to_pose/_action/send_goal"
    )
    humble = KeyScheme("rmw_zenoh", ros_distro="humble")
    assert humble.action_key("navigate_to_pose", "status", NAVIGATE_TO_POSE).endswith(
        "/action_msgs::msg::dds_::GoalStatusArray_/TypeHashNotSupported"
    )


@pytest.mark.parametrize(
    "convention, distro", [("ros2dds", "humble"), ("rmw_zenoh", "jazzy"), ("rmw_zenoh", "humble")]
)
def test_pose_trial_through_navigate_to_pose(router: str, convention: str, distro: str) -> None:
    """The robot reports SUCCEEDED inside its goal checker's 0.25 m / 0.25 rad while it
    still converges and turns; the trial ends only once it has settled there."""
    prof = profile(convention, distro)
    server = serve(router, prof)
    trial = replace(pose_trial(), command_poses=((2.0, 0.0, 90.0),))
    with serving(server, backend(router, prof)) as be:
        record = be.execute(trial, deadline=30)
    assert record.termination == "goal_reached" and record.extras["goal_mode"] == "action"
    assert_attained(record.attained[0], (2.0, 0.0, 90.0))
    assert server.stops_received == 0  # success: nothing to stop
    reached = next(e.t for e in record.events if e.kind == "goal_reached")
    turning = np.abs(record.ground_truth[:, 3] - 90.0) > 1.0  # mocap noise: 0.05 deg
    last_turn = record.ground_truth[turning, 0].max()
    assert reached >= last_turn - 0.6  # the rest began after the turn (0.5 s speed window)


def test_an_aborted_goal_is_the_robots_refusal_with_its_error(router: str) -> None:
    """Every goal aborted (error 9000): aborted_by_robot at once, with the robot's code and
    message, within a second of its status; the robot is stopped (zero Twist)."""
    prof = profile("rmw_zenoh")
    server = serve(router, prof, abort_every=1)
    began = time.monotonic()
    try:
        with backend(router, prof) as be:
            record = be.execute(pose_trial(), deadline=30)
            took = time.monotonic() - began
        _wait_for(lambda: server.stops_received > 0)
    finally:
        server.stop()
    assert took < 10.0  # not the 120 s goal timeout
    assert record.termination == "aborted_by_robot"
    (event,) = [e for e in record.events if e.kind == "aborted_by_robot"]
    assert f"ABORTED (error_code {ERROR_UNKNOWN}: sim-robot: every 1-th goal" in event.detail
    assert max(record.extras["outcome_after_status_s"]) <= 1.0
    assert "zero Twist on cmd_vel" in [e.detail for e in record.events if e.kind == "robot_stopped"]  # fmt: skip
    assert server.stops_received == 1


def test_humble_aborts_carry_no_error_code(router: str) -> None:
    prof = profile("ros2dds", "humble")
    server = serve(router, prof, abort_every=1)
    with serving(server, backend(router, prof)) as be:
        record = be.execute(pose_trial(), deadline=30)
    (event,) = [e for e in record.events if e.kind == "aborted_by_robot"]
    assert event.detail.endswith("NavigateToPose goal ABORTED by the robot")


def test_a_goal_inside_an_obstacle_is_aborted_goal_occupied(router: str) -> None:
    prof = profile("ros2dds")
    box = Solid("O9", "obstacle", "box", 2.0, 0.0, 0.0, 0.4, 0.4, 0.0, 0.5)
    trial = replace(pose_trial(), objects=(box,))
    server = serve(router, prof)
    with serving(server, backend(router, prof)) as be:
        record = be.execute(trial, deadline=30)
    assert record.termination == "aborted_by_robot"
    details = [e.detail for e in record.events if e.kind == "aborted_by_robot"]
    assert f"error_code {ERROR_GOAL_OCCUPIED}: goal in obstacle O9" in details[0]


def test_the_time_limit_cancels_the_goal_and_stops_the_robot(router: str) -> None:
    """A trial that ends by its time limit cancels the robot's goal (CANCELED on its side)
    and publishes a zero Twist: the robot does not drive on."""
    prof = profile("rmw_zenoh")
    server = serve(router, prof)
    trial = replace(pose_trial(speed=0.5, length=3.0), time_limit=1.5)
    with serving(server, backend(router, prof)) as be:
        record = be.execute(trial, deadline=30)
        time.sleep(1.0)
        x_after = be._pose_F()[1]
        time.sleep(0.5)
        x_later = be._pose_F()[1]
    assert record.termination == "time_limit"
    stopped = [e.detail for e in record.events if e.kind == "robot_stopped"]
    assert stopped == ["NavigateToPose goal canceled".join(["nav2_msgs/action/", ""]), "zero Twist on cmd_vel"]  # fmt: skip
    # braked, not driving on: at rest a second after its trial ended, short of the 3 m goal
    # (a robot that drove on at 0.5 m/s would still move; how far it braked depends on load)
    assert abs(x_later - x_after) < 0.005, (x_after, x_later)
    assert x_after < trial.command_poses[0][0] - 1.0, x_after


def test_rejected_goals_while_busy_and_preemption(router: str) -> None:
    """A second goal preempts the first (ABORTED, error 0), unless the robot rejects goals
    while busy; a rejection is aborted_by_robot."""
    from isoplan.backends.zenoh.link import open_session
    from isoplan.backends.zenoh.nav_client import NavClient

    prof = profile("ros2dds")
    server = serve(router, prof)
    session = open_session(LinkSettings(connect=(router,), mode="client"))
    try:
        with backend(router, prof) as be:  # sets up the world over the operator channel
            be._offer_trial(pose_trial())
        client = NavClient(session, KeyScheme.from_profile(prof), "navigate_to_pose", NAVIGATE_TO_POSE, "jazzy")  # fmt: skip
        codec = client.codec
        from isoplan.backends import rosio

        def goal(x: float):
            return codec.new(f"{NAVIGATE_TO_POSE}_Goal", pose=rosio.pose_stamped(0, x, 0.0, 0.0, "map"), behavior_tree="")  # fmt: skip

        first = client.send(goal(3.0))
        second = client.send(goal(50.0))  # still driving when the third comes
        end = time.monotonic() + 5.0
        while first.result_at is None and time.monotonic() < end:  # the result: its error
            time.sleep(0.01)
        assert first.describe() == "NavigateToPose goal ABORTED (error_code 0: preempted by a new goal)"  # fmt: skip
        server.settings.misbehave.reject_while_busy = True
        third = client.send(goal(2.0))
        assert second.accepted and not third.accepted
        client.close()
    finally:
        session.close()
        server.stop()


def test_drive_back_resends_p0_then_asks_the_operator(router: str) -> None:
    """Every goal aborted: the P0 goal is sent ``drive_attempts`` times, then the operator
    is asked once; the trial's own goal is then aborted by the robot."""
    from test_zenoh_backend import _Misplaced

    prof = profile("ros2dds").model_copy(update={"drive_attempts": 2})
    link = LinkSettings(connect=(router,), mode="peer")
    settings = SimSettings(speed_factor=SPEED, misbehave=Misbehaviour(abort_every=1))
    server = SimRobotServer(link, prof, factory=_Misplaced, settings=settings).start()
    asked: list[str] = []
    try:
        with backend(router, prof, prompt=lambda s: asked.append(s) or True) as be:
            record = be.execute(pose_trial(), deadline=30)
    finally:
        server.stop()
    assert server.nav.accepted == 3  # P0 twice, then P1
    assert len(asked) == 1 and "place the robot at P0" in asked[0]
    away = float(asked[0].split("it is ")[1].split(" m")[0])
    assert away == pytest.approx(0.4, abs=0.01)  # mocap noise 0.5 mm
    assert record.termination == "aborted_by_robot"
    assert "start_finding" in record.extras


@pytest.mark.parametrize("convention", ["ros2dds", "rmw_zenoh"])
def test_a_map_published_once_reaches_a_later_subscriber(router: str, convention: str) -> None:
    """Transient local (Nav2's map_server): the map is published once, before isoplan
    connects; the backend still receives it, from the publisher's cache."""
    from test_zenoh_emulator import factory as kinematic

    prof = LabProfile(convention=convention)
    mapping = replace(pose_trial(), clause="mapping")
    link = LinkSettings(connect=(router,), mode="peer")
    settings = SimSettings(speed_factor=SPEED, map_period=float("inf"))
    server = SimRobotServer(link, prof, factory=kinematic, settings=settings, world=mapping).start()
    try:
        end = time.monotonic() + 10.0
        while server.maps_published == 0 and time.monotonic() < end:
            time.sleep(0.01)
        time.sleep(0.2)  # delivered to nobody: no subscriber yet
        assert server.maps_published == 1
        with backend(router, prof) as be:
            end = time.monotonic() + 10.0
            while be.map.value is None and time.monotonic() < end:
                time.sleep(0.01)
            assert be.map.value is not None and be.map.received == 1
    finally:
        server.stop()


def test_isoplan_is_in_the_ros_graph_with_liveliness_tokens(router: str) -> None:
    """rmw_zenoh: the node, its subscriptions (the map transient local) and its action
    clients are announced as rmw_zenoh announces them."""
    from isoplan.backends.zenoh.link import open_session

    prof = profile("rmw_zenoh", namespace="robot1")
    session = open_session(LinkSettings(connect=(router,), mode="client"))
    try:
        with backend(router, prof) as be:
            zid = str(be._session.info.zid())
            seen: list[str] = []
            end = time.monotonic() + 10.0  # tokens propagate through the router
            while len(seen) < len(be.graph_tokens) and time.monotonic() < end:
                seen = [str(r.ok.key_expr) for r in session.liveliness().get("@ros2_lv/**", timeout=5.0) if r.ok]  # fmt: skip
    finally:
        session.close()
    assert f"@ros2_lv/0/{zid}/0/0/NN/%/%robot1/isoplan" in seen
    odom = next(t for t in seen if "/MS/" in t and "%robot1%odom/" in t)
    assert odom.endswith("/nav_msgs::msg::dds_::Odometry_/RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0/::,10:,:,:,,")  # fmt: skip
    assert any("%robot1%map/nav_msgs::msg::dds_::OccupancyGrid_/" in t and t.endswith("/:1:,1:,:,:,,") for t in seen)  # fmt: skip
    assert any("/SC/%/%robot1/isoplan/%robot1%navigate_to_pose%_action%send_goal/nav2_msgs::action::dds_::NavigateToPose_SendGoal_/" in t for t in seen)  # fmt: skip
    assert any("/MP/" in t and "%robot1%cmd_vel/geometry_msgs::msg::dds_::Twist_/" in t for t in seen)  # fmt: skip
    assert len(seen) == len(be.graph_tokens)


@pytest.mark.parametrize("robot", ["labelled", "compact"])
def test_older_rmw_zenoh_attachments_are_detected_and_emitted(router: str, robot: str) -> None:
    """A robot on an rmw_zenoh release before the 33-byte attachment sends (and expects)
    the labelled 77-byte one: isoplan (``attachment: auto``) reads it from the first sample
    and answers in kind."""
    prof = profile("rmw_zenoh")
    server = serve(router, prof.model_copy(update={"attachment": robot}))
    with serving(server, backend(router, prof)) as be:
        record = be.execute(pose_trial(), deadline=30)
        style = be.attachment.emit
    assert record.termination == "goal_reached" and style == robot
    assert record.extras["ground_truth_lost"] == 0


def test_a_wrong_ros_distro_is_named_as_the_likely_cause(router: str) -> None:
    """A Jazzy robot, a profile saying humble: the goal topic's key carries the Humble
    'hash', nobody subscribes, and the error names ros_distro and the robot's hash."""
    server = serve(router, profile("rmw_zenoh", "jazzy"))
    prof = profile("rmw_zenoh", "humble", goal="topic")
    with serving(server, backend(router, prof)) as be, pytest.raises(TrialAborted) as info:
        be.execute(pose_trial(), deadline=30)
    text = str(info.value)
    assert "ros_distro 'humble'" in text and "likely cause" in text
    assert "RIHS01_" in text  # the robot's own hash, heard on its topics


def test_a_humble_result_read_as_jazzy_names_ros_distro(router: str) -> None:
    from isoplan.spec.errors import BackendProtocolError

    server = serve(router, profile("ros2dds", "humble"))
    prof = profile("ros2dds", "jazzy")
    try:
        with backend(router, prof) as be, pytest.raises(BackendProtocolError, match="ros_distro 'jazzy' in the lab profile is the likely cause"):  # fmt: skip
            be.execute(pose_trial(), deadline=30)
    finally:
        server.stop()


@pytest.mark.parametrize("convention", ["ros2dds", "rmw_zenoh"])
def test_topic_goals_read_the_navigators_status_too(router: str, convention: str) -> None:
    """``goal: topic``: bt_navigator makes its own goal of the goal_pose; its ABORTED
    status (and error) ends the trial as the robot's refusal, not as a time limit."""
    prof = profile(convention, goal="topic")
    server = serve(router, prof, abort_every=1)
    began = time.monotonic()
    with serving(server, backend(router, prof)) as be:
        record = be.execute(pose_trial(), deadline=30)
    assert time.monotonic() - began < 10.0
    assert record.termination == "aborted_by_robot" and record.extras["goal_mode"] == "topic"
    (event,) = [e for e in record.events if e.kind == "aborted_by_robot"]
    assert f"error_code {ERROR_UNKNOWN}" in event.detail


def test_topic_goals_complete_a_continuous_path(router: str) -> None:
    """Pass-through goals on the goal topic do not abort each other into a refusal."""
    prof = profile("ros2dds", goal="topic")
    trial = path_trial("pose-1")
    server = serve(router, prof)
    with serving(server, backend(router, prof)) as be:
        record = be.execute(trial, deadline=30)
    assert record.termination == "goal_reached", record.events
    assert_attained(record.attained[1], (1.5, 1.0, 90.0), 0.02)


def test_a_fault_mid_trial_cancels_the_goal_and_stops_the_robot(router: str) -> None:
    """The motion capture drops out mid-trial (an infrastructure error): the robot's goal
    is cancelled and a zero Twist sent before the abort reaches the runner."""
    from isoplan.backends.zenoh.action import CANCELED

    prof = profile("rmw_zenoh")
    server = serve(router, prof)
    server.inject({"mocap_silence": 1.0, "on_goal": 1})  # as soon as the robot drives
    with serving(server, backend(router, prof)) as be:
        with pytest.raises(TrialAborted, match="silent"):
            be.execute(pose_trial(speed=0.5, length=10.0), deadline=60)
        statuses = [g.status for g in server.nav._goals]
        _wait_for(lambda: server.stops_received > 0)
    assert statuses[-1] == CANCELED and server.stops_received == 1
