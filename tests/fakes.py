"""A scripted fake backend for the runner tests (never shipped; lives in tests/ only).

Select it as ``--backend tests.fakes:FakeBackend`` or construct it in a test. Its
behaviour per trial comes from ``settings["script"]`` (a dict or a JSON string), falling
back to the ``ISOPLAN_FAKE_SCRIPT`` environment variable: keys are trial ids, ``order:<n>``
(the trial's ``order``) or ``*`` (every trial); values are lists of actions, one per
attempt (after the list runs out, ``ok``):

- ``ok``: a record whose trajectory and attained poses are a pure function of the seed;
- ``robot``: raises ``RobotFailure``; ``stuck``: a record ending with ``time_limit``;
- ``abort``: raises ``TrialAborted``; ``protocol``: raises ``BackendProtocolError``;
- ``hang``: sleeps past the deadline; ``hot``: ok, but records 45 degC (clause 4 should);
- ``flat``: ok, but records a 20 % battery (clause 4.1 shall: not fully charged);
- ``restless``: ok, but the robot never comes to rest at the goal: the attained poses come
  from :func:`isoplan.spec.standstill.attained_poses` and are NaN;
- ``crash``: the process exits at once (a worker dying); ``block``: hangs with the
  deadline signal blocked (a stuck native call: only a worker kill ends it);
- ``ask``: asks the operator mid-trial (``BackendOptions.operator``, as the zenoh backend
  does) to place an obstacle, ``TrialAborted`` when declined or nobody can be asked;
- ``partial``: raises ``TrialAborted`` carrying the first half of the record (``exc.record``);
- ``unprepared``: ``prepare`` raises ``TrialAborted`` (the link did not come up).

The action of an attempt is drawn in ``prepare`` (the runner calls it before ``execute``)
or, without it, in ``execute``. ``settings["sleep"]`` (or ``ISOPLAN_FAKE_SLEEP``) sleeps
that many seconds per trial in ``execute``, ``settings["prepare_sleep"]`` in ``prepare``;
``settings["state_dir"]`` counts attempts in files, so a replaced worker process goes on;
a list in ``settings["calls"]`` receives ``("prepare" | "execute", trial_id)`` per call.
"""

from __future__ import annotations

import json
import os
import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from isoplan.backends.base import Backend, BackendOptions, Capability
from isoplan.spec.errors import BackendProtocolError, RobotFailure, TrialAborted
from isoplan.spec.trial import Event, OccupancyGrid, Trial, TrialRecord

ALL = frozenset(Capability)

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = ROOT.parent / "shared" / "data"
"""Real third-party recordings, beside the clone as CI lays it out (``<root>/../shared/data``)."""


def in_ci() -> bool:
    """True when the environment says CI (``CI=true``, as CI services set it)."""
    return os.environ.get("CI", "").strip().lower() in {"true", "1", "yes"}


def shared_data(name: str) -> Path:
    """A file of :data:`SHARED_DATA`; when it is missing the test skips, and fails in CI."""
    path = SHARED_DATA / name
    if not path.is_file():
        why = f"shared data {name} not found in {SHARED_DATA} (<repository root>/../shared/data)"
        if in_ci():
            pytest.fail(f"{why}; CI must provide it")
        pytest.skip(why)
    return path


def make_trial(order: int, *, clause: str = "pose", configuration_key: str = "straight/none", repetition: int | None = None, seed: int | None = None, setup_steps: tuple[str, ...] = (), time_limit: float = 60.0) -> Trial:  # fmt: skip
    """A small hand-built pose trial (what the compiler would emit), for runner tests."""
    rep = order if repetition is None else repetition
    return Trial(
        trial_id=f"{clause[:2]}-{configuration_key.replace('/', '-')}-{rep:03d}",
        clause=clause,  # type: ignore[arg-type]
        configuration_key=configuration_key,
        configuration={"path": configuration_key.split("/")[0]},
        repetition=rep,
        seed=1000 + order if seed is None else seed,
        order=order,
        length_unit=1.0,
        load="none",
        load_kg=0.0,
        speed=1.0,
        footprint=(0.78, 0.62),
        start=(0.0, 0.0, 0.0),
        command_poses=((5.0, 0.0, 0.0),),
        stops=(True,),
        measured=(True,),
        pass_through_radius=0.0,
        goal_tolerance=0.1,
        time_limit=time_limit,
        evaluation={"robot_height": 1.1},
        setup_steps=setup_steps,
    )


def make_schedule(n: int, *, configurations: tuple[str, ...] = ("straight/none", "straight/rated")) -> list[Trial]:  # fmt: skip
    """``n`` trials spread over ``configurations``, repetitions numbered per configuration."""
    per = -(-n // len(configurations))
    trials = []
    for i in range(n):
        key = configurations[i // per]
        trials.append(make_trial(i, configuration_key=key, repetition=i % per))
    return trials


def small_plan(tmp_path: Path, trials: int = 3, name: str = "plan.yaml", **changes: Any) -> Path:
    """plans/full.yaml reduced to clause 5 straight paths (2 loads x ``trials``), written
    to ``tmp_path / name``; ``changes`` replace top-level sections."""
    import yaml

    data = yaml.safe_load((Path(__file__).resolve().parents[1] / "plans" / "full.yaml").read_text())
    data["tests"] = {"pose": {"paths": ["straight"], "trials": trials}}
    data["deviations"] = [{"rule": "5.3-trials-minimum", "what": f"{trials} pose trials", "reason": "fast tests"}]  # fmt: skip
    data.update(changes)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def free_endpoint(scheme: str = "tcp", host: str = "127.0.0.1") -> str:
    """A Zenoh endpoint on a port of 127.0.0.1 that is free right now."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"{scheme}/{host}:{s.getsockname()[1]}"


@contextmanager
def serving(server: Any, backend: Any) -> Iterator[Any]:
    """A started ``SimRobotServer`` and a ``ZenohBackend`` (opened here): yields the open
    backend; closes it and stops the robot at the end, whatever happens."""
    try:
        with backend as be:
            yield be
    finally:
        server.stop()


def stop_process(proc: Any, grace: float = 10.0) -> int:
    """SIGTERM ``proc``, SIGKILL it if it is still running after ``grace`` s; its exit code.
    A robot process left behind would go on serving the next test on the shared router."""
    import subprocess

    proc.terminate()
    try:
        return proc.wait(timeout=grace)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


@contextmanager
def sim_robot_process(router: str, plan: Path, speed: str, convention: str | None = None) -> Iterator[Any]:  # fmt: skip
    """``isoplan sim-robot`` for ``plan`` in its own process, until the block ends."""
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "isoplan.runner.cli", "sim-robot", "--connect", router,
           "--plan", str(plan), "--speed", speed]  # fmt: skip
    if convention is not None:
        cmd += ["--convention", convention]
    sim = subprocess.Popen(cmd, stderr=subprocess.DEVNULL)
    try:
        wait_for_trial_channel(router, sim)
        yield sim
    finally:
        stop_process(sim)


def wait_for_trial_channel(router: str, proc: Any, seconds: float = 180.0) -> None:
    """Wait until a simulated robot serves the emulated operator channel (``isoplan/trial``,
    no namespace), so that the run's pre-flight can offer it the first trial (a robot still
    importing drake would miss that offer). Start-up on a loaded host: up to ``seconds``."""
    from isoplan.backends.zenoh.keys import TRIAL_CHANNEL
    from isoplan.backends.zenoh.link import LinkSettings, open_session

    session = open_session(LinkSettings(connect=(router,), mode="client"))
    try:
        querier = session.declare_querier(TRIAL_CHANNEL)
        end = time.monotonic() + seconds
        while not querier.matching_status.matching:
            assert proc.poll() is None, f"the simulated robot exited ({proc.returncode})"
            assert time.monotonic() < end, (
                f"no simulated robot on {TRIAL_CHANNEL} after {seconds} s"
            )
            time.sleep(0.05)
    finally:
        session.close()


def stored_count(store: Path) -> int:
    """Trials with an outcome in a SQLite store, read-only (0 while it does not exist yet or
    is being created): for tests that kill a run and look at what survived."""
    import sqlite3

    if not store.exists():
        return 0
    db = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=10)
    try:
        return db.execute("SELECT COUNT(*) FROM trials WHERE outcome IS NOT NULL").fetchone()[0]
    except sqlite3.Error:
        return 0
    finally:
        db.close()


def make_factory(target: str, script: dict | None = None, **settings: Any) -> Any:
    """A runner ``BackendFactory`` for a fake backend (``fakes:Class``) with its script."""
    from isoplan.runner.execute import BackendFactory

    return BackendFactory(target, BackendOptions(plan=None, settings={"script": script or {}, **settings}))  # fmt: skip


def run_fake(tmp_path: Path, trials: list[Trial], factory: Any, settings: Any = None, **kw: Any) -> tuple[Any, str, Any, list]:  # fmt: skip
    """Run ``trials`` through ``run_schedule`` into a fresh store; returns (store, run id,
    summary, the (trial, record) pairs the evaluator saw)."""
    from isoplan.runner.execute import RunSettings, run_schedule
    from isoplan.runner.store import Store

    store = Store(tmp_path / "s.db")
    rid = store.create_run(trials=trials, plan_text="", plan_json="{}", plan_hash="h", backend="fake")  # fmt: skip
    seen: list = []

    def evaluator(pairs: Any) -> list:
        seen.extend(pairs)
        return []

    summary = run_schedule(store, rid, factory, settings or RunSettings(), evaluator=kw.pop("evaluator", evaluator), **kw)  # fmt: skip
    return store, rid, summary, seen


def fake_record(trial: Trial) -> TrialRecord:
    """A deterministic observation of ``trial``: a noisy straight run to the last goal."""
    rng = np.random.default_rng(trial.seed)
    goal = np.array(trial.command_poses[-1])
    t = np.linspace(0.0, 5.0, 51)
    xy = np.outer(t / t[-1], goal[:2] - np.array(trial.start[:2])) + np.array(trial.start[:2])
    xy += rng.normal(0.0, 0.002, xy.shape)
    theta = np.full(len(t), goal[2]) + rng.normal(0.0, 0.1, len(t))
    ground_truth = np.column_stack([t, xy, theta])
    attained = np.array(
        [np.array(p) + rng.normal(0.0, [0.01, 0.01, 0.5]) for p in trial.command_poses]
    )
    return TrialRecord(
        trial_id=trial.trial_id,
        occupancy_map=fake_map(trial) if trial.clause == "mapping" else None,
        ground_truth=ground_truth,
        attained=attained,
        termination="goal_reached",
        duration=float(t[-1]),
        odometry=ground_truth + rng.normal(0.0, 0.01, ground_truth.shape) * [0, 1, 1, 1],
        events=(Event(float(t[-1]), "goal_reached", str(len(trial.command_poses) - 1)),),
        conditions={"temperature_degC": 22.0, "humidity_pct": 40.0, "illuminance_lx": 450.0},
    )


def fake_map(trial: Trial, resolution: float = 0.05) -> OccupancyGrid:
    """A perfect map of the trial's solids over its area (or the solids' extent)."""
    solids = trial.objects
    if trial.area is not None:
        x0, y0, x1, y1 = trial.area
    else:
        xs = [o.x for o in solids] or [0.0]
        ys = [o.y for o in solids] or [0.0]
        x0, y0, x1, y1 = min(xs) - 2, min(ys) - 2, max(xs) + 2, max(ys) + 2
    x0, y0, x1, y1 = x0 - 1.0, y0 - 1.0, x1 + 1.0, y1 + 1.0
    cols, rows = int(np.ceil((x1 - x0) / resolution)), int(np.ceil((y1 - y0) / resolution))
    cx = x0 + (np.arange(cols) + 0.5) * resolution
    cy = y0 + (np.arange(rows) + 0.5) * resolution
    gx, gy = np.meshgrid(cx, cy)
    occupied = np.zeros((rows, cols), dtype=bool)
    for o in solids:
        c, s_ = np.cos(np.radians(o.theta_deg)), np.sin(np.radians(o.theta_deg))
        dx, dy = gx - o.x, gy - o.y
        if o.kind == "cylinder":
            occupied |= np.hypot(dx, dy) <= o.length / 2
        else:
            u, v = c * dx + s_ * dy, -s_ * dx + c * dy
            occupied |= (np.abs(u) <= o.length / 2) & (np.abs(v) <= o.width / 2)
    return OccupancyGrid(np.where(occupied, 100, 0).astype(np.int8), resolution, (x0, y0, 0.0))


class FakeBackend(Backend):
    """A simulator-like fake: no operator, parallel, every capability."""

    name: ClassVar[str] = "fake"
    version: ClassVar[str] = "1.0"
    capabilities: ClassVar[frozenset[Capability]] = ALL
    parallel: ClassVar[bool] = True
    operator: ClassVar[bool] = False

    def __init__(self, options: BackendOptions) -> None:
        super().__init__(options)
        settings = dict(options.settings)
        script: Any = settings.get("script", os.environ.get("ISOPLAN_FAKE_SCRIPT", "{}"))
        self.script: dict[str, list[str]] = (
            json.loads(script) if isinstance(script, str) else dict(script)
        )
        self.sleep = float(settings.get("sleep", os.environ.get("ISOPLAN_FAKE_SLEEP", 0.0)))
        self.prepare_sleep = float(settings.get("prepare_sleep", 0.0))
        self.calls: defaultdict[str, int] = defaultdict(int)
        self.prepared: list[str] = []
        self._drawn: tuple[str, str] | None = None
        self.opened = 0
        self.closed = 0

    def open(self) -> None:
        if "open_error" in self.options.settings:  # a robot that cannot be reached
            raise ConnectionRefusedError(111, str(self.options.settings["open_error"]))
        self.opened += 1

    def close(self) -> None:
        self.closed += 1

    def _attempt(self, trial: Trial) -> int:
        """Attempts so far; counted in ``settings["state_dir"]`` when given (across processes)."""
        attempt = self.calls[trial.trial_id]
        self.calls[trial.trial_id] += 1
        state = self.options.settings.get("state_dir")
        if state:
            path = os.path.join(state, trial.trial_id)
            attempt = os.path.getsize(path) if os.path.exists(path) else 0
            with open(path, "a") as f:
                f.write(".")
        return attempt

    def _action(self, trial: Trial) -> str:
        attempt = self._attempt(trial)
        for key in (trial.trial_id, f"order:{trial.order}", "*"):
            if key in self.script:
                actions = self.script[key]
                return actions[attempt] if attempt < len(actions) else "ok"
        return "ok"

    def _log(self, what: str, trial: Trial) -> None:
        calls = self.options.settings.get("calls")
        if isinstance(calls, list):  # in-process tests: the order of the runner's calls
            calls.append((what, trial.trial_id))

    def prepare(self, trial: Trial) -> None:
        self._log("prepare", trial)
        action = self._action(trial)
        self._drawn = (trial.trial_id, action)
        self.prepared.append(trial.trial_id)
        if self.prepare_sleep:
            time.sleep(self.prepare_sleep)
        if action == "unprepared":
            raise TrialAborted("link not up: no ground truth")

    def execute(self, trial: Trial, *, deadline: float) -> TrialRecord:
        self._log("execute", trial)
        drawn, self._drawn = self._drawn, None
        action = drawn[1] if drawn and drawn[0] == trial.trial_id else self._action(trial)
        if self.sleep:
            time.sleep(self.sleep)
        if action == "ask":
            ask = self.options.operator
            if ask is None or not ask(f"place obstacle O2 for trial {trial.trial_id}"):
                raise TrialAborted("operator declined: place obstacle O2")
        if action == "partial":
            record = fake_record(trial)
            half = len(record.ground_truth) // 2
            record.ground_truth = record.ground_truth[:half]
            record.termination = "aborted"
            record.duration = float(record.ground_truth[-1, 0])
            raise TrialAborted("ground truth silent for 0.8 s", record=record)
        if action == "abort":
            raise TrialAborted("measurement gap of 0.8 s")
        if action == "protocol":
            raise BackendProtocolError("undecodable pose message")
        if action == "robot":
            raise RobotFailure("robot reported: localisation lost")
        if action == "hang":
            time.sleep(deadline + 60.0)
        if action == "crash":
            os._exit(3)
        if action == "block":  # a native call that ignores the runner's deadline signal
            import signal

            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
            time.sleep(deadline + 300.0)
        record = fake_record(trial)
        if action == "stuck":
            record.termination = "time_limit"
        if action == "hot":
            record.conditions["temperature_degC"] = 45.0
        if action == "flat":
            record.conditions["battery_pct"] = 20.0
        if action == "restless":
            from isoplan.spec.standstill import attained_poses

            record.attained = attained_poses(record.ground_truth, trial)
        return record


class FakeOperatorBackend(FakeBackend):
    """A real-robot-like fake: set-up steps are prompted, one process only."""

    name: ClassVar[str] = "fake-robot"
    parallel: ClassVar[bool] = False
    operator: ClassVar[bool] = True


class ParallelOperatorBackend(FakeBackend):
    """Claims ``parallel`` but needs an operator: ``--jobs N`` must still refuse it."""

    name: ClassVar[str] = "parallel-robot"
    operator: ClassVar[bool] = True


class PoseOnlyBackend(FakeBackend):
    """A fake that can only run clause 5 (for the capability check)."""

    name: ClassVar[str] = "pose-only"
    capabilities: ClassVar[frozenset[Capability]] = frozenset(
        {Capability.POSE, Capability.GROUND_TRUTH}
    )


class NotABackend:
    """Has the right name but is not a Backend subclass (for the registry's type check)."""


def drive(argv: list[str]) -> int:
    """``python tests/fakes.py STORE N [JOBS] [SLEEP]``: start a run of N fake trials, or
    resume the store's last run; used by the kill-and-resume test."""
    from isoplan.runner.execute import BackendFactory, RunSettings, StopController, run_schedule
    from isoplan.runner.progress import PlainProgress
    from isoplan.runner.store import Store

    path, n = argv[0], int(argv[1])
    jobs = int(argv[2]) if len(argv) > 2 else 1
    sleep = float(argv[3]) if len(argv) > 3 else 0.0
    with Store(path) as store:
        runs = store.runs()
        if runs:
            rid = runs[-1].id
            store.resume_run(rid)
        else:
            trials = make_schedule(n)
            rid = store.create_run(trials=trials, plan_text="", plan_json="{}", plan_hash="h", backend="fake")  # fmt: skip
        factory = BackendFactory("fakes:FakeBackend", BackendOptions(plan=None, settings={"sleep": sleep}))  # fmt: skip
        with open(os.devnull, "w") as devnull, StopController() as controller:
            summary = run_schedule(
                store, rid, factory, RunSettings(jobs=jobs), evaluator=lambda pairs: [],
                observer=PlainProgress(devnull), controller=controller,
            )  # fmt: skip
    print(f"{summary.status} run: {rid}")
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(drive(sys.argv[1:]))
