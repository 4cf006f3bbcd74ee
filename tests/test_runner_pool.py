"""``--jobs N``: worker processes store the same results as one process."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from fakes import make_schedule
from isoplan.backends.base import BackendOptions
from isoplan.runner.execute import BackendFactory, RunSettings, run_schedule
from isoplan.runner.store import Store

ROOT = Path(__file__).resolve().parents[1]


def _pose_trials():
    from isoplan.spec.compiler import compile_plan
    from isoplan.spec.plan import load_plan

    trials = [t for t in compile_plan(load_plan(ROOT / "plans" / "full.yaml")).trials if t.clause == "pose"]  # fmt: skip
    keys = list(dict.fromkeys(t.configuration_key for t in trials))[:2]
    return [t for t in trials if t.configuration_key in keys]


def _run(path: Path, trials, jobs: int, script: dict | None = None, **settings):
    factory = BackendFactory("fakes:FakeBackend", BackendOptions(plan=None, settings={"script": script or {}, **settings}))  # fmt: skip
    store = Store(path)
    rid = store.create_run(trials=trials, plan_text="", plan_json="{}", plan_hash="h", backend="fake")  # fmt: skip
    summary = run_schedule(store, rid, factory, RunSettings(jobs=jobs))
    return store, rid, summary


def test_two_jobs_store_the_same_results_as_one(tmp_path: Path) -> None:
    trials = _pose_trials()
    script = {"order:3": ["abort", "ok"], "order:5": ["robot"], "order:7": ["abort"] * 3,
              "order:9": ["partial", "ask"]}  # fmt: skip
    s1, r1, sum1 = _run(tmp_path / "one.db", trials, 1, script)
    s2, r2, sum2 = _run(tmp_path / "two.db", trials, 2, script)
    assert sum1.status == sum2.status == "completed"

    def outcomes(store, rid):
        return [(r.trial_id, r.outcome, r.reason, r.attempts) for r in store.trials(rid)]

    assert outcomes(s1, r1) == outcomes(s2, r2)
    for t in trials:
        a, b = s1.record(r1, t.trial_id), s2.record(r2, t.trial_id)
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_array_equal(a.ground_truth, b.ground_truth)
            np.testing.assert_array_equal(a.attained, b.attained)

    # partial records and the backend's (auto-confirmed) requests, identical in the workers
    def partials(store, rid):
        return sorted((a["trial_id"], a["attempt"], a["partial_samples"]) for a in store.attempts(rid))  # fmt: skip

    assert partials(s1, r1) == partials(s2, r2) and any(p[2] for p in partials(s1, r1))
    t9 = trials[9].trial_id
    np.testing.assert_array_equal(s1.attempt_record(r1, t9, 1).ground_truth, s2.attempt_record(r2, t9, 1).ground_truth)  # fmt: skip
    keep = ("trial_id", "attempt", "step", "by", "source")
    c1, c2 = ([{k: c[k] for k in keep} for c in s.confirmations(r) if c["source"] == "backend"] for s, r in ((s1, r1), (s2, r2)))  # fmt: skip
    assert c1 == c2 == [{"trial_id": t9, "attempt": 2, "step": f"place obstacle O2 for trial {t9}", "by": "auto", "source": "backend"}]  # fmt: skip
    m1, m2 = s1.metrics(r1), s2.metrics(r2)
    assert m1 and [m.to_json() for m in m1] == [m.to_json() for m in m2]
    assert [m.samples for m in m1] == [m.samples for m in m2]


def test_a_dying_worker_is_replaced_and_its_trial_retried(tmp_path: Path) -> None:
    trials = make_schedule(6)
    store, rid, summary = _run(tmp_path / "s.db", trials, 2, {"order:1": ["crash", "partial"], "order:4": ["crash"] * 3}, state_dir=str(tmp_path))  # fmt: skip
    rows = store.trials(rid)
    assert rows[1].outcome == "completed" and rows[1].attempts == 3
    # renumbered after the lost attempt, the partial record stays with its attempt
    assert [a["partial_samples"] is not None for a in store.attempts(rid, rows[1].trial_id)] == [False, True, False]  # fmt: skip
    assert store.attempt_record(rid, rows[1].trial_id, 2).termination == "aborted"
    assert rows[4].outcome == "infrastructure_error" and "worker process died" in rows[4].reason
    assert [a["outcome"] for a in store.attempts(rid, rows[1].trial_id)] == ["infrastructure_error"] * 2 + ["completed"]  # fmt: skip
    assert sum(r.outcome == "completed" for r in rows) == 5


def test_a_worker_stuck_past_its_deadline_is_killed(tmp_path: Path, monkeypatch) -> None:
    from fakes import make_trial
    from isoplan.runner import pool

    monkeypatch.setattr(pool, "HARD_KILL_SLACK", 0.5)
    trials = [make_trial(0, time_limit=0.2), make_trial(1, time_limit=0.2)]
    factory = BackendFactory("fakes:FakeBackend", BackendOptions(plan=None, settings={"script": {"order:0": ["block"] * 2}, "state_dir": str(tmp_path)}))  # fmt: skip
    store = Store(tmp_path / "s.db")
    rid = store.create_run(trials=trials, plan_text="", plan_json="{}", plan_hash="h", backend="fake")  # fmt: skip
    run_schedule(store, rid, factory, RunSettings(jobs=2, retries=1, deadline_grace=0.1), evaluator=lambda pairs: [])  # fmt: skip
    rows = store.trials(rid)
    assert rows[0].outcome == "infrastructure_error" and "stopped answering" in rows[0].reason
    assert rows[0].attempts == 2 and rows[1].outcome == "failed_by_robot"  # 5 s > 0.2 s limit
