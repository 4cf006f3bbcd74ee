"""Store and run-bag throughput: trials stored per second, bytes per trial, read-back rate.

Run: ``/work/venv/bin/python benchmarks/store.py [TRIALS] [SAMPLES]`` (default 200 trials
of 3000 ground-truth + 1500 odometry samples: a 30 s trial at 100 Hz / 50 Hz).
Each trial is one transaction with ``synchronous=FULL`` (an fsync per trial). Then the
runner's own overhead per trial: the execution loop on the fake backend.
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


def loop_overhead(n: int = 300) -> None:
    """Trials per second of the whole loop on the fake backend (51-sample records)."""
    from isoplan.backends.base import BackendOptions
    from isoplan.runner.execute import BackendFactory, RunSettings, run_schedule

    for jobs, with_bag in ((1, False), (1, True), (2, True)):
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "loop.db"
            with Store(path) as store:
                rid = store.create_run(trials=make_schedule(n), plan_text="", plan_json="{}", plan_hash="h", backend="fake")  # fmt: skip
                bag = RunBag(segment_path(path, rid), now()) if with_bag else None
                factory = BackendFactory("fakes:FakeBackend", BackendOptions(plan=None))
                t0 = time.perf_counter()
                run_schedule(store, rid, factory, RunSettings(jobs=jobs), evaluator=lambda pairs: [], bag=bag)  # fmt: skip
                wall = time.perf_counter() - t0
                if bag is not None:
                    bag.close()
        print(f"loop, jobs {jobs}, bag {'on ' if with_bag else 'off'}: {n / wall:7.1f} trials/s ({wall / n * 1e3:.2f} ms/trial, worker start-up included)")  # fmt: skip


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
    loop_overhead()
