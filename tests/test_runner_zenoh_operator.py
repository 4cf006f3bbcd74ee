"""The runner and the zenoh backend together: the backend's operator request (``return:
operator``) is asked in ``prepare`` through the runner's channel and stored with its time; a
start still outside the tolerance afterwards is recorded as a clause-4 finding (issue 11.4)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from isoplan.backends.base import BackendOptions
from isoplan.runner.execute import BackendFactory, RunSettings, run_schedule
from isoplan.runner.store import Store
from test_zenoh_backend import _Misplaced, profile, serve
from test_zenoh_emulator import pose_trial

pytestmark = pytest.mark.zenoh


def test_a_zenoh_operator_request_is_recorded_by_the_runner(router: str, tmp_path: Path) -> None:
    prof = profile("ros2dds").model_copy(update={"return_mode": "operator"})
    factory = BackendFactory(
        "isoplan.backends.zenoh:ZenohBackend",
        BackendOptions(plan=None, settings={"connect": [router], "profile": prof}),
    )
    asked: list[str] = []

    def operator(text: str) -> str:
        asked.append(text)
        return "operator"

    trial = pose_trial()
    server = serve(router, prof, _Misplaced)  # the robot is 0.4 m from P0 and stays there
    try:
        with Store(tmp_path / "s.db") as store:
            rid = store.create_run(trials=[trial], plan_text="", plan_json="{}", plan_hash="h", backend="zenoh")  # fmt: skip
            run_schedule(store, rid, factory, RunSettings(retries=0), ask=operator, evaluator=lambda p: [])  # fmt: skip
            row = store.trials(rid)[0]
            conf = store.confirmations(rid)
            record = store.record(rid, row.trial_id)
    finally:
        server.stop()
    # still 0.4 m from P0 after the operator: a clause-4 finding on the trial, not an abort
    assert row.outcome == "completed" and record is not None
    (finding,) = [e for e in record.events if e.kind == "start_outside_tolerance"]
    found = re.match(r"start (\d+\.\d+) m / ", finding.detail)
    assert found and abs(float(found[1]) - 0.4) < 0.01, finding.detail  # measured, with noise
    assert len(asked) == 1 and "place the robot at P0" in asked[0]
    assert [(c["step"], c["by"], c["source"], c["attempt"]) for c in conf] == [(asked[0], "operator", "backend", 1)]  # fmt: skip
