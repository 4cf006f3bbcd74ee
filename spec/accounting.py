"""Every result a schedule implies, with its value or the reason it was not computed.

ISO 18646-2 clauses 5-10 fix which results a test configuration yields; a result that the
data cannot define (no eligible trial, no attained pose, one trial where a spread needs two)
is not dropped: :func:`account` lists it as a :class:`~isoplan.spec.metrics.common.Metric`
whose ``value`` is NaN and whose ``warning`` reads ``"not computed: <reason with counts>"``
(or ``"not run: ..."`` for trials the plan itself skips, e.g. clause 9 stepping down).
:func:`status_of` and :func:`reason_of` read that back from a stored or reported row.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Literal

import numpy as np
from isoplan.spec.errors import MetricError
from isoplan.spec.metrics.common import Metric
from isoplan.spec.metrics.names import METRICS
from isoplan.spec.trial import Trial, TrialRecord

NOT_COMPUTED = "not computed"
NOT_RUN = "not run"
Status = Literal["computed", "not computed", "not run"]
STEPPED_OVER = "stop_after_failure"
"""Reason prefix of a clause-9 trial the runner did not run because a wider width failed."""

ELIGIBLE_OUTCOMES = ("completed", "failed_by_robot")
"""The outcomes whose records enter the results (``isoplan.runner.outcomes.ELIGIBLE``)."""

Key = tuple[str, str, str]
Outcomes = Mapping[str, tuple[str | None, str]]
"""trial id -> (outcome, reason); outcome None while the trial is pending."""


def missing(clause: str, configuration: str, name: str, reason: str, n: int,
            status: Status = NOT_COMPUTED) -> Metric:  # fmt: skip
    """The row of a result that was not computed: value NaN, ``warning`` = status: reason."""
    return Metric(clause=clause, configuration=configuration, name=name, value=math.nan,
                  unit=METRICS.get(clause, {}).get(name, "1"), n=n, ci_low=None, ci_high=None,
                  version="", warning=f"{status}: {reason}")  # fmt: skip


def status_of(metric: Any) -> Status:
    """``computed``, ``not computed`` or ``not run`` of a Metric, MetricRow or JSON row."""
    value = metric.get("value") if isinstance(metric, Mapping) else metric.value
    if value is not None and math.isfinite(float(value)):
        return "computed"
    warning = (metric.get("warning") if isinstance(metric, Mapping) else metric.warning) or ""
    return NOT_RUN if warning.startswith(NOT_RUN + ":") else NOT_COMPUTED


def reason_of(metric: Any) -> str | None:
    """Why a result was not computed (None when it was)."""
    if status_of(metric) == "computed":
        return None
    warning = (metric.get("warning") if isinstance(metric, Mapping) else metric.warning) or ""
    _, sep, text = warning.partition(": ")
    return text if sep else "no reason recorded"


# -- what the schedule implies ---------------------------------------------------------------


def _configurations(trials: Iterable[Trial]) -> dict[str, dict[str, list[Trial]]]:
    groups: dict[str, dict[str, list[Trial]]] = {}
    for t in trials:
        groups.setdefault(t.clause, {}).setdefault(t.configuration_key, []).append(t)
    return groups


def _names(trial: Trial) -> list[tuple[str, str]]:
    """(configuration, name) of the results one configuration's trials imply."""
    key, names = trial.configuration_key, list(METRICS[trial.clause])
    if trial.clause == "pose":
        from isoplan.spec.metrics.pose import pose_labels

        labels = pose_labels(trial)
        return [(f"{key}@{labels[i]}", n) for i in range(len(labels)) if trial.measured[i]
                for n in names]  # fmt: skip
    if trial.clause == "narrow_passage":
        names.remove("narrowest_width_passed")
    if trial.clause == "path_deviation" and not _has_corner(trial):
        names = [n for n in names if not n.startswith("corner_")]
    if trial.clause == "mapping":
        if len(trial.features) < 2:
            names = [n for n in names if not n.startswith(("pair_", "alignment_"))]
        if not trial.features:
            names.remove("features_found")
        if not trial.objects:
            names = [n for n in names if not n.startswith("cell_distance") and n != "coverage"]
    return [(key, n) for n in names]


def _has_corner(trial: Trial) -> bool:
    from isoplan.spec.metrics.path import clean_polyline

    path = np.array([trial.start[:2], *[p[:2] for p in trial.command_poses]], dtype=float)
    try:
        return clean_polyline(path).shape[0] > 2
    except MetricError:
        return False


def _passage_group(trials: Sequence[Trial]) -> str:
    loads = sorted({t.load for t in trials})
    return "all" if len(loads) == 1 else "load={}"


def scheduled_results(trials: Sequence[Trial]) -> list[Key]:
    """(clause, configuration, name) of every result the schedule implies, in schedule order.

    Per configuration the names of :data:`~isoplan.spec.metrics.names.METRICS` that apply
    to it (clause 5: per measured pose; clause 8: corner results only on a path with a
    corner; clause 10: feature and surface results only when the area has them), then the
    clause-9 ``narrowest_width_passed`` per load (``all`` with one load).
    """
    out: list[Key] = []
    for clause, configs in _configurations(trials).items():
        for group in configs.values():
            out += [(clause, c, n) for c, n in _names(group[0])]
        if clause == "narrow_passage":
            clause_trials = [t for g in configs.values() for t in g]
            pattern = _passage_group(clause_trials)
            for load in dict.fromkeys(t.load for t in clause_trials):
                out.append((clause, pattern.format(load), "narrowest_width_passed"))
    return out


# -- why a result is missing -----------------------------------------------------------------


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def _outcome_summary(trials: Sequence[Trial], outcomes: Outcomes) -> str:
    """'10 infrastructure_error (link lost), 2 pending' for the trials not in the results."""
    counts: Counter[str] = Counter()
    reasons: dict[str, str] = {}
    for t in trials:
        outcome, reason = outcomes.get(t.trial_id, (None, ""))
        label = outcome or "pending"
        if label in ELIGIBLE_OUTCOMES:  # eligible, but the backend stored no record
            label += " without a record"
        counts[label] += 1
        if reason and label not in reasons:
            reasons[label] = reason
    return ", ".join(
        f"{k} {label}" + (f" ({reasons[label]})" if label in reasons else "")
        for label, k in counts.most_common()
    )


def attained_gap(trial: Trial, record: TrialRecord, goal: int) -> str:
    """Why the record has no attained pose at goal ``goal`` (clause 5 [default] detector).

    Categorical, so that trials failing the same way share one reason: no ground truth; the
    trial ended early (``aborted_by_robot``, ``time_limit``, ...) before a rest at the goal;
    no rest at all; rests only away from the goal; a rest at the goal before the robot left
    its start (a closed path); rests at the goal that an earlier goal took (goals take the
    standstills in order, :func:`isoplan.spec.standstill.rest_matches`); or a recording
    that ends inside the averaging window.
    """
    from isoplan.spec.standstill import (
        capture_radius,
        interval_centres,
        rest_matches,
        standstill_parameters,
    )

    gt = np.asarray(record.ground_truth, dtype=float)
    if gt.ndim != 2 or gt.shape[0] == 0:
        return "no ground truth was recorded"
    speed, hold, average = standstill_parameters(trial)
    intervals, matched, left_at = rest_matches(gt, trial)
    if matched[goal] >= 0:  # a standstill at the goal, but no sample to average
        return (
            f"no ground-truth sample in the {average:g} s averaging window after the "
            "standstill at the goal (the recording is too sparse there, or ends)"
        )
    radius = capture_radius(trial)
    goal_xy = np.asarray(trial.command_poses[goal][:2], dtype=float)
    near = np.hypot(*(interval_centres(gt, intervals) - goal_xy).T) <= radius
    if not near.any():
        ended = (
            f"the trial ended {record.termination} and "
            if record.termination not in ("goal_reached", "stopped")
            else ""
        )
        rule = f"within {radius:g} m of the goal for {hold:g} s (speed below {speed:g} m/s)"
        if intervals.shape[0]:
            return f"{ended}the robot came to rest only away from the goal, never {rule}"
        return f"{ended}the robot never came to rest, position and heading, {rule}"
    if not (near & (intervals[:, 0] >= left_at)).any():
        return "the robot rested at the goal only before it left its start"
    return (
        "the robot's rests at the goal were taken by earlier goals (goals take the "
        "standstills in order, each after the one the goal before it took)"
    )


Memo = dict[tuple[str, Any], Any]
"""Per-trial diagnoses computed once per :func:`account` call (trial id, what) -> value."""


def _memo(memo: Memo, key: tuple[str, Any], compute: Any) -> Any:
    if key not in memo:
        memo[key] = compute()
    return memo[key]


def _pose_reason(name: str, group: Sequence[tuple[Trial, TrialRecord]], goal: int, memo: Memo) -> str:  # fmt: skip
    e = len(group)
    why: Counter[str] = Counter()
    have = 0
    for trial, rec in group:
        att = np.asarray(rec.attained, dtype=float).reshape(-1, 3)
        if att.shape[0] > goal and np.isfinite(att[goal]).all():
            have += 1
        else:
            why[_memo(memo, (trial.trial_id, goal), lambda: attained_gap(trial, rec, goal))] += 1  # noqa: B023
    causes = "; ".join(f"{k} of {e}: {text}" if len(why) > 1 else text
                       for text, k in why.most_common())  # fmt: skip
    if have == 0:
        return f"{e} of {e} trials have no attained pose: {causes}"
    if name in ("R_p", "R_o") and have < 2:
        return f"repeatability needs at least 2 attained poses; {have} of {e} trials has one" + (
            f" ({e - have} have none: {causes})" if why else ""
        )
    return f"the {have} attained pose(s) of {e} trials do not define {name}"


_CAUSES: dict[str, str] = {
    "detection_distance": "the robot did not react to the object (no speed drop or swerve "
    "before contact)",
    "stopping_clearance": "the robot did not come to rest in front of the object",
    "clearance": "no ground truth, or no obstacle within the robot's height band",
    "path_length_ratio": "no ground truth",
    "travel_time": "the robot did not arrive within the goal tolerance",
    "final_position_error": "no final pose (no ground truth)",
    "final_orientation_error": "no final pose (no ground truth)",
    "lateral_clearance": "no sample inside the passage",
    "traversal_time": "the robot did not pass through the passage",
}


def _per_trial(clause: str, trial: Trial, record: TrialRecord) -> dict[str, float]:
    """Per-trial values of a clause (NaN where undefined), named as the results' stems."""
    if clause == "obstacle_detection":
        from isoplan.spec.metrics.detection import trial_detection

        d = trial_detection(trial, record)
        return {"detection_distance": d.detection_distance,
                "stopping_clearance": d.stopping_clearance}  # fmt: skip
    if clause == "obstacle_avoidance":
        from isoplan.spec.metrics.avoidance import trial_values

        return trial_values(trial, record)
    if clause == "narrow_passage":
        from isoplan.spec.metrics.passage import lateral_clearance, traversal_time

        return {"lateral_clearance": lateral_clearance(trial, record),
                "traversal_time": traversal_time(trial, record)}  # fmt: skip
    if clause == "mapping":
        from isoplan.spec.metrics.mapping import trial_values as map_values

        return map_values(trial, record)
    return {}


def _stem(name: str) -> str:
    for suffix in ("_mean", "_min", "_max", "_std", "_rms", "_p95"):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return name


def _value_reason(clause: str, name: str, group: Sequence[tuple[Trial, TrialRecord]], memo: Memo) -> str:  # fmt: skip
    e = len(group)
    if clause == "path_deviation":
        observed = sum(np.asarray(r.ground_truth).reshape(-1, 4).shape[0] > 0 for _, r in group)
        if observed == 0:
            return f"{e} of {e} trials have no ground truth"
        if name in ("AT_p", "RT_p"):
            return (
                f"needs at least 2 trajectories crossing every station of the path within "
                f"the corner zone; {observed} of {e} trials have ground truth"
            )
        if name.startswith("straight_"):
            return "every sample lies within a corner zone"
        return f"the ground truth of {observed} of {e} trials does not define it"
    if clause == "narrow_passage" and name == "narrowest_width_passed":
        return "no width was passed in every one of its trials"
    stem = _stem(name)
    values = [_memo(memo, (t.trial_id, "values"), lambda: _per_trial(clause, t, r)).get(stem, math.nan)  # noqa: B023
              for t, r in group]  # fmt: skip
    finite = sum(math.isfinite(v) for v in values)
    if finite == 0:
        cause = _CAUSES.get(stem, f"the record does not define {stem}")
        return f"{e} of {e} trials have no {stem.replace('_', ' ')}: {cause}"
    if name.endswith("_std") and finite < 2:
        return f"a standard deviation needs at least 2 values; {finite} of {e} trials has one"
    return f"{finite} of {e} trials have a {stem.replace('_', ' ')}, which does not define it"


def _reason(key: Key, trials: Sequence[Trial], outcomes: Outcomes,
            pairs: Sequence[tuple[Trial, TrialRecord]], memo: Memo) -> tuple[str, Status]:  # fmt: skip
    clause, configuration, name = key
    n = len(trials)
    if not pairs:
        stepped = [t for t in trials if outcomes.get(t.trial_id, ("", ""))[1].startswith(STEPPED_OVER)]  # fmt: skip
        if stepped and len(stepped) == n:
            return outcomes[stepped[0].trial_id][1], NOT_RUN
        return f"0 of {n} trials entered the results: {_outcome_summary(trials, outcomes)}", NOT_COMPUTED  # fmt: skip
    entered = {p[0].trial_id for p in pairs}
    excluded = [t for t in trials if t.trial_id not in entered]
    if clause == "pose":
        from isoplan.spec.metrics.pose import pose_labels

        label = configuration.rsplit("@", 1)[1]
        text = _pose_reason(name, pairs, pose_labels(trials[0]).index(label), memo)
    else:
        text = _value_reason(clause, name, pairs, memo)
    if excluded:
        text += f"; {len(excluded)} of {n} excluded: {_outcome_summary(excluded, outcomes)}"
    return text, NOT_COMPUTED


def _trials_of(key: Key, groups: Mapping[tuple[str, str], list[Trial]]) -> list[Trial]:
    """The trials behind one result; ``groups``: (clause, configuration key) -> trials."""
    clause, configuration, _ = key
    if clause == "narrow_passage" and key[2] == "narrowest_width_passed":
        group = [t for (c, _), ts in groups.items() if c == clause for t in ts]
        if configuration.startswith("load="):
            group = [t for t in group if t.load == configuration[len("load=") :]]
        return group
    return list(groups.get((clause, configuration.split("@", 1)[0]), ()))


def account(
    trials: Sequence[Trial],
    outcomes: Outcomes,
    computed: Sequence[Metric],
    pairs: Sequence[tuple[Trial, TrialRecord]],
) -> list[Metric]:
    """``computed`` plus a not-computed row for each scheduled result missing from it.

    Rows follow the schedule's order (:func:`scheduled_results`); computed results the
    schedule does not list keep their place after their clause's rows. ``n`` of a missing
    row = the eligible trials behind it; the reason names the counts and the causes.
    """
    computed = [_per_load(m, trials, pairs) for m in computed]
    by_key = {(m.clause, m.configuration, m.name): m for m in computed}
    eligible: dict[str, list[tuple[Trial, TrialRecord]]] = defaultdict(list)
    for trial, record in pairs:
        eligible[trial.trial_id].append((trial, record))
    groups: dict[tuple[str, str], list[Trial]] = defaultdict(list)
    for t in trials:
        groups[(t.clause, t.configuration_key)].append(t)
    memo: Memo = {}
    out: list[Metric] = []
    seen: set[Key] = set()
    expected = scheduled_results(trials)
    for key in expected:
        seen.add(key)
        if key in by_key:
            out.append(by_key[key])
            continue
        group = _trials_of(key, groups)
        group_pairs = [p for t in group for p in eligible.get(t.trial_id, ())]
        reason, status = _reason(key, group, outcomes, group_pairs, memo)
        out.append(missing(*key, reason, len(group_pairs), status))
    extra = [m for m in computed if (m.clause, m.configuration, m.name) not in seen]
    for m in extra:  # place after the last row of its clause
        last = max((i for i, r in enumerate(out) if r.clause == m.clause), default=len(out) - 1)
        out.insert(last + 1, m)
    return out


def _per_load(metric: Metric, trials: Sequence[Trial], pairs: Sequence[tuple[Trial, TrialRecord]]) -> Metric:  # fmt: skip
    """Clause 9 names ``narrowest_width_passed`` ``all`` when one load has eligible trials;
    with several loads scheduled it is that load's row (``load=<load>``)."""
    if metric.name != "narrowest_width_passed" or metric.configuration != "all":
        return metric
    loads = {t.load for t in trials if t.clause == metric.clause}
    eligible = {t.load for t, _ in pairs if t.clause == metric.clause}
    if len(loads) > 1 and len(eligible) == 1:
        from dataclasses import replace

        return replace(metric, configuration=f"load={eligible.pop()}")
    return metric


def unaccounted(metrics: Sequence[Any]) -> list[Any]:
    """The rows of ``metrics`` that are ``not computed`` (not the plan's own ``not run``)."""
    return [m for m in metrics if status_of(m) == NOT_COMPUTED]
