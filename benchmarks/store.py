"""Store and run-bag throughput: trials stored per second, bytes per trial, read-back rate.

Run: ``/work/venv/bin/python benchmarks/store.py [TRIALS] [SAMPLES]`` (default 200 trials
of 3000 ground-truth + 1500 odometry samples: a 30 s trial at 100 Hz / 50 Hz).
Each trial is one transaction with ``synchronous=FULL`` (an fsync per trial).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from fakes import make_schedule  # noqa: E402
from isoplan.runner.bag import RunBag, segment_path  # noqa: E402
from isoplan.runner.outcomes import Attempt, Outcome, TrialResult  # noqa: E402
from isoplan.runner.store import Store, now  # noqa: E402
from isoplan.spec.trial import TrialRecord  # noqa: E402


def record(trial, samples: int, rng: np.random.Generator) -> TrialRecord:
    t = np.linspace(0.0, 30.0, samples)
    gt = np.column_stack([t, rng.normal(0, 1, samples).cumsum() * 1e-3, rng.normal(0, 1, samples).cumsum() * 1e-3, rng.normal(0, 0.1, samples)])  # fmt: skip
    return TrialRecord(trial.trial_id, gt, gt[-1:, 1:], "goal_reached", 30.0, odometry=gt[::2] + 1e-3)  # fmt: skip


def main(n: int = 200, samples: int = 3000) -> None:
    rng = np.random.default_rng(0)
    trials = make_schedule(n)
    results = []
    for t in trials:
        s = now()
        results.append(TrialResult(t, Outcome.COMPLETED, "", s, s, record(t, samples, rng), [Attempt(1, Outcome.COMPLETED, "", s, s)]))  # fmt: skip
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "bench.db"
        with Store(path) as store:
            rid = store.create_run(trials=trials, plan_text="", plan_json="{}", plan_hash="h", backend="bench")  # fmt: skip
            t0 = time.perf_counter()
            for r in results:
                store.store_trial(rid, r)
            write = time.perf_counter() - t0
            t0 = time.perf_counter()
            for t in trials:
                store.record(rid, t.trial_id)
            read = time.perf_counter() - t0
        size = path.stat().st_size
        bag = RunBag(segment_path(path, rid), now())
        t0 = time.perf_counter()
        for r in results:
            bag.write_trial(r)
        bag.close()
        bag_s = time.perf_counter() - t0
        bag_size = bag.path.stat().st_size
    raw = samples * 4 * 8 * 1.5
    print(f"{n} trials x {samples} ground-truth samples (+{samples // 2} odometry)")
    print(f"store write: {n / write:8.1f} trials/s  ({write / n * 1e3:.2f} ms/trial, one fsync'd transaction each)")  # fmt: skip
    print(f"store read : {n / read:8.1f} records/s ({read / n * 1e3:.2f} ms/record)")
    print(f"db size    : {size / n / 1024:8.1f} KiB/trial (raw float64 {raw / 1024:.1f} KiB)")
    print(f"bag write  : {n / bag_s:8.1f} trials/s  ({bag_s / n * 1e3:.2f} ms/trial), {bag_size / n / 1024:.1f} KiB/trial")  # fmt: skip


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
