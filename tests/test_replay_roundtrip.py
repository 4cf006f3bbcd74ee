"""CI round trip (issue 7): drake run -> run bag -> replay run -> identical metrics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from isoplan.runner.bag import segments
from isoplan.runner.cli import main
from isoplan.runner.store import Store

PLANS = Path(__file__).resolve().parents[1] / "plans"

pytestmark = pytest.mark.drake


def _run(store: Path, plan: Path, *extra: str) -> str:
    rc = main(["run", str(plan), "--store", str(store), *extra])
    assert rc in (0, 1), f"isoplan run exited {rc}"
    with Store(str(store)) as db:
        return db.runs()[-1].id


def _same(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is b
    return (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)


def _metric_diffs(live: list, replayed: list) -> list[str]:
    """Every metric whose value, interval or samples differ beyond float round-off."""
    if [(m.clause, m.configuration, m.name, m.n) for m in live] != [(m.clause, m.configuration, m.name, m.n) for m in replayed]:  # fmt: skip
        return ["the metric lists differ"]
    out = []
    for a, b in zip(live, replayed, strict=True):
        fields = [(a.value, b.value), (a.ci_low, b.ci_low), (a.ci_high, b.ci_high), *zip(a.samples, b.samples, strict=True)]  # fmt: skip
        if not all(_same(x, y) for x, y in fields):
            out.append(f"{a.configuration} {a.name}: {a.value} != {b.value}")
    return out


@pytest.mark.parametrize(
    "plan",
    [
        "pose.yaml",
        "obstacle_detection.yaml",
        "obstacle_avoidance.yaml",
        "path_deviation.yaml",
        "narrow_passage.yaml",
        "mapping.yaml",
    ],
)
def test_drake_run_replays_to_identical_metrics(tmp_path: Path, plan: str) -> None:
    pytest.importorskip("pydrake")
    live_store, replay_store = tmp_path / "live.db", tmp_path / "replay.db"
    live_id = _run(live_store, PLANS / plan, "--backend", "drake")
    bags = segments(live_store, live_id)
    assert bags, "the drake run wrote no run bag"
    replay_id = _run(replay_store, PLANS / plan, "--backend", "replay", "--log", str(bags[0]), "--no-bag")  # fmt: skip
    with Store(str(live_store)) as live_db, Store(str(replay_store)) as replay_db:
        live_rows = {r.trial_id: r.outcome for r in live_db.trials(live_id)}
        assert {r.trial_id: r.outcome for r in replay_db.trials(replay_id)} == live_rows
        for trial_id in live_rows:
            a, b = live_db.record(live_id, trial_id), replay_db.record(replay_id, trial_id)
            if a is None:
                assert b is None
                continue
            np.testing.assert_allclose(b.ground_truth[:, :3], a.ground_truth[:, :3], rtol=0, atol=1e-9)  # fmt: skip
            assert b.events == a.events and b.termination == a.termination
        live, replayed = live_db.metrics(live_id), replay_db.metrics(replay_id)
    assert live, "the drake run computed no metrics"
    assert _metric_diffs(live, replayed) == []
