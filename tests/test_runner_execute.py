"""The execution loop: outcomes, retries, deadline, fail-fast, confirmations, stop and resume."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from fakes import fake_record, make_factory, make_schedule, make_trial, run_fake
from isoplan.runner.execute import BackendFactory, RunSettings, StopController, run_schedule
from isoplan.runner.outcomes import ELIGIBLE
from isoplan.runner.prompts import TerminalConfirmer
from isoplan.runner.store import Store

FAKE = "fakes:FakeBackend"


def _factory(script: dict | None = None, target: str = FAKE, **settings) -> BackendFactory:
    return make_factory(target, script, **settings)


DEFAULT = RunSettings()


def _run(tmp_path: Path, trials, factory, settings=DEFAULT, **kw):
    return run_fake(tmp_path, trials, factory, settings, **kw)


def _outcomes(store: Store, rid: str) -> list[tuple[str | None, int]]:
    return [(r.outcome, r.attempts) for r in store.trials(rid)]


def test_each_outcome_and_its_reason(tmp_path: Path) -> None:
    trials = make_schedule(6)
    script = {"order:1": ["robot"], "order:2": ["stuck"], "order:3": ["protocol"] * 3,
              "order:4": ["hot"], "order:5": ["abort", "ok"]}  # fmt: skip

    def check(trial, record):
        t = record.conditions.get("temperature_degC", 22.0)
        return [] if t <= 30 else [type("F", (), {"rule": "temperature", "clause": "4.2", "level": "error", "message": f"{t} degC above 30 degC"})()]  # fmt: skip

    store, rid, summary, seen = _run(tmp_path, trials, _factory(script), check=check)
    assert _outcomes(store, rid) == [
        ("completed", 1), ("failed_by_robot", 1), ("failed_by_robot", 1),
        ("infrastructure_error", 3), ("invalid_conditions", 1), ("completed", 2),
    ]  # fmt: skip
    rows = store.trials(rid)
    assert "localisation lost" in rows[1].reason and rows[2].reason == "time_limit"
    assert "protocol error" in rows[3].reason and "after 3 attempts" in rows[3].reason
    assert "45.0 degC" in rows[4].reason
    assert store.findings(rid, trial_level=True)[0]["rule"] == "temperature"
    # a robot failure without observations still gets a record, so it counts in the results
    failed = store.record(rid, trials[1].trial_id)
    assert failed.termination == "aborted_by_robot" and failed.ground_truth.shape == (0, 4)
    assert store.record(rid, trials[3].trial_id) is None
    assert [t.trial_id for t, _ in seen] == [trials[i].trial_id for i in (0, 1, 2, 5)]
    assert summary.status == "completed" and store.run(rid).status == "completed"
    assert [a["outcome"] for a in store.attempts(rid, trials[5].trial_id)] == ["infrastructure_error", "completed"]  # fmt: skip


def test_retries_follow_the_setting(tmp_path: Path) -> None:
    trials = make_schedule(2)
    store, rid, _, _ = _run(
        tmp_path, trials, _factory({"*": ["abort"] * 5}), RunSettings(retries=0)
    )
    assert _outcomes(store, rid) == [("infrastructure_error", 1)] * 2


def test_record_over_the_time_limit_is_a_robot_failure(tmp_path: Path) -> None:
    trials = [make_trial(0, time_limit=2.0)]  # the fake's trajectory lasts 5 s
    store, rid, _, _ = _run(tmp_path, trials, _factory())
    row = store.trials(rid)[0]
    assert row.outcome == "failed_by_robot" and "time limit of 2.0 s" in row.reason


def test_a_hanging_backend_hits_the_wall_clock_deadline(tmp_path: Path) -> None:
    trials = [make_trial(0, time_limit=0.2), make_trial(1, time_limit=10.0)]
    settings = RunSettings(retries=1, deadline_grace=0.1)
    store, rid, _, _ = _run(tmp_path, trials, _factory({"order:0": ["hang", "hang"]}), settings)
    rows = store.trials(rid)
    assert rows[0].outcome == "infrastructure_error" and "deadline" in rows[0].reason
    # cut at the deadline: an attempt it did not cut would sleep a minute more (fakes "hang")
    assert rows[0].attempts == 2 and (rows[0].wall_s or 0) < 30.0
    assert rows[1].outcome == "completed"  # the backend was restarted and went on


def test_fail_fast_stops_and_resume_finishes(tmp_path: Path) -> None:
    trials = make_schedule(5)
    factory = _factory({"order:2": ["robot"]})
    store, rid, summary, _ = _run(tmp_path, trials, factory, RunSettings(fail_fast=True))
    assert summary.status == "stopped" and store.run(rid).status == "stopped"
    assert [o for o, _ in _outcomes(store, rid)] == ["completed", "completed", "failed_by_robot", None, None]  # fmt: skip
    again = run_schedule(store, rid, factory, RunSettings(), evaluator=lambda pairs: [])
    assert again.status == "completed"
    assert [o for o, _ in _outcomes(store, rid)] == ["completed"] * 2 + ["failed_by_robot"] + ["completed"] * 2  # fmt: skip


def test_stop_request_finishes_current_trial_and_resume_runs_the_rest_once(tmp_path: Path) -> None:
    trials = make_schedule(8)
    controller = StopController()

    class StopAfterThree:
        def __init__(self):
            self.n = 0

        def start(self, total, counts): ...
        def trial_started(self, trial): ...
        def note(self, text): ...
        def stop(self): ...

        def trial_finished(self, result):
            self.n += 1
            if self.n == 3:
                controller.request_stop()

    store, rid, summary, _ = _run(tmp_path, trials, _factory(), observer=StopAfterThree(), controller=controller)  # fmt: skip
    assert summary.status == "interrupted" and store.run(rid).status == "interrupted"
    assert store.counts(rid) == {"completed": 3, "pending": 5}
    store.resume_run(rid)
    summary = run_schedule(store, rid, _factory(), RunSettings(), evaluator=lambda pairs: [])
    assert summary.status == "completed" and store.counts(rid) == {"completed": 8}
    assert store.run(rid).resumes == 1
    for t in trials:
        np.testing.assert_array_equal(store.record(rid, t.trial_id).ground_truth, fake_record(t).ground_truth)  # fmt: skip


def test_operator_steps_are_prompted_and_recorded(tmp_path: Path) -> None:
    steps = ("place the robot at P0", "attach the rated load")
    trials = [make_trial(i, setup_steps=steps) for i in range(3)]
    answers = iter(["", "", "s", "", "", ""])
    out = io.StringIO()
    confirm = TerminalConfirmer(out, read=lambda prompt: next(answers))
    store, rid, _, _ = _run(tmp_path, trials, _factory(target="fakes:FakeOperatorBackend"), confirm=confirm)  # fmt: skip
    assert [o for o, _ in _outcomes(store, rid)] == ["completed", "skipped", "completed"]
    assert store.trials(rid)[1].reason.startswith("skipped by the operator at step 1")
    conf = store.confirmations(rid)
    assert [(c["trial_id"], c["step"], c["by"]) for c in conf] == [
        (trials[0].trial_id, steps[0], "operator"), (trials[0].trial_id, steps[1], "operator"),
        (trials[2].trial_id, steps[0], "operator"), (trials[2].trial_id, steps[1], "operator"),
    ]  # fmt: skip
    assert all(c["confirmed_at"].endswith("Z") for c in conf)
    assert "set-up for trial" in out.getvalue()
    assert store.run(rid).status == "incomplete"  # a skipped trial waits for a resume


def test_operator_can_stop_the_run(tmp_path: Path) -> None:
    trials = [make_trial(i, setup_steps=("place the robot at P0",)) for i in range(3)]
    answers = iter(["", "q"])
    confirm = TerminalConfirmer(io.StringIO(), read=lambda prompt: next(answers))
    store, rid, summary, _ = _run(tmp_path, trials, _factory(target="fakes:FakeOperatorBackend"), confirm=confirm)  # fmt: skip
    assert summary.status == "interrupted"
    assert store.counts(rid) == {"completed": 1, "pending": 2}


def test_simulator_steps_are_confirmed_automatically(tmp_path: Path) -> None:
    trials = [make_trial(0, setup_steps=("place the robot at P0",))]
    store, rid, _, _ = _run(tmp_path, trials, _factory())
    assert [c["by"] for c in store.confirmations(rid)] == ["auto"]


def test_only_eligible_trials_reach_the_evaluator_and_metrics_are_stored(tmp_path: Path) -> None:
    from isoplan.spec.metrics.common import Metric

    trials = make_schedule(4)

    def evaluator(pairs):
        xs = [float(rec.attained[0, 0]) for _, rec in pairs]
        return [Metric("pose", "all", "mean_x", float(np.mean(xs)), "m", len(xs), None, None, "1", None, tuple(xs))]  # fmt: skip

    store, rid, summary, _ = _run(tmp_path, trials, _factory({"order:0": ["abort"] * 3}), evaluator=evaluator)  # fmt: skip
    stored = store.metrics(rid)
    (m,) = [m for m in stored if m.name == "mean_x"]
    assert m.n == 3 and m.value == pytest.approx(np.mean([fake_record(t).attained[0, 0] for t in trials[1:]]))  # fmt: skip
    assert [x.value for x in summary.metrics] == pytest.approx([x.value for x in stored], nan_ok=True)  # fmt: skip
    # the schedule's clause-5 results the evaluator did not produce are listed, with why
    assert {x.name for x in stored if x is not m} == {"A_p", "A_o", "R_p", "R_o"}
    assert all(x.warning.startswith("not computed: ") for x in stored if x is not m)
    assert {o.value for o in ELIGIBLE} == {"completed", "failed_by_robot"}


def test_bad_backend_output_is_an_infrastructure_error(tmp_path: Path) -> None:
    from isoplan.runner.execute import classify

    trial = make_trial(0)
    record = fake_record(trial)
    record.attained = np.zeros((2, 3))
    outcome, reason = classify(trial, record)
    assert outcome.value == "infrastructure_error" and "attained" in reason
    record = fake_record(make_trial(1))
    assert classify(trial, record)[0].value == "infrastructure_error"


def test_schedule_is_read_back_from_the_store(tmp_path: Path) -> None:
    trials = make_schedule(3)
    with Store(tmp_path / "s.db") as store:
        rid = store.create_run(trials=trials, plan_text="", plan_json="{}", plan_hash="h", backend="fake")  # fmt: skip
        assert store.schedule(rid) == trials
        assert json.loads(store.trials(rid)[0].trial_json)["trial_id"] == trials[0].trial_id


def test_unknown_pending_backend_error_leaves_trials_pending(tmp_path: Path) -> None:
    from isoplan.spec.errors import BackendUnavailable

    with pytest.raises(BackendUnavailable):
        _run(tmp_path, make_schedule(2), _factory(target="fakes:NoSuchBackend"))
    with Store(tmp_path / "s.db") as store:
        assert store.counts(store.resolve("last")) == {"pending": 2}


def test_ctrl_c_at_an_operator_prompt_abandons_the_trial_at_once(tmp_path: Path) -> None:
    import os
    import signal

    trials = [make_trial(i, setup_steps=("place the robot at P0",)) for i in range(3)]
    answers = iter([""])

    def read(prompt: str) -> str:
        try:
            return next(answers)
        except StopIteration:
            os.kill(os.getpid(), signal.SIGINT)  # the operator presses Ctrl-C once
            raise AssertionError("the prompt was not abandoned") from None

    confirm = TerminalConfirmer(io.StringIO(), read=read)
    with StopController() as controller:
        store, rid, summary, _ = _run(tmp_path, trials, _factory(target="fakes:FakeOperatorBackend"), confirm=confirm, controller=controller)  # fmt: skip
    assert summary.status == "interrupted"
    assert store.counts(rid) == {"completed": 1, "pending": 2}
