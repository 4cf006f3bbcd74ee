"""Round trip (issue 7): a run on the zenoh backend (against ``isoplan sim-robot``) replays
from its run bag to the same outcomes, ground truth and metrics."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from isoplan.runner.bag import segments
from isoplan.runner.cli import main
from isoplan.runner.store import Store

pytestmark = [pytest.mark.zenoh, pytest.mark.drake, pytest.mark.slow]
PLANS = Path(__file__).resolve().parents[1] / "plans"
SMALL_POSE = (
    "tests:\n  pose:\n    trials: 2\n    configurations:\n      - {path: straight, load: none}\n"
)


def _run(plan: Path, store: Path, *extra: str) -> str:
    assert main(["run", str(plan), "--store", str(store), "--accept-deviations", "--yes", *extra]) == 0  # fmt: skip
    with Store(str(store)) as db:
        return db.runs()[-1].id


def _wait_until_ready(plan: Path, router: str, sim: subprocess.Popen) -> None:  # type: ignore[type-arg]
    """``isoplan check`` until the starting sim-robot passes it (the run's own pre-flight
    would refuse a robot that is still building its world); its windows are wall clock, so
    on a loaded machine this takes a few of them, bounded by a generous deadline."""
    deadline = time.monotonic() + 180.0
    while main(["check", str(plan), "--backend", "zenoh", "--connect", router, "--format", "plain"]) != 0:  # fmt: skip
        assert sim.poll() is None, "sim-robot exited before it was ready"
        assert time.monotonic() < deadline, "sim-robot never passed isoplan check"


def test_zenoh_run_replays_to_identical_metrics(router: str, tmp_path: Path) -> None:
    plan = tmp_path / "pose.yaml"
    plan.write_text(f"extends: {PLANS / 'pose.yaml'}\nname: replay of a zenoh run\n" + SMALL_POSE)
    sim = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "isoplan.runner.cli",
            "sim-robot",
            "--connect",
            router,
            "--plan",
            str(plan),
            "--speed",
            "10",
        ],  # fmt: skip
        stderr=subprocess.DEVNULL,
        env={**os.environ},
    )
    try:
        _wait_until_ready(plan, router, sim)
        live_id = _run(plan, tmp_path / "zenoh.db", "--backend", "zenoh", "--connect", router, "--retries", "0")  # fmt: skip
    finally:
        sim.terminate()
        sim.wait(timeout=10)
    bags = segments(tmp_path / "zenoh.db", live_id)
    assert bags, "the zenoh run wrote no run bag"
    replay_id = _run(plan, tmp_path / "replay.db", "--backend", "replay", "--log", str(bags[0]), "--no-bag")  # fmt: skip
    with Store(str(tmp_path / "zenoh.db")) as live_db, Store(str(tmp_path / "replay.db")) as replay_db:  # fmt: skip
        live_rows = {r.trial_id: r.outcome for r in live_db.trials(live_id)}
        assert live_rows and set(live_rows.values()) == {"completed"}
        assert {r.trial_id: r.outcome for r in replay_db.trials(replay_id)} == live_rows
        for trial_id in live_rows:
            a, b = live_db.record(live_id, trial_id), replay_db.record(replay_id, trial_id)
            np.testing.assert_allclose(b.ground_truth[:, :3], a.ground_truth[:, :3], rtol=0, atol=1e-9)  # fmt: skip
            np.testing.assert_allclose(b.attained, a.attained, rtol=0, atol=1e-9)
            assert b.termination == a.termination
        live, replayed = live_db.metrics(live_id), replay_db.metrics(replay_id)
    assert live
    assert [(m.name, m.configuration, m.n) for m in replayed] == [(m.name, m.configuration, m.n) for m in live]  # fmt: skip
    for a, b in zip(live, replayed, strict=True):
        assert b.value == pytest.approx(a.value, rel=1e-9, abs=1e-12), a.name
