"""Drake backend speed: simulated robot-seconds per wall-second per core, and the full plan.

    /work/venv/bin/python benchmarks/sim.py            # pose trials with the LiDAR on
    /work/venv/bin/python benchmarks/sim.py --full     # + isoplan run plans/full.yaml --jobs 2

The pose trial is the clause-5 rectangle (16 m, four stops) with the facility's landmarks
of plans/full.yaml, so the 2-D LiDAR scans at 10 Hz and the landmark EKF runs.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def pose_rate(n: int) -> tuple[float, float]:
    """(robot-s per wall-s, mean trial wall s) over ``n`` rectangle pose trials, LiDAR on."""
    from isoplan.backends.drake import DrakeBackend
    from isoplan.backends.drake import scenarios as sc
    from isoplan.backends.drake.robot import FacilitySpec, Landmark, SimSetup

    marks = tuple(
        Landmark("reflector", x, y) for x, y in [(-1.5, 4.5), (7.5, 4.5), (7.5, -4.5), (-1.5, -4.5)]
    )
    backend = DrakeBackend(setup=SimSetup(facility=FacilitySpec(landmarks=marks)))
    backend.execute(sc.pose_trial(0, path="rectangular"), deadline=120)  # warm-up (imports)
    sim = 0.0
    t0 = time.perf_counter()
    for seed in range(1, n + 1):
        record = backend.execute(sc.pose_trial(seed, path="rectangular"), deadline=120)
        assert backend.setup.settings.lidar.rate > 0 and record.termination == "goal_reached"
        sim += record.duration
    wall = time.perf_counter() - t0
    return sim / wall, wall / n


def full_plan() -> tuple[float, float] | None:
    """(wall s, peak RSS MB of the largest process) of ``isoplan run plans/full.yaml -j 2``."""
    plan = os.path.join(ROOT, "plans", "full.yaml")
    if not os.path.exists(plan):
        return None
    exe = os.path.join(os.path.dirname(sys.executable), "isoplan")
    with tempfile.TemporaryDirectory() as tmp:
        cmd = ["/usr/bin/time", "-v", exe, "run", plan, "--jobs", "2", "--store",
               os.path.join(tmp, "bench.db"), "--yes"]  # fmt: skip
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp)
        wall = time.perf_counter() - t0
    if proc.returncode not in (0, 1):
        print(proc.stderr[-2000:], file=sys.stderr)
        raise SystemExit(f"isoplan run failed with exit code {proc.returncode}")
    m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", proc.stderr)
    return wall, (int(m.group(1)) / 1024.0 if m else float("nan"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--full", action="store_true", help="also time plans/full.yaml")
    args = parser.parse_args()
    rate, per_trial = pose_rate(args.trials)
    print(f"pose trial (rectangle, LiDAR on): {rate:.0f} robot-s per wall-s per core "
          f"({per_trial * 1000:.0f} ms per trial; target >= 300)")  # fmt: skip
    if args.full:
        result = full_plan()
        if result is None:
            print("plans/full.yaml not found: full-plan timing skipped")
        else:
            wall, rss = result
            print(f"isoplan run plans/full.yaml --jobs 2: {wall:.1f} s wall (target <= 60 s), "
                  f"peak RSS {rss:.0f} MB (target <= 1500 MB)")  # fmt: skip


if __name__ == "__main__":
    main()
