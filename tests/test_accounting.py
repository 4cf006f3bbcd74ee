"""Every scheduled result is accounted for (issue 14 item 1): value, or not computed + why."""

from __future__ import annotations

import csv
import json
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fakes import make_factory, make_schedule, make_trial, run_fake
from isoplan.runner.cli import main
from isoplan.spec.accounting import account, reason_of, scheduled_results, status_of
from isoplan.spec.evaluate import evaluate
from isoplan.spec.standstill import attained_poses

POSE = ("A_p", "A_o", "R_p", "R_o")


@pytest.fixture(autouse=True)
def _wide(monkeypatch: pytest.MonkeyPatch) -> None:
    """One line per reason: the terminal output is wrapped to $COLUMNS."""
    monkeypatch.setenv("COLUMNS", "400")


def _cli(capsys, *args: str) -> tuple[int, str]:
    code = main(list(args))
    return code, capsys.readouterr().out


def test_a_configuration_without_attained_poses_is_listed_everywhere(tmp_path: Path, capsys) -> None:  # fmt: skip
    """The zenoh case: every trial of one configuration lacked an attained pose."""
    trials = make_schedule(6)  # straight/none x3, straight/rated x3
    rated = {t.trial_id: ["restless"] for t in trials if t.configuration_key == "straight/rated"}
    store, rid, summary, _ = run_fake(tmp_path, trials, make_factory("fakes:FakeBackend", rated), evaluator=evaluate)  # fmt: skip
    store.close()
    db = str(tmp_path / "s.db")
    code, out = _cli(capsys, "results", rid, "--store", db, "--json")
    assert code == 3
    rows = {(r["configuration"], r["metric"]): r for r in json.loads(out)}
    assert set(rows) == {(f"straight/{k}@P1", n) for k in ("none", "rated") for n in POSE}
    lost = rows[("straight/rated@P1", "A_p")]
    assert lost["status"] == "not computed" and lost["value"] is None and lost["n"] == 3
    assert lost["reason"].startswith("3 of 3 trials have no attained pose: the robot never came to rest")  # fmt: skip
    assert rows[("straight/none@P1", "R_p")]["status"] == "computed"

    code, out = _cli(capsys, "results", rid, "--store", db, "--full")
    assert code == 3 and "straight/rated@P1 R_o: not computed: 3 of 3 trials" in out
    assert "4 of 8 scheduled results not computed" in out
    assert _cli(capsys, "results", rid, "--store", db, "--allow-missing")[0] == 0

    code, _ = _cli(capsys, "report", rid, "--store", db, "--out", str(tmp_path / "r"))
    assert code == 0
    doc = json.loads((tmp_path / "r" / "report.json").read_text())
    (metrics,) = [c["metrics"] for c in doc["clauses"]]
    assert [m["status"] for m in metrics].count("not computed") == 4
    assert all("no attained pose" in m["reason"] for m in metrics if m["status"] != "computed")
    with open(tmp_path / "r" / "pose.csv") as f:
        table = list(csv.DictReader(f))
    assert len(table) == 8 and sum(r["status"] == "not computed" and r["value"] == "" for r in table) == 4  # fmt: skip
    junit = ET.parse(tmp_path / "r" / "junit.xml").getroot()
    failures = [f for f in junit.iter("failure") if f.get("type") == "not-computed"]
    assert len(failures) == 4 and all("no attained pose" in f.get("message") for f in failures)
    html = (tmp_path / "r" / "report.html").read_text()
    assert html.count("not computed: 3 of 3 trials have no attained pose") >= 1


def test_closed_path_without_results_names_each_one(tmp_path: Path, capsys) -> None:
    """The replay case: completed trials of a closed path stored no result and no reason."""
    base = make_trial(0)
    closed = [
        replace(
            make_trial(i, configuration_key="closed/none"),
            command_poses=((5.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
            stops=(False, True),
            measured=(False, True),
        )  # fmt: skip
        for i in range(3)
    ]
    assert base.start == closed[0].command_poses[-1]
    script = {t.trial_id: ["restless"] for t in closed}
    store, rid, _, _ = run_fake(tmp_path, closed, make_factory("fakes:FakeBackend", script), evaluator=evaluate)  # fmt: skip
    store.close()
    code, out = _cli(capsys, "results", rid, "--store", str(tmp_path / "s.db"), "--full")
    assert code == 4  # nothing at all could be computed
    assert "no results stored" not in out
    for name in POSE:
        assert f"closed/none@P0 {name}: not computed: 3 of 3 trials have no attained pose" in out


def test_excluded_trials_are_counted_with_their_outcome(tmp_path: Path, capsys) -> None:
    trials = make_schedule(6)
    script = {trials[0].trial_id: ["abort"] * 3, trials[1].trial_id: ["hot"]}
    store, rid, _, _ = run_fake(tmp_path, trials, make_factory("fakes:FakeBackend", script), evaluator=evaluate,
                                check=_too_hot)  # fmt: skip
    store.close()
    code, out = _cli(capsys, "results", rid, "--store", str(tmp_path / "s.db"), "--json")
    rows = [r for r in json.loads(out) if r["configuration"] == "straight/none@P1"]
    assert {r["metric"]: r["status"] for r in rows} == {"A_p": "computed", "A_o": "computed", "R_p": "not computed", "R_o": "not computed"}  # fmt: skip
    assert all(r["excluded"] == {"infrastructure_error": 1, "invalid_conditions": 1} for r in rows)
    r_p = next(r for r in rows if r["metric"] == "R_p")
    assert r_p["reason"].startswith("repeatability needs at least 2 attained poses; 1 of 1 trials")
    assert "2 of 3 excluded: 1 infrastructure_error (measurement gap of 0.8 s (after 3 attempts)), 1 invalid_conditions (45.0 degC > 35)" in r_p["reason"]  # fmt: skip
    assert code == 3


def _too_hot(trial, record):
    from isoplan.spec.validator import Finding

    t = record.conditions.get("temperature_degC", 20.0)
    return [Finding("4.2-temperature", "4.2", "error", f"{t} degC > 35")] if t > 35 else []


def test_every_trial_an_infrastructure_error_exits_4(tmp_path: Path, capsys) -> None:
    plan = _plan(tmp_path)
    code, out = _cli(capsys, "run", str(plan), "--backend", "fakes:FakeBackend", "--store", str(tmp_path / "s.db"),
                     "--no-bag", "--retries", "0", "-o", 'script={"*": ["abort"]}', "--allow-missing")  # fmt: skip
    assert code == 4
    assert "no scheduled result could be computed (exit 4)" in out and "0 of 3 trials entered the results: 3 infrastructure_error" in out  # fmt: skip


def test_run_exits_3_on_a_missing_result_unless_allowed(tmp_path: Path, capsys) -> None:
    plan = _plan(tmp_path)
    args = ["run", str(plan), "--backend", "fakes:FakeBackend", "--no-bag", "-o", 'script={"order:3": ["restless"], "order:4": ["restless"], "order:5": ["restless"]}']  # fmt: skip
    code, out = _cli(capsys, *args, "--store", str(tmp_path / "a.db"))
    assert code == 3 and "4 of 8 scheduled results not computed (exit 3" in out
    code, out = _cli(capsys, *args, "--store", str(tmp_path / "b.db"), "--allow-missing")
    assert code == 0 and "accepted: --allow-missing" in out


def _plan(tmp_path: Path) -> Path:
    from fakes import small_plan

    return small_plan(tmp_path)


def test_an_interrupted_run_lists_its_results_as_not_computed(tmp_path: Path, capsys) -> None:
    from isoplan.runner.store import Store

    trials = make_schedule(4)
    with Store(tmp_path / "s.db") as store:
        rid = store.create_run(trials=trials, plan_text="", plan_json="{}", plan_hash="h", backend="fake")  # fmt: skip
        store.finish_run(rid, "interrupted")
    code, out = _cli(capsys, "results", rid, "--store", str(tmp_path / "s.db"), "--json")
    rows = json.loads(out)
    assert code == 4 and len(rows) == 8
    assert all(r["reason"].startswith("the run is interrupted") and "4 of 4 trials not run yet" in r["reason"] for r in rows)  # fmt: skip


def test_scheduled_results_per_clause_against_the_catalogue() -> None:
    from isoplan.spec.compiler import compile_plan
    from isoplan.spec.plan import load_plan

    trials = compile_plan(load_plan(Path(__file__).resolve().parents[1] / "plans" / "narrow_passage.yaml")).trials  # fmt: skip
    keys = scheduled_results(trials)
    configs = list(dict.fromkeys(t.configuration_key for t in trials))
    per_config = ["success_rate", "lateral_clearance_min", "lateral_clearance_mean", "traversal_time_mean", "contact_count"]  # fmt: skip
    loads = list(dict.fromkeys(t.load for t in trials))
    tail = [("narrow_passage", "all" if len(loads) == 1 else f"load={x}", "narrowest_width_passed") for x in loads]  # fmt: skip
    assert keys == [("narrow_passage", c, n) for c in configs for n in per_config] + tail


def test_computed_rows_keep_their_values_and_missing_rows_say_why() -> None:
    from fakes import fake_record

    trials = make_schedule(4)
    pairs = [(t, fake_record(t)) for t in trials[:3]]  # one rated trial only
    pairs[0][1].attained[:] = np.nan  # the fake trajectory never rests: no attained pose
    outcomes = {t.trial_id: ("completed", "") for t in trials[:3]} | {trials[3].trial_id: ("infrastructure_error", "link lost")}  # fmt: skip
    computed = evaluate(pairs)
    rows = account(trials, outcomes, computed, pairs)
    assert [m for m in rows if status_of(m) == "computed"] == computed
    missing = {(m.configuration, m.name): reason_of(m) for m in rows if status_of(m) != "computed"}
    assert set(missing) == {
        (f"straight/{k}@P1", n) for k in ("none", "rated") for n in ("R_p", "R_o")
    }
    assert missing[("straight/none@P1", "R_o")].startswith(
        "repeatability needs at least 2 attained poses; 1 of 2 trials has one (1 have none: the robot never came to rest"
    )
    assert missing[("straight/rated@P1", "R_p")] == (
        "repeatability needs at least 2 attained poses; 1 of 1 trials has one; "
        "1 of 2 excluded: 1 infrastructure_error (link lost)"
    )
    gt = pairs[0][1].ground_truth
    assert np.isnan(attained_poses(gt, trials[0])).all()  # a consistent NaN for the diagnosis


def test_attained_gap_names_the_cause() -> None:
    from fakes import fake_record
    from isoplan.spec.accounting import attained_gap

    trial = make_trial(0)  # goal (5, 0), tolerance 0.1 m, speed 1 m/s
    record = fake_record(trial)  # drives to the goal and ends there, never resting
    rule = "within 0.1 m of the goal for 1 s (speed below 0.01 m/s)"
    assert attained_gap(trial, record, 0) == f"the robot never came to rest, position and heading, {rule}"  # fmt: skip
    record.termination = "time_limit"
    assert attained_gap(trial, record, 0).startswith(
        "the trial ended time_limit and the robot never"
    )
    t = np.linspace(0.0, 8.0, 801)
    record.ground_truth = np.column_stack([t, np.minimum(t, 3.0), 0 * t, 0 * t])  # rests at x = 3
    record.termination = "stopped"
    assert attained_gap(trial, record, 0) == f"the robot came to rest only away from the goal, never {rule}"  # fmt: skip
    from isoplan.spec.standstill import standstill_intervals, turn_radius

    rest = np.column_stack([t, np.minimum(t, 5.0), 0 * t, 0 * t])  # at the goal from 5 s
    (t_s, _), *_ = standstill_intervals(rest, 0.01, 1.0, radius=turn_radius(trial))
    hole = (t >= t_s + 1.0 - 0.005) & (t <= t_s + 1.5 + 0.005)  # no sample in the window
    record.ground_truth = rest[~hole]
    assert np.isnan(attained_poses(record.ground_truth, trial)).all()
    assert attained_gap(trial, record, 0).startswith("no ground-truth sample in the 0.5 s averaging window")  # fmt: skip
    twice = replace(trial, command_poses=((5.0, 0.0, 0.0),) * 2, stops=(True, True), measured=(True, True))  # fmt: skip
    record.ground_truth = rest  # one rest at the goal, which the first of two goals there takes
    assert not np.isnan(attained_poses(rest, twice)[0]).any()
    assert np.isnan(attained_poses(rest, twice)[1]).all()
    assert attained_gap(twice, record, 1).startswith("the robot's rests at the goal were taken by earlier goals")  # fmt: skip
    record.ground_truth = np.column_stack([t, 0 * t, 0 * t, 0 * t])  # never left P0
    closed = replace(trial, command_poses=((0.0, 0.0, 0.0),))
    assert attained_gap(closed, record, 0) == "the robot rested at the goal only before it left its start"  # fmt: skip
    record.ground_truth = np.empty((0, 4))
    assert attained_gap(trial, record, 0) == "no ground truth was recorded"


def test_eligible_outcomes_are_the_runners() -> None:
    from isoplan.runner.outcomes import ELIGIBLE
    from isoplan.spec.accounting import ELIGIBLE_OUTCOMES

    assert set(ELIGIBLE_OUTCOMES) == {o.value for o in ELIGIBLE}


def test_narrowest_width_of_the_one_load_with_trials_is_that_loads_row() -> None:
    from fakes import fake_record
    from isoplan.spec.compiler import compile_plan
    from isoplan.spec.plan import load_plan

    root = Path(__file__).resolve().parents[1]
    trials = [t for t in compile_plan(load_plan(root / "plans" / "full.yaml")).trials if t.clause == "narrow_passage"]  # fmt: skip
    two = [replace(t, load="none", trial_id=t.trial_id + "n") for t in trials] + trials
    pairs = [(t, fake_record(t)) for t in trials]  # only the rated load ran
    outcomes = {t.trial_id: ("completed", "") for t in trials} | {t.trial_id: ("infrastructure_error", "link lost") for t in two[: len(trials)]}  # fmt: skip
    rows = {(m.configuration, m.name): m for m in account(two, outcomes, evaluate(pairs), pairs)}
    assert status_of(rows[("load=rated", "narrowest_width_passed")]) == "computed"
    assert reason_of(rows[("load=none", "narrowest_width_passed")]).startswith("0 of ")
    assert ("all", "narrowest_width_passed") not in rows
