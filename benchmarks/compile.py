"""Benchmark: compile plans that expand to 100,000 trials, and the largest allowed plan.

Run: python benchmarks/compile.py [--no-max]
Two shapes: few configurations with many repetitions (pose, 10 x 10,000) and many
configurations with few repetitions (obstacle detection, 5 objects x 1,000 lateral
positions x 2 loads x 10). Prints the best of three wall times, the trials per second and
the ratio to the bare interpreter's ``import pydantic, yaml`` measured in the same run
(issue 17 target: <= 5x). Then the maximum plan (``trials: 100000`` x 6 pose
configurations = 600,000 trials): ``isoplan compile --jsonl`` and ``--json`` to a file
(peak RSS, target <= 300 MB) and the start-up of ``isoplan run`` on the fake backend up to
its first trial (when its first progress line, the end of storing the schedule and the
first trial came; peak RSS, target <= 500 MB; exit 130 after SIGINT), each in a fresh
process.
"""

from __future__ import annotations

import copy
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml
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


def import_baseline(runs: int = 5) -> float:
    """Best wall time of a fresh interpreter running ``import pydantic, yaml``."""
    best = float("inf")
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import pydantic, yaml"], check=True)
        best = min(best, time.perf_counter() - t0)
    return best


def peak_rss(cmd: list[str], *, env: dict[str, str] | None = None, until: str | None = None) -> tuple[float, float, int, dict[str, float]]:  # fmt: skip
    """(wall s, peak RSS MB, exit code, seconds from the start to the first line containing
    each of ``until``'s texts) of ``cmd``; with ``until``, SIGINT once a line of its stdout
    contains the last of them (the run's start-up is over)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE if until else subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, text=True)  # fmt: skip
    peak = [0]
    threading.Thread(target=_watch_memory, args=(proc, peak), daemon=True).start()
    seen: dict[str, float] = {}
    if until is not None:
        assert proc.stdout is not None
        *marks, last = until.split("|")
        for line in proc.stdout:
            for mark in marks:
                if mark in line and mark not in seen:
                    seen[mark] = time.perf_counter() - t0
            if last in line and last not in seen:
                seen[last] = time.perf_counter() - t0
                proc.send_signal(signal.SIGINT)  # then read on: its last lines need a reader
        proc.stdout.close()
    proc.wait()
    return time.perf_counter() - t0, peak[0] / 1024, proc.returncode, seen


def _watch_memory(proc: subprocess.Popen[str], peak: list[int]) -> None:
    """The child's peak RSS in kB (``VmHWM`` of its own address space; ``wait4``'s
    ``ru_maxrss`` would count this benchmark's memory too, the child being forked from it)."""
    status = Path(f"/proc/{proc.pid}/status")
    while proc.poll() is None:
        try:
            lines = status.read_text().splitlines()
        except OSError:
            return
        peak[0] = max([peak[0]] + [int(x.split()[1]) for x in lines if x.startswith("VmHWM:")])
        time.sleep(0.01)


def maximum_plan(tmp: Path) -> None:
    data = yaml.safe_load((ROOT / "plans" / "full.yaml").read_text(encoding="utf-8"))
    data["tests"] = {"pose": {"trials": 100_000}}
    plan = tmp / "plans" / "max.yaml"
    shutil.copytree(ROOT / "plans", tmp / "plans")
    plan.write_text(yaml.safe_dump(data, sort_keys=False))
    exe = [sys.executable, "-m", "isoplan.runner.cli"]
    for flag, target in (("--jsonl", 300), ("--json", 300)):
        wall, rss, code, _ = peak_rss([*exe, "compile", str(plan), flag, "-o", str(tmp / "out")])
        size = (tmp / "out").stat().st_size / 1e6
        verdict = "ok" if rss <= target and code == 0 else f"OVER (target <= {target} MB)"
        print(f"isoplan compile max plan (600,000 trials) {flag}: {wall:.1f} s, {size:.0f} MB written, peak RSS {rss:.0f} MB {verdict}")  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(ROOT / "tests")}
    run = [*exe, "run", str(plan), "--backend", "fakes:FakeBackend", "--store", str(tmp / "s.db"), "--accept-deviations", "--no-bag"]  # fmt: skip
    wall, rss, code, seen = peak_rss(run, env=env, until="storing the schedule: |schedule stored: |[     1/600000]")  # fmt: skip
    verdict = "ok" if rss <= 500 and code == 130 else "OVER (target <= 500 MB, exit 130)"
    times = ", ".join(f"{what.strip(' :[')!r} at {t:.1f} s" for what, t in seen.items())
    print(f"isoplan run max plan: start-up ({times}), then SIGINT: {wall:.1f} s in all, peak RSS {rss:.0f} MB, exit {code} {verdict}")  # fmt: skip


def main() -> None:
    base = import_baseline()
    print(f"bare interpreter 'import pydantic, yaml': {base:.3f} s")
    for name, plan in plans().items():
        best = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            schedule = compile_plan(plan)
            best = min(best, time.perf_counter() - t0)
        n = len(schedule.trials)
        ratio = best / base
        verdict = "ok" if ratio <= 5 else "SLOW (target <= 5x the import)"
        print(f"compile {name}: {n} trials in {best:.3f} s ({n / best:,.0f} trials/s), {ratio:.1f}x the import {verdict}")  # fmt: skip
    if "--no-max" not in sys.argv:
        with tempfile.TemporaryDirectory() as tmp:
            maximum_plan(Path(tmp))


if __name__ == "__main__":
    main()
