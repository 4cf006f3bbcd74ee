"""CI end to end: ``isoplan run --backend zenoh`` against ``isoplan sim-robot`` (the drake
LiveRobot) through a router-mode session on 127.0.0.1, in both key conventions, for a small
pose plan (clause 5) and a small obstacle-detection plan (clause 6). The results must lie
within the simulator's expected ranges: those of the drake backend on the same plan."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fakes import free_endpoint, sim_robot_process, stop_process, wait_for_trial_channel
from isoplan.backends.zenoh.link import LinkSettings

pytestmark = [pytest.mark.zenoh, pytest.mark.drake, pytest.mark.slow]
PLANS = Path(__file__).resolve().parent.parent / "plans"
SPEED = "10"

SMALL = {
    "pose": "tests:\n  pose:\n    trials: 2\n    configurations:\n"
    "      - {path: straight, load: none}\n",
    "obstacle_detection": "tests:\n  obstacle_detection:\n    objects: [O2]\n"
    "    lateral: centre\n    loads: none\n    trials: 2\n",
    "narrow_passage": "tests:\n  narrow_passage:\n    clearances: [50 mm]\n    trials: 1\n",
}


SIX = (
    "tests:\n"
    "  pose: {paths: [rectangular], directions: [ccw], trials: 1, loads: none}\n"
    "  obstacle_detection: {objects: [O2], lateral: centre, loads: none, trials: 1}\n"
    "  obstacle_avoidance: {layouts: [single], trials: 1, loads: none}\n"
    "  path_deviation: {paths: [rectangular], trials: 1, loads: none}\n"
    "  narrow_passage: {clearances: [0.5 L_U], trials: 1, loads: none}\n"
    "  mapping: {trials: 1, loads: none}\n"
    # the simulated robot publishes nothing while its planner (clauses 7, 9) runs inside a
    # simulation step - planner_time 1 s per request, several requests, a Python validity
    # check: on a busy 2-core host more than robot_silence's 5 s of wall clock. Silence as
    # a fault is tested on its own (mocap-silent-2s, test_zenoh_backend).
    "zenoh: {timeouts: {robot_silence: 60}}\n"
)


def small_plan(tmp_path: Path, clause: str) -> Path:
    path = tmp_path / f"{clause}.yaml"
    path.write_text(f"extends: {PLANS / (clause + '.yaml')}\nname: zenoh CI {clause}\n" + SMALL[clause])  # fmt: skip
    return path


def run(plan: Path, store: Path, *extra: str) -> int:
    from isoplan.runner.cli import main

    return main(["run", str(plan), "--store", str(store), "--accept-deviations", "--yes", *extra])


def records(store: Path) -> list:
    from isoplan.runner.store import Store

    with Store(str(store)) as st:
        rid = st.run("last").id
        rows = st.trials(rid)
        return [(row, st.record(rid, row.trial_id)) for row in rows]


def final_x(rec) -> float:
    return float(rec.ground_truth[-1, 1])


@pytest.mark.parametrize("convention", ["ros2dds", "rmw_zenoh"])
@pytest.mark.parametrize("clause", ["pose", "obstacle_detection"])
def test_plan_on_the_simulated_robot_over_zenoh(
    router: str, tmp_path: Path, convention: str, clause: str
) -> None:
    plan = small_plan(tmp_path, clause)
    assert run(plan, tmp_path / "drake.db") == 0
    expected = records(tmp_path / "drake.db")
    with sim_robot_process(router, plan, SPEED, convention):
        code = run(plan, tmp_path / "zenoh.db", "--backend", "zenoh", "--connect", router,
                   "-o", f"convention={convention}", "--retries", "0")  # fmt: skip
    assert code == 0
    got = records(tmp_path / "zenoh.db")
    assert [row.outcome for row, _ in got] == ["completed"] * len(expected)
    for (_, rec), (_, ref) in zip(got, expected, strict=True):
        assert rec.termination == ref.termination
        assert rec.extras["convention"] == convention
        assert not rec.contacts()
        if clause == "pose":
            assert rec.attained[0, :2] == pytest.approx(ref.attained[0, :2], abs=0.02)
            assert np.hypot(*(rec.attained[0, :2] - (5.0, 0.0))) < 0.05  # plan: A_p < 50 mm
        else:  # the robot stops in front of O2 where the batch simulator stops
            assert final_x(rec) == pytest.approx(final_x(ref), abs=0.15)


@pytest.mark.parametrize(
    "fault, reason",
    [
        ({"mocap_silence": 2.0, "on_goal": 1}, r"ground truth \(vrpn_mocap/robot/pose\) silent"),
        ({"malformed": "ground_truth", "on_goal": 1}, r"topic vrpn_mocap/robot/pose \(key "),
        # killed while it answers the goal, or just after: no reply, or silence
        (
            {"exit": 3, "on_goal": 1},
            r"silent|no nav2_msgs/action/NavigateToPose action server answered",
        ),
    ],
    ids=["mocap-silent-2s", "malformed-cdr", "robot-killed-and-restarted"],
)
def test_faults_mid_run_are_infrastructure_errors_and_the_run_goes_on(
    router: str, tmp_path: Path, fault: dict, reason: str
) -> None:
    """Each fault aborts the attempt in progress (infrastructure_error, reason stored); the
    retry completes, the other trial is untouched and the store holds every trial."""
    import json
    import sqlite3
    import threading
    import time

    plan = small_plan(tmp_path, "pose")
    profile = tmp_path / "lab.yaml"
    profile.write_text(
        "timeouts: {reconnect: 30}\n"
    )  # a restarted robot may take long to boot on a busy host
    cmd = [sys.executable, "-m", "isoplan.runner.cli", "sim-robot", "--connect", router,
           "--plan", str(plan), "--speed", SPEED]  # fmt: skip
    procs = [subprocess.Popen([*cmd, "--fault", json.dumps(fault)], stderr=subprocess.DEVNULL)]
    wait_for_trial_channel(router, procs[0])
    stop = threading.Event()

    def restart_when_dead() -> None:  # the lab brings a crashed robot back
        while not stop.is_set():
            if procs[-1].poll() is not None:
                procs.append(subprocess.Popen(cmd, stderr=subprocess.DEVNULL))
            time.sleep(0.1)

    watcher = threading.Thread(target=restart_when_dead, daemon=True)
    watcher.start()
    store = tmp_path / "zenoh.db"
    try:
        code = run(plan, store, "--backend", "zenoh", "--connect", router,
                   "--profile", str(profile), "--retries", "1")  # fmt: skip
    finally:
        stop.set()
        watcher.join()
        for p in procs:
            stop_process(p)
    assert code == 0
    got = records(store)
    assert [row.outcome for row, _ in got] == ["completed", "completed"]
    assert [row.attempts for row, _ in got] == [2, 1]
    with sqlite3.connect(store) as db:
        reasons = [r[0] for r in db.execute("SELECT reason FROM attempts WHERE outcome != 'completed'")]  # fmt: skip
    assert len(reasons) == 1 and re.search(reason, reasons[0]), reasons
    for _, rec in got:
        assert np.hypot(*(rec.attained[0, :2] - (5.0, 0.0))) < 0.05


def test_mapping_plan_exports_the_robots_map_over_zenoh(router: str, tmp_path: Path) -> None:
    """Clause 10: the OccupancyGrid crosses the link; the map metrics match the simulator's."""
    from isoplan.runner.store import Store

    plan = PLANS / "mapping.yaml"
    assert run(plan, tmp_path / "drake.db") == 0
    with sim_robot_process(router, plan, SPEED):
        code = run(plan, tmp_path / "zenoh.db", "--backend", "zenoh", "--connect", router)
    assert code == 0
    ((row, rec),) = records(tmp_path / "zenoh.db")
    assert row.outcome == "completed" and rec.occupancy_map is not None
    assert rec.occupancy_map.data.ndim == 2 and rec.occupancy_map.resolution > 0

    def metric(store: Path, name: str) -> float:
        with Store(str(store)) as st:
            return next(m.value for m in st.metrics(st.run("last").id) if m.name == name)

    for name, tolerance in (("coverage", 0.05), ("pair_error_mean", 0.02), ("cell_distance_mean", 0.02)):  # fmt: skip
        assert metric(tmp_path / "zenoh.db", name) == pytest.approx(
            metric(tmp_path / "drake.db", name), abs=tolerance
        )


def test_pose_plan_on_a_robot_known_only_by_its_lab_profile(tmp_path: Path) -> None:
    """The issue's acceptance check in small: a robot emulator that knows nothing of isoplan
    (ros2dds keys under a bridge namespace, its own mocap body, no operator channel, never
    reset between trials) completes a pose plan from a lab profile alone; the backend drives
    it back to P0 before the second trial."""
    from isoplan.backends.zenoh.simrobot import SimRobotServer, SimSettings
    from isoplan.spec.compiler import compile_plan
    from isoplan.spec.lab_profile import load_lab_profile
    from isoplan.spec.plan import load_plan
    from test_zenoh_emulator import factory

    plan = small_plan(tmp_path, "pose")
    profile = tmp_path / "lab.yaml"
    profile.write_text(
        "namespace: courier\ntopics: {ground_truth: vrpn_mocap/courier_x/pose, map: null}\n"
    )
    endpoint = free_endpoint()
    first = compile_plan(load_plan(str(plan))).trials[0]
    robot = SimRobotServer(
        LinkSettings(connect=(), listen=(endpoint,), mode="peer"),
        load_lab_profile(str(profile)),
        factory=factory,
        settings=SimSettings(speed_factor=float(SPEED)),
        world=first,
        operator_channel=False,
    ).start()
    try:
        code = run(plan, tmp_path / "lab.db", "--backend", "zenoh", "--connect", endpoint,
                   "--profile", str(profile), "--retries", "0")  # fmt: skip
    finally:
        robot.stop()
    assert code == 0
    got = records(tmp_path / "lab.db")
    assert [row.outcome for row, _ in got] == ["completed", "completed"]
    assert robot.goals_received == 3  # P1; back to P0; P1
    for _, rec in got:
        assert rec.extras["ground_truth_key"] == "courier/vrpn_mocap/courier_x/pose"
        assert np.hypot(*(rec.attained[0, :2] - (5.0, 0.0))) < 0.01


def test_a_refused_passage_over_zenoh_is_the_robots_refusal(router: str, tmp_path: Path) -> None:
    """670 mm < w + 2 x inflation: the simulated robot refuses at once, as in the batch run,
    and the zenoh record says so (not a time limit)."""
    plan = small_plan(tmp_path, "narrow_passage")
    # exit 3: a refused width has no lateral clearance or traversal time (listed, with why)
    assert run(plan, tmp_path / "drake.db") == 3
    ((_, ref),) = records(tmp_path / "drake.db")
    assert ref.termination == "aborted_by_robot"
    with sim_robot_process(router, plan, SPEED):
        code = run(plan, tmp_path / "zenoh.db", "--backend", "zenoh", "--connect", router,
                   "--retries", "0")  # fmt: skip
    assert code == 3
    ((row, rec),) = records(tmp_path / "zenoh.db")
    assert row.outcome == "failed_by_robot" and rec.termination == "aborted_by_robot"
    reasons = [e.detail for e in rec.events if e.kind == "aborted_by_robot"]
    assert any("no opening fits" in r for r in reasons), rec.events
    assert rec.duration < 10.0 and not rec.contacts()


@pytest.mark.parametrize("convention", ["ros2dds", "rmw_zenoh"])
def test_all_six_clauses_through_nav2s_actions(
    router: str, tmp_path: Path, convention: str
) -> None:
    """One trial of each clause (5-10) over Zenoh, goals through NavigateToPose and
    NavigateThroughPoses: every trial ends as in the batch simulator, every measured goal
    has an attained pose matching it, every trial's start pose is in the report."""
    from isoplan.runner.report.assemble import load_report
    from isoplan.spec.accounting import attained_gap

    plan = tmp_path / "six.yaml"
    plan.write_text(f"extends: {PLANS / 'full.yaml'}\nname: zenoh CI six clauses\n{SIX}")
    batch = run(plan, tmp_path / "drake.db")
    assert batch in (0, 3)  # 3: one trial per clause leaves some results not computed
    expected = records(tmp_path / "drake.db")
    with sim_robot_process(router, plan, SPEED, convention):
        code = run(plan, tmp_path / "zenoh.db", "--backend", "zenoh", "--connect", router,
                   "-o", f"convention={convention}", "--retries", "0")  # fmt: skip
    assert code == batch  # the same results computed as in the batch simulator
    got = records(tmp_path / "zenoh.db")
    assert [row.clause for row, _ in got] == [row.clause for row, _ in expected]
    assert all(row.outcome == "completed" for row, _ in got), [(r.clause, r.reason) for r, _ in got]  # fmt: skip
    for (row, rec), (_, ref) in zip(got, expected, strict=True):
        assert rec.termination == ref.termination, row.clause
        assert rec.extras["goal_mode"] == "action"
        measured = ~np.isnan(ref.attained[:, 0])
        assert (~np.isnan(rec.attained[:, 0]) == measured).all(), row.clause
        assert rec.attained[measured, :2] == pytest.approx(ref.attained[measured, :2], abs=0.03)
        for goal in np.flatnonzero(np.array(row.trial().measured) & ~measured):
            assert attained_gap(row.trial(), rec, int(goal))  # every missing pose has its reason
    report = load_report("last", tmp_path / "zenoh.db")
    starts = [f for f in report.findings if f.rule == "4-start-pose"]
    assert sorted(f.trial_id for f in starts) == sorted(row.trial_id for row, _ in got)
