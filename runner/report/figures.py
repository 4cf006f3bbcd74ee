"""Plot data of the report, computed from trials and records before anything is drawn.

Each builder returns :class:`~isoplan.runner.report.data.Figure` objects whose ``data`` is
plain JSON (it goes into report.json, so another lab can redraw the plots). Lengths in m,
angles in deg. Kinds, by clause of ISO 18646-2:

- ``pose_cluster`` (5): attained poses around each measured command pose;
- ``path_deviation`` (8): commanded vs attained paths, signed deviation along the path;
- ``trajectories`` (6, 7): trajectories among the obstacles, with the reaction points;
- ``passage_success`` (9): success rate per passage width;
- ``map_overlay`` (10): the exported map over the true facility, with feature errors.

Trajectories are thinned to :data:`MAX_POINTS` samples each for drawing only; no metric
is computed here.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
from isoplan.runner.report.data import Figure, MetricRow
from isoplan.spec.trial import Solid, Trial, TrialRecord

MAX_POINTS = 300
"""Samples kept per trajectory in the plot data."""
PROFILE_POINTS = 2000
"""Samples per trajectory used to draw the deviation band."""
MAX_MAP_CELLS = 6000
"""Occupied cells kept per map in the plot data."""

Pair = tuple[Trial, TrialRecord]


def build_figures(clause: str, pairs: Sequence[Pair], metrics: Sequence[MetricRow]) -> list[Figure]:
    """The figures of one clause from its eligible (trial, record) pairs."""
    builder = _BUILDERS.get(clause)
    return builder(pairs, metrics) if builder and pairs else []


def _by_configuration(pairs: Iterable[Pair]) -> dict[str, list[Pair]]:
    groups: dict[str, list[Pair]] = defaultdict(list)
    for trial, record in pairs:
        groups[trial.configuration_key].append((trial, record))
    return dict(groups)


def _thin(xy: np.ndarray, limit: int = MAX_POINTS) -> list[list[float]]:
    if len(xy) > limit:
        xy = xy[np.linspace(0, len(xy) - 1, limit).round().astype(int)]
    return np.round(np.asarray(xy, float), 5).tolist()


def _path(trial: Trial) -> list[list[float]]:
    """The commanded polyline: start, then every command pose (x, y)."""
    return [[trial.start[0], trial.start[1]], *([p[0], p[1]] for p in trial.command_poses)]


def _solid(s: Solid) -> dict[str, Any]:
    return {
        "id": s.id,
        "role": s.role,
        "kind": s.kind,
        "x": s.x,
        "y": s.y,
        "theta_deg": s.theta_deg,
        "length": s.length,
        "width": s.width,
        "z_min": s.z_min,
        "z_max": s.z_max,
    }


def _metric(metrics: Sequence[MetricRow], configuration: str, name: str) -> float | None:
    return next(
        (m.value for m in metrics if m.configuration == configuration and m.name == name), None
    )


# -- clause 5 ---------------------------------------------------------------------------------


def pose_clusters(pairs: Sequence[Pair], metrics: Sequence[MetricRow]) -> list[Figure]:
    """ISO 18646-2 5: per configuration, the attained poses at each measured command pose."""
    from isoplan.spec.metrics.pose import pose_characteristics, pose_labels

    figures = []
    for key, group in _by_configuration(pairs).items():
        trial = group[0][0]
        labels = pose_labels(trial)
        poses = []
        for i, command in enumerate(trial.command_poses):
            if not trial.measured[i]:
                continue
            attained = np.array([rec.attained[i] for _, rec in group if len(rec.attained) > i])
            attained = attained[np.isfinite(attained).all(axis=1)] if attained.size else attained
            if len(attained) == 0:
                continue
            entry: dict[str, Any] = {
                "index": i,
                "label": labels[i],
                "command": list(command),
                "attained": np.round(attained, 6).tolist(),
            }
            if len(attained) >= 2:
                result = pose_characteristics(command, attained)
                entry.update(
                    barycentre=[float(v) for v in result.barycentre[:2]],
                    A_p=float(result.A_p),
                    R_p=float(result.R_p),
                    A_o=float(result.A_o),
                    R_o=float(result.R_o),
                )
            poses.append(entry)
        if poses:
            figures.append(Figure("pose_cluster", f"Attained poses, {key}", key, {"poses": poses}))
    return figures


# -- clause 8 ---------------------------------------------------------------------------------


def project(polyline: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arc length along ``polyline`` of each point's closest point, and the signed offset.

    The offset is positive to the left of the direction of travel. A drawing aid for the
    deviation band; the clause-8 metrics themselves come from the store.
    """
    from isoplan.spec.metrics.geometry import closest_on_segments, polyline_arclength

    a, b = polyline[:-1], polyline[1:]
    near = closest_on_segments(points, a, b)
    d = (b - a)[near.segment]
    rel = points - a[near.segment]
    cross = d[:, 0] * rel[:, 1] - d[:, 1] * rel[:, 0]
    seg_len = np.hypot(d[:, 0], d[:, 1])
    s = polyline_arclength(polyline)[near.segment] + near.u * seg_len
    return s, np.sign(cross) * near.distance


def path_deviations(pairs: Sequence[Pair], metrics: Sequence[MetricRow]) -> list[Figure]:
    """ISO 18646-2 8: commanded vs attained paths and the band of deviation along the path."""
    figures = []
    for key, group in _by_configuration(pairs).items():
        trial = group[0][0]
        polyline = np.array(_path(trial), float)
        total = float(np.hypot(*np.diff(polyline, axis=0).T).sum())
        spacing = float(trial.evaluation.get("station_spacing", 0.1 * trial.length_unit))
        stations = np.arange(0.0, total + 1e-9, spacing)
        profiles = []
        for _, record in group:
            xy = np.asarray(_thin(record.ground_truth[:, 1:3], PROFILE_POINTS))
            s, off = project(polyline, xy)
            order = np.argsort(s, kind="stable")
            profiles.append(np.interp(stations, s[order], off[order]))
        band = np.array(profiles)
        figures.append(
            Figure(
                "path_deviation",
                f"Commanded and attained paths, {key}",
                key,
                {
                    "path": polyline.tolist(),
                    "trajectories": [_thin(r.ground_truth[:, 1:3]) for _, r in group],
                    "stations": np.round(stations, 6).tolist(),
                    "deviation_min": np.round(band.min(axis=0), 6).tolist(),
                    "deviation_max": np.round(band.max(axis=0), 6).tolist(),
                    "deviation_mean": np.round(band.mean(axis=0), 6).tolist(),
                    "corners": [
                        float(x) for x in np.cumsum(np.hypot(*np.diff(polyline, axis=0).T))[:-1]
                    ],
                },
            )
        )
    return figures


# -- clauses 6 and 7 --------------------------------------------------------------------------


def reaction_index(trial: Trial, record: TrialRecord) -> int | None:
    """Index of the ground-truth sample where the robot's reaction begins, or None.

    Clause 6: the reaction of the clause-6 result (``trial_detection``), only when the
    detection counts. Clause 7: the same reaction rule (speed drop or lateral offset, from
    ``Trial.evaluation`` with the clause-6 defaults), marking where the avoidance starts.
    """
    from isoplan.spec.metrics import detection
    from isoplan.spec.metrics.trajectory import along_and_lateral, ground_truth

    gt = ground_truth(record)
    if trial.clause == "obstacle_detection":
        t = detection.trial_detection(trial, record).reaction_time
        return None if np.isnan(t) else int(np.searchsorted(gt[:, 0], t))
    ev = trial.evaluation
    _, lateral = along_and_lateral(trial, gt)
    return detection.reaction_index(
        gt,
        lateral,
        float(ev.get("speed_drop_ratio", 0.9)),
        float(ev.get("lateral_offset", 0.1 * trial.length_unit)),
    )


def trajectories(pairs: Sequence[Pair], metrics: Sequence[MetricRow]) -> list[Figure]:
    """ISO 18646-2 6 and 7: trajectories among the obstacles, reaction and contact points."""
    from isoplan.spec.metrics.trajectory import ground_truth

    figures = []
    for key, group in _by_configuration(pairs).items():
        trial = group[0][0]
        reactions, contacts, paths, finals = [], [], [], []
        for t, record in group:
            gt = ground_truth(record)
            paths.append(_thin(gt[:, 1:3]))
            finals.append([float(v) for v in gt[-1, 1:4]])
            idx = reaction_index(t, record)
            if idx is not None:
                reactions.append([float(gt[idx, 1]), float(gt[idx, 2])])
            for event in record.contacts():
                j = min(int(np.searchsorted(gt[:, 0], event.t)), len(gt) - 1)
                contacts.append([float(gt[j, 1]), float(gt[j, 2])])
        figures.append(
            Figure(
                "trajectories",
                f"Trajectories, {key}",
                key,
                {
                    "path": _path(trial),
                    "footprint": list(trial.footprint),
                    "objects": [_solid(s) for s in trial.objects],
                    "area": list(trial.area) if trial.area else None,
                    "trajectories": paths,
                    "reactions": reactions,
                    "contacts": contacts,
                    "final_poses": finals,
                },
            )
        )
    return figures


# -- clause 9 ---------------------------------------------------------------------------------


SUCCESS_METRIC = "success_rate"


def passage_success(pairs: Sequence[Pair], metrics: Sequence[MetricRow]) -> list[Figure]:
    """ISO 18646-2 9: success rate per passage width (with its CI), widest first."""
    rows = []
    for key, group in _by_configuration(pairs).items():
        trial = group[0][0]
        m = next((x for x in metrics if x.configuration == key and x.name == SUCCESS_METRIC), None)
        if m is None or m.value is None:
            continue
        rows.append(
            {
                "configuration": key,
                "width": float(trial.evaluation.get("width", float("nan"))),
                "clearance": float(trial.evaluation.get("clearance", float("nan"))),
                "load": trial.load,
                "success": m.value,
                "ci_low": m.ci_low,
                "ci_high": m.ci_high,
                "n": m.n,
            }
        )
    if not rows:
        return []
    rows.sort(key=lambda r: (r["load"], -r["width"]))
    robot_width = float(pairs[0][0].footprint[1])
    return [
        Figure(
            "passage_success",
            "Success rate per passage width",
            "",
            {"robot_width": robot_width, "widths": rows},
        )
    ]


# -- clause 10 --------------------------------------------------------------------------------


def map_overlays(pairs: Sequence[Pair], metrics: Sequence[MetricRow]) -> list[Figure]:
    """ISO 18646-2 10: each exported map over the true facility, mapped vs surveyed features."""
    from isoplan.spec.metrics import mapping

    figures = []
    for trial, record in pairs:
        grid = record.occupancy_map
        if grid is None:
            continue
        ev = trial.evaluation
        registration = (
            float(ev.get("map_x", 0.0)),
            float(ev.get("map_y", 0.0)),
            float(ev.get("map_theta_deg", 0.0)),
        )
        threshold = float(ev.get("occupied_threshold", mapping.OCCUPIED_THRESHOLD))
        cells = mapping.occupied_points(grid, registration, threshold)
        found = mapping.extract_features(
            grid,
            trial.features,
            list(trial.objects),
            registration=registration,
            search_radius=float(ev.get("feature_search_radius", 0.5 * trial.length_unit)),
            threshold=threshold,
        )
        if len(cells) > MAX_MAP_CELLS:
            cells = cells[np.linspace(0, len(cells) - 1, MAX_MAP_CELLS).round().astype(int)]
        features = [
            {
                "id": f.id,
                "kind": f.kind,
                "x": f.x,
                "y": f.y,
                "mapped": [float(v) for v in found[f.id]] if f.id in found else None,
            }
            for f in trial.features
        ]
        figures.append(
            Figure(
                "map_overlay",
                f"Map over the facility, {trial.configuration_key} #{trial.repetition}",
                trial.configuration_key,
                {
                    "trial_id": trial.trial_id,
                    "resolution": grid.resolution,
                    "registration": list(registration),
                    "cells": np.round(cells, 4).tolist(),
                    "objects": [_solid(s) for s in trial.objects],
                    "area": list(trial.area) if trial.area else None,
                    "features": features,
                },
            )
        )
    return figures


_BUILDERS: dict[str, Callable[[Sequence[Pair], Sequence[MetricRow]], list[Figure]]] = {
    "pose": pose_clusters,
    "obstacle_detection": trajectories,
    "obstacle_avoidance": trajectories,
    "path_deviation": path_deviations,
    "narrow_passage": passage_success,
    "mapping": map_overlays,
}
