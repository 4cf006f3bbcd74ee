"""Issue 11's check: ``isoplan run --backend zenoh`` drives an independent robot that behaves
like Nav2 (tests/nav2_twin.py: no isoplan code, rosbags CDR of the published interface
definitions, its own reading of zenoh-bridge-ros2dds and rmw_zenoh) through a pose plan and
an obstacle-detection plan, in both conventions and both result flavours (Humble, Jazzy).

Checked: aborted goals end as ``aborted_by_robot`` within seconds, with the robot's error
(Jazzy); every configuration has results; the attained poses and A_p / A_o match the
twin's true rest poses, worked out here by hand from its log; the stopping clearance matches
the twin's rest pose in front of the box; nothing keeps driving after a trial ended (every
abandoned goal is cancelled before the twin would drive around the obstacle, and the twin
ends the run at rest without a goal); in rmw_zenoh isoplan's graph tokens carry the type
hashes the twin computes (tests/nav2_twin_types.py) and no sample or query is refused.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from fakes import stop_process

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]
pytest.importorskip("zenoh")

HERE = Path(__file__).resolve().parent
PLANS = HERE.parent / "plans"
TWIN = HERE / "nav2_twin.py"
sys.path.insert(0, str(HERE))
import nav2_twin as twin_model  # noqa: E402  (constants of the twin: bias, footprint)
import nav2_twin_types  # noqa: E402

POSE = "tests:\n  pose:\n    trials: 3\n    configurations:\n      - {path: straight, load: none}\n"
DETECTION = "tests:\n  obstacle_detection:\n    objects: [O2]\n    lateral: centre\n    loads: none\n    trials: 2\n"  # fmt: skip
ABORT_EVERY = 3
"""Goals: 1 trial 1, 2 back to P0, 3 trial 2 (aborted), 4 back to P0, 5 trial 3."""


def plan(tmp_path: Path, base: str, body: str) -> Path:
    path = tmp_path / f"{base}.yaml"
    path.write_text(f"extends: {PLANS / (base + '.yaml')}\nname: Nav2 twin {base}\n{body}")
    return path


def lab_profile(tmp_path: Path, convention: str, distro: str, goal: str = "action") -> Path:
    path = tmp_path / "lab.yaml"
    path.write_text(
        f"convention: {convention}\nros_distro: {distro}\nnamespace: twin\ngoal: {goal}\n"
        "topics: {map: null, cmd_vel: cmd_vel}\n"
        # a loaded host can starve the twin's publisher for seconds; silence as a fault has
        # its own tests (test_zenoh_run), this one checks outcomes and poses
        "timeouts: {robot_silence: 60}\n"
    )
    return path


def read_log(log: Path) -> list[dict]:
    return [json.loads(line) for line in log.read_text().splitlines() if line.strip()]


@contextmanager
def nav2_twin(router: str, tmp_path: Path, convention: str, distro: str, *extra: str) -> Iterator[Path]:  # fmt: skip
    """The twin in its own process, until the block ends; yields its log."""
    log = tmp_path / "twin.jsonl"
    proc = subprocess.Popen(
        [sys.executable, str(TWIN), "--connect", router, "--convention", convention,
         "--distro", distro, "--namespace", "twin", "--log", str(log), *extra],
        stderr=subprocess.PIPE,
    )  # fmt: skip
    try:
        began = time.monotonic()
        while not (log.exists() and any(e["event"] == "ready" for e in read_log(log))):
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() - began < 120, "the twin did not start"
            time.sleep(0.05)
        yield log
    finally:
        code = stop_process(proc, grace=60.0)  # it writes its final state on SIGTERM
    assert code == 0, proc.stderr.read().decode()


def run(plan_path: Path, store: Path, router: str, profile: Path) -> int:
    from isoplan.runner.cli import main

    return main(["run", str(plan_path), "--store", str(store), "--accept-deviations", "--yes",
                 "--backend", "zenoh", "--connect", router, "--profile", str(profile),
                 "--retries", "0"])  # fmt: skip


def stored(store: Path) -> list:
    from isoplan.runner.store import Store

    with Store(str(store)) as st:
        rid = st.run("last").id
        return [(row, st.record(rid, row.trial_id)) for row in st.trials(rid)]


def metrics(store: Path, clause: str) -> dict[str, object]:
    from isoplan.runner.report.assemble import load_report

    rows = [m for m in load_report("last", store).metrics if m.clause == clause]
    return {m.name: m for m in rows}


def rests(events: list[dict]) -> list[dict]:
    return [e for e in events if e["event"] == "rest"]


def nothing_drives_on(events: list[dict]) -> None:
    """Every goal ended; none made the twin drive around the obstacle; it ends at rest."""
    assert not [e for e in events if e["event"] == "detour"], "a goal kept the robot driving"
    numbers = {e["number"] for e in events if e["event"] == "goal"}
    ended = {e["number"] for e in events if e["event"] == "status"}
    assert numbers == ended, f"goals never ended: {sorted(numbers - ended)}"
    (last,) = [e for e in events if e["event"] == "exit"]
    assert last["active"] is None and not last["moving"], last


def graph_checks(events: list[dict], convention: str, distro: str, goal: str = "action") -> None:
    assert not [e for e in events if e["event"].endswith("_refused")], "the robot refused isoplan's data"  # fmt: skip
    if convention != "rmw_zenoh":
        return
    tokens = {e["key"] for e in events if e["event"] == "token" and "/isoplan" in e["key"] and e["kind"].endswith("PUT")}  # fmt: skip
    assert any(k.endswith("/NN/%/%twin/isoplan") for k in tokens), tokens
    store = nav2_twin_types.typestore(distro)
    want = {
        "%twin%vrpn_mocap%robot%pose": "geometry_msgs/msg/PoseStamped",
        "%twin%cmd_vel": "geometry_msgs/msg/Twist",
    }
    if goal == "action":
        want |= {
            "%twin%navigate_to_pose%_action%send_goal": "nav2_msgs/action/NavigateToPose_SendGoal",
            "%twin%navigate_to_pose%_action%cancel_goal": "action_msgs/srv/CancelGoal",
            "%twin%navigate_to_pose%_action%status": "action_msgs/msg/GoalStatusArray",
        }
    else:
        want["%twin%goal_pose"] = "geometry_msgs/msg/PoseStamped"
    for name, typename in want.items():
        found = {k.split("/")[-2] for k in tokens if f"/isoplan/{name}/" in k}
        expected = "TypeHashNotSupported" if distro == "humble" else nav2_twin_types.rihs01(store, typename)  # fmt: skip
        assert found == {expected}, f"{name}: isoplan advertises {found}, the robot's type is {expected}"  # fmt: skip


@pytest.mark.parametrize(
    ("convention", "distro", "goal"),
    [
        ("ros2dds", "jazzy", "action"),
        ("rmw_zenoh", "jazzy", "action"),
        ("rmw_zenoh", "humble", "action"),
        ("rmw_zenoh", "jazzy", "topic"),  # goal_pose, the navigator's status read for the outcome
    ],
)
def test_pose_plan_on_an_independent_nav2_robot(router: str, tmp_path: Path, convention: str, distro: str, goal: str) -> None:  # fmt: skip
    plan_path = plan(tmp_path, "pose", POSE)
    profile = lab_profile(tmp_path, convention, distro, goal)
    with nav2_twin(router, tmp_path, convention, distro, "--abort-every", str(ABORT_EVERY)) as log:
        code = run(plan_path, tmp_path / "twin.db", router, profile)
    events = read_log(log)
    got = stored(tmp_path / "twin.db")
    assert [row.outcome for row, _ in got] == ["completed", "failed_by_robot", "completed"], [
        (row.outcome, row.reason) for row, _ in got
    ]
    assert code == 0  # a trial failed by the robot is a result: every result is computed
    # the aborted goal: the robot's refusal, within seconds of its decision, not the 120 s goal timeout
    _, aborted = got[1]
    assert aborted.termination == "aborted_by_robot"
    (why,) = [e.detail for e in aborted.events if e.kind == "aborted_by_robot"]
    assert "ABORTED" in why
    if distro == "jazzy":
        assert "error_code 105: Failed to make progress" in why
    assert aborted.duration < twin_model.ABORT_AFTER + 5.0
    assert max(aborted.extras["outcome_after_status_s"]) < 5.0
    # attained poses: the twin's true rest poses at the goal (its bias), worked out by hand
    command = (5.0, 0.0, 0.0)
    at_goal = [e["pose"] for e in rests(read_log(log)) if e["number"] % 2 == 1 and e["at_aim"]]
    assert len(at_goal) == 2  # trials 1 and 3 (goal 3 was aborted on the way)
    true = np.array(at_goal)
    for (_, rec), pose in zip([got[0], got[2]], true, strict=True):
        assert rec.termination == "goal_reached"
        assert rec.attained[0, :2] == pytest.approx(pose[:2], abs=0.001)
        assert rec.attained[0, 2] == pytest.approx(math.degrees(pose[2]), abs=0.05)
    a_p = math.hypot(*(true[:, :2].mean(axis=0) - command[:2]))  # clause 5.4: A_p
    a_o = math.degrees(true[:, 2].mean()) - command[2]  # A_o, deg
    assert a_p == pytest.approx(math.hypot(*twin_model.BIAS[:2]), abs=1e-6)
    assert a_o == pytest.approx(math.degrees(twin_model.BIAS[2]), abs=1e-6)
    results = metrics(tmp_path / "twin.db", "pose")
    assert results, "the configuration has no results"
    assert all(m.status == "computed" for m in results.values() if m.name in ("A_p", "A_o"))
    assert results["A_p"].value == pytest.approx(a_p, abs=0.001)
    assert abs(results["A_o"].value) == pytest.approx(abs(a_o), abs=0.05)
    nothing_drives_on(events)
    graph_checks(events, convention, distro, goal)


@pytest.mark.parametrize(("convention", "distro"), [("ros2dds", "humble"), ("rmw_zenoh", "jazzy")])
def test_obstacle_detection_plan_on_an_independent_nav2_robot(router: str, tmp_path: Path, convention: str, distro: str) -> None:  # fmt: skip
    from isoplan.spec.compiler import compile_plan
    from isoplan.spec.plan import load_plan

    plan_path = plan(tmp_path, "obstacle_detection", DETECTION)
    trial = compile_plan(load_plan(str(plan_path))).trials[0]
    (box,) = trial.objects
    assert box.kind == "box" and box.theta_deg == 0.0
    obstacle = f"{box.x},{box.y},{box.length},{box.width}"
    profile = lab_profile(tmp_path, convention, distro)
    with nav2_twin(router, tmp_path, convention, distro, "--obstacle", obstacle) as log:
        code = run(plan_path, tmp_path / "twin.db", router, profile)
    events = read_log(log)
    got = stored(tmp_path / "twin.db")
    assert [row.outcome for row, _ in got] == ["completed", "completed"], [(r.outcome, r.reason) for r, _ in got]  # fmt: skip
    assert code in (0, 3)  # 3: two trials leave some clause-6 results not computed
    # each trial ends with the robot stopped in front of the box and its goal cancelled
    cancels = [e for e in events if e["event"] == "cancel" and e["return_code"] == 0]
    assert len(cancels) == 2, cancels
    blocked = [e for e in rests(events) if e["blocked"]]
    assert len(blocked) == 2
    face = box.x - box.length / 2
    for (_, rec), rest in zip(got, blocked, strict=True):
        assert rec.termination == "stopped"
        clearance = face - (
            rest["pose"][0] + twin_model.HALF_LENGTH
        )  # by hand, from the twin's pose
        assert final_gap(rec, face) == pytest.approx(clearance, abs=0.002)
    results = metrics(tmp_path / "twin.db", "obstacle_detection")
    assert results, "the configuration has no results"
    clearances = [face - (r["pose"][0] + twin_model.HALF_LENGTH) for r in blocked]
    mean = results.get("stopping_clearance_mean")
    assert mean is not None and mean.status == "computed", results.keys()
    assert mean.value == pytest.approx(np.mean(clearances), abs=0.005)
    nothing_drives_on(events)
    graph_checks(events, convention, distro)


def final_gap(rec, face: float) -> float:
    """m between the robot's front and the box's face at the end of the trial (ground truth)."""
    return face - (float(rec.ground_truth[-1, 1]) + twin_model.HALF_LENGTH)
