"""Benchmark: compile plans that expand to 100,000 trials (target < 2 s each).

Run: /work/venv/bin/python benchmarks/compile.py
Two shapes: few configurations with many repetitions (pose, 10 x 10,000) and many
configurations with few repetitions (obstacle detection, 5 objects x 1,000 lateral
positions x 2 loads x 10). Prints the best of three wall times and the trials per second.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

from isoplan.spec.compiler import compile_plan
from isoplan.spec.plan import Plan
from isoplan.spec.source import load_document

ROOT = Path(__file__).resolve().parents[1]


def plans() -> dict[str, Plan]:
    base = load_document(ROOT / "plans" / "full.yaml").data
    many_reps = copy.deepcopy(base)
    many_reps["tests"] = {"pose": {"directions": ["ccw", "cw"], "trials": 10_000}}
    many_configs = copy.deepcopy(base)
    lateral = [f"{i - 500} mm" for i in range(1000)]
    many_configs["tests"] = {"obstacle_detection": {"lateral": lateral, "trials": 10}}
    return {
        "pose 10 configurations x 10,000": Plan.model_validate(many_reps),
        "detection 10,000 configurations x 10": Plan.model_validate(many_configs),
    }


def main() -> None:
    for name, plan in plans().items():
        best = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            schedule = compile_plan(plan)
            best = min(best, time.perf_counter() - t0)
        n = len(schedule.trials)
        verdict = "ok" if best < 2.0 else "SLOW (target < 2 s)"
        print(f"compile {name}: {n} trials in {best:.3f} s ({n / best:,.0f} trials/s) {verdict}")


if __name__ == "__main__":
    main()
