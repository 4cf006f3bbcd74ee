"""The compiler: Plan -> Schedule of Trials (docs/architecture.md, "Contracts").

Passes, in order:

1. resolve per clause: L_U (4.5), commanded speed, loads and trials, recording every value
   that fell back to a [default] (``defaults_used``);
2. expand each clause section into configurations (sweeps: cross product of the axes, or
   the explicit ``configurations``, minus ``exclude``), via the clause modules;
3. repeat each configuration ``trials`` times; ``trial_id`` = 16 hex digits of sha256 of
   the clause, the resolved configuration (canonical JSON) and the repetition index, so
   it depends neither on key order nor on the clock; ``seed`` = the first 8 bytes of
   sha256(plan seed, trial_id) as an integer < 2**63;
4. order the trials by the plan's order policy, clause by clause in the order of the
   standard:
   - ``grouped``: all repetitions of a configuration in a row, configurations sorted by
     load, then by the clause's stage (clause 9: passage type, widest first), then in
     declaration order (fewest physical set-up changes);
   - ``interleaved``: round-robin across the configurations of a stage (spreads drift);
   - ``random``: shuffled within a stage with a generator seeded by the plan seed.
"""

from __future__ import annotations

import gc
import hashlib
import json
import random
from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from isoplan.spec.clauses import CLAUSES
from isoplan.spec.clauses.base import TestSection, is_project_default, iter_fields
from isoplan.spec.clauses.context import Configuration, Context
from isoplan.spec.errors import Issue, PlanError
from isoplan.spec.geometry import path_length
from isoplan.spec.plan import Plan, plan_from_document
from isoplan.spec.source import Document, undotted

if TYPE_CHECKING:
    from isoplan.spec.trial import Trial

SEED_BITS = 63
MAX_TRIALS = 2_000_000
"""Largest schedule compiled (a plan beyond it is almost certainly a typo in a sweep)."""


@dataclass(frozen=True)
class Schedule:
    """The compiled plan: trials in execution order plus provenance."""

    plan_hash: str
    """sha256 hex of ``plan_json``."""
    plan_json: str
    """The canonical resolved plan (sorted keys): independent of YAML key order."""
    trials: tuple[Trial, ...]
    defaults_used: tuple[str, ...]
    """Dotted plan paths of every field that took a project [default] value."""

    def to_json(self) -> dict[str, Any]:
        """A JSON-compatible dict: plan hash, resolved plan, defaults used, trials."""
        return {
            "plan_hash": self.plan_hash,
            "plan": json.loads(self.plan_json),
            "defaults_used": list(self.defaults_used),
            "trials": [t.to_json() for t in self.trials],
        }

    def by_clause(self) -> dict[str, list[Trial]]:
        out: dict[str, list[Trial]] = {}
        for t in self.trials:
            out.setdefault(t.clause, []).append(t)
        return out


def canonical(value: Any) -> str:
    """Canonical JSON: sorted keys, no whitespace, floats as Python writes them."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


def trial_id(clause: str, configuration_json: str, repetition: int) -> str:
    """Stable id of a trial: sha256 of clause, canonical configuration and repetition."""
    return _finish_id(_id_prefix(clause, configuration_json), repetition)


def _id_prefix(clause: str, configuration_json: str) -> Any:
    return hashlib.sha256(f"{clause}\n{configuration_json}\n".encode())


def _finish_id(prefix: Any, repetition: int) -> str:
    digest = prefix.copy()
    digest.update(str(repetition).encode())
    return digest.hexdigest()[:16]


def trial_seed(plan_seed: int, tid: str) -> int:
    """Per-trial seed derived from the plan seed and the trial id (< 2**63)."""
    return _finish_seed(_seed_prefix(plan_seed), tid)


def _seed_prefix(plan_seed: int) -> Any:
    return hashlib.sha256(f"{plan_seed}:".encode())


def _finish_seed(prefix: Any, tid: str) -> int:
    digest = prefix.copy()
    digest.update(tid.encode())
    return int.from_bytes(digest.digest()[:8], "big") >> (64 - SEED_BITS)


@dataclass(frozen=True)
class _Section:
    name: str
    ctx: Context
    configurations: list[Configuration]
    n: int
    offset: int
    loads: tuple[str, ...]


@dataclass(frozen=True)
class TrialStream:
    """A compiled plan whose trials are generated on demand, in execution order.

    Everything but the trials is known up front (hash, resolved plan, [default]s used,
    ``count``); iterating generates the trials one by one (the same as ``compile_plan``),
    so a plan of the largest allowed size is written to a file or a store in bounded memory.
    """

    plan_hash: str
    plan_json: str
    defaults_used: tuple[str, ...]
    count: int
    """Number of trials."""
    plan: Plan
    _sections: tuple[_Section, ...]

    def __iter__(self) -> Iterator[Trial]:
        for s in self._sections:
            yield from _order(self.plan, s.name, s.ctx, s.configurations, s.n, s.offset, s.loads)  # fmt: skip

    def configuration_trials(self) -> list[Trial]:
        """The first repetition of each configuration: what a schedule's needs of a backend
        (capabilities, pre-flight) are judged on, the same for every repetition."""
        return [
            _TrialFactory(self.plan, s.name, s.ctx, c).make(0, s.offset)
            for s in self._sections
            if s.n
            for c in s.configurations
        ]

    def header(self) -> dict[str, Any]:
        """The JSON of ``Schedule.to_json`` without the trials."""
        return {"plan_hash": self.plan_hash, "plan": json.loads(self.plan_json), "defaults_used": list(self.defaults_used)}  # fmt: skip


def compile_plan(plan: Plan) -> Schedule:
    """Expand a validated plan into its schedule (every trial in memory).

    Raises:
        PlanError: a combination refers to something the section does not define.
    """
    stream = stream_plan(plan)
    collecting = gc.isenabled()
    gc.disable()  # the trials hold no cycles: collections meanwhile would only rescan them
    try:
        trials = tuple(stream)
    finally:
        if collecting:
            gc.enable()
    return Schedule(stream.plan_hash, stream.plan_json, trials, stream.defaults_used)


def stream_document(doc: Document) -> TrialStream:
    """``stream_plan`` of a loaded plan document, every issue located in its sources
    (``file:line:column``, at the field the compiler names)."""
    plan = plan_from_document(doc)
    try:
        return stream_plan(plan)
    except PlanError as exc:
        located = [i if i.file or not i.field else doc.issue(undotted(i.field), i.message) for i in exc.issues]  # fmt: skip
        raise PlanError([replace(n, field=i.field) for n, i in zip(located, exc.issues, strict=True)]) from None  # fmt: skip


def stream_plan(plan: Plan) -> TrialStream:
    """Resolve and check a validated plan; its trials are generated when iterated.

    Raises:
        PlanError: a combination refers to something the section does not define, or
            the plan expands to more than ``MAX_TRIALS`` trials.
    """
    plan_json = plan.canonical_json()
    defaults_used: list[str] = _defaults_used(plan)
    sections: list[_Section] = []
    count = 0
    issues: list[Issue] = []
    for name, section in plan.sections():
        module = CLAUSES[name]
        ctx = _context(plan, name, section)
        loads, loads_default = _loads(plan, section)
        n, trials_default = _trials(plan, section)
        if loads_default:
            defaults_used.append(f"tests.{name}.loads")
        if trials_default:
            defaults_used.append(f"tests.{name}.trials")
        configurations: list[Configuration] = []
        for combo in section.combinations(loads):
            try:
                configurations.append(module.configure(section, ctx, combo))
            except ValueError as exc:
                issues.append(Issue(str(exc), field=f"tests.{name}"))
        if not configurations and not issues:
            issues.append(Issue("no configurations left after exclude", field=f"tests.{name}"))
        if count + n * len(configurations) > MAX_TRIALS:
            raise PlanError(
                Issue(
                    f"the plan expands to more than {MAX_TRIALS:,} trials "
                    f"({len(configurations)} configurations x {n} trials in {name} alone)",
                    field=f"tests.{name}",
                )
            )
        sections.append(_Section(name, ctx, configurations, n, count, loads))
        count += n * len(configurations)
    if issues:
        raise PlanError(issues)
    return TrialStream(
        plan_hash=hashlib.sha256(plan_json.encode()).hexdigest(),
        plan_json=plan_json,
        defaults_used=tuple(sorted(set(defaults_used))),
        count=count,
        plan=plan,
        _sections=tuple(sections),
    )


def _context(plan: Plan, name: str, section: TestSection) -> Context:
    robot = plan.robot
    setting = section.speed if section.speed is not None else plan.defaults.speed
    if setting == "rated":
        speed, label = robot.rated_speed, "rated"
    else:
        speed, label = float(setting), f"{float(setting):g} m/s"
    return Context(
        clause=name,
        lu=plan.length_unit_of(name),
        lu_reason=plan.length_unit_reason(name),
        speed=speed,
        speed_label=label,
        rated_load=robot.rated_load,
        robot_width=robot.width,
        robot_length=robot.length,
        robot_height=robot.height,
    )


def _loads(plan: Plan, section: TestSection) -> tuple[tuple[str, ...], bool]:
    if section.loads is not None:
        return tuple(section.loads), False
    if plan.defaults.loads is not None:
        return tuple(plan.defaults.loads), False
    return tuple(section.default_loads), True


def _trials(plan: Plan, section: TestSection) -> tuple[int, bool]:
    if section.trials is not None:
        return section.trials, False
    if plan.defaults.trials is not None:
        return plan.defaults.trials, False
    return section.default_trials, True


def resolved_trials(plan: Plan, clause: str) -> int:
    """Trials per configuration of a clause after defaults (used by the validator)."""
    return _trials(plan, getattr(plan.tests, clause))[0]


def resolved_loads(plan: Plan, clause: str) -> tuple[str, ...]:
    """Loads of a clause after defaults (used by the validator)."""
    return _loads(plan, getattr(plan.tests, clause))[0]


def resolved_speed(plan: Plan, clause: str) -> float:
    """Commanded speed of a clause in m/s after defaults (used by the validator)."""
    section = getattr(plan.tests, clause)
    return _context(plan, clause, section).speed


def _defaults_used(plan: Plan) -> list[str]:
    out: list[str] = []
    for path, owner, name in iter_fields(plan):
        if name not in owner.model_fields_set and is_project_default(type(owner), name):
            out.append(path)
    return out


def _order(
    plan: Plan,
    clause: str,
    ctx: Context,
    configurations: list[Configuration],
    n: int,
    offset: int,
    loads: tuple[str, ...],
) -> Iterator[Trial]:
    policy = plan.defaults.order
    load_rank = {load: i for i, load in enumerate(loads)}
    indexed = list(enumerate(configurations))
    factories = [_TrialFactory(plan, clause, ctx, c) for c in configurations]
    order = offset
    if policy == "grouped":
        indexed.sort(key=lambda ic: (load_rank.get(ic[1].load, 0), ic[1].stage, ic[0]))
        for i, _ in indexed:
            make = factories[i].make
            for r in range(n):
                yield make(r, order)
                order += 1
        return
    stages: dict[tuple[Any, ...], list[int]] = {}
    for i, c in sorted(indexed, key=lambda ic: (ic[1].stage, ic[0])):
        stages.setdefault(c.stage, []).append(i)
    rng = random.Random(f"{plan.defaults.seed}:{clause}")
    for members in stages.values():
        seq = [(i, r) for r in range(n) for i in members]
        if policy == "random":
            rng.shuffle(seq)
        for i, r in seq:
            yield factories[i].make(r, order)
            order += 1


class _TrialFactory:
    """Builds the trials of one configuration, sharing everything but id, seed and order.

    A template trial is built once; each repetition is a copy of its fields with its own
    ``trial_id``, ``repetition``, ``seed`` and ``order`` (what ``Trial(**fields)`` would
    give, without running the frozen dataclass ``__init__`` 100,000 times).
    """

    def __init__(self, plan: Plan, clause: str, ctx: Context, config: Configuration):
        from isoplan.spec.trial import SharedJSON, Trial

        self.trial_type = Trial
        params_json = canonical(dict(config.params))  # == canonical(params): a JSON round trip
        params = json.loads(params_json)
        # trial_id() and trial_seed() of this configuration without re-hashing the prefixes
        self._id_prefix = _id_prefix(clause, params_json)
        self._seed_prefix = _seed_prefix(plan.defaults.seed)
        c = config
        template = Trial(
            trial_id="",
            clause=clause,  # type: ignore[arg-type]
            configuration_key=c.key,
            configuration=params,
            repetition=0,
            seed=0,
            order=0,
            length_unit=ctx.lu,
            load=c.load,
            load_kg=c.load_kg,
            speed=ctx.speed,
            footprint=(ctx.robot_length, ctx.robot_width),
            start=c.start,
            command_poses=c.command_poses,
            stops=c.stops,
            measured=c.measured,
            pass_through_radius=c.pass_through_radius,
            goal_tolerance=c.goal_tolerance,
            time_limit=c.time_limit,
            objects=c.objects,
            features=c.features,
            area=c.area,
            evaluation=c.evaluation,
            setup_steps=c.setup_steps,
        )
        self._fields = dict(vars(template))
        self._fields["_json_base"] = SharedJSON(template)  # for Trial.to_json, made when asked

    def make(self, repetition: int, order: int) -> Trial:
        tid = _finish_id(self._id_prefix, repetition)
        fields = self._fields.copy()
        fields["trial_id"] = tid
        fields["repetition"] = repetition
        fields["seed"] = _finish_seed(self._seed_prefix, tid)
        fields["order"] = order
        trial = object.__new__(self.trial_type)
        object.__setattr__(trial, "__dict__", fields)
        return trial


def estimated_seconds(trial: Trial) -> float:
    """Rough robot time of a trial: travel at the commanded speed plus 1.5 s per stop."""
    travel = path_length(trial.start, trial.command_poses) / max(trial.speed, 1e-6)
    return travel + 1.5 * sum(trial.stops)


__all__ = [
    "Schedule",
    "TrialStream",
    "canonical",
    "compile_plan",
    "estimated_seconds",
    "resolved_loads",
    "resolved_speed",
    "resolved_trials",
    "stream_document",
    "stream_plan",
    "trial_id",
    "trial_seed",
]
