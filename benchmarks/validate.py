"""Benchmark: wall time of `isoplan validate plans/full.yaml` (target < 0.5 s, and at most
2x the bare interpreter's `import pydantic, yaml` measured in the same run, issue 17).

Run: python benchmarks/validate.py
Starts the installed console script as a fresh process (the start-up cost is the point),
interleaved with the bare interpreter, 7 runs each, and prints min / median / max and the
ratio of the minima, of wall times and of CPU times (the latter is steadier on a busy
machine), and the same ratio for the floor of any pydantic program: one model with one
field, defined and validated once (pydantic builds its schema machinery on the first model). Twice: with Python's bytecode cache (``__pycache__``, as every
installed package has it: pip compiles site-packages, the first run writes the cache of a
source tree) and with ``PYTHONDONTWRITEBYTECODE=1`` and no cache of isoplan's own modules
(each run compiles them from source; pydantic and yaml keep their cache). Then checks that no
simulator module was imported.
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("pydrake", "ompl", "zenoh", "matplotlib", "rosbags", "mcap", "scipy", "numpy", "sqlalchemy")  # fmt: skip
RUNS = 7


def _wall(cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(wall s, CPU s of the process) of one run of ``cmd``."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    _, status, usage = os.wait4(proc.pid, 0)
    elapsed = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(cmd)} exited {os.waitstatus_to_exitcode(status)}")
    return elapsed, usage.ru_utime + usage.ru_stime


def _clear_cache() -> None:
    for folder in ("isoplan", "spec", "runner", "backends"):
        for cache in (ROOT / folder).rglob("__pycache__"):
            shutil.rmtree(cache, ignore_errors=True)


FLOOR = "import pydantic, yaml\nclass A(pydantic.BaseModel):\n    x: int\nA(x=1)"
Times = list[tuple[float, float]]


def measure(cached: bool) -> tuple[Times, Times, Times]:
    """(validate, import, floor) (wall, CPU) times, interleaved."""
    env = dict(os.environ)
    if cached:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
    else:
        env["PYTHONDONTWRITEBYTECODE"] = "1"
        _clear_cache()
    exe = shutil.which("isoplan", path=str(Path(sys.executable).parent)) or "isoplan"
    cmd = [exe, "validate", str(ROOT / "plans" / "full.yaml")]
    base_cmd = [sys.executable, "-c", "import pydantic, yaml"]
    _wall(cmd, env)  # writes the cache when allowed
    times, base, floor = [], [], []
    for _ in range(RUNS):
        times.append(_wall(cmd, env))
        base.append(_wall(base_cmd, env))
        floor.append(_wall([sys.executable, "-c", FLOOR], env))
    return times, base, floor


def main() -> None:
    for cached, what in ((True, "with the bytecode cache"), (False, "compiling isoplan from source")):  # fmt: skip
        runs, base_runs, floor_runs = measure(cached)
        times, base = [w for w, _ in runs], [w for w, _ in base_runs]
        floor = min(w for w, _ in floor_runs) / min(base)
        ratio = min(times) / min(base)
        cpu = min(c for _, c in runs) / min(c for _, c in base_runs)
        med = statistics.median(times)
        verdict = "ok" if ratio <= 2 else "SLOW (target <= 2x)"
        print(
            f"{what}: isoplan validate plans/full.yaml min {min(times):.3f} s, median {med:.3f} s, "
            f"max {max(times):.3f} s; 'import pydantic, yaml' min {min(base):.3f} s; "
            f"validate / import = {ratio:.2f}x wall {verdict}, {cpu:.2f}x CPU time; "
            f"floor (one one-field pydantic model) / import = {floor:.2f}x wall"
        )
    probe = (
        "import sys; from isoplan.runner.cli import main; "
        f"main(['validate', '-q', {str(ROOT / 'plans' / 'full.yaml')!r}]); "
        f"print('HEAVY:' + ','.join(m for m in {HEAVY!r} if m in sys.modules))"
    )
    heavy = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=False)  # fmt: skip
    lines = [x for x in heavy.stdout.splitlines() if x.startswith("HEAVY:")]
    loaded = lines[-1].removeprefix("HEAVY:") if lines else "?"
    print(f"heavy modules imported: {loaded or 'none'}")


if __name__ == "__main__":
    main()
