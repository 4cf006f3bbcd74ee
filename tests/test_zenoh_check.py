"""The robot pre-flight (``isoplan check``, and ``isoplan run`` before its first trial) against
``isoplan sim-robot``'s server (the tests' kinematic robot) on 127.0.0.1, in both key
conventions: every key alive with its measured rate, frame and type; a dead key, a wrong
frame, a missing goal interface, a wrong ros_distro and a missing bridge each named with
their fix; the run refused before any trial on a failing check."""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fakes import free_endpoint
from isoplan.backends.zenoh.keys import type_hash
from isoplan.backends.zenoh.link import LinkSettings
from isoplan.backends.zenoh.preflight import KeyResult, Needs, PreflightReport, _Check, check_robot
from isoplan.backends.zenoh.ros_graph import bridge_tokens, parse_token, ros_type_name
from isoplan.backends.zenoh.simrobot import SimRobotServer, SimSettings
from isoplan.spec.errors import BackendUnavailable
from isoplan.spec.lab_profile import LabProfile, Timeouts
from test_zenoh_emulator import factory, pose_trial

pytestmark = pytest.mark.zenoh
CONVENTIONS = ["ros2dds", "rmw_zenoh"]
WINDOW = 1.5
"""s of sampling per check (wall clock); rates are judged on the robot's own stamps."""
PLANS = Path(__file__).resolve().parent.parent / "plans"


def profile(convention: str, **kw: object) -> LabProfile:
    return LabProfile(
        convention=convention,
        timeouts=Timeouts(reconnect=3.0),
        topics=kw.pop("topics", {"cmd_vel": "cmd_vel"}),
        **kw,
    )


def serve(endpoint: str, prof: LabProfile, trial=None, **settings: object) -> SimRobotServer:
    sim = SimSettings(**{"speed_factor": 1.0, **settings})
    link = LinkSettings(connect=(endpoint,), mode="peer")
    world = trial or pose_trial()
    return SimRobotServer(link, prof, factory=factory, settings=sim, world=world).start()


def check(endpoint: str, prof: LabProfile, **kw: object) -> PreflightReport:
    return check_robot(LinkSettings(connect=(endpoint,)), prof, window=WINDOW, **kw)


def row(report: PreflightReport, key: str) -> KeyResult:
    return next(k for k in report.keys if k.key == key)


def problems(report: PreflightReport, key: str, level: str = "error") -> list:
    return [p for p in report.problems if p.key == key and p.level == level]


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_every_key_alive_with_its_rate_frame_and_type(router: str, convention: str) -> None:
    prof = profile(convention)
    server = serve(router, prof, rate_hz=40.0, odom_every=2)
    try:
        report = check(router, prof)
    finally:
        server.stop()
    assert report.ok, report.problems
    gt, odom = row(report, "topics.ground_truth"), row(report, "topics.odom")
    # the configured rates, within the resolution of the window measured (one sample more
    # or less over the span the samples cover)
    assert gt.rate_clock == odom.rate_clock == "stamp"
    assert abs(gt.rate_hz - 40.0) <= gt.rate_resolution_hz
    assert abs(odom.rate_hz - 20.0) <= odom.rate_resolution_hz
    assert gt.rate_resolution_hz == pytest.approx(gt.rate_hz / (gt.samples - 1))
    assert gt.samples >= 2 and gt.max_gap_s == pytest.approx(1 / 40.0, abs=1e-6)
    assert gt.frames == ["mocap"] and odom.frames == ["odom"] and odom.child_frames == ["base_link"]
    assert gt.types == ["geometry_msgs/msg/PoseStamped"] and odom.types == ["nav_msgs/msg/Odometry"]
    # latency, or why not: a simulated robot catching up its clock (a loaded host) runs at
    # another pace than this PC's for a while
    paced = [p for p in problems(report, "topics.ground_truth", "warning") if "stamps advance" in p.what]  # fmt: skip
    assert (gt.latency_ms is not None and np.isfinite(gt.latency_ms)) != bool(paced)
    if convention == "rmw_zenoh":  # from the keys: type name and the hash of the distro
        assert gt.type_source == "key"
        assert gt.hashes == [type_hash("geometry_msgs/msg/PoseStamped", "jazzy")]
    else:  # from the bridge's liveliness tokens
        assert gt.type_source == "graph"
    assert gt.publishers == 1
    tf = row(report, "tf")
    assert tf.alive and tf.frames == ["map"] and "odom -> base_link" in tf.detail
    for key in ("actions.navigate_to_pose", "actions.navigate_through_poses"):
        action = row(report, key)
        assert action.alive and "MISSING" not in action.detail, action.detail
        assert action.types == [action.expected_type]
    assert row(report, "topics.cmd_vel").alive  # the robot subscribes: a stop reaches it
    # the map of a pose world is not published: its publisher is declared
    (no_map,) = problems(report, "topics.map", "warning")
    assert "sent no map yet" in no_map.what
    assert "0 of" not in report.summary() and report.summary().startswith("pre-flight OK")


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_a_dead_key_is_named_with_its_fix(router: str, convention: str) -> None:
    server = serve(router, profile(convention))
    try:
        report = check(router, profile(convention, topics={"odom": "wheel/odom"}))
    finally:
        server.stop()
    assert not report.ok
    (dead,) = problems(report, "topics.odom")
    assert "nothing published" in dead.what and "wheel/odom" in dead.what
    assert "set topics.odom: odom if that is the one" in dead.fix  # the robot's Odometry
    assert not row(report, "topics.odom").alive
    assert "FAILED" in report.summary() and "topics.odom" in report.summary()


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_a_dead_publisher_is_named(router: str, convention: str) -> None:
    server = serve(router, profile(convention))
    server.inject({"mocap_silence": 20 * WINDOW})  # the mocap node is up, its data is not
    try:
        report = check(router, profile(convention), needs=Needs(map=True))
    finally:
        server.stop()
    (dead,) = problems(report, "topics.ground_truth")
    who = "sim_robot" if convention == "rmw_zenoh" else "a ROS node behind zenoh-bridge-ros2dds"
    assert dead.what.startswith(f"dead publisher: {who} declares vrpn_mocap/robot/pose")
    assert "ros2 topic hz /vrpn_mocap/robot/pose" in dead.fix
    # a declared map not sent yet is a SLAM node before it maps: trials wait for it
    assert not problems(report, "topics.map") and problems(report, "topics.map", "warning")


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_a_robot_under_another_namespace_is_named(router: str, convention: str) -> None:
    server = serve(router, profile(convention, namespace="robot1"))
    try:
        report = check(router, profile(convention))
    finally:
        server.stop()
    (gt,) = problems(report, "topics.ground_truth")
    assert "robot1/vrpn_mocap/robot/pose" in gt.what
    assert "set namespace: robot1" in gt.fix


def test_a_robot_on_another_domain_is_named(router: str) -> None:
    server = serve(router, profile("rmw_zenoh", domain_id=3))
    try:
        report = check(router, profile("rmw_zenoh"))
    finally:
        server.stop()
    (gt,) = problems(report, "topics.ground_truth")
    assert gt.fix.startswith("the robot is on ROS domain 3: set domain_id: 3")


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_a_wrong_goal_frame_is_named(router: str, convention: str) -> None:
    server = serve(router, profile(convention))
    try:
        report = check(router, profile(convention, frame_id="world"))
    finally:
        server.stop()
    (frame,) = problems(report, "frame_id")
    assert "'world'" in frame.what and "set frame_id: map" in frame.fix
    assert not report.ok


def test_a_map_in_another_frame_than_the_goals_is_named(router: str) -> None:
    mapping = replace(pose_trial("map-1"), clause="mapping")
    server = serve(router, profile("ros2dds"), mapping)
    try:
        report = check(router, profile("ros2dds", frame_id="odom"), needs=Needs(map=True))
    finally:
        server.stop()
    assert row(report, "topics.map").alive and row(report, "topics.map").frames == ["map"]
    (frame,) = problems(report, "topics.map")
    assert "map in frame 'map'" in frame.what and "set frame_id: map" in frame.fix
    unnamed = check_robot(LinkSettings(connect=(router,)), profile("ros2dds", topics={"map": None}), window=0.2, needs=Needs(map=True))  # fmt: skip
    (no_map,) = problems(unnamed, "topics.map")
    assert "topics.map is null" in no_map.what


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_a_missing_action_server_is_named(router: str, convention: str) -> None:
    server = serve(router, profile(convention))
    try:
        bad = profile(
            convention, actions={"navigate_to_pose": "nav_to_pose", "navigate_through_poses": None}
        )
        report = check(router, bad)
    finally:
        server.stop()
    (missing,) = problems(report, "actions.navigate_to_pose")
    assert "no nav2_msgs/action/NavigateToPose server on nav_to_pose" in missing.what
    assert "actions.navigate_to_pose" in missing.fix
    assert not row(report, "actions.navigate_to_pose").alive
    assert all(k.key != "actions.navigate_through_poses" for k in report.keys)


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_the_goal_topic_needs_a_subscriber(router: str, convention: str) -> None:
    server = serve(router, profile(convention))
    try:
        good = check(router, profile(convention, goal="topic"))
        bad = check(router, profile(convention, goal="topic", topics={"goal": "goal_pose_2"}))
    finally:
        server.stop()
    assert row(good, "topics.goal").alive and good.ok, good.problems
    (missing,) = problems(bad, "topics.goal")
    assert "nobody subscribes" in missing.what and "goal_pose_2" in missing.what


def test_a_wrong_ros_distro_is_named(router: str) -> None:
    server = serve(router, profile("rmw_zenoh", ros_distro="humble"))
    try:
        report = check(router, profile("rmw_zenoh"))
    finally:
        server.stop()
    gt = row(report, "topics.ground_truth")
    assert gt.alive and gt.hashes == ["TypeHashNotSupported"]
    (hash_,) = problems(report, "topics.ground_truth")
    assert "set ros_distro: humble" in hash_.fix
    # Humble's navigators answer with an empty result, which Jazzy's types do not read
    (action,) = problems(report, "actions.navigate_to_pose")
    assert "set ros_distro" in action.fix
    assert not report.ok


def test_a_wrong_rmw_attachment_is_named(router: str) -> None:
    server = serve(router, profile("rmw_zenoh", attachment="labelled"))
    try:
        report = check(router, profile("rmw_zenoh", attachment="compact"))
        auto = check(router, profile("rmw_zenoh"))
    finally:
        server.stop()
    (wrong,) = problems(report, "attachment")
    assert "sends the labelled rmw_zenoh attachment" in wrong.what
    assert wrong.fix.startswith("set attachment: labelled")
    assert auto.ok, auto.problems  # auto follows the robot


def test_an_unreadable_rmw_attachment_is_named(router: str) -> None:
    """Samples whose attachment is neither rmw_zenoh layout: a run refuses every one, so the
    pre-flight says so (it used to count them as good samples)."""
    import threading

    from isoplan.backends import rosio
    from isoplan.backends.zenoh.keys import KeyScheme
    from isoplan.backends.zenoh.link import open_session

    prof = profile("rmw_zenoh", topics={"cmd_vel": "cmd_vel", "ground_truth": "other/pose"})
    server = serve(router, profile("rmw_zenoh"))
    key = KeyScheme.from_profile(prof).publish_key("other/pose", "geometry_msgs/msg/PoseStamped")
    session = open_session(LinkSettings(connect=(router,), mode="peer"))
    stop = threading.Event()

    def publish() -> None:  # 50 Hz with a 20-byte attachment (no rmw_zenoh release sends it)
        while not stop.wait(0.02):
            msg = rosio.pose_stamped(time.time_ns(), 1.0, 2.0, 0.0, "facility")
            session.put(key, rosio.serialize(msg), attachment=bytes(20))

    sender = threading.Thread(target=publish, daemon=True)
    sender.start()
    try:
        report = check(router, prof)
    finally:
        stop.set()
        sender.join()
        session.close()
        server.stop()
    (bad,) = problems(report, "topics.ground_truth")
    assert "samples with an attachment isoplan cannot read, and a run refuses them" in bad.what
    assert "got 20" in bad.what and "docs/zenoh.md" in bad.fix
    assert not report.ok


def test_ground_truth_below_the_clause_8_rate_is_named(router: str) -> None:
    prof = profile("ros2dds")
    server = serve(router, prof, rate_hz=8.0)
    try:
        report = check(router, prof, needs=Needs(ground_truth_hz=10.0, declared_hz=8.0))
    finally:
        server.stop()
    gt = row(report, "topics.ground_truth")
    assert abs(gt.rate_hz - 8.0) <= gt.rate_resolution_hz
    (slow,) = problems(report, "topics.ground_truth")
    assert "below the 10 Hz clause 8 needs" in slow.what
    declared = [p for p in problems(report, "topics.ground_truth", "warning") if "facility.measurement.rate" in p.what]  # fmt: skip
    assert not declared  # 8 Hz as declared


def test_nothing_on_the_network_names_the_bridge(router: str) -> None:
    report = check(router, profile("ros2dds"))
    assert [p.key for p in report.errors][-1] == "link"
    assert "zenoh-bridge-ros2dds is not running" in report.errors[-1].fix
    assert "sim-robot" not in report.errors[-1].fix  # no trial was offered
    assert not any(k.alive for k in report.keys)


def test_an_unanswered_trial_offer_names_a_simulated_robot_still_starting(router: str) -> None:
    report = check(router, profile("ros2dds"), offer=pose_trial())
    assert [p.key for p in report.errors][-1] == "link"
    assert "isoplan sim-robot) still starting answers no trial offer" in report.errors[-1].fix


def test_names_that_are_not_ros_names_are_named(router: str) -> None:
    topics = {"ground_truth": "mocap?pose", "odom": "od*m"}
    report = check(router, profile("ros2dds", topics=topics, actions={"navigate_to_pose": "nav#"}))
    named = {p.key: p for p in report.errors}
    for key in ("topics.ground_truth", "topics.odom", "actions.navigate_to_pose"):
        assert "is not a ROS name" in named[key].what, named
    with pytest.raises(BackendUnavailable, match="Zenoh refused the pre-flight check"):
        check(router, profile("ros2dds", namespace="robot#1"))


def test_an_unreachable_router_is_a_clear_error() -> None:
    link = LinkSettings(connect=(free_endpoint(),), open_timeout=1.0)
    with pytest.raises(BackendUnavailable, match="no Zenoh router or robot answers there"):
        check_robot(link, profile("ros2dds"), window=WINDOW)


def test_needs_follow_the_plan() -> None:
    from isoplan.spec.compiler import compile_plan
    from isoplan.spec.plan import load_plan

    plan = load_plan(str(PLANS / "path_deviation.yaml"))
    needs = Needs.of(plan, compile_plan(plan).trials)
    assert needs.ground_truth_hz == plan.tests.path_deviation.min_sampling_rate == 10.0
    assert needs.through_poses and not needs.map
    assert needs.declared_hz == plan.facility.measurement.rate
    plan = load_plan(str(PLANS / "pose.yaml"))
    pose = Needs.of(plan, compile_plan(plan).trials)
    assert pose.ground_truth_hz is None and not pose.map
    assert Needs.of(None, ()) == Needs()
    assert needs.describe().endswith("also ground truth >= 10 Hz (clause 8), NavigateThroughPoses (continuous paths)")  # fmt: skip
    assert Needs().describe().startswith("no plan given")


def judged(recv_s: np.ndarray, stamp_s: np.ndarray, needs: Needs | None = None, **kw: object):
    """The ground-truth row and problems ``_Check`` makes of these receive times and stamps
    (s; a stamp 0 is an unstamped sample)."""
    c = _Check(None, LinkSettings(), LabProfile(**kw), needs or Needs(), WINDOW)
    r = KeyResult("topics.ground_truth", "gt", "gt", "in", "x", True)
    recv, stamps = (np.round(a * 1e9).astype(np.int64).tolist() for a in (recv_s, stamp_s))
    r.samples = len(recv)
    c._judge_timing(r, recv, stamps)
    return r, c.problems


T = 1_700_000_000.0 + np.arange(0.0, 2.0, 0.01)
"""2 s of a 100 Hz publisher."""


def test_clock_warnings() -> None:
    assert judged(T, T - 0.002)[1] == []  # 2 ms latency
    r, _ = judged(T, T - 0.002)
    assert r.latency_ms == pytest.approx(2.0, abs=1e-3) and r.rate_clock == "stamp"
    (ahead,) = judged(T, T + 0.05)[1]
    assert "50.0 ms ahead" in ahead.what and ahead.level == "warning"
    (behind,) = judged(T, T - 3.0)[1]
    assert "3.00 s behind" in behind.what
    r, (pace,) = judged(T, T[0] + (T - T[0]) * 6.0)
    assert "advance 6.00 s per s" in pace.what and r.latency_ms is None


def test_rates_gaps_and_needs_of_the_ground_truth() -> None:
    r, found = judged(T, T, Needs(ground_truth_hz=10.0, declared_hz=100.0))
    assert r.rate_hz == pytest.approx(100.0) and r.rate_resolution_hz == pytest.approx(100.0 / 199)
    assert found == []
    # a 0.6 s hole in the capture stamps: longer than ground_truth_gap (0.5 s)
    holed = np.concatenate([T[:50], T[110:]])
    r, found = judged(holed, holed)
    assert r.max_gap_s == pytest.approx(0.61)
    assert [p.level for p in found] == ["error"] and "ground_truth_gap 0.5 s" in found[0].what
    # 5 Hz: below clause 8's 10 Hz, and not the declared 100 Hz
    slow = T[::20]
    r, found = judged(slow, slow, Needs(ground_truth_hz=10.0, declared_hz=100.0))
    assert r.rate_hz == pytest.approx(5.0)
    assert [(p.level, "clause 8" in p.what) for p in found] == [("error", True), ("warning", False)]
    # unstamped: the receive clock (as ros2 topic hz), and a warning naming the stamps
    r, found = judged(T, np.zeros_like(T))
    assert r.rate_clock == "receive" and r.rate_hz == pytest.approx(100.0) and r.latency_ms is None
    assert [p.level for p in found] == ["warning"] and "unstamped" in found[0].what


def test_tokens_of_both_conventions_parse() -> None:
    assert (
        ros_type_name("geometry_msgs::msg::dds_::PoseStamped_") == "geometry_msgs/msg/PoseStamped"
    )
    assert ros_type_name("PoseStamped") is None
    bridge = bridge_tokens("abc1", [("MP", "robot1/odom", "nav_msgs/msg/Odometry", False)])
    assert bridge[0] == "@ros2_lv/abc1"
    e = parse_token(bridge[1])
    assert (e.kind, e.name, e.msgtype, e.source) == (
        "MP",
        "robot1/odom",
        "nav_msgs/msg/Odometry",
        "bridge",
    )
    rmw = "@ros2_lv/0/abc1/0/3/MS/%/%robot1/nav/%robot1%goal_pose/geometry_msgs::msg::dds_::PoseStamped_/RIHS01_x/::,10:,:,:,,"
    e = parse_token(rmw)
    assert (e.kind, e.name, e.msgtype, e.type_hash, e.node) == (
        "MS",
        "robot1/goal_pose",
        "geometry_msgs/msg/PoseStamped",
        "RIHS01_x",
        "robot1/nav",
    )
    assert parse_token("other/key") is None


# --- the command line -----------------------------------------------------------------


def write_profile(tmp_path: Path, text: str) -> str:
    path = tmp_path / "lab.yaml"
    path.write_text(text)
    return str(path)


def test_check_command_formats_and_exit_codes(router: str, tmp_path: Path, capsys) -> None:
    from isoplan.runner.cli import main

    good = write_profile(tmp_path, "convention: rmw_zenoh\ntimeouts: {reconnect: 3}\n")
    server = serve(router, profile("rmw_zenoh"))
    try:
        rc = main(
            [
                "check",
                "--connect",
                router,
                "--profile",
                good,
                "--window",
                str(WINDOW),
                "--format",
                "json",
            ]
        )
        data = json.loads(capsys.readouterr().out)
        assert rc == 0 and data["ok"] is True
        assert {k["key"] for k in data["keys"]} >= {
            "topics.ground_truth",
            "topics.odom",
            "actions.navigate_to_pose",
        }
        rc = main(["check", "--connect", router, "--profile", good, "--window", str(WINDOW), "--format", "plain", "--width", "60"])  # fmt: skip
        plain = capsys.readouterr().out
        assert rc == 0 and max(len(line) for line in plain.splitlines()) <= 60
        assert "topics.ground_truth (0/vrpn_mocap/robot/pose/*/*): alive;" in plain
        assert "stamp clock" in " ".join(plain.split()) and "(key)" in plain
        bad = write_profile(tmp_path, "convention: rmw_zenoh\ntopics: {ground_truth: mocap/pose}\n")
        rc = main(
            [
                "check",
                "--connect",
                router,
                "--profile",
                bad,
                "--window",
                str(WINDOW),
                "--width",
                "80",
            ]
        )
        out = capsys.readouterr().out
    finally:
        server.stop()
    assert rc == 1
    lines = out.splitlines()
    assert max(len(line) for line in lines) <= 80
    assert any(line.startswith("ground_truth") and "DEAD" in line for line in lines)
    assert "error topics.ground_truth: nothing published on 0/mocap/pose/*/*" in out
    # the one PoseStamped the robot publishes is proposed
    assert "set topics.ground_truth: vrpn_mocap/robot/pose if that is the one" in " ".join(
        out.split()
    )
    summary = next(i for i, line in enumerate(lines) if line.startswith("pre-flight FAILED"))
    assert all(line.startswith("    ") for line in lines[summary + 1 :])  # the last paragraph


def test_check_command_rejects_bad_input(tmp_path: Path, capsys) -> None:
    from isoplan.runner.cli import main

    bad = write_profile(tmp_path, "convention: carrier_pigeon\n")
    assert main(["check", "--profile", bad]) == 2
    assert "convention" in capsys.readouterr().err
    assert main(["check", "--backend", "tests.fakes:FakeBackend"]) == 2
    assert "no pre-flight check" in capsys.readouterr().err
    assert main(["check", "-o", "check_window=soon"]) == 2
    assert "check_window expects seconds" in capsys.readouterr().err
    rc = main(["check", "--connect", free_endpoint(), "-o", "open_timeout=1"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "no Zenoh router or robot answers there" in err and "Traceback" not in err


SMALL_PLAN = (
    "extends: {plans}/pose.yaml\nname: check before run\n"
    "tests:\n  pose:\n    trials: 1\n    configurations:\n      - {{path: straight, load: none}}\n"
)


def run(plan: Path, router: str, lab: str, store: Path, *extra: str) -> int:
    from isoplan.runner.cli import main

    argv = ["run", str(plan), "--backend", "zenoh", "--connect", router, "--profile", lab]
    return main([*argv, "--store", str(store), "--yes", "--accept-deviations", *extra])


def test_run_refuses_to_start_on_a_failing_check(router: str, tmp_path: Path, capsys) -> None:
    from isoplan.runner.store import Store

    plan = tmp_path / "plan.yaml"
    plan.write_text(SMALL_PLAN.format(plans=PLANS))
    bad = write_profile(tmp_path, "timeouts: {reconnect: 1}\ntopics: {ground_truth: mocap/pose}\n")
    store = tmp_path / "runs.db"
    server = serve(router, profile("ros2dds"))
    try:
        rc = run(plan, router, bad, store, "-o", f"check_window={WINDOW}")
        captured = capsys.readouterr()
        assert rc == 2
        assert "DEAD" in captured.out and "error topics.ground_truth" in captured.out
        assert "the run is not started" in captured.err and "--no-check" in captured.err
        assert not store.exists()  # no run recorded, no store created
        assert server.trials_received == 1  # the check offered the first trial; none ran
        assert server.goals_received == 0  # and never moved the robot
        # --no-check: the run starts (and its trial finds the dead ground truth)
        rc = run(plan, router, bad, store, "--retries", "0", "--no-check")
        captured = capsys.readouterr()
        assert "pre-flight" not in captured.out
        with Store(str(store)) as st:
            (before,) = st.runs()
        # resuming checks again, and a failing check leaves the run as it was
        resumed = run(plan, router, bad, store, "--resume", "last", "-o", f"check_window={WINDOW}")  # fmt: skip
        assert resumed == 2 and "the run is not started" in capsys.readouterr().err
    finally:
        server.stop()
    with Store(str(store)) as st:
        (after,) = st.runs()
    assert (after.id, after.status, after.resumes) == (before.id, before.status, before.resumes)


def test_run_checks_the_robot_then_runs(router: str, tmp_path: Path, capsys) -> None:
    plan = tmp_path / "plan.yaml"
    plan.write_text(SMALL_PLAN.format(plans=PLANS))
    lab = write_profile(tmp_path, "timeouts: {reconnect: 3}\n")
    server = serve(router, profile("ros2dds"), speed_factor=4.0)
    try:
        rc = run(plan, router, lab, tmp_path / "runs.db", "--allow-missing", "-o", f"check_window={WINDOW}")  # fmt: skip
    finally:
        server.stop()
    out = capsys.readouterr().out.splitlines()
    assert rc == 0
    check = next(i for i, line in enumerate(out) if line.startswith("pre-flight OK"))
    first = next(i for i, line in enumerate(out) if line.startswith("[1/1]"))
    assert check < first and "completed" in out[first]
