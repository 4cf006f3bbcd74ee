"""The runner's side of the backend contract: the operator channel a backend asks through
mid-trial (``BackendOptions.operator``), the ``prepare`` hook outside the deadline, and the
partial records of failed attempts (``TrialAborted.record``), kept but never in the results.
"""

from __future__ import annotations

import io
import sqlite3
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from fakes import fake_record, make_factory, make_schedule, make_trial, run_fake, small_plan
from isoplan.runner.cli import main
from isoplan.runner.execute import BackendFactory, RunSettings
from isoplan.runner.prompts import TerminalConfirmer, auto_asker
from isoplan.spec.errors import UsageError

ROBOT = "fakes:FakeOperatorBackend"
STEP = ("place the robot at P0",)


def _factory(script: dict | None = None, target: str = ROBOT, **settings) -> BackendFactory:
    return make_factory(target, script, **settings)


DEFAULT = RunSettings()


def _run(tmp_path: Path, trials, factory, settings=DEFAULT, **kw):
    return run_fake(tmp_path, trials, factory, settings, **kw)


def _terminal(answers: list[str]) -> tuple[TerminalConfirmer, list[str], list[str]]:
    """A terminal whose operator types ``answers``; returns it, the prompts and pause log."""
    feed, prompts, pauses = iter(answers), [], []

    @contextmanager
    def pause():
        pauses.append("paused")
        yield

    def read(prompt: str) -> str:
        prompts.append(prompt)
        return next(feed)

    return TerminalConfirmer(io.StringIO(), pause=pause, read=read), prompts, pauses


# -- 1. operator requests from inside a backend ----------------------------------------------


def test_a_backend_request_is_asked_on_the_terminal_and_recorded(tmp_path: Path) -> None:
    trials = [make_trial(0, setup_steps=STEP)]
    terminal, prompts, pauses = _terminal(["", ""])
    store, rid, _, _ = _run(tmp_path, trials, _factory({"*": ["ask"]}), confirm=terminal, ask=terminal.ask)  # fmt: skip
    assert store.trials(rid)[0].outcome == "completed"
    assert "place obstacle O2" in prompts[1] and pauses == ["paused", "paused"]
    rows = store.confirmations(rid)
    assert [(c["step_index"], c["by"], c["source"], c["attempt"]) for c in rows] == [
        (0, "operator", "setup", 1), (1, "operator", "backend", 1),
    ]  # fmt: skip
    assert rows[1]["step"] == f"place obstacle O2 for trial {trials[0].trial_id}"
    assert rows[0]["confirmed_at"] <= rows[1]["confirmed_at"] and rows[1]["confirmed_at"].endswith("Z")  # fmt: skip


def test_a_declined_request_aborts_the_attempt_and_the_retry_asks_again(tmp_path: Path) -> None:
    trials = [make_trial(0)]
    terminal, prompts, _ = _terminal(["x", "n", ""])  # a typo, then "not possible", then done
    store, rid, _, _ = _run(tmp_path, trials, _factory({"*": ["ask", "ask"]}), confirm=terminal, ask=terminal.ask)  # fmt: skip
    attempts = store.attempts(rid)
    assert [a["outcome"] for a in attempts] == ["infrastructure_error", "completed"]
    assert "operator declined" in attempts[0]["reason"] and len(prompts) == 3
    assert [(c["attempt"], c["by"]) for c in store.confirmations(rid)] == [(2, "operator")]


def test_yes_and_auto_confirm_backend_requests_and_record_who(tmp_path: Path) -> None:
    store, rid, _, _ = _run(tmp_path, [make_trial(0)], _factory({"*": ["ask"]}), ask=auto_asker("yes"))  # fmt: skip
    assert [(c["by"], c["source"]) for c in store.confirmations(rid)] == [("yes", "backend")]
    store.close()
    (tmp_path / "s.db").unlink()
    store, rid, _, _ = _run(tmp_path, [make_trial(0)], _factory({"*": ["ask"]}))  # the default
    assert [c["by"] for c in store.confirmations(rid)] == ["auto"]


def test_time_at_an_operator_request_does_not_count_against_the_deadline(tmp_path: Path) -> None:
    """Deadline 0.3 s; the operator takes 0.6 s: the record still arrives (and, lasting 5 s
    with a 0.2 s time limit, is a robot failure, not a deadline infrastructure error)."""
    settings = RunSettings(retries=0, deadline_grace=0.1)

    def slow_operator(text: str) -> str:
        time.sleep(0.6)
        return "operator"

    trials = [make_trial(0, time_limit=0.2)]
    store, rid, _, _ = _run(tmp_path, trials, _factory({"*": ["ask"]}), settings, ask=slow_operator)  # fmt: skip
    row = store.trials(rid)[0]
    assert row.outcome == "failed_by_robot" and "over the time limit" in row.reason
    store.close()
    (tmp_path / "s.db").unlink()  # control: the same 0.6 s spent by the backend itself
    store, rid, _, _ = _run(tmp_path, trials, _factory(sleep=0.6), settings)
    row = store.trials(rid)[0]
    assert row.outcome == "infrastructure_error" and "deadline" in row.reason


def test_ctrl_c_at_a_backend_request_abandons_the_trial_at_once(tmp_path: Path) -> None:
    import os
    import signal

    from isoplan.runner.execute import StopController

    asked: list[str] = []

    def operator(text: str) -> str:
        asked.append(text)
        os.kill(os.getpid(), signal.SIGINT)  # the operator presses Ctrl-C once
        raise AssertionError("the request was not abandoned")

    trials = [make_trial(i) for i in range(2)]
    with StopController() as controller:
        store, rid, summary, _ = _run(tmp_path, trials, _factory({"*": ["ask"]}), ask=operator, controller=controller)  # fmt: skip
    assert summary.status == "interrupted" and store.counts(rid) == {"pending": 2}
    assert store.confirmations(rid) == [] and len(asked) == 1  # no retry asked again


def test_cli_yes_reaches_the_backend_and_jobs_refuse_an_operator_backend(tmp_path: Path, capsys) -> None:  # fmt: skip
    plan, store = str(small_plan(tmp_path, trials=2)), str(tmp_path / "s.db")
    code = main(["run", plan, "--backend", ROBOT, "--yes", "--store", store, "--no-bag", "-o", 'script={"*": ["ask"]}'])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    with sqlite3.connect(store) as db:
        rows = db.execute("SELECT DISTINCT by, source FROM confirmations WHERE source = 'backend'").fetchall()  # fmt: skip
        asked = db.execute("SELECT COUNT(*) FROM confirmations WHERE source = 'backend'").fetchone()[0]  # fmt: skip
    assert rows == [("yes", "backend")] and asked == 4  # 2 loads x 2 trials
    capsys.readouterr()
    code = main(["run", plan, "--backend", "fakes:ParallelOperatorBackend", "--yes", "--jobs", "2", "--store", store])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "needs an operator at the terminal; --jobs 2 is not allowed" in err


def test_the_worker_pool_refuses_an_operator_backend() -> None:
    from isoplan.runner.pool import WorkerPool

    with pytest.raises(UsageError, match="needs an operator"):
        WorkerPool(_factory(target="fakes:ParallelOperatorBackend"), RunSettings(jobs=2))


# -- 2. prepare ------------------------------------------------------------------------------


def test_prepare_runs_after_the_set_up_steps_and_before_execute(tmp_path: Path) -> None:
    calls: list = []
    trials = [make_trial(i, setup_steps=STEP) for i in range(2)]

    def confirm(trial, attempt):
        calls.append(("confirm", trial.trial_id))
        return []

    _run(tmp_path, trials, _factory({"order:1": ["abort"]}, calls=calls), confirm=confirm)
    a, b = (t.trial_id for t in trials)
    assert calls == [
        ("confirm", a), ("prepare", a), ("execute", a),
        ("confirm", b), ("prepare", b), ("execute", b),  # aborted: the retry prepares again
        ("confirm", b), ("prepare", b), ("execute", b),
    ]  # fmt: skip


def test_prepare_time_does_not_count_against_the_deadline(tmp_path: Path) -> None:
    """prepare sleeps 0.6 s, past the 0.3 s deadline window: the attempt is not cut off."""
    settings = RunSettings(retries=0, deadline_grace=0.1)
    trials = [make_trial(0, time_limit=0.2)]
    store, rid, _, _ = _run(tmp_path, trials, _factory(prepare_sleep=0.6), settings)
    row = store.trials(rid)[0]
    assert row.outcome == "failed_by_robot" and "over the time limit" in row.reason
    assert (row.wall_s or 0) >= 0.6


def test_trial_aborted_in_prepare_is_an_infrastructure_error_and_retried(tmp_path: Path) -> None:
    trials = make_schedule(2)
    store, rid, _, _ = _run(tmp_path, trials, _factory({"order:0": ["unprepared"], "order:1": ["unprepared"] * 3}))  # fmt: skip
    rows = store.trials(rid)
    assert [(r.outcome, r.attempts) for r in rows] == [("completed", 2), ("infrastructure_error", 3)]  # fmt: skip
    assert "link not up" in rows[1].reason


# -- 3. partial records ----------------------------------------------------------------------


def test_partial_records_are_kept_per_attempt_and_never_in_the_results(tmp_path: Path) -> None:
    trials = make_schedule(3)
    script = {"order:0": ["partial"], "order:1": ["partial"] * 3}
    store, rid, _, seen = _run(tmp_path, trials, _factory(script, target="fakes:FakeBackend"))
    t0, t1, t2 = (t.trial_id for t in trials)
    full = fake_record(trials[0]).ground_truth
    # trial 0: aborted once (partial kept), then completed: the results use the final record
    partial = store.attempt_record(rid, t0, 1)
    assert partial.termination == "aborted" and partial.trial_id == t0
    np.testing.assert_array_equal(partial.ground_truth, full[: len(full) // 2])
    np.testing.assert_array_equal(store.record(rid, t0).ground_truth, full)
    assert store.attempt_record(rid, t0, 2) is None
    assert [a["partial_samples"] for a in store.attempts(rid, t0)] == [len(full) // 2, None]
    # trial 1: every attempt aborted: three partial records, no record, not in the results
    assert store.trials(rid)[1].outcome == "infrastructure_error" and store.record(rid, t1) is None
    assert all(store.attempt_record(rid, t1, n) is not None for n in (1, 2, 3))
    assert [t.trial_id for t, _ in seen] == [t0, t2] == [t.trial_id for t, _ in store.eligible(rid)]
    assert all(r.termination == "goal_reached" for _, r in seen)
    with sqlite3.connect(tmp_path / "s.db") as db:  # readable with the sqlite3 CLI alone
        n = db.execute("SELECT COUNT(*) FROM attempt_records WHERE run_id = ?", (rid,)).fetchone()[0]  # fmt: skip
    assert n == 4


def test_a_record_rejected_as_malformed_is_kept_as_the_attempt_partial(tmp_path: Path) -> None:
    from isoplan.runner.execute import _attempt
    from isoplan.runner.outcomes import Outcome

    trial = make_trial(0)
    backend = _factory(target="fakes:FakeBackend")()
    wrong = make_trial(1)
    backend.execute = lambda t, deadline: fake_record(wrong)  # the record of another trial
    end = _attempt(backend, trial, 10.0)
    assert end.outcome is Outcome.INFRASTRUCTURE_ERROR and end.record is None
    assert end.partial is not None and end.partial.trial_id == wrong.trial_id


def test_the_zenoh_backend_asks_through_the_runner_channel_first() -> None:
    """backends/zenoh takes ``BackendOptions.operator`` over its fallback settings."""
    from isoplan.backends.zenoh.operator import Operator
    from isoplan.spec.errors import TrialAborted

    asked: list[str] = []
    assert Operator({}, lambda s: asked.append(s) or True).confirm("place the robot at P0") == "confirmed"  # fmt: skip
    assert asked == ["place the robot at P0"]
    with pytest.raises(TrialAborted, match="operator declined"):  # the channel wins over yes
        Operator({"yes": "true"}, lambda s: False).confirm("place the robot at P0")
    assert Operator({"yes": "true"}).confirm("x") == "auto-confirmed"
