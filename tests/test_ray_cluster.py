"""``--executor ray --address`` on a real cluster, and replay trials on workers (issue 13).

A Ray head of our own (``ray start --head --block``: 2 CPUs, 127.0.0.1, its own temporary
directory and ports; its processes killed by process group at the end, never ``ray stop``,
which would stop every Ray on the machine) is reached with ``--address auto``
(``RAY_ADDRESS``) and with Ray Client (``ray://127.0.0.1:PORT``). A simulator sweep and the
replay of its recorded run bag store what ``--jobs 1`` stores, and a replay worker builds
each record from the slice of the log the driver shipped it, without the log file.
"""

from __future__ import annotations

import contextlib
import json
import os
import pickle
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import pytest
import yaml
from fakes import make_factory, make_schedule, make_trial, run_fake
from isoplan.runner.cli import main
from isoplan.runner.execute import RunSettings
from isoplan.runner.ray_executor import LOOPBACK_ENV
from isoplan.runner.store import Store

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
START_TIMEOUT = 180.0
"""Seconds the head may take to open its ports (a loaded 2-core machine)."""

# one Ray at a time on the machine: two on two cores starve each other's deadlines
pytestmark = [pytest.mark.drake, pytest.mark.slow, pytest.mark.xdist_group("ray")]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
    except OSError:
        return False
    return True


@dataclass(frozen=True)
class Head:
    gcs: str
    """``127.0.0.1:PORT`` of the head's GCS (what ``RAY_ADDRESS`` holds)."""
    client: str
    """``ray://127.0.0.1:PORT`` of its Ray Client server."""


def _ours(group: int, tmp: Path) -> list[int]:
    """Processes of our head: in its process group, or naming its temporary directory."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes()
            pgid = os.getpgid(int(entry.name))
        except OSError:
            continue
        if pgid == group or str(tmp).encode() in cmdline:
            pids.append(int(entry.name))
    return pids


@pytest.fixture(scope="module")
def head() -> Iterator[Head]:
    """``ray start --head`` on 127.0.0.1 with free ports, in a temporary directory (short:
    Ray's Unix sockets live under it); stopped by killing its own processes."""
    tmp = Path(tempfile.mkdtemp(prefix="isoplan-ray-", dir="/tmp"))
    gcs, client = _free_port(), _free_port()
    ports = {opt: str(_free_port()) for opt in ("--dashboard-port", "--dashboard-agent-listen-port", "--dashboard-agent-grpc-port", "--runtime-env-agent-port", "--metrics-export-port")}  # fmt: skip
    cmd = [str(Path(sys.executable).parent / "ray"), "start", "--head", "--block", "--num-cpus", "2",
           "--node-ip-address", "127.0.0.1", "--port", str(gcs), "--ray-client-server-port", str(client),
           "--include-dashboard", "false", "--disable-usage-stats", "--temp-dir", str(tmp),
           *[x for kv in ports.items() for x in kv]]  # fmt: skip
    # without GRPC_ENABLE_FORK_SUPPORT=false the Ray Client server often fails to fork the
    # server of a new client ("Initialization failure from server"; docs/scale.md)
    # PYTHONPATH: the workers import tests/fakes.py (a cluster imports what its nodes have)
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"} | {LOOPBACK_ENV: "0", "GRPC_ENABLE_FORK_SUPPORT": "false", "PYTHONPATH": str(HERE)}  # fmt: skip
    with open(tmp / "head.log", "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)  # fmt: skip
    try:
        deadline = time.monotonic() + START_TIMEOUT
        while not (_listening(gcs) and _listening(client)):
            assert proc.poll() is None, (tmp / "head.log").read_text()
            assert time.monotonic() < deadline, f"no Ray head within {START_TIMEOUT} s"
            time.sleep(0.2)
        yield Head(f"127.0.0.1:{gcs}", f"ray://127.0.0.1:{client}")
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(15)
        for pid in _ours(proc.pid, tmp):
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        proc.wait()
        shutil.rmtree(tmp, ignore_errors=True)


def _plan(tmp: Path, trials: int) -> Path:
    """plans/obstacle_detection.yaml (two objects, clause 6), ``trials`` per object."""
    data = yaml.safe_load((ROOT / "plans" / "obstacle_detection.yaml").read_text())
    data["include"] = [str(ROOT / "plans" / p) for p in data["include"]]
    data["tests"]["obstacle_detection"]["trials"] = trials
    path = tmp / f"sweep-{trials}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """``isoplan`` in a process of its own (a driver connects to Ray once per process)."""
    base = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    cmd = [sys.executable, "-m", "isoplan.runner.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=base | (env or {}))


def _results(store: Path) -> dict:
    out = _cli("results", "last", "--store", str(store), "--json")
    assert out.returncode in (0, 3), out.stderr
    return json.loads(out.stdout)


def _same_record(a: object, b: object) -> None:
    """Two ``TrialRecord`` (or None) hold the same observations, field by field."""
    assert (a is None) == (b is None)
    if a is None:
        return
    for f in fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "occupancy_map" and x is not None:
            np.testing.assert_array_equal(x.data, y.data)
            assert (x.resolution, x.origin) == (y.resolution, y.origin)
        elif isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            np.testing.assert_array_equal(x, y)
        else:
            assert x == y, f.name


def _stored(store: Path) -> tuple[list, dict]:
    """Per trial (id, outcome, reason, attempts) and the records of a store's last run."""
    with Store(store, readonly=True) as s:
        rid = s.resolve("last")
        rows = [(r.trial_id, r.outcome, r.reason, r.attempts) for r in s.trials(rid)]
        return rows, {r[0]: s.record(rid, r[0]) for r in rows}


def _assert_same_run(a: Path, b: Path) -> None:
    (rows_a, rec_a), (rows_b, rec_b) = _stored(a), _stored(b)
    assert rows_a and rows_a == rows_b
    for trial_id, record in rec_a.items():
        _same_record(record, rec_b[trial_id])
    assert _results(a) == _results(b)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """A 4-trial clause-6 simulator run with --jobs 1 (the reference), its store and run bag."""
    tmp = tmp_path_factory.mktemp("recorded")
    plan, store = _plan(tmp, 2), tmp / "one.db"
    assert main(["run", str(plan), "--store", str(store), "--jobs", "1"]) == 0
    (bag,) = (tmp / "one-runs").glob("*.mcap")
    return plan, store, bag


def test_address_auto_reaches_the_cluster_of_ray_address(head: Head, recorded, tmp_path: Path) -> None:  # fmt: skip
    plan, one, _ = recorded
    store = tmp_path / "auto.db"
    out = _cli("run", str(plan), "--store", str(store), "--no-bag", "--executor", "ray", "--address", "auto", env={"RAY_ADDRESS": head.gcs})  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "executor: Ray, 2 tasks at once on auto" in out.stdout
    assert "run completed: 4 completed" in out.stdout
    _assert_same_run(one, store)


def test_replay_on_ray_client_and_in_two_jobs_stores_what_one_job_stores(head: Head, recorded, tmp_path: Path) -> None:  # fmt: skip
    """The recorded bag holds 2 of the 3 repetitions: the third of each object is 'not in the
    log' (an infrastructure error with its reason), equally in every executor."""
    _, _, bag = recorded
    plan = _plan(tmp_path, 3)
    stores = {name: tmp_path / f"{name}.db" for name in ("one", "two", "client")}
    common = ["--backend", "replay", "--log", str(bag), "--no-bag"]
    assert main(["run", str(plan), "--store", str(stores["one"]), *common, "--jobs", "1"]) == 0
    assert main(["run", str(plan), "--store", str(stores["two"]), *common, "--jobs", "2"]) == 0
    out = _cli("run", str(plan), "--store", str(stores["client"]), *common, "--executor", "ray", "--address", head.client)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert f"2 tasks at once on {head.client}" in out.stdout
    assert "run completed: 4 completed, 2 infrastructure_error" in out.stdout
    rows, _ = _stored(stores["one"])
    assert sum("is not in the log" in (r[2] or "") for r in rows) == 2
    for name in ("two", "client"):
        _assert_same_run(stores["one"], stores[name])


def test_a_worker_lost_with_a_ray_client_batch_reruns_its_trials_alone(head: Head, tmp_path: Path) -> None:  # fmt: skip
    """Under Ray Client a batch's results come when it ends: a worker dying in a batch of two
    (16 trials, 2 slots) leaves it unknown which trial ran, so both rerun in tasks of their
    own; the crashing one loses one attempt there, and every trial is stored once."""
    trials = make_schedule(16)
    factory = make_factory("fakes:FakeBackend", {"order:1": ["crash", "crash"]}, state_dir=str(tmp_path))  # fmt: skip
    settings = RunSettings(executor="ray", address=head.client)
    store, rid, summary, _ = run_fake(tmp_path, trials, factory, settings)
    rows = store.trials(rid)
    assert summary.status == "completed" and all(r.outcome == "completed" for r in rows)
    assert sorted(r.trial_id for r in rows) == sorted(t.trial_id for t in trials)
    assert [r.attempts for r in rows] == [1] + [2] + [1] * 14
    history = store.attempts(rid, rows[1].trial_id)
    assert [a["outcome"] for a in history] == ["infrastructure_error", "completed"]
    assert history[0]["reason"].startswith("Ray worker"), history[0]["reason"]
    ran = {t.trial_id: (tmp_path / t.trial_id).stat().st_size for t in trials}  # executions
    assert ran[rows[1].trial_id] == 3  # the batch, then alone: crash, then ok
    assert ran[rows[0].trial_id] == 2  # its result was lost with the batch: run again


@pytest.mark.parametrize("how", ["ray://", "auto"])
def test_an_unreachable_address_is_a_clear_error_and_records_nothing(tmp_path: Path, how: str) -> None:  # fmt: skip
    port = _free_port()  # nobody listens there
    address, env = (f"ray://127.0.0.1:{port}", {}) if how == "ray://" else ("auto", {"RAY_ADDRESS": f"127.0.0.1:{port}"})  # fmt: skip
    store = tmp_path / "s.db"
    out = _cli("run", str(_plan(tmp_path, 1)), "--executor", "ray", "--address", address, "--store", str(store), env=env)  # fmt: skip
    assert out.returncode == 2, out.stderr
    assert f"cannot reach the Ray cluster at {address if how == 'ray://' else env['RAY_ADDRESS']}" in out.stderr  # fmt: skip
    assert "Traceback" not in out.stderr and not store.exists()


def test_a_shipped_replay_trial_needs_no_log_file(recorded, tmp_path: Path) -> None:
    """What a worker gets (``ReplayBackend.detach``) builds the driver's record after the log
    is gone, and is a slice: smaller than the recording it was cut from."""
    from isoplan.backends.base import BackendOptions
    from isoplan.backends.replay import ReplayBackend
    from isoplan.spec.compiler import compile_plan
    from isoplan.spec.errors import TrialAborted
    from isoplan.spec.plan import load_plan

    _, _, bag = recorded
    log = tmp_path / bag.name
    log.write_bytes(bag.read_bytes())
    plan = load_plan(_plan(tmp_path, 3))
    backend = ReplayBackend(BackendOptions(plan=plan, settings={"log": str(log)}))
    backend.open()
    expected, shipped = {}, {}
    for trial in compile_plan(plan).trials:
        try:
            expected[trial.trial_id] = backend.execute(trial, deadline=60.0)
        except TrialAborted as exc:
            expected[trial.trial_id] = str(exc)
        shipped[trial.trial_id] = pickle.dumps(backend.detach(trial))
    (recording,) = {id(s.recording): s.recording for s in backend.segments.values()}.values()
    whole = len(pickle.dumps(recording))
    backend.close()
    log.unlink()
    assert sum(isinstance(v, str) for v in expected.values()) == 2
    for trial in compile_plan(plan).trials:
        worker = pickle.loads(shipped[trial.trial_id])
        want = expected[trial.trial_id]
        if isinstance(want, str):
            with pytest.raises(TrialAborted, match="is not in the log") as exc:
                worker.execute(trial, deadline=60.0)
            assert str(exc.value) == want
        else:
            _same_record(worker.execute(trial, deadline=60.0), want)
            assert len(shipped[trial.trial_id]) < whole / 2


def test_a_trial_slice_keeps_what_its_record_is_built_from() -> None:
    """A hand-made recording with data before, inside and after the trial: an event-driven
    pose held from long before the start, condition samples, maps and events on all sides."""
    from isoplan.backends.logs.model import Recording, Stamped, Track
    from isoplan.backends.replay.record import build_record
    from isoplan.backends.replay.segment import Segment
    from isoplan.backends.replay.ship import trial_slice
    from isoplan.spec.lab_profile import LabProfile
    from isoplan.spec.trial import OccupancyGrid

    trial = make_trial(0)  # pose, straight 5 m at 1 m/s
    s = 1_000_000_000
    # at rest at 0 from t = -100 s (amcl publishes nothing), moving from 1 s on, at rest from 5 s
    t = np.concatenate([[-200.0, -100.0], np.arange(1.0, 5.0, 0.01), np.arange(5.0, 8.0, 0.5), [30.0, 40.0]])  # fmt: skip
    x = np.clip(t - 1.0, 0.0, 4.0)
    poses = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    gt = Track(
        (t * s).astype(np.int64), poses, "facility", ("facility", "robot"), event_driven=True
    )
    odom = Track(gt.t_ns.copy(), poses + 0.01, "odom")
    grid = [OccupancyGrid(np.full((4, 4), v, np.int8), 0.05, (0.0, 0.0, 0.0)) for v in (0, 50, 100, 7)]  # fmt: skip
    rec = Recording(
        source="hand-made",
        ground_truth=gt,
        odometry=odom,
        events=[Stamped(int(k * s), {"kind": "contact", "detail": str(k)}) for k in (-1, 2, 9)],
        maps=[Stamped(int(k * s), g) for k, g in zip((-5, 3, 6, 20), grid, strict=True)],
        conditions={
            "temperature_degC": [
                Stamped(int(k * s), v) for k, v in ((-50, 20.0), (4, 21.0), (25, 22.0))
            ]
        },  # fmt: skip
        topics={"ground_truth": "/amcl_pose"},
        notes=["a note"],
    )
    seg = Segment(trial.trial_id, rec, 0, 8 * s, "manifest")
    part = trial_slice(seg)
    _same_record(build_record(trial, part, LabProfile()), build_record(trial, seg, LabProfile()))
    cut = part.recording
    assert cut.ground_truth.t_ns[0] == -100 * s and cut.ground_truth.t_ns[-1] == 30 * s
    assert len(cut.ground_truth) == len(gt) - 2 and cut.ground_truth.event_driven
    assert [e.value["detail"] for e in cut.events] == ["2"]
    assert [m.t_ns for m in cut.maps] == [6 * s]  # the latest inside: what the record keeps
    assert cut.conditions == {"temperature_degC": [Stamped(4 * s, 21.0)]}
    assert cut.markers == [] and cut.notes == rec.notes
    assert cut.odometry is not None and cut.odometry.t_ns[0] == s and cut.odometry.t_ns[-1] == 7_500_000_000  # fmt: skip
