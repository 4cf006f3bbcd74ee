"""SIGKILL at random moments, then resume: every trial exactly once, records intact, file ok.

ISO 18646-2 campaigns take days; a crash must never cost or duplicate a stored trial.
"""

from __future__ import annotations

import os
import random
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fakes import fake_record, make_schedule, stored_count
from isoplan.runner.store import Store

HERE = Path(__file__).resolve().parent
N = 200


def _driver(store: Path, jobs: int = 1) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, str(HERE / "fakes.py"), str(store), str(N), str(jobs), "0.006"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


@pytest.mark.parametrize(("jobs", "kills"), [(1, 5), (2, 3)])
def test_sigkill_then_resume_keeps_every_trial_exactly_once(
    tmp_path: Path, jobs: int, kills: int
) -> None:
    store = tmp_path / "kill.db"
    rng = random.Random(18646)
    targets = sorted(rng.sample(range(5, N - 5), kills))
    killed, progress = 0, []
    for target in targets:
        proc = _driver(store, jobs)
        deadline = time.monotonic() + 180  # start-up under load; the loop ends at its target
        while stored_count(store) < target and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        time.sleep(rng.uniform(0.0, 0.012))  # land anywhere in a trial or its commit
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            killed += 1
        proc.communicate()
        progress.append(stored_count(store))
    final = _driver(store, jobs)
    out, err = final.communicate(timeout=60)
    assert final.returncode == 0, err
    assert out.startswith("completed"), out
    assert killed == len(targets) and progress[-1] < N, progress  # every kill cut a run short
    assert progress == sorted(progress)  # nothing stored is ever lost

    trials = {t.trial_id: t for t in make_schedule(N)}
    with Store(store, readonly=True) as s:
        assert s.integrity_check() == "ok"
        rid = s.resolve("last")
        rows = s.trials(rid)
        assert sorted(r.trial_id for r in rows) == sorted(trials)  # exactly once each
        assert all(r.outcome == "completed" for r in rows)
        for r in rows:
            rec = s.record(rid, r.trial_id)
            expected = fake_record(trials[r.trial_id])
            np.testing.assert_array_equal(rec.ground_truth, expected.ground_truth)
            np.testing.assert_array_equal(rec.attained, expected.attained)
        assert s.run(rid).resumes == len(progress)
    db = sqlite3.connect(store)
    assert db.execute("SELECT COUNT(*) FROM records").fetchone()[0] == N
    assert db.execute("SELECT COUNT(*) FROM attempts").fetchone()[0] == N
    bags = (
        sorted((tmp_path / "kill-runs").glob("*.mcap")) if (tmp_path / "kill-runs").exists() else []
    )
    assert bags == []  # the driver writes no bag; the CLI test covers bag segments


def test_cli_sigkill_and_resume_last(tmp_path: Path) -> None:
    """The same through ``isoplan run PLAN`` / ``--resume last``, with run-bag segments."""
    from fakes import small_plan

    plan = small_plan(tmp_path, trials=N // 2)  # 2 loads x 100 = 200 trials
    store = tmp_path / "isoplan.db"
    base = [sys.executable, "-m", "isoplan.runner.cli", "run", str(plan), "--backend", "tests.fakes:FakeBackend", "--store", str(store), "-o", "sleep=0.006"]  # fmt: skip
    rng = random.Random(7)
    for i, target in enumerate(sorted(rng.sample(range(5, N - 5), 2))):
        proc = subprocess.Popen(base + (["--resume", "last"] if i else []), cwd=HERE.parent, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
        deadline = time.monotonic() + 180  # start-up under load; the loop ends at its target
        while stored_count(store) < target and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        time.sleep(rng.uniform(0.0, 0.012))
        proc.kill()
        proc.communicate()
    done = subprocess.run(base + ["--resume", "last"], cwd=HERE.parent, capture_output=True, text=True, timeout=60)  # fmt: skip
    assert done.returncode == 0, done.stderr
    rid = done.stdout.strip().splitlines()[-1].removeprefix("run: ")
    with Store(store, readonly=True) as s:
        assert s.integrity_check() == "ok"
        rows = s.trials(rid)
        assert len(rows) == N and len({r.trial_id for r in rows}) == N
        assert all(r.outcome == "completed" for r in rows)
        assert all(s.record(rid, r.trial_id) is not None for r in rows)
        assert s.metrics(rid) and s.run(rid).status == "completed"
    bags = sorted((tmp_path / "isoplan-runs").glob(f"{rid}*.mcap"))
    assert len(bags) == 3  # the first segment and one per resume
    from isoplan.runner.bag import scan_segment

    in_bags = [scan_segment(b)[1] for b in bags]
    assert set().union(*in_bags) == {r.trial_id for r in rows}  # every stored trial is in a bag
