"""The zenoh backend end to end on 127.0.0.1: a router-mode session, ``isoplan sim-robot``'s
server (with the tests' kinematic robot) and the backend, in both key conventions."""

from __future__ import annotations

import json
import time
from dataclasses import replace

import numpy as np
import pytest
from fakes import free_endpoint, serving
from isoplan.backends.base import BackendOptions
from isoplan.backends.zenoh import ZenohBackend
from isoplan.backends.zenoh.keys import FAULT_CHANNEL, KeyScheme
from isoplan.backends.zenoh.link import LinkSettings, open_session
from isoplan.backends.zenoh.simrobot import SimRobotServer, SimSettings
from isoplan.spec.accounting import attained_gap
from isoplan.spec.errors import BackendProtocolError, TrialAborted
from isoplan.spec.lab_profile import LabProfile, Timeouts
from isoplan.spec.trial import Solid, Trial
from test_zenoh_emulator import CLEARANCE, KinematicRobot, factory, pose_trial

pytestmark = pytest.mark.zenoh
SPEED = 6.0


def assert_attained(attained: np.ndarray, command: tuple, metres: float = 0.01) -> None:
    """Within the emulator's expected range: 1 cm (its arrival threshold 5 mm plus mocap
    noise 0.5 mm) and 0.2 deg (mocap noise 0.05 deg averaged over 0.5 s)."""
    assert attained[:2] == pytest.approx(command[:2], abs=metres)
    assert attained[2] == pytest.approx(command[2], abs=0.2)


def profile(convention: str, **kw: object) -> LabProfile:
    return LabProfile(convention=convention, timeouts=Timeouts(reconnect=3.0, stall=2.0), **kw)


def serve(endpoint: str, prof: LabProfile, fac=factory) -> SimRobotServer:
    link = LinkSettings(connect=(endpoint,), mode="peer")
    return SimRobotServer(link, prof, factory=fac, settings=SimSettings(speed_factor=SPEED)).start()


def backend(endpoint: str, prof: LabProfile, **settings: object) -> ZenohBackend:
    return ZenohBackend(
        BackendOptions(plan=None, settings={"connect": [endpoint], "profile": prof, **settings})
    )


@pytest.mark.parametrize("convention", ["ros2dds", "rmw_zenoh"])
def test_pose_trial_through_a_router(router: str, convention: str) -> None:
    prof = profile(convention)
    server = serve(router, prof)
    with serving(server, backend(router, prof)) as be:
        record = be.execute(pose_trial(), deadline=30)
        again = be.execute(pose_trial("pose-2"), deadline=30)
    assert record.termination == "goal_reached" == again.termination
    assert_attained(record.attained[0], (2.0, 0.0, 0.0))
    gt = record.ground_truth
    assert gt[0, 1:3] == pytest.approx([0.0, 0.0], abs=0.005)
    assert record.extras["ground_truth_rate_hz"] == pytest.approx(100.0, rel=0.05)
    assert record.odometry is not None and record.odometry.shape[1] == 4
    assert [e.kind for e in record.events] == ["goal_reached"]
    if convention == "rmw_zenoh":
        assert record.extras["ground_truth_lost"] == 0
        assert "PoseStamped_" in record.extras["ground_truth_key"]


def test_obstacle_detection_trial_stops_in_front_of_the_object(router: str) -> None:
    prof = profile("ros2dds")
    o1 = Solid("O1", "obstacle", "cylinder", 1.5, 0.0, 0.0, 0.07, 0.07, 0.0, 0.4)
    trial = replace(pose_trial("od-1"), clause="obstacle_detection", objects=(o1,))
    server = serve(router, prof)
    with serving(server, backend(router, prof)) as be:
        record = be.execute(trial, deadline=30)
    assert record.termination == "stopped"
    kinds = [e.kind for e in record.events]
    assert kinds == ["stopped", "robot_stopped"], record.events
    assert record.events[1].detail == "nav2_msgs/action/NavigateToPose goal canceled"
    # why the goal has no attained pose: one source, the accounting's (results, isoplan trial)
    assert np.isnan(record.attained[0]).all()
    assert attained_gap(trial, record, 0).startswith("the robot came to rest only away from the goal")  # fmt: skip
    front = record.ground_truth[-1, 1] + trial.footprint[0] / 2
    assert front == pytest.approx(1.5 - 0.035 - CLEARANCE, abs=0.02)


class _Blind(KinematicRobot):
    blind = True


def test_contact_with_an_obstacle_is_an_event(router: str) -> None:
    prof = profile("rmw_zenoh")
    o2 = Solid("O2", "obstacle", "cylinder", 1.5, 0.0, 0.0, 0.2, 0.2, 0.0, 0.2)
    trial = replace(pose_trial("oa-1"), clause="obstacle_avoidance", objects=(o2,), time_limit=6.0)
    server = serve(router, prof, _Blind)
    with serving(server, backend(router, prof)) as be:
        record = be.execute(trial, deadline=30)
    # no "stopped" outside clause 6: the robot at rest could be replanning; the limit ends it
    assert record.termination == "time_limit"
    (contact,) = record.contacts()
    assert contact.detail == "O2" and 0.5 < contact.t < record.duration


def path_trial(trial_id: str = "path-1") -> Trial:
    """A clause-8 continuous path: pass through (1.5, 0), stop at (1.5, 1) heading 90 deg."""
    return replace(
        pose_trial(trial_id),
        clause="path_deviation",
        command_poses=((1.5, 0.0, 0.0), (1.5, 1.0, 90.0)),
        stops=(False, True),
        measured=(False, True),
        pass_through_radius=0.3,
    )


def test_continuous_path_passes_through_intermediate_goals(router: str) -> None:
    prof = profile("ros2dds")
    trial = path_trial()
    server = serve(router, prof)
    with serving(server, backend(router, prof)) as be:
        record = be.execute(trial, deadline=30)
    assert record.termination == "goal_reached"
    reached = [e for e in record.events if e.kind == "goal_reached"]
    assert [e.detail for e in reached] == ["0", "1"]
    assert np.isnan(record.attained[0]).all()
    assert_attained(record.attained[1], (1.5, 1.0, 90.0), 0.02)
    assert server.goals_received == 2


class _Misplaced(KinematicRobot):
    """The world's robot stands 0.4 m behind P0, as after an imperfect return."""

    def __init__(self, plan: object, trial: Trial, seed: int) -> None:
        super().__init__(plan, trial, seed)
        self.x -= 0.4


def test_robot_is_driven_back_to_p0_before_the_trial(router: str) -> None:
    prof = profile("ros2dds")
    server = serve(router, prof, _Misplaced)
    with serving(server, backend(router, prof)) as be:
        record = be.execute(pose_trial(), deadline=30)
    assert server.goals_received == 2  # P0, then P1
    assert record.ground_truth[0, 1] == pytest.approx(0.0, abs=0.05)
    assert_attained(record.attained[0], (2.0, 0.0, 0.0))


def test_a_start_outside_the_tolerance_after_the_operator_is_a_finding(router: str) -> None:
    """Clause 4: the robot still 0.4 m from P0 after the operator's confirmation starts
    anyway; its actual start pose and the finding are in the record (not an abort)."""
    prof = profile("ros2dds").model_copy(update={"return_mode": "operator"})
    asked: list[str] = []
    server = serve(router, prof, _Misplaced)
    with serving(server, backend(router, prof, prompt=lambda s: asked.append(s) or True)) as be:
        record = be.execute(pose_trial(), deadline=30)
    assert len(asked) == 1 and "place the robot at P0" in asked[0]
    assert record.termination == "goal_reached"
    assert record.extras["start_pose"][:2] == pytest.approx([-0.4, 0.0], abs=0.01)
    assert "outside start_tolerance 0.3 m" in record.extras["start_finding"]
    assert [e.kind for e in record.events][:2] == ["operator", "start_outside_tolerance"]
    assert_attained(record.attained[0], (2.0, 0.0, 0.0))


def test_a_start_within_nav2s_goal_tolerance_needs_no_return(router: str) -> None:
    """Parked 0.2 m and 10 deg off P0 (inside Nav2's 0.25 m / 0.25 rad): no P0 goal."""

    class _NearlyThere(KinematicRobot):
        def __init__(self, plan: object, trial: Trial, seed: int) -> None:
            super().__init__(plan, trial, seed)
            self.x, self.th = self.x - 0.2, 10.0

    prof = profile("rmw_zenoh")
    server = serve(router, prof, _NearlyThere)
    with serving(server, backend(router, prof)) as be:
        record = be.execute(pose_trial(), deadline=30)
    assert server.goals_received == 1 and "start_finding" not in record.extras
    assert record.extras["start_pose"][:2] == pytest.approx([-0.2, 0.0], abs=0.01)
    assert record.extras["start_pose"][2] == pytest.approx(10.0, abs=0.3)  # one mocap sample


def _fault(endpoint: str, prof: LabProfile, fault: dict) -> None:
    session = open_session(LinkSettings(connect=(endpoint,), mode="client"))
    session.put(KeyScheme.from_profile(prof).isoplan_key(FAULT_CHANNEL), json.dumps(fault))
    time.sleep(0.1)
    session.close()


def _run_with_fault(router: str, prof: LabProfile, fault: dict, exc: type) -> tuple:
    """Start a slow trial, inject the fault mid-trial, then run a clean trial."""
    server = serve(router, prof)
    with serving(server, backend(router, prof)) as be:
        import threading

        timer = threading.Timer(0.4, _fault, (router, prof, fault))
        timer.start()
        with pytest.raises(exc) as info:
            be.execute(pose_trial(speed=0.5, length=3.0), deadline=30)
        timer.join()
        after = be.execute(pose_trial("after"), deadline=30)
    return info.value, after


def test_motion_capture_silent_for_2_s_aborts_the_trial_and_the_run_continues(router: str) -> None:
    err, after = _run_with_fault(router, profile("rmw_zenoh"), {"mocap_silence": 2.0}, TrialAborted)
    assert "ground truth (vrpn_mocap/robot/pose) silent" in str(err)
    assert err.record.ground_truth.shape[0] > 10  # what was measured is kept
    assert after.termination == "goal_reached"


def test_malformed_payload_names_topic_and_key(router: str) -> None:
    err, after = _run_with_fault(
        router, profile("ros2dds"), {"malformed": "ground_truth"}, BackendProtocolError
    )
    assert "topic vrpn_mocap/robot/pose (key vrpn_mocap/robot/pose)" in str(err)
    assert after.termination == "goal_reached"


def test_a_robot_described_only_by_a_lab_profile_completes_a_pose_trial(tmp_path) -> None:
    """A robot that knows nothing of isoplan: bridge namespace, its own mocap body name, no
    operator channel; the backend connects straight to it (as to zenoh-bridge-ros2dds)."""
    from isoplan.spec.lab_profile import load_lab_profile

    path = tmp_path / "lab.yaml"
    path.write_text(
        "convention: ros2dds\nnamespace: courier\n"
        "topics: {ground_truth: /vrpn_mocap/rb1/pose, odom: /odom, map: null}\n"
        "map_from_facility: {x: 1.0, y: -2.0, theta: 90}\n"
    )
    prof = load_lab_profile(str(path))
    endpoint = free_endpoint()
    link = LinkSettings(connect=(), listen=(endpoint,), mode="peer")
    server = SimRobotServer(
        link,
        prof,
        factory=factory,
        settings=SimSettings(speed_factor=SPEED),
        world=pose_trial(),
        operator_channel=False,
    ).start()
    try:
        with backend(endpoint, str(path)) as be:
            record = be.execute(pose_trial(), deadline=30)
    finally:
        server.stop()
    assert record.termination == "goal_reached"
    assert "world" not in record.extras
    assert record.extras["ground_truth_key"] == "courier/vrpn_mocap/rb1/pose"
    assert_attained(record.attained[0], (2.0, 0.0, 0.0))


def test_robot_gone_pauses_for_the_operator_then_aborts(router: str) -> None:
    """Nobody publishes: the backend waits ``timeouts.reconnect``, asks the operator, waits
    once more, then aborts the trial naming the silent topics and the link."""
    prof = LabProfile(timeouts=Timeouts(reconnect=0.3))
    asked: list[str] = []
    with (
        backend(router, prof, prompt=lambda s: asked.append(s) or True) as be,
        pytest.raises(
            TrialAborted, match="robot unreachable: no data on vrpn_mocap/robot/pose, odom"
        ),
    ):
        be.execute(pose_trial(), deadline=30)
    assert len(asked) == 1 and "silent" in asked[0] and router in asked[0]


def test_operator_refusal_aborts(router: str) -> None:
    prof = LabProfile(timeouts=Timeouts(reconnect=0.2))
    with (
        backend(router, prof, prompt=lambda s: False) as be,
        pytest.raises(TrialAborted, match="operator declined"),
    ):
        be.execute(pose_trial(), deadline=30)


def test_prepare_does_the_set_up_outside_the_deadline(router: str) -> None:
    """``prepare`` offers the trial, waits for the link and drives the robot back to P0;
    ``execute`` then only runs the goals."""
    prof = profile("ros2dds")
    server = serve(router, prof, _Misplaced)
    with serving(server, backend(router, prof)) as be:
        be.prepare(pose_trial())
        assert server.goals_received == 1  # back to P0
        record = be.execute(pose_trial(), deadline=30)
    assert server.goals_received == 2 and server.trials_received == 1
    assert_attained(record.attained[0], (2.0, 0.0, 0.0))


def test_a_silent_robot_is_reported_to_the_operator_before_the_deadline(router: str) -> None:
    prof = LabProfile(timeouts=Timeouts(reconnect=30.0))
    asked: list[str] = []
    began = time.monotonic()
    with (
        backend(router, prof, prompt=lambda s: asked.append(s) or True) as be,
        pytest.raises(TrialAborted),
    ):
        be.execute(pose_trial(), deadline=4.0)
    assert len(asked) == 1 and time.monotonic() - began < 4.0
