"""Small hand-built Trials per clause (ISO 18646-2 [default] geometry, L_U = 1 m).

For the backend's tests, the benchmark and ``LiveRobot`` demos when no compiled plan is at
hand; the compiler (spec/) builds the real ones from a plan.
"""

from __future__ import annotations

from isoplan.spec.trial import Feature, Solid, Trial

W, L, H = 0.62, 0.78, 1.1
LU = 1.0


def _trial(clause: str, seed: int, **kw: object) -> Trial:
    base: dict[str, object] = {
        "trial_id": f"{clause}-{seed}",
        "clause": clause,
        "configuration_key": clause,
        "configuration": {},
        "repetition": 0,
        "seed": seed,
        "order": 0,
        "length_unit": LU,
        "load": "none",
        "load_kg": 0.0,
        "speed": 1.0,
        "footprint": (L, W),
        "start": (0.0, 0.0, 0.0),
        "command_poses": ((5.0, 0.0, 0.0),),
        "stops": (True,),
        "measured": (True,),
        "pass_through_radius": 0.1 * LU,
        "goal_tolerance": 0.5 * LU,
        "time_limit": 60.0,
        "evaluation": {"robot_height": H},
    }
    base.update(kw)
    return Trial(**base)  # type: ignore[arg-type]


def pose_trial(seed: int = 1, *, path: str = "straight", load_kg: float = 0.0) -> Trial:
    """Clause 5: straight 5 L_U, or the 5 x 3 L_U rectangle stopping at every corner."""
    if path == "rectangular":
        poses = ((5.0, 0.0, 0.0), (5.0, 3.0, 90.0), (0.0, 3.0, 180.0), (0.0, 0.0, 0.0))
        return _trial(
            "pose",
            seed,
            command_poses=poses,
            stops=(True,) * 4,
            measured=(True,) * 4,
            load_kg=load_kg,
            time_limit=90.0,
        )
    return _trial("pose", seed, load_kg=load_kg)


def path_trial(seed: int = 1) -> Trial:
    """Clause 8: the composite path, passing P1 without stopping."""
    return _trial(
        "path_deviation",
        seed,
        command_poses=((5.0, 0.0, 0.0), (5.0, 5.0, 90.0)),
        stops=(False, True),
        measured=(False, True),
    )


def detection_trial(seed: int = 1, *, obj: str = "O1", lateral: float = 0.0) -> Trial:
    """Clause 6: an ISO 18646-2 [default] test object at 3 L_U on the straight path."""
    d = 3.0 * LU
    objects = {
        "O1": Solid("O1", "obstacle", "cylinder", d + 0.035, lateral, 0.0, 0.07, 0.07, 0.0, 0.4),
        "O2": Solid("O2", "obstacle", "box", d + 0.1, lateral, 0.0, 0.2, 0.6, 0.0, 0.2),
        "O3": Solid("O3", "obstacle", "box", d + 0.1, lateral, 0.0, 0.2 * LU, LU, 0.0, 0.1),
        "O4": Solid(
            "O4", "obstacle", "box", d + 0.01, lateral, 0.0, 0.02, LU, 2 * H / 3, 2 * H / 3 + 0.5
        ),
        "O5": Solid("O5", "obstacle", "box", d + 0.1, lateral, 0.0, 0.2 * LU, LU, 0.0, 0.5, 0.05),
    }
    return _trial(
        "obstacle_detection",
        seed,
        objects=(objects[obj],),
        evaluation={"robot_height": H, "object_distance": d, "lateral_position": lateral},
    )


def avoidance_trial(seed: int = 1, *, layout: str = "single") -> Trial:
    """Clause 7: a 1 x 1 L_U obstacle at 2.5 L_U (centred, offset) or a slalom pair."""
    if layout == "slalom":
        objs = (
            Solid("A1", "obstacle", "box", 2.0, 0.5, 0.0, 0.5, 1.0, 0.0, 1.0),
            Solid("A2", "obstacle", "box", 3.5, -0.5, 0.0, 0.5, 1.0, 0.0, 1.0),
        )
    else:
        y = 0.0 if layout == "single" else 0.5
        objs = (Solid("A1", "obstacle", "box", 2.5, y, 0.0, LU, LU, 0.0, 1.0),)
    return _trial(
        "obstacle_avoidance",
        seed,
        objects=objs,
        area=(-1.0, -2.5, 6.0, 2.5),
        evaluation={"robot_height": H, "free_space": 2 * LU},
    )


def passage_trial(seed: int = 1, *, clearance: float = 0.2) -> Trial:
    """Clause 9: a 1 L_U corridor of width w + c between 2 L_U approach and exit zones."""
    width = W + clearance
    wall = 0.1
    y = width / 2 + wall / 2
    walls = (
        Solid("wall_left", "wall", "box", 2.5, y, 0.0, LU, wall, 0.0, 1.0),
        Solid("wall_right", "wall", "box", 2.5, -y, 0.0, LU, wall, 0.0, 1.0),
    )
    return _trial(
        "narrow_passage",
        seed,
        objects=walls,
        area=(-1.0, -2.0, 6.0, 2.0),
        evaluation={
            "robot_height": H,
            "width": width,
            "clearance": clearance,
            "passage_start": 2.0,
            "passage_end": 3.0,
        },
    )


def mapping_trial(seed: int = 1) -> Trial:
    """Clause 10: an 8 x 6 L_U walled area with two pillars, a loop 1 L_U from the walls."""
    t = 0.1
    walls = (
        Solid("wall_s", "wall", "box", 4.0, -t / 2, 0.0, 8.0 + 2 * t, t, 0.0, 2.0),
        Solid("wall_n", "wall", "box", 4.0, 6.0 + t / 2, 0.0, 8.0 + 2 * t, t, 0.0, 2.0),
        Solid("wall_w", "wall", "box", -t / 2, 3.0, 0.0, t, 6.0, 0.0, 2.0),
        Solid("wall_e", "wall", "box", 8.0 + t / 2, 3.0, 0.0, t, 6.0, 0.0, 2.0),
        Solid("pillar_1", "feature", "box", 3.0, 3.0, 0.0, 0.5, 0.5, 0.0, 2.0),
        Solid("pillar_2", "feature", "box", 5.5, 3.0, 0.0, 0.5, 0.5, 0.0, 2.0),
    )
    feats = (
        Feature("c_sw", "corner_inner", 0.0, 0.0),
        Feature("c_se", "corner_inner", 8.0, 0.0),
        Feature("c_ne", "corner_inner", 8.0, 6.0),
        Feature("c_nw", "corner_inner", 0.0, 6.0),
        Feature("p1", "pillar", 3.0, 3.0),
        Feature("p2", "pillar", 5.5, 3.0),
    )
    loop = ((7.0, 1.0, 0.0), (7.0, 5.0, 90.0), (1.0, 5.0, 180.0), (1.0, 1.0, -90.0))
    return _trial(
        "mapping",
        seed,
        objects=walls,
        features=feats,
        area=(0.0, 0.0, 8.0, 6.0),
        start=(1.0, 1.0, 0.0),
        command_poses=loop,
        stops=(False, False, False, True),
        measured=(False, False, False, False),
        pass_through_radius=0.3,
        time_limit=120.0,
    )
