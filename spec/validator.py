"""The clause-4 validator: test conditions of ISO 18646-2 checked before and after a run.

Every rule of the clause-4 table (iso18646-2.md) is a ``Rule`` with an id, its clause and
its kind: a "shall" that is not met is an ``error``, a "should" outside its range a
``warning``. A deviation the plan declares (``deviations: [{rule, what, reason}]``) turns
the finding of that rule into level ``deviation``, which the report shows with the reason.
``validate_plan`` checks the plan; ``validate_conditions`` checks the conditions a backend
recorded during a trial against the plan's profile (indoor 4.2 or the outdoor ranges of
Annex A) and the readiness of 4.1.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Literal

from isoplan.spec.clauses.base import LengthUnitOverride
from isoplan.spec.compiler import resolved_loads, resolved_speed, resolved_trials
from isoplan.spec.geometry import computed_length_unit
from isoplan.spec.metrics.names import FEW_TRIALS
from isoplan.spec.plan import Plan

Level = Literal["error", "warning", "deviation"]


@dataclass(frozen=True)
class Finding:
    """One result of a clause-4 rule."""

    rule: str
    clause: str
    level: Level
    message: str
    field: str | None = None
    """Dotted plan path the finding is about, when there is one."""

    def __str__(self) -> str:
        where = f" {self.field}:" if self.field else ""
        return f"{self.level} [{self.rule}, clause {self.clause}]{where} {self.message}"


@dataclass(frozen=True)
class Rule:
    """A clause-4 rule: ``kind`` "shall" gives errors, "should" warnings."""

    id: str
    clause: str
    kind: Literal["shall", "should"]
    text: str


RULES: dict[str, Rule] = {
    r.id: r
    for r in (
        Rule(
            "4.1-readiness",
            "4.1",
            "shall",
            "robot completely assembled, fully charged and operational; battery state recorded",
        ),
        Rule("4.1-preparations", "4.1", "shall", "preparations for operation listed"),
        Rule("4.2-declared", "4.2", "shall", "environmental conditions declared"),
        Rule("4.2-temperature", "4.2", "should", "ambient temperature 10 degC to 30 degC"),
        Rule("4.2-humidity", "4.2", "should", "relative humidity 0 % to 80 %"),
        Rule("4.2-illumination", "4.2", "should", "illuminance 100 lx to 1000 lx"),
        Rule(
            "A-outdoor-ranges",
            "A",
            "shall",
            "an outdoor profile states the manufacturer's environmental ranges",
        ),
        Rule("4.3-surface", "4.3", "shall", "travel surface hard, even and horizontal"),
        Rule("4.3-friction", "4.3", "shall", "friction coefficient 0.6 to 1.0"),
        Rule("4.3-friction-method", "4.3", "shall", "friction measured per ISO 7176-13"),
        Rule(
            "4.4-operating-conditions",
            "4.4",
            "shall",
            "normal operating conditions, any other condition declared",
        ),
        Rule("4.4-rated-speed", "4.4", "shall", "tests run at rated speed"),
        Rule("4.4-rated-load", "4.4", "shall", "tests run with rated load"),
        Rule(
            "4.5-length-unit",
            "4.5",
            "shall",
            "L_U = ceil(w / 500 mm) x 500 mm, increased only with a reason",
        ),
        Rule("4.6-landmarks", "4.6", "shall", "external equipment: type and location declared"),
        Rule("5.3-measurement", "5.3", "shall", "measurement system type and accuracy declared"),
        Rule("5.3-trials", "5.3", "should", "30 trials per pose configuration (at least 10)"),
        Rule("5.3-trials-minimum", "5.3", "shall", "at least 10 trials per pose configuration"),
        Rule("8.2-sampling-rate", "8", "shall", "ground truth sampled at the least rate (10 Hz)"),
        Rule("8.3-trials-minimum", "8", "shall", "at least 2 trials per path (repeatability)"),
        Rule("9.2-clearance", "9", "shall", "every passage is wider than the robot"),
        Rule("10.2-features", "10", "shall", "at least 8 reference features in the mapping area"),
        *(
            Rule(
                f"{n}-trials",
                n,
                "should",
                f"at least {FEW_TRIALS} trials per configuration (fewer: non-conforming results)",
            )
            for n in ("6", "7", "8", "9", "10")
        ),
        Rule(
            "plausible-values",
            "4",
            "should",
            "quantities within the plausible ranges "
            "(docs/plan-language.md, 'Plausibility warnings')",
        ),
        Rule("4.5-ignored-keys", "4.5", "should", "every key given is used by its test path"),
        Rule("deviation-unknown-rule", "4", "shall", "a declared deviation names a known rule"),
    )  # fmt: skip
}
"""Every rule, by id."""

INDOOR_RANGES = {
    "temperature": (10.0, 30.0, "degC"),
    "humidity": (0.0, 80.0, "%"),
    "illumination": (100.0, 1000.0, "lx"),
}
"""ISO 18646-2 4.2: the indoor ranges."""

RECORDED_KEYS = {
    "temperature_degC": "temperature",
    "humidity_pct": "humidity",
    "illuminance_lx": "illumination",
}

_Raw = tuple[str, str, str | None]
"""(rule id, message, field) of a check's hit before deviations are applied."""


def validate_plan(plan: Plan) -> list[Finding]:
    """Check a plan against clause 4 (and the clause rules the compiler cannot enforce)."""
    raw: list[_Raw] = []
    for check in _PLAN_CHECKS:
        raw.extend(check(plan))
    return _apply_deviations(plan, raw)


def validate_conditions(plan: Plan, conditions: Mapping[str, float]) -> list[Finding]:
    """Check conditions recorded during a trial (keys ``temperature_degC``, ``humidity_pct``,
    ``illuminance_lx``, ``battery_pct``). A 4.2 quantity with a range that the backend did
    not measure is reported ``not measured`` (a warning: its range cannot be confirmed); the
    plan's declared value never stands in for a reading."""
    raw: list[_Raw] = []
    ranges = _ranges(plan)
    for key, name in RECORDED_KEYS.items():
        value = conditions.get(key)
        if name not in ranges:
            continue
        if value is None:
            lo, hi, unit = ranges[name]
            raw.append((f"4.2-{name}", f"{name} not measured during the trial: the "
                        f"{lo:g}-{hi:g} {unit} range ({_profile(plan)}) is not confirmed", None))  # fmt: skip
            continue
        lo, hi, unit = ranges[name]
        if not lo <= value <= hi:
            raw.append((f"4.2-{name}", f"recorded {name} {value:g} {unit} outside "
                        f"{lo:g}-{hi:g} {unit} ({_profile(plan)})", None))  # fmt: skip
    battery = conditions.get("battery_pct")
    if battery is not None and battery < plan.readiness.battery_min:
        raw.append(("4.1-readiness", f"recorded battery {battery:g} % below "
                    f"{plan.readiness.battery_min:g} % (not fully charged)", None))  # fmt: skip
    return _apply_deviations(plan, raw)


def _profile(plan: Plan) -> str:
    return "Annex A outdoor ranges" if plan.conditions.profile == "outdoor" else "4.2 indoor ranges"


def _ranges(plan: Plan) -> dict[str, tuple[float, float, str]]:
    c = plan.conditions
    if c.profile == "outdoor":
        if c.ranges is None:
            return {}
        r = c.ranges
        return {
            "temperature": (r.temperature.min, r.temperature.max, "degC"),
            "humidity": (r.humidity.min, r.humidity.max, "%"),
            "illumination": (r.illumination.min, r.illumination.max, "lx"),
        }
    return dict(INDOOR_RANGES)


def _apply_deviations(plan: Plan, raw: list[_Raw]) -> list[Finding]:
    declared = {d.rule: d for d in plan.deviations}
    out: list[Finding] = []
    for rule_id, message, field in raw:
        rule = RULES[rule_id]
        level: Level = "error" if rule.kind == "shall" else "warning"
        if rule_id in declared:
            d = declared[rule_id]
            level = "deviation"
            message = f"{message} — declared deviation: {d.what} ({d.reason})"
        out.append(Finding(rule_id, rule.clause, level, message, field))
    return out


# --- plan checks ------------------------------------------------------------------------


def _readiness(plan: Plan) -> Iterator[_Raw]:
    r = plan.readiness
    for name in ("assembled", "fully_charged", "operational"):
        value = getattr(r, name)
        if value is None:
            yield ("4.1-readiness", f"readiness.{name} not declared (set it to true once "
                   "checked)", f"readiness.{name}")  # fmt: skip
        elif not value:
            yield ("4.1-readiness", f"the robot is not {name.replace('_', ' ')}",
                   f"readiness.{name}")  # fmt: skip


def _preparations(plan: Plan) -> Iterator[_Raw]:
    if not plan.preparations:
        yield ("4.1-preparations", "no preparations listed (the manufacturer's preparations "
               "for operation go in the report)", "preparations")  # fmt: skip


def _environment(plan: Plan) -> Iterator[_Raw]:
    c = plan.conditions
    for name in ("temperature", "humidity", "illumination"):
        if getattr(c, name) is None:
            yield ("4.2-declared", f"conditions.{name} not declared", f"conditions.{name}")
    if c.profile == "outdoor" and c.ranges is None:
        yield ("A-outdoor-ranges", "profile outdoor needs conditions.ranges (the "
               "manufacturer's declared temperature, humidity and illumination ranges)",
               "conditions.ranges")  # fmt: skip
    ranges = _ranges(plan)
    for name, (lo, hi, unit) in ranges.items():
        value = getattr(c, name)
        if value is not None and not lo <= value <= hi:
            yield (f"4.2-{name}", f"{name} {value:g} {unit} outside {lo:g}-{hi:g} {unit} "
                   f"({_profile(plan)})", f"conditions.{name}")  # fmt: skip


def _surface(plan: Plan) -> Iterator[_Raw]:
    s = plan.facility.surface
    if s is None:
        yield ("4.3-surface", "facility.surface not declared (material, friction "
               "coefficient, method)", "facility.surface")  # fmt: skip
        return
    bad = [n for n in ("hard", "even", "horizontal") if not getattr(s, n)]
    if bad:
        yield ("4.3-surface", f"the travel surface is not {', '.join(bad)}", "facility.surface")
    if not 0.6 <= s.friction_coefficient <= 1.0:
        yield ("4.3-friction", f"friction coefficient {s.friction_coefficient:g} outside "
               "0.6-1.0", "facility.surface.friction_coefficient")  # fmt: skip
    if "7176-13" not in s.method.replace(" ", ""):
        yield ("4.3-friction-method", f"friction measured by '{s.method}', not ISO 7176-13",
               "facility.surface.method")  # fmt: skip


def _operating(plan: Plan) -> Iterator[_Raw]:
    c = plan.conditions
    if not c.normal_operation and not c.other:
        yield ("4.4-operating-conditions", "normal_operation is false but no other "
               "condition is declared under conditions.other", "conditions.other")  # fmt: skip


def _rated(plan: Plan) -> Iterator[_Raw]:
    rated = plan.robot.rated_speed
    for name, _section in plan.sections():
        speed = resolved_speed(plan, name)
        if abs(speed - rated) > 1e-9:
            yield ("4.4-rated-speed", f"{name} runs at {speed:g} m/s, rated speed is "
                   f"{rated:g} m/s", f"tests.{name}.speed")  # fmt: skip
        loads = resolved_loads(plan, name)
        if "rated" not in loads and not any(_is_rated_mass(x, plan) for x in loads):
            yield ("4.4-rated-load", f"{name} has no trials with rated load (loads: "
                   f"{', '.join(loads)})", f"tests.{name}.loads")  # fmt: skip


def _is_rated_mass(load: str, plan: Plan) -> bool:
    from isoplan.spec.clauses.context import load_kg

    return load not in ("none", "rated") and abs(load_kg(load, 0.0) - plan.robot.rated_load) < 1e-9


def _length_unit(plan: Plan) -> Iterator[_Raw]:
    computed = computed_length_unit(plan.robot.width)
    settings = [("length_unit", plan.length_unit)] + [
        (f"tests.{n}.length_unit", s.length_unit) for n, s in plan.sections()
    ]
    for where, setting in settings:
        if isinstance(setting, LengthUnitOverride):
            if setting.value + 1e-12 < computed:
                yield ("4.5-length-unit", f"L_U {setting.value * 1000:g} mm is below the "
                       f"computed {computed * 1000:g} mm", where)  # fmt: skip
            if not setting.reason.strip():
                yield ("4.5-length-unit", "an increased L_U needs a reason", where)


def _landmarks(plan: Plan) -> Iterator[_Raw]:
    if plan.facility.landmarks is None:
        yield ("4.6-landmarks", "facility.landmarks not declared (list the external "
               "equipment with type and pose, or [] if the robot uses none)",
               "facility.landmarks")  # fmt: skip


def _measurement(plan: Plan) -> Iterator[_Raw]:
    if plan.facility.measurement is None:
        yield ("5.3-measurement", "facility.measurement not declared (type, model, position "
               "and orientation accuracy, rate)", "facility.measurement")  # fmt: skip


def _trials(plan: Plan) -> Iterator[_Raw]:
    if plan.tests.pose is not None:
        n = resolved_trials(plan, "pose")
        if n < 10:
            yield ("5.3-trials-minimum", f"{n} pose trials per configuration; at least 10",
                   "tests.pose.trials")  # fmt: skip
        elif n < 30:
            yield ("5.3-trials", f"{n} pose trials per configuration, below the [default] 30",
                   "tests.pose.trials")  # fmt: skip
    if plan.tests.path_deviation is not None:
        n = resolved_trials(plan, "path_deviation")
        if n < 2:
            yield ("8.3-trials-minimum", f"{n} path-deviation trial per configuration: path "
                   "repeatability needs at least 2", "tests.path_deviation.trials")  # fmt: skip


def _few_trials(plan: Plan) -> Iterator[_Raw]:
    """Clauses 6-10: the report marks every result of fewer than FEW_TRIALS trials
    "at least 10 are needed for a conforming result" (spec.metrics.common)."""
    for name, section in plan.sections():
        if name == "pose":
            continue  # 5.3-trials-minimum
        n = resolved_trials(plan, name)
        if n < FEW_TRIALS:
            default = (
                f" (the clause's [default] {n} included)"
                if n == type(section).default_trials
                else ""
            )
            yield (f"{section.clause_number}-trials", f"{n} trial(s) per configuration: the report "
                   f"will call every {name} result non-conforming{default}, as at least "
                   f"{FEW_TRIALS} are needed", f"tests.{name}.trials")  # fmt: skip


PLAUSIBLE_LU_FACTOR = 10.0
"""An L_U above this multiple of the computed one (4.5) is taken for a typing error."""
PLAUSIBLE_LOAD_FACTOR = 2.0
"""A test load above this multiple of the rated load is taken for a typing error."""
PLAUSIBLE = {
    "conditions.temperature": (-40.0, 60.0, "degC"),
    "conditions.illumination": (0.0, 150_000.0, "lx"),
    "robot.width": (0.05, 5.0, "m"),
    "robot.length": (0.05, 10.0, "m"),
    "robot.height": (0.05, 5.0, "m"),
    "robot.rated_speed": (0.01, 10.0, "m/s"),
    "robot.mass": (0.1, 10_000.0, "kg"),
}
"""Dotted plan field -> (low, high, unit) outside which a value is warned as implausible
(documented in docs/plan-language.md)."""


def _plausible(plan: Plan) -> Iterator[_Raw]:
    for field, (lo, hi, unit) in PLAUSIBLE.items():
        owner, _, name = field.rpartition(".")
        value = getattr(getattr(plan, owner), name)
        if value is not None and not lo <= value <= hi:
            yield ("plausible-values", f"{name.replace('_', ' ')} {value:g} {unit} is outside "
                   f"the plausible {lo:g}-{hi:g} {unit}: a typing error?", field)  # fmt: skip
    computed = computed_length_unit(plan.robot.width)
    settings = [("length_unit", plan.length_unit)] + [
        (f"tests.{n}.length_unit", s.length_unit) for n, s in plan.sections()
    ]
    for where, setting in settings:
        if (
            isinstance(setting, LengthUnitOverride)
            and setting.value > PLAUSIBLE_LU_FACTOR * computed
        ):
            yield ("plausible-values", f"L_U {setting.value:g} m is more than "
                   f"{PLAUSIBLE_LU_FACTOR:g} x the computed {computed * 1000:g} mm: a typing "
                   "error?", f"{where}.value")  # fmt: skip
    from isoplan.spec.clauses.context import load_kg

    rated = plan.robot.rated_load
    for name, _section in plan.sections():
        for load in resolved_loads(plan, name):
            kg = load_kg(load, rated)
            if load not in ("none", "rated") and kg > PLAUSIBLE_LOAD_FACTOR * rated:
                ratio = (
                    f"{kg / rated:.3g} x the rated {rated:g} kg"
                    if rated
                    else "a robot rated for no load"
                )
                yield ("plausible-values", f"load {load} is {ratio} (plausible: up to "
                       f"{PLAUSIBLE_LOAD_FACTOR:g} x): a typing error?", f"tests.{name}.loads")  # fmt: skip


def _ignored_keys(plan: Plan) -> Iterator[_Raw]:
    """4.5: the straight path has no direction; a direction given for it is dropped."""
    for name, section in plan.sections():
        if "directions" not in type(section).model_fields:
            continue
        if "directions" in section.model_fields_set and set(section.paths) == {"straight"}:
            yield ("4.5-ignored-keys", "directions is ignored: the straight path has no "
                   "direction (it applies to rectangular and composite)",
                   f"tests.{name}.directions")  # fmt: skip
        for kind in ("configurations", "exclude"):
            for i, entry in enumerate(getattr(section, kind, None) or []):
                if getattr(entry, "path", None) == "straight" and entry.direction is not None:
                    yield ("4.5-ignored-keys", f"direction {entry.direction} is ignored: the "
                           "straight path has no direction",
                           f"tests.{name}.{kind}[{i}].direction")  # fmt: skip


def _sampling(plan: Plan) -> Iterator[_Raw]:
    section = plan.tests.path_deviation
    m = plan.facility.measurement
    if section is not None and m is not None and m.rate < section.min_sampling_rate:
        yield ("8.2-sampling-rate", f"measurement rate {m.rate:g} Hz below "
               f"{section.min_sampling_rate:g} Hz", "facility.measurement.rate")  # fmt: skip


def _clearance(plan: Plan) -> Iterator[_Raw]:
    section = plan.tests.narrow_passage
    if section is None:
        return
    w = plan.robot.width
    widths = section.widths if section.widths is not None else [w + c for c in section.clearances]
    for width in widths:
        if width <= w:
            yield ("9.2-clearance", f"passage width {width * 1000:.0f} mm is not wider than "
                   f"the robot ({w * 1000:.0f} mm)", "tests.narrow_passage")  # fmt: skip


def _features(plan: Plan) -> Iterator[_Raw]:
    section = plan.tests.mapping
    if section is not None and section.features != "default" and len(section.features) < 8:
        yield ("10.2-features", f"{len(section.features)} reference features; at least 8",
               "tests.mapping.features")  # fmt: skip


def _deviation_rules(plan: Plan) -> Iterator[_Raw]:
    for i, d in enumerate(plan.deviations):
        if d.rule not in RULES:
            close = difflib.get_close_matches(d.rule, list(RULES), n=1)
            hint = f"; did you mean '{close[0]}'?" if close else f" (rules: {', '.join(RULES)})"
            yield ("deviation-unknown-rule", f"unknown rule '{d.rule}'{hint}",
                   f"deviations[{i}].rule")  # fmt: skip


_PLAN_CHECKS: tuple[Callable[[Plan], Iterator[_Raw]], ...] = (
    _readiness,
    _preparations,
    _environment,
    _surface,
    _operating,
    _rated,
    _length_unit,
    _landmarks,
    _measurement,
    _trials,
    _few_trials,
    _plausible,
    _ignored_keys,
    _sampling,
    _clearance,
    _features,
    _deviation_rules,
)

__all__ = ["RULES", "Finding", "Rule", "validate_conditions", "validate_plan"]
