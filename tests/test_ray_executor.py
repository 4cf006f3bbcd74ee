"""``--executor ray`` on a real local Ray (2 CPUs, loopback): the guarantees of local runs.

Same stored results as ``--jobs 1`` on the simulator, every trial stored exactly once when
the driver is SIGKILLed and resumed, a killed Ray worker costs its trial one attempt (no
duplicate), the plan's retries bound the attempts, and clear refusals (issue 13).
"""

from __future__ import annotations

import json
import os
import random
import re
import shlex
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml
from fakes import fake_record, make_factory, make_schedule, make_trial, run_fake, stored_count
from isoplan.runner.cli import main
from isoplan.runner.execute import RunSettings
from isoplan.runner.ray_executor import LOOPBACK_ENV, RayExecutor, import_ray
from isoplan.runner.store import Store

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RAY = RunSettings(executor="ray")

# one Ray at a time on the machine: two on two cores starve each other's deadlines
pytestmark = [pytest.mark.drake, pytest.mark.slow, pytest.mark.xdist_group("ray")]


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    """One real local Ray for the module: 2 CPUs, 127.0.0.1 only, quiet; its GCS address."""
    os.environ[LOOPBACK_ENV] = "0"  # read when ray is imported (here, or by a subprocess)
    ray = import_ray()
    for attempt in range(3):  # Ray gives its raylet a fixed 30 s; a busy machine may need more
        try:
            ray.init(
                num_cpus=2,
                include_dashboard=False,
                log_to_driver=False,
                configure_logging=False,
                runtime_env={"env_vars": {"PYTHONPATH": os.pathsep.join([str(HERE), str(ROOT)])}},
            )
            break
        except Exception as exc:
            ray.shutdown()
            if "timed out during startup" not in str(exc) or attempt == 2:
                raise
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ray.shutdown()


def _sweep_plan(tmp_path: Path, trials: int) -> Path:
    """plans/obstacle_detection.yaml (two objects, clause 6) with ``trials`` per object."""
    data = yaml.safe_load((ROOT / "plans" / "obstacle_detection.yaml").read_text())
    data["include"] = [str(ROOT / "plans" / p) for p in data["include"]]
    data["tests"]["obstacle_detection"]["trials"] = trials
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _cli(capsys, *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def _snapshot(store: Path) -> tuple[list, dict, list]:
    """What a run stored: per trial (id, outcome, reason, attempts), records, metrics."""
    with Store(store, readonly=True) as s:
        rid = s.resolve("last")
        rows = [(r.trial_id, r.outcome, r.reason, r.attempts) for r in s.trials(rid)]
        records = {r[0]: s.record(rid, r[0]) for r in rows}
        metrics = [m.to_json() for m in s.metrics(rid)]
    return rows, records, metrics


def _assert_same(a: tuple[list, dict, list], b: tuple[list, dict, list]) -> None:
    assert a[0] == b[0]
    assert a[0] and all(r[1] == "completed" for r in a[0])
    for trial_id, rec in a[1].items():
        other = b[1][trial_id]
        np.testing.assert_array_equal(rec.ground_truth, other.ground_truth)
        np.testing.assert_array_equal(rec.attained, other.attained)
        assert rec.events == other.events and rec.termination == other.termination
    assert a[2] and a[2] == b[2]


@pytest.fixture(scope="module")
def reference(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[Path, Path, tuple[list, dict, list]]:
    """A 40-trial clause-6 sweep on the simulator with --jobs 1: the plan and what it stored."""
    tmp = tmp_path_factory.mktemp("reference")
    plan = _sweep_plan(tmp, 20)
    store = tmp / "one.db"
    assert main(["run", str(plan), "--store", str(store), "--no-bag", "--jobs", "1"]) == 0
    return plan, store, _snapshot(store)


def test_ray_stores_the_same_results_as_one_job(cluster: str, reference, tmp_path: Path, capsys) -> None:  # fmt: skip
    plan, one, expected = reference
    store = tmp_path / "ray.db"
    code, out, err = _cli(capsys, "run", str(plan), "--store", str(store), "--no-bag", "--executor", "ray", "--address", cluster)  # fmt: skip
    assert code == 0, err
    assert "executor: Ray, 2 tasks at once" in out and "run completed: 40 completed" in out
    _assert_same(_snapshot(store), expected)
    with Store(store, readonly=True) as s:
        assert s.run("last").options["executor"] == "ray"
    results = [json.loads(_cli(capsys, "results", "last", "--store", str(p), "--json")[1]) for p in (one, store)]  # fmt: skip
    assert results[0] and results[0] == results[1]


def _driver_until(cmd: list[str], store: Path, target: int) -> subprocess.Popen:
    """Start a driver; return it once ``target`` trials are stored (it still running)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while stored_count(store) < target and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.002)
    assert proc.poll() is None, proc.communicate()
    return proc


def test_driver_killed_or_interrupted_mid_sweep_then_resumed_stores_every_trial_once(cluster: str, reference, tmp_path: Path) -> None:  # fmt: skip
    plan, _, expected = reference
    store = tmp_path / "kill.db"
    total = len(expected[0])
    cmd = [sys.executable, "-m", "isoplan.runner.cli", "run", str(plan), "--store", str(store), "--no-bag", "--executor", "ray", "--address", cluster]  # fmt: skip
    # SIGKILL after a random number of stored trials
    proc = _driver_until(cmd, store, random.Random(13).randrange(3, total // 2))
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate()
    killed = stored_count(store)
    # resumed, then Ctrl-C: the trials in progress are stored, the rest of the batches not run
    proc = _driver_until(cmd + ["--resume", "last"], store, killed + 3)
    os.kill(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    interrupted = stored_count(store)
    rid = out.strip().splitlines()[-1].removeprefix("run: ")
    assert proc.returncode == 130, err
    assert "interrupted by SIGINT" in out, out
    (hint,) = [ln.removeprefix("resume with: ") for ln in out.splitlines() if ln.startswith("resume with: ")]  # fmt: skip
    words = shlex.split(hint)
    for option, value in (("--resume", rid), ("--executor", "ray"), ("--address", cluster)):
        assert words[words.index(option) + 1] == value, hint
    assert 3 <= killed < killed + 3 <= interrupted < total, (killed, interrupted)
    with Store(store, readonly=True) as s:
        assert s.run(rid).status == "interrupted"
    final = subprocess.run(cmd + ["--resume", "last"], capture_output=True, text=True, timeout=300)  # fmt: skip
    assert final.returncode == 0, final.stderr
    assert f"run completed: {total} completed" in final.stdout
    with Store(store, readonly=True) as s:
        assert s.integrity_check() == "ok"
        ids = [r.trial_id for r in s.trials(rid)]
        assert len(ids) == len(set(ids)) == total
        assert all(len(s.attempts(rid, t)) == 1 for t in ids)  # exactly once, never rerun
    _assert_same(_snapshot(store), expected)


def _ray_task_pids() -> list[int]:
    """Processes running a Ray task of the executor (Ray titles them ``ray::run_batch``)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmdline = (entry / "cmdline").read_bytes()
            except OSError:
                continue
            if cmdline.startswith(b"ray::run_batch"):
                pids.append(int(entry.name))
    return pids


def test_a_ray_worker_killed_mid_trial_is_retried_without_a_duplicate(cluster: str, tmp_path: Path) -> None:  # fmt: skip
    trials = make_schedule(8)
    state = tmp_path / "state"
    state.mkdir()
    sleep = 0.5
    factory = make_factory("fakes:FakeBackend", state_dir=str(state), sleep=str(sleep))
    killed: list[int] = []

    def killer() -> None:  # once the third attempt has begun, kill a worker in its trial
        deadline = time.monotonic() + 120
        while len(list(state.iterdir())) < 3 and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(sleep / 5)
        for pid in _ray_task_pids()[:1]:
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    thread = threading.Thread(target=killer)
    thread.start()
    store, rid, summary, _ = run_fake(tmp_path, trials, factory, RAY)
    thread.join()
    assert killed and summary.status == "completed"
    rows = store.trials(rid)
    assert sorted(r.trial_id for r in rows) == sorted(t.trial_id for t in trials)
    assert all(r.outcome == "completed" for r in rows)
    retried = [r for r in rows if r.attempts > 1]
    assert len(retried) == 1 and retried[0].attempts == 2, [(r.trial_id, r.attempts) for r in rows]
    history = store.attempts(rid, retried[0].trial_id)
    assert [a["outcome"] for a in history] == ["infrastructure_error", "completed"]
    assert history[0]["reason"].startswith(f"Ray worker (pid {killed[0]}) died")
    # the backend saw the killed attempt and its retry, every other trial once
    seen = {p.name: p.stat().st_size for p in state.iterdir()}
    assert seen == {r.trial_id: r.attempts for r in rows}
    for t in trials:
        np.testing.assert_array_equal(store.record(rid, t.trial_id).ground_truth, fake_record(t).ground_truth)  # fmt: skip


def test_worker_deaths_follow_the_plans_retries(cluster: str, tmp_path: Path) -> None:
    trials = make_schedule(6)
    script = {"order:1": ["crash", "partial"], "order:4": ["crash"] * 3}
    factory = make_factory("fakes:FakeBackend", script, state_dir=str(tmp_path))
    store, rid, summary, _ = run_fake(tmp_path, trials, factory, RAY)
    rows = store.trials(rid)
    assert rows[1].outcome == "completed" and rows[1].attempts == 3
    assert [a["outcome"] for a in store.attempts(rid, rows[1].trial_id)] == ["infrastructure_error"] * 2 + ["completed"]  # fmt: skip
    assert store.attempt_record(rid, rows[1].trial_id, 2).termination == "aborted"
    assert rows[4].outcome == "infrastructure_error" and rows[4].attempts == 3
    # the pid is named when the worker reported ready before it died (a race with the crash)
    assert re.match(r"Ray worker (\(pid \d+\) )?died \(", rows[4].reason), rows[4].reason
    assert rows[4].reason.endswith("(after 3 attempts)")
    assert sum(r.outcome == "completed" for r in rows) == 5 and summary.status == "completed"


def test_a_worker_stuck_past_its_deadline_is_killed_and_its_trial_retried(cluster: str, tmp_path: Path, monkeypatch) -> None:  # fmt: skip
    import isoplan.runner.ray_executor as ray_executor

    monkeypatch.setattr(ray_executor, "HARD_KILL_SLACK", 1.0)
    trials = [make_trial(i, time_limit=5.0) for i in range(3)]  # fake records last 5 s
    # "block": a native call that ignores the worker's own deadline signal, then the retry runs
    factory = make_factory("fakes:FakeBackend", {"order:1": ["block", "ok"]}, state_dir=str(tmp_path))  # fmt: skip
    started = time.monotonic()
    store, rid, summary, _ = run_fake(tmp_path, trials, factory, RunSettings(executor="ray", deadline_grace=0.0))  # fmt: skip
    assert time.monotonic() - started < 150  # killed, not waited for (it would sleep 305 s)
    rows = store.trials(rid)
    assert [r.outcome for r in rows] == ["completed"] * 3 and [r.attempts for r in rows] == [
        1,
        2,
        1,
    ]
    first = store.attempts(rid, rows[1].trial_id)[0]
    assert (
        first["outcome"] == "infrastructure_error"
        and "stopped answering; killed" in first["reason"]
    )


def test_batches_shrink_to_one_trial_at_the_tail() -> None:
    executor = RayExecutor(make_factory("fakes:FakeBackend"), RAY)
    executor.slots = 2
    assert executor.batch_size(1000) == 4  # nothing measured yet
    executor._trial_seconds = 0.035
    assert executor.batch_size(1000) == 57  # about 2 s of trials per task
    assert executor.batch_size(40) == 5 and executor.batch_size(3) == 1


@pytest.mark.parametrize(
    ("backend", "message"),
    [
        (
            "zenoh",
            "backend 'zenoh' runs one trial at a time (one physical robot or resource) and needs an operator",
        ),
        ("fakes:FakeOperatorBackend", "backend 'fake-robot' runs one trial at a time"),
        ("fakes:ParallelOperatorBackend", "backend 'parallel-robot' needs an operator"),
    ],
)
def test_backends_that_hold_a_robot_refuse_ray(tmp_path: Path, capsys, backend: str, message: str) -> None:  # fmt: skip
    plan = _sweep_plan(tmp_path, 1)
    code, _, err = _cli(capsys, "run", str(plan), "--backend", backend, "--executor", "ray", "--yes", "--store", str(tmp_path / "s.db"))  # fmt: skip
    assert code == 2 and message in err and "--executor ray" in err
    assert not (tmp_path / "s.db").exists()  # refused before anything is recorded


def test_address_needs_the_ray_executor(tmp_path: Path, capsys) -> None:
    code, _, err = _cli(capsys, "run", str(_sweep_plan(tmp_path, 1)), "--address", "auto", "--store", str(tmp_path / "s.db"))  # fmt: skip
    assert code == 2 and "--address names a Ray cluster; it needs --executor ray" in err


def test_missing_ray_tells_how_to_install_it(tmp_path: Path) -> None:
    code = (
        "import sys; sys.modules['ray'] = None\n"  # what an environment without the extra sees
        "from isoplan.runner.cli import main\n"
        f"sys.exit(main(['run', {str(_sweep_plan(tmp_path, 1))!r}, '--executor', 'ray', '--store', {str(tmp_path / 's.db')!r}]))\n"  # fmt: skip
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr
    assert "pip install 'isoplan[ray]'" in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "s.db").exists()


def test_the_sweep_plan_validates_and_compiles_to_10000_trials() -> None:
    from isoplan.spec.compiler import compile_plan
    from isoplan.spec.plan import load_plan
    from isoplan.spec.validator import validate_plan

    plan = load_plan(ROOT / "plans" / "sweeps" / "obstacle-detection-10k.yaml")
    assert [f for f in validate_plan(plan) if f.level == "error"] == []
    trials = compile_plan(plan).trials
    keys = {t.configuration_key for t in trials}
    assert len(trials) == 10_000 and len(keys) == 400
    assert len({t.trial_id for t in trials}) == len({t.seed for t in trials}) == 10_000
    axes = [dict(part.split("=") for part in key.split(",")) for key in keys]
    assert [len({a[k] for a in axes}) for k in ("object", "lateral", "load")] == [5, 20, 4]


def test_an_unreachable_cluster_is_reported_before_the_run_is_recorded(tmp_path: Path) -> None:
    import socket

    with socket.socket() as s:  # a port nobody listens on (bound, never listening)
        s.bind(("127.0.0.1", 0))
        address = f"127.0.0.1:{s.getsockname()[1]}"
        cmd = [sys.executable, "-m", "isoplan.runner.cli", "run", str(_sweep_plan(tmp_path, 1)), "--executor", "ray", "--address", address, "--store", str(tmp_path / "s.db")]  # fmt: skip
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and f"cannot reach the Ray cluster at {address}" in out.stderr
    assert "Traceback" not in out.stderr and not (tmp_path / "s.db").exists()
