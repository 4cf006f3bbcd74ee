"""The runner and the zenoh backend together: the backend's operator request (``return:
operator``) is asked in ``prepare`` through the runner's channel and stored with its time."""

from __future__ import annotations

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
    finally:
        server.stop()
    assert row.outcome == "infrastructure_error" and "not at P0 after the operator" in row.reason
    assert len(asked) == 1 and "place the robot at P0" in asked[0]
    assert [(c["step"], c["by"], c["source"], c["attempt"]) for c in conf] == [(asked[0], "operator", "backend", 1)]  # fmt: skip
