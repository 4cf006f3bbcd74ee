"""A synthetic stored run of every clause, for the report and diff tests (no backend).

``synthetic_run(store_path, ...)`` builds hand-made Trials and TrialRecords for clauses 5–10
(straight and rectangular pose paths, a detection approach, an avoidance detour, a
rectangular path-deviation loop, three passage widths, a mapped room), stores them with the
runner's Store and the clause modules' results, and returns the run id. ``pose_shift``
moves every attained pose (a firmware with a position bias); ``seed`` changes the noise.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from isoplan.runner.outcomes import Attempt, Outcome, TrialResult
from isoplan.runner.store import Store, now
from isoplan.spec.trial import Feature, OccupancyGrid, Solid, Trial, TrialRecord

W, L, H = 0.62, 0.78, 1.1
LU = 1.0
RECT = ((5.0, 0.0, 90.0), (5.0, 3.0, 180.0), (0.0, 3.0, -90.0), (0.0, 0.0, 0.0))

PLAN: dict[str, Any] = {
    "isoplan": 1,
    "standard": "ISO 18646-2:2024",
    "name": "Synthetic courier evaluation",
    "robot": {
        "model": "Courier X",
        "firmware": "2.4.1",
        "width": W,
        "length": L,
        "height": H,
        "rated_speed": 1.0,
        "rated_load": 40.0,
    },
    "conditions": {"temperature": 22.0, "humidity": 40.0, "illumination": 450.0},
    "preparations": ["charged to 100 %", "localisation map loaded"],
    "facility": {"measurement_system": {"type": "motion capture", "accuracy": 0.001}},
    "tests": {
        "pose": {"trials": 10, "accept": {"A_p": "< 20 mm", "R_p": "< 15 mm"}},
        "obstacle_detection": {"accept": {"detection_rate": ">= 90 %"}},
        "narrow_passage": {"accept": {"narrowest_width_passed": "<= 1000 mm"}},
        "mapping": {"length_unit": {"value": 1.5, "reason": "robot length"}},
    },
    "diff": {"thresholds": {"A_p": "2 mm"}},
}


def _trial(clause: str, key: str, rep: int, seed: int, **kw: Any) -> Trial:
    base: dict[str, Any] = {
        "trial_id": f"{clause[:3]}-{key.replace('/', '-')}-{rep:02d}",
        "clause": clause,
        "configuration_key": key,
        "configuration": {"key": key},
        "repetition": rep,
        "seed": seed * 1000 + rep,
        "order": rep,
        "length_unit": LU,
        "load": "none",
        "load_kg": 0.0,
        "speed": 1.0,
        "footprint": (L, W),
        "start": (0.0, 0.0, 0.0),
        "command_poses": ((5.0, 0.0, 0.0),),
        "stops": (True,),
        "measured": (True,),
        "pass_through_radius": 0.0,
        "goal_tolerance": 0.5,
        "time_limit": 60.0,
        "evaluation": {"robot_height": H, "standstill_speed": 0.01, "standstill_time": 1.0},
    }
    base.update(kw)
    return Trial(**base)


def _polyline_track(points: np.ndarray, speed: float, rate: float = 20.0) -> np.ndarray:
    """(t, x, y, theta) samples moving along ``points`` at ``speed``, then 2 s at rest."""
    seg = np.diff(points, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    s_end = np.concatenate([[0.0], np.cumsum(lengths)])
    s = np.arange(0.0, s_end[-1], speed / rate)
    x = np.interp(s, s_end, points[:, 0])
    y = np.interp(s, s_end, points[:, 1])
    k = np.clip(np.searchsorted(s_end, s, side="right") - 1, 0, len(seg) - 1)
    theta = np.degrees(np.arctan2(seg[k, 1], seg[k, 0]))
    rest = int(2 * rate)
    x = np.concatenate([x, np.full(rest, points[-1, 0])])
    y = np.concatenate([y, np.full(rest, points[-1, 1])])
    theta = np.concatenate([theta, np.full(rest, theta[-1])])
    t = np.arange(len(x)) / rate
    return np.column_stack([t, x, y, theta])


def _record(trial: Trial, gt: np.ndarray, attained: np.ndarray, **kw: Any) -> TrialRecord:
    return TrialRecord(
        trial_id=trial.trial_id,
        ground_truth=gt,
        attained=attained,
        termination=kw.pop("termination", "goal_reached"),
        duration=float(gt[-1, 0]),
        conditions={"temperature_degC": 22.0 + 0.1 * trial.repetition, "humidity_pct": 41.0},
        **kw,
    )


def pose_pairs(seed: int, shift: float, n: int = 10) -> list[tuple[Trial, TrialRecord]]:
    rng = np.random.default_rng(seed)
    out = []
    for key, commands in (("straight/none", ((5.0, 0.0, 0.0),)), ("rectangular/none", RECT)):
        for rep in range(n):
            k = len(commands)
            trial = _trial("pose", key, rep, seed, command_poses=commands, stops=(True,) * k,
                           measured=(True,) * k)  # fmt: skip
            noise = rng.normal(0.0, [0.004, 0.004, 0.4], (k, 3))
            attained = np.asarray(commands, float) + noise + np.array([shift, 0.0, 0.0])
            pts = np.vstack([[0.0, 0.0], attained[:, :2]])
            out.append((trial, _record(trial, _polyline_track(pts, 1.0), attained)))
    return out


def detection_pairs(seed: int) -> list[tuple[Trial, TrialRecord]]:
    rng = np.random.default_rng(seed + 1)
    o1 = Solid("O1", "obstacle", "cylinder", 3.035, 0.0, 0.0, 0.07, 0.07, 0.0, 0.4)
    out = []
    for rep in range(10):
        trial = _trial("obstacle_detection", "O1/centre/none", rep, seed, objects=(o1,))
        stop = 2.25 + rng.normal(0.0, 0.02)
        t = np.arange(0.0, 6.0, 0.05)
        t_brake = stop - 0.25  # cruise at 1 m/s, then brake at 2 m/s^2 over 0.25 m
        tau = np.clip(t - t_brake, 0.0, 0.5)
        x = np.minimum(t, t_brake) + tau - tau**2
        gt = np.column_stack([t, x, rng.normal(0.0, 0.002, t.size), np.zeros_like(t)])
        out.append((trial, _record(trial, gt, np.full((1, 3), np.nan), termination="stopped")))
    return out


def avoidance_pairs(seed: int) -> list[tuple[Trial, TrialRecord]]:
    rng = np.random.default_rng(seed + 2)
    box = Solid("A1", "obstacle", "box", 2.5, 0.0, 0.0, 1.0, 1.0, 0.0, 0.5)
    out = []
    for rep in range(10):
        trial = _trial("obstacle_avoidance", "single/none", rep, seed, objects=(box,))
        x = np.linspace(0.0, 5.0, 80)
        y = (1.6 + rng.normal(0.0, 0.05)) * np.exp(-(((x - 2.5) / 1.2) ** 2))
        gt = _polyline_track(np.column_stack([x, y]), 1.0)
        out.append((trial, _record(trial, gt, gt[-1:, 1:4].copy())))
    return out


def path_pairs(seed: int) -> list[tuple[Trial, TrialRecord]]:
    rng = np.random.default_rng(seed + 3)
    out = []
    for rep in range(10):
        trial = _trial("path_deviation", "rectangular/none", rep, seed, command_poses=RECT,
                       stops=(False, False, False, True), measured=(False,) * 4,
                       pass_through_radius=0.3)  # fmt: skip
        gt = _polyline_track(np.array([[0.0, 0.0], *[p[:2] for p in RECT]]), 1.0)
        phase = rng.uniform(0, 2 * np.pi)
        gt[:, 1] += 0.02 * np.sin(gt[:, 0] / 2 + phase)
        gt[:, 2] += 0.02 * np.cos(gt[:, 0] / 2 + phase)
        out.append((trial, _record(trial, gt, np.full((4, 3), np.nan))))
    return out


def passage_pairs(seed: int) -> list[tuple[Trial, TrialRecord]]:
    rng = np.random.default_rng(seed + 4)
    out = []
    for c in (0.5, 0.3, 0.1):
        width = W + c
        walls = tuple(
            Solid(f"wall{side}", "wall", "box", 2.5, side * (width / 2 + 0.05), 0.0, 1.0, 0.1,
                  0.0, 1.0)
            for side in (-1, 1)
        )  # fmt: skip
        key = f"c={c * 1000:.0f}mm/none"
        for rep in range(5):
            trial = _trial("narrow_passage", key, rep, seed, objects=walls,
                           evaluation={"robot_height": H, "width": width, "clearance": c,
                                       "passage_start": 2.0, "passage_end": 3.0})  # fmt: skip
            fail = c < 0.2 and rep >= 3
            end = 1.4 if fail else 5.0
            pts = np.array([[0.0, 0.0], [end, rng.normal(0.0, 0.005)]])
            gt = _polyline_track(pts, 1.0)
            out.append((trial, _record(trial, gt, gt[-1:, 1:4].copy(),
                                       termination="stopped" if fail else "goal_reached")))  # fmt: skip
    return out


def _room() -> tuple[tuple[Solid, ...], tuple[Feature, ...]]:
    walls = (
        Solid("south", "wall", "box", 4.0, -0.05, 0.0, 8.2, 0.1, 0.0, 2.0),
        Solid("north", "wall", "box", 4.0, 6.05, 0.0, 8.2, 0.1, 0.0, 2.0),
        Solid("west", "wall", "box", -0.05, 3.0, 0.0, 0.1, 6.2, 0.0, 2.0),
        Solid("east", "wall", "box", 8.05, 3.0, 0.0, 0.1, 6.2, 0.0, 2.0),
        Solid("pillar", "feature", "box", 4.0, 3.0, 0.0, 0.5, 0.5, 0.0, 2.0),
    )
    features = (
        Feature("C1", "corner_inner", 0.0, 0.0),
        Feature("C2", "corner_inner", 8.0, 0.0),
        Feature("C3", "corner_inner", 8.0, 6.0),
        Feature("C4", "corner_inner", 0.0, 6.0),
        Feature("P1", "pillar", 4.0, 3.0),
    )
    return walls, features


def mapping_pairs(seed: int) -> list[tuple[Trial, TrialRecord]]:
    rng = np.random.default_rng(seed + 5)
    walls, features = _room()
    res = 0.05
    out = []
    for rep in range(3):
        trial = _trial("mapping", "room/none", rep, seed, length_unit=1.5, objects=walls,
                       features=features, area=(0.0, 0.0, 8.0, 6.0),
                       command_poses=((1.0, 1.0, 0.0),))  # fmt: skip
        grid = np.zeros((130, 170), dtype=np.int8)
        drift = rng.normal(0.0, 0.02, 2)

        def mark(
            x: np.ndarray, y: np.ndarray, grid: np.ndarray = grid, drift: np.ndarray = drift
        ) -> None:
            c = np.floor((x + 0.25 + drift[0]) / res).astype(int)
            r = np.floor((y + 0.25 + drift[1]) / res).astype(int)
            ok = (r >= 0) & (r < grid.shape[0]) & (c >= 0) & (c < grid.shape[1])
            grid[r[ok], c[ok]] = 100

        s = np.arange(0.0, 8.0, 0.02)
        mark(s, np.zeros_like(s) - 0.01)
        mark(s, np.full_like(s, 6.01))
        u = np.arange(0.0, 6.0, 0.02)
        mark(np.zeros_like(u) - 0.01, u)
        mark(np.full_like(u, 8.01), u)
        p = np.arange(-0.25, 0.25, 0.02)
        for a, b in ((p, np.full_like(p, -0.26)), (p, np.full_like(p, 0.26)),
                     (np.full_like(p, -0.26), p), (np.full_like(p, 0.26), p)):  # fmt: skip
            mark(4.0 + a, 3.0 + b)
        loop = np.array([[1, 1], [7, 1], [7, 5], [1, 5], [1, 1]], float)
        gt = _polyline_track(loop, 0.8)
        record = _record(trial, gt, np.full((1, 3), np.nan),
                         occupancy_map=OccupancyGrid(grid, res, (-0.25, -0.25, 0.0)))  # fmt: skip
        out.append((trial, record))
    return out


def all_pairs(seed: int = 0, pose_shift: float = 0.0) -> list[tuple[Trial, TrialRecord]]:
    return [
        *pose_pairs(seed, pose_shift),
        *detection_pairs(seed),
        *avoidance_pairs(seed),
        *path_pairs(seed),
        *passage_pairs(seed),
        *mapping_pairs(seed),
    ]


def evaluate_all(pairs: list[tuple[Trial, TrialRecord]]) -> list[Any]:
    """Every clause result of the pairs, from the clause modules (as the runner does)."""
    from isoplan.spec.metrics import avoidance, detection, mapping, passage, path, pose

    modules = {"pose": pose, "obstacle_detection": detection, "obstacle_avoidance": avoidance,
               "path_deviation": path, "narrow_passage": passage, "mapping": mapping}  # fmt: skip
    groups: dict[tuple[str, str], list[tuple[Trial, TrialRecord]]] = {}
    for t, r in pairs:
        groups.setdefault((t.clause, t.configuration_key), []).append((t, r))
    out = []
    for (clause, key), group in groups.items():
        out += modules[clause].evaluate(key, group)
    out += passage.evaluate_clause([p for p in pairs if p[0].clause == "narrow_passage"])
    return out


def synthetic_run(
    store_path: Path,
    *,
    seed: int = 0,
    pose_shift: float = 0.0,
    firmware: str = "2.4.1",
    excluded: bool = True,
) -> str:
    """Store a synthetic run of every clause; return its run id.

    With ``excluded``, two trials end as excluded outcomes (an infrastructure error with its
    reason, and a clause-4 violation) and carry no record.
    """
    pairs = all_pairs(seed, pose_shift)
    trials = [t for t, _ in pairs]
    plan = json.loads(json.dumps(PLAN))
    plan["robot"]["firmware"] = firmware
    text = json.dumps(plan, sort_keys=True)
    bad = {
        trials[3].trial_id: (Outcome.INFRASTRUCTURE_ERROR, "ground truth gap of 0.8 s"),
        trials[25].trial_id: (Outcome.INVALID_CONDITIONS, "temperature 34 degC above 30 degC"),
    }
    if not excluded:
        bad = {}
    eligible = []
    with Store(store_path) as store:
        run_id = store.create_run(
            trials=trials, plan_text=text, plan_json=text, plan_hash=hashlib.sha256(text.encode()).hexdigest(),
            backend="synthetic", backend_version="1", name=plan["name"], robot="Courier X",
            firmware=firmware, site="test hall",
            findings=[{"rule": "4.2-illumination", "clause": "4.2", "level": "warning",
                       "message": "illumination 1200 lx above 1000 lx"}],
            options={"defaults_used": ["tests.pose.trials",
                                       "tests.obstacle_detection.speed_drop_ratio"]},
        )  # fmt: skip
        for trial, record in pairs:
            outcome, reason = bad.get(trial.trial_id, (Outcome.COMPLETED, ""))
            if (
                outcome == Outcome.COMPLETED
                and record.termination == "stopped"
                and trial.clause == "narrow_passage"
            ):
                outcome, reason = Outcome.FAILED_BY_ROBOT, "stopped before the passage"
            t0 = now()
            store.store_trial(run_id, TrialResult(
                trial=trial, outcome=outcome, reason=reason, started=t0, ended=now(),
                record=None if outcome in (Outcome.INFRASTRUCTURE_ERROR, Outcome.INVALID_CONDITIONS) else record,
                attempts=[Attempt(1, outcome, reason, t0, now())]))  # fmt: skip
            if outcome in (Outcome.COMPLETED, Outcome.FAILED_BY_ROBOT):
                eligible.append((trial, record))
        store.store_metrics(run_id, evaluate_all(eligible))
        store.finish_run(run_id, "completed")
    return run_id


def test_synthetic_run_stores_every_clause(tmp_path: Path) -> None:
    run_id = synthetic_run(tmp_path / "s.db")
    with Store(tmp_path / "s.db", readonly=True) as store:
        clauses = {m.clause for m in store.metrics(run_id)}
        counts = store.counts(run_id)
    assert clauses == {"pose", "obstacle_detection", "obstacle_avoidance", "path_deviation",
                       "narrow_passage", "mapping"}  # fmt: skip
    assert counts["infrastructure_error"] == 1 and counts["invalid_conditions"] == 1


def test_synthetic_pose_shift_moves_a_p(tmp_path: Path) -> None:
    from isoplan.spec.metrics import pose

    base = pose.evaluate("straight/none", pose_pairs(0, 0.0)[:10])
    moved = pose.evaluate("straight/none", pose_pairs(0, 0.01)[:10])
    a_p = {m.name: m.value for m in base}["A_p"]
    a_p_moved = {m.name: m.value for m in moved}["A_p"]
    assert math.isclose(a_p_moved - a_p, 0.01, abs_tol=0.004)
