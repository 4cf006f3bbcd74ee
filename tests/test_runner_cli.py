"""``isoplan run / results / runs / backends`` end to end with the fake backend."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fakes import small_plan
from isoplan.runner.cli import main

ROOT = Path(__file__).resolve().parents[1]
FAKE = "fakes:FakeBackend"


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_run_prints_results_and_run_id_last(tmp_path: Path, capsys) -> None:
    store = tmp_path / "s.db"
    code, out, err = run_cli(capsys, "run", str(small_plan(tmp_path)), "--backend", FAKE, "--store", str(store))  # fmt: skip
    assert code == 0, err
    lines = out.strip().splitlines()
    rid = lines[-1].removeprefix("run: ")
    assert lines[-1].startswith("run: ") and len(rid) == 20
    assert "run completed: 6 completed" in out and "A_p" in out and "R_o" in out
    assert (tmp_path / "s-runs" / f"{rid}.mcap").stat().st_size > 0

    code, out, _ = run_cli(capsys, "results", rid, "--store", str(store), "--json")
    rows = json.loads(out)
    assert code == 0 and {r["metric"] for r in rows} >= {"A_p", "A_o", "R_p", "R_o"}
    assert set(rows[0]) == {"clause", "configuration", "metric", "value", "unit", "n", "ci_low", "ci_high", "status", "reason", "excluded"}  # fmt: skip
    assert {r["status"] for r in rows} == {"computed"} and {r["reason"] for r in rows} == {None}
    assert {r["unit"] for r in rows} == {"mm", "deg"} and all(r["n"] == 3 for r in rows)
    from isoplan.runner.store import Store

    with Store(store, readonly=True) as db:  # lengths in mm, as the report shows them
        stored = {(m.configuration, m.name): m for m in db.metrics(rid)}
    for r in rows:
        m = stored[(r["configuration"], r["metric"])]
        factor = 1000.0 if m.unit == "m" else 1.0
        assert r["value"] == pytest.approx(m.value * factor) and r["ci_high"] == pytest.approx(
            m.ci_high * factor
        )

    code, out, _ = run_cli(capsys, "runs", "--store", str(store))
    assert code == 0 and rid in out and "Courier X" in out and "2.4.1" in out and "completed" in out

    code, out, _ = run_cli(capsys, "results", "last", "--store", str(store))
    assert code == 0 and "A_p" in out
    from isoplan.runner.store import Store
    from isoplan.spec.compiler import compile_plan
    from isoplan.spec.plan import load_plan

    with Store(store, readonly=True) as db:  # the report lists the [default]s the run used
        used = db.run(rid).options["defaults_used"]
    assert used == list(compile_plan(load_plan(small_plan(tmp_path))).defaults_used) and used


def test_resume_refuses_a_changed_plan_and_shows_the_change(tmp_path: Path, capsys) -> None:
    store = tmp_path / "s.db"
    plan = small_plan(tmp_path)
    run_cli(capsys, "run", str(plan), "--backend", FAKE, "--store", str(store), "--fail-fast", "-o", "script={\"order:1\": [\"robot\"]}")  # fmt: skip
    before = store.read_bytes()
    changed = small_plan(tmp_path, trials=4, name="changed.yaml")
    code, out, err = run_cli(capsys, "run", str(changed), "--backend", FAKE, "--store", str(store), "--resume", "last")  # fmt: skip
    assert code == 2 and "plan changed" in err and "trials: 3 -> 4" in err
    assert store.read_bytes() == before
    code, out, err = run_cli(capsys, "run", str(plan), "--backend", FAKE, "--store", str(store), "--resume", "last")  # fmt: skip
    assert code == 0, err
    assert "resuming: 2 of 6 trials already stored" in out
    with sqlite3.connect(store) as db:
        assert db.execute("SELECT COUNT(*), COUNT(DISTINCT trial_id) FROM trials").fetchone() == (6, 6)  # fmt: skip
        assert db.execute("SELECT status, resumes FROM runs").fetchone() == ("completed", 1)
    assert len(list((tmp_path / "s-runs").glob("*.mcap"))) == 2  # a new segment on resume


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["results", "20000101T000000-0000"], "no run 20000101T000000-0000"),
        (["runs"], "not an isoplan store"),
        (["results", "last"], "not an isoplan store"),
    ],
)
def test_bad_store_inputs_exit_2(tmp_path: Path, capsys, args, message) -> None:
    store = tmp_path / "s.db"
    if "no run" in message:
        main(["run", str(small_plan(tmp_path)), "--backend", FAKE, "--store", str(store)])
    else:
        store.write_text("not a database")
    before = store.read_bytes()
    code, _, err = run_cli(capsys, *args, "--store", str(store))
    assert code == 2 and message in err and "Traceback" not in err
    assert store.read_bytes() == before


def test_run_into_a_bad_store_exits_2_and_writes_nothing(tmp_path: Path, capsys) -> None:
    plan = str(small_plan(tmp_path))
    bad = tmp_path / "notes.db"
    bad.write_text("not a database")
    code, _, err = run_cli(capsys, "run", plan, "--backend", FAKE, "--store", str(bad))
    assert code == 2 and "not an isoplan store" in err and bad.read_text() == "not a database"
    code, _, err = run_cli(capsys, "run", plan, "--backend", FAKE, "--store", "/proc/isoplan.db")
    assert code == 2 and "not writable" in err
    code, _, err = run_cli(capsys, "run", plan, "--backend", FAKE, "--store", str(tmp_path / "new.db"), "--resume", "last")  # fmt: skip
    assert code == 2 and "no store" in err and not (tmp_path / "new.db").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.db", "plan.yaml"]


def test_backend_lacking_a_clause_is_refused_before_the_run(tmp_path: Path, capsys) -> None:
    data = {"pose": {"paths": ["straight"], "trials": 2}, "path_deviation": {"paths": ["straight"], "trials": 2}}  # fmt: skip
    plan = small_plan(tmp_path, tests=data)
    code, _, err = run_cli(capsys, "run", str(plan), "--backend", "fakes:PoseOnlyBackend", "--store", str(tmp_path / "s.db"))  # fmt: skip
    assert code == 2 and "lacks: path_deviation" in err
    assert not (tmp_path / "s.db").exists()


def test_conditions_after_each_trial_and_deviations_before(tmp_path: Path, capsys) -> None:
    store = tmp_path / "s.db"
    script = json.dumps({"order:0": ["flat"]})
    code, out, err = run_cli(capsys, "run", str(small_plan(tmp_path)), "--backend", FAKE, "--store", str(store), "-o", f"script={script}")  # fmt: skip
    assert code == 0, err
    with sqlite3.connect(store) as db:
        outcome, reason = db.execute("SELECT outcome, reason FROM trials ORDER BY position").fetchone()  # fmt: skip
    assert outcome == "invalid_conditions" and "battery" in reason

    bad = small_plan(tmp_path, name="bad.yaml", readiness={"assembled": True, "fully_charged": False, "operational": True})  # fmt: skip
    code, _, err = run_cli(capsys, "run", str(bad), "--backend", FAKE, "--store", str(tmp_path / "b.db"))  # fmt: skip
    assert code == 2 and "--accept-deviations" in err and not (tmp_path / "b.db").exists()
    code, out, err = run_cli(capsys, "run", str(bad), "--backend", FAKE, "--store", str(tmp_path / "b.db"), "--accept-deviations")  # fmt: skip
    assert code == 0, err
    with sqlite3.connect(tmp_path / "b.db") as db:
        rows = db.execute("SELECT level, accepted FROM findings WHERE trial_id IS NULL AND level = 'error'").fetchall()  # fmt: skip
    assert rows and all(a == 1 for _, a in rows)


def test_jobs_needs_a_parallel_backend_and_operator_needs_yes(tmp_path: Path, capsys) -> None:
    plan = str(small_plan(tmp_path))
    code, _, err = run_cli(capsys, "run", plan, "--backend", "fakes:FakeOperatorBackend", "--jobs", "2", "--store", str(tmp_path / "s.db"))  # fmt: skip
    assert code == 2 and "--jobs 2 is not allowed" in err
    code, _, err = run_cli(capsys, "run", plan, "--backend", "fakes:FakeOperatorBackend", "--store", str(tmp_path / "s.db"))  # fmt: skip
    assert code == 2 and "--yes" in err
    code, out, err = run_cli(capsys, "run", plan, "--backend", "fakes:FakeOperatorBackend", "--yes", "--store", str(tmp_path / "s.db"))  # fmt: skip
    assert code == 0, err
    with sqlite3.connect(tmp_path / "s.db") as db:
        bys = {r[0] for r in db.execute("SELECT by FROM confirmations")}
    assert bys == {"yes"}


def test_backends_lists_versions_capabilities_and_import_errors(monkeypatch, capsys) -> None:
    from importlib.metadata import EntryPoint

    from isoplan.backends import registry

    eps = {"fake": [EntryPoint("fake", FAKE, registry.GROUP)],
           "broken": [EntryPoint("broken", "no_such_module_xyz:Backend", registry.GROUP)]}  # fmt: skip
    monkeypatch.setattr(registry, "_entry_points", lambda: eps)
    code, out, err = run_cli(capsys, "backends")
    assert code == 0 and "Traceback" not in out + err
    assert "fake" in out and "1.0" in out and "ground_truth" in out
    assert "broken" in out and "cannot import backend module 'no_such_module_xyz'" in out


@pytest.mark.parametrize(
    ("sig", "jobs"), [(signal.SIGINT, 1), (signal.SIGTERM, 1), (signal.SIGINT, 2)]
)
def test_signal_stops_cleanly_and_prints_the_resume_command(tmp_path: Path, sig, jobs) -> None:
    plan = small_plan(tmp_path, trials=40)
    store = tmp_path / "s.db"
    cmd = [sys.executable, "-m", "isoplan.runner.cli", "run", str(plan), "--backend", "tests.fakes:FakeBackend", "--store", str(store), "-o", "sleep=0.05", "--jobs", str(jobs)]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    deadline = time.monotonic() + 180  # start-up under load; the loop ends at its target
    while time.monotonic() < deadline:
        time.sleep(0.05)
        if store.exists():
            with sqlite3.connect(f"file:{store}?mode=ro", uri=True) as db:
                try:
                    if db.execute("SELECT COUNT(*) FROM trials WHERE outcome IS NOT NULL").fetchone()[0] >= 5:  # fmt: skip
                        break
                except sqlite3.Error:
                    pass
    os.kill(proc.pid, sig)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    lines = out.strip().splitlines()
    rid = lines[-1].removeprefix("run: ")
    assert lines[-1].startswith("run: ") and f"--resume {rid}" in lines[-2]
    with sqlite3.connect(store) as db:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        assert db.execute("SELECT status FROM runs").fetchone()[0] == "interrupted"
        done, records = db.execute("SELECT (SELECT COUNT(*) FROM trials WHERE outcome IS NOT NULL), (SELECT COUNT(*) FROM records)").fetchone()  # fmt: skip
    assert 5 <= done < 80 and records == done  # nothing half-stored


def test_resume_reuses_the_backend_settings_of_the_first_session(tmp_path: Path, capsys, monkeypatch) -> None:  # fmt: skip
    monkeypatch.setenv("COLUMNS", "400")  # a reason on one line
    store = tmp_path / "s.db"
    plan = str(small_plan(tmp_path))
    code, _, _ = run_cli(capsys, "run", plan, "--backend", FAKE, "--store", str(store), "--fail-fast", "-o", 'script={"*": ["robot"]}')  # fmt: skip
    assert code == 1
    code, out, err = run_cli(capsys, "run", plan, "--backend", FAKE, "--store", str(store), "--resume", "last")  # fmt: skip
    # every trial failed without a record: stored, but no result could be computed (exit 4)
    assert code == 4, err
    assert "no scheduled result could be computed (exit 4): 8 of 8 scheduled results not computed; per clause: pose 8:" in out  # fmt: skip
    assert "path=straight,load=none@P1 A_p: not computed: 3 of 3 trials have no attained pose: no ground truth was recorded" in out  # fmt: skip
    assert "... and 7 more (--full lists every one)" in out
    with sqlite3.connect(store) as db:
        assert {r[0] for r in db.execute("SELECT outcome FROM trials")} == {"failed_by_robot"}


SHIPPED = sorted(p.name for p in (ROOT / "plans").glob("*.yaml") if p.name != "lab-template.yaml")
"""Every shipped plan but the lab template (ISO default trial counts: too long for CI)."""


@pytest.mark.parametrize("plan", SHIPPED)
def test_every_shipped_plan_runs_on_the_fake_backend(tmp_path: Path, capsys, plan: str) -> None:
    store = tmp_path / "s.db"
    code, out, err = run_cli(capsys, "run", str(ROOT / "plans" / plan), "--backend", FAKE, "--store", str(store), "--no-bag", "--accept-deviations", "--allow-missing")  # fmt: skip
    assert code == 0, err
    with sqlite3.connect(store) as db:
        pending = db.execute("SELECT COUNT(*) FROM trials WHERE outcome IS NULL").fetchone()[0]
        infra = db.execute("SELECT reason FROM trials WHERE outcome = 'infrastructure_error'").fetchall()  # fmt: skip
        stored = db.execute("SELECT clause, configuration, name, value, warning FROM metrics ORDER BY position").fetchall()  # fmt: skip
        schedule = [json.loads(r[0]) for r in db.execute("SELECT trial_json FROM trials ORDER BY position")]  # fmt: skip
    assert pending == 0 and infra == []
    from isoplan.spec.accounting import scheduled_results
    from isoplan.spec.trial import Trial

    # every result the schedule implies is stored: with a value, or not computed and why
    assert [r[:3] for r in stored] == scheduled_results([Trial.from_json(t) for t in schedule])
    assert all((v is None) == (w or "").startswith(("not computed: ", "not run: ")) for *_, v, w in stored)  # fmt: skip
    assert any(v is not None for *_, v, _ in stored)
    assert "run completed: " in out and out.strip().splitlines()[-1].startswith("run: ")


@pytest.mark.drake
def test_bad_backend_settings_fail_before_the_run_is_recorded(tmp_path: Path, capsys) -> None:
    store = tmp_path / "s.db"
    code, _, err = run_cli(capsys, "run", str(ROOT / "plans" / "pose.yaml"), "--profile", "nope", "--store", str(store))  # fmt: skip
    assert code == 2 and "unknown simulator profile 'nope'" in err and "nominal" in err
    assert not store.exists()
