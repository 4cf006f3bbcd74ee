"""The test report as one self-contained HTML file (no network, no external CSS or JS).

Laid out as a test report of ISO 18646-2 ("What every report contains"): provenance, robot
and L_U, conditions and preparations, measurement system and landmarks, clause-4 findings
and declared deviations, every [default] used, then one section per clause (configurations,
results with units, n and 95 % CI, acceptance checks, plots, excluded trials), and every
trial in an appendix. Plots are inline SVG from :mod:`isoplan.runner.report.plots`.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping, Sequence
from html import escape
from typing import Any

from isoplan.runner.output import display, interval, quantity, with_unit
from isoplan.runner.report.checks import (
    DECISION_RULES,
    HEADLINES,
    Check,
    check_section,
    worst_of,
)
from isoplan.runner.report.data import WORLDS, ClauseSection, MetricRow, ReportData
from isoplan.runner.report.plan_units import unit_at
from isoplan.runner.report.plots import render_all
from isoplan.spec.trial import CLAUSE_METHODS

CONDITION_KEYS = ("temperature_degC", "humidity_pct", "illuminance_lx", "battery_pct")
"""The clause-4 conditions a backend may record (TrialRecord.conditions)."""

CSS = """
body{font-family:"DejaVu Sans",Arial,sans-serif;font-size:13px;color:#111;margin:0;background:#f4f4f4}
main{max-width:1060px;margin:0 auto;background:#fff;padding:24px 36px 48px}
h1{font-size:22px;margin:0 0 4px}h2{font-size:17px;border-bottom:2px solid #234;padding-bottom:3px;margin-top:30px}
h3{font-size:14px;margin:18px 0 6px}.sub{color:#555;margin:0 0 14px}
table{border-collapse:collapse;margin:6px 0 10px;width:100%}
th,td{border:1px solid #ccc;padding:3px 6px;text-align:left;vertical-align:top}
th{background:#e8edf3}td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
table.kv th{width:28%}.pass{color:#176a1d;font-weight:bold}.fail{color:#b00020;font-weight:bold}
.warn{color:#8a5a00}.badge{display:inline-block;padding:1px 7px;border-radius:9px;background:#e8edf3;margin-right:6px}
figure.plot{margin:10px 0 16px;border:1px solid #ddd;padding:6px}figure.plot svg{width:100%;height:auto}
figcaption{font-size:12px;color:#444}nav{columns:2;font-size:12px}code{font-size:12px}
.summary td{font-size:13px}table.sign td{height:34px}
.world{border:2px solid #b00020;color:#b00020;font-weight:bold;padding:6px 10px;margin:8px 0}
.world.physical{border-color:#234;color:#234;font-weight:normal}
.ident{font-size:12px;color:#333;margin:0 0 6px}
@media print{body{background:#fff}main{max-width:none;padding:0}figure,tr{break-inside:avoid}
nav{display:none}section.clause{break-before:page}}
"""

CSP = "default-src 'none'; style-src 'unsafe-inline'; img-src data:"
"""Content-Security-Policy of the report: the browser fetches nothing, whatever it contains."""


def render_html(report: ReportData) -> str:
    """The whole report as one HTML document."""
    p = report.provenance
    title = f"Test report: {p.plan_name or 'isoplan run'} — {p.robot} {p.firmware}".strip()
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f'<meta http-equiv="Content-Security-Policy" content="{CSP}">',
        f"<title>{escape(title)}</title><style>{CSS}</style></head><body><main>",
        f"<h1>{escape(title)}</h1>",
        '<p class="sub">Navigation performance tests per ISO 18646-2:2024, '
        f"run <code>{escape(p.run_id)}</code>, {escape(p.started)} – {escape(p.ended)}</p>",
        _identity_line(report),
        f'<p class="world {escape(p.world or "unknown")}" id="world">'
        f"{escape(WORLDS.get(p.world, WORLDS['']))}</p>",
        _summary(report),
        _glance(report),
        _contents(report),
        _section(
            "identification", "Report identification, customer and item", _identification(report)
        ),
        _section("provenance", "1 Provenance", _provenance(report)),
        _section("robot", "2 Robot and length unit", _robot(report)),
        _section("conditions", "3 Test conditions and facility", _conditions(report)),
        _section("findings", "4 Clause-4 findings and declared deviations", _findings(report)),
        _section("defaults", "5 Project defaults used", _defaults(report)),
    ]
    figure_no = 0
    svgs = iter(render_all([fig for section in report.clauses for fig in section.figures]))
    for i, section in enumerate(report.clauses, start=6):
        body, figure_no = _clause(section, figure_no, svgs)
        parts.append(
            f'<section class="clause" id="clause-{section.number}" data-clause="{section.clause}">'
            f"<h2>{i} Clause {section.number}: {escape(section.title)}</h2>{body}</section>"
        )
    parts.append(_section("sign", "Authorisation", _signatures(report)))
    parts.append(
        _section("trials", "Appendix: every trial", _trial_table(report.trials, reasons=True))
    )
    parts.append("</main></body></html>")
    return "\n".join(parts)


SIGN_ROLES = {
    "performed": "Tests performed by",
    "checked": "Report checked by",
    "approved": "Report approved by",
}


def _signatures(report: ReportData) -> str:
    """A line per signatory of the plan's ``report.signatories`` (name and function printed,
    date and signature left blank), and a blank line for each role nobody was named for."""
    named = ((report.plan.get("report") or {}).get("signatories")) or []
    rows = []
    for role, label in SIGN_ROLES.items():
        people = [p for p in named if p.get("role") == role] or [{}]
        for person in people:
            who = " — ".join(x for x in (person.get("name"), person.get("title")) if x)
            rows.append(f"<tr><th>{label}</th><td>{escape(who)}</td><td></td><td></td></tr>")
    rows = "".join(rows)
    return (
        '<table class="sign"><tr><th>Role</th><th>Name</th><th>Date</th><th>Signature</th></tr>'
        f"{rows}</table><p>This report relates only to the robot and firmware identified in "
        "section 1 and to the conditions under which it was tested.</p>"
    )


def _identity_line(report: ReportData) -> str:
    ident = report.identity
    if ident is None:
        return ""
    text = ident.label + (f" (issued {ident.issued})" if ident.issued else "")
    if ident.revision:
        text += f"; replaces revision {ident.revision - 1}: {ident.revision_reason}"
    return f'<p class="ident" id="identity">{escape(text)}</p>'


def _identification(report: ReportData) -> str:
    """ISO/IEC 17025 7.8.2.1: report identification, customer, the item and its receipt."""
    info = report.plan.get("report") or {}
    ident = report.identity
    rows: list[tuple[str, Any]] = []
    if ident is not None:
        rows += [
            ("Report number", ident.number),
            ("Issue / revision", f"{ident.issue} / {ident.revision}"),
            ("Reason for the revision", ident.revision_reason or "original issue"),
            ("Date of issue", ident.issued),
        ]
    customer = info.get("customer") or {}
    item = info.get("item") or {}
    rows += [
        ("Customer", ", ".join(str(customer[k]) for k in ("name", "address", "contact") if customer.get(k)) or "not stated"),
        ("Item tested", f"{report.provenance.robot} {report.provenance.firmware}".strip()),
        ("Item identification", item.get("identification") or (report.plan.get("robot") or {}).get("serial") or "not stated"),
        ("Item received", item.get("received") or "not stated"),
        ("Condition on receipt", item.get("condition") or "not stated"),
        ("Kind of test", WORLDS.get(report.provenance.world, WORLDS[""])),
        ("Decision rule", DECISION_RULES[info.get("decision_rule") or "simple"]),
    ]  # fmt: skip
    return _kv(rows)


def _section(ident: str, heading: str, body: str) -> str:
    return f'<section id="{ident}"><h2>{escape(heading)}</h2>{body}</section>'


def _glance(report: ReportData) -> str:
    """One row per clause: trials used, acceptance checks met, the worst headline results."""
    rows = []
    for section in report.clauses:
        eligible = sum(k.eligible for k in section.configurations)
        total = sum(k.trials for k in section.configurations)
        checks = check_section(section)
        met = sum(c.passed for c in checks)
        verdict = (
            f'<span class="{"pass" if met == len(checks) else "fail"}">{met}/{len(checks)}</span>'
            if checks
            else "—"
        )
        worst = []
        for name in HEADLINES.get(section.clause, ()):
            m = worst_of(section, name)
            if m is not None:
                worst.append(f"{escape(name)} {escape(quantity(m.value, m.unit, m.name))}")
        rows.append(
            f'<tr><td><a href="#clause-{section.number}">{section.number}</a></td>'
            f"<td>{escape(section.title)}</td><td class='num'>{eligible}/{total}</td>"
            f"<td class='num'>{verdict}</td><td>{'; '.join(worst) or '—'}</td></tr>"
        )
    return (
        "<table class='glance'><tr><th>Clause</th><th>Test</th><th>Trials used</th>"
        "<th>Acceptance</th><th>Worst result over the configurations</th></tr>"
        + "".join(rows)
        + "</table>"
    )


def _contents(report: ReportData) -> str:
    items = [
        ("provenance", "Provenance"),
        ("robot", "Robot and length unit"),
        ("conditions", "Test conditions and facility"),
        ("findings", "Clause-4 findings and deviations"),
        ("defaults", "Project defaults used"),
        *((f"clause-{c.number}", f"Clause {c.number}: {c.title}") for c in report.clauses),
        ("sign", "Authorisation"),
        ("trials", "Every trial"),
    ]
    links = "".join(f'<li><a href="#{a}">{escape(t)}</a></li>' for a, t in items)
    return f"<nav><ol>{links}</ol></nav>"


def conformity(report: ReportData) -> str:
    """The statement of conformity (ISO/IEC 17025 7.8.6), or why the report makes none."""
    checks = [c for s in report.clauses for c in check_section(s)]
    if not report.provenance.physical:
        return (
            "none: this is not a physical test of the robot "
            f"({report.provenance.world or 'kind of test not recorded'}); a simulated or "
            "replayed run never carries a statement of conformity"
        )
    if not checks:
        return "none: the plan declares no acceptance limits"
    counts = Counter(c.verdict for c in checks)
    overall = next(v for v in ("fail", "conditional", "pass") if counts.get(v))
    words = {"pass": "conforms", "fail": "does not conform", "conditional": "conditional"}
    return (
        f"{words[overall]} to the declared limits ({counts.get('pass', 0)} met, "
        f"{counts.get('conditional', 0)} conditional, {counts.get('fail', 0)} not met), "
        "under the decision rules stated per limit"
    )


def _summary(report: ReportData) -> str:
    outcomes = Counter(t.outcome for t in report.trials)
    checks = [c for s in report.clauses for c in check_section(s)]
    failed = sum(not c.passed for c in checks)
    levels = Counter(f.level for f in report.findings)
    verdict = (
        "no acceptance thresholds declared"
        if not checks
        else f'<span class="{"fail" if failed else "pass"}">'
        f"{len(checks) - failed} of {len(checks)} acceptance checks met</span>"
    )
    rows = [
        ("Acceptance", verdict),
        ("Statement of conformity", escape(conformity(report))),
        ("Trials", " ".join(f'<span class="badge">{escape(k)}: {v}</span>' for k, v in sorted(outcomes.items()))),
        ("Excluded trials", str(len(report.excluded))),
        ("Clause-4 findings", ", ".join(f"{v} {escape(k)}" for k, v in sorted(levels.items())) or "none"),
        ("Clauses", ", ".join(f"{c.number} ({escape(c.clause)})" for c in report.clauses)),
    ]  # fmt: skip
    return (
        '<table class="kv summary">'
        + "".join(f"<tr><th>{escape(k)}</th><td>{v}</td></tr>" for k, v in rows)
        + "</table>"
    )


def _kv(pairs: Iterable[tuple[str, Any]]) -> str:
    rows = "".join(f"<tr><th>{escape(k)}</th><td>{_value(v)}</td></tr>" for k, v in pairs)
    return f'<table class="kv">{rows}</table>' if rows else "<p>none recorded</p>"


def _flatten(value: Any, prefix: str = "") -> list[tuple[str, Any]]:
    if isinstance(value, Mapping):
        out: list[tuple[str, Any]] = []
        for k, v in value.items():
            out += _flatten(v, f"{prefix}.{k}" if prefix else str(k))
        return out
    return [(prefix, value)]


def _plan_value(path: str, value: Any) -> str:
    """A plan value as text with its unit (from the plan schema); lists item by item."""
    if isinstance(value, Mapping):
        return ", ".join(f"{k}: {_plan_value(f'{path}.{k}', v)}" for k, v in value.items())
    if isinstance(value, (list, tuple)):
        return "; ".join(_plan_value(path, v) for v in value) if value else "none"
    return with_unit(value, unit_at(path))


def _plan_kv(plan: Mapping[str, Any], root: str) -> str:
    """The plan section ``root`` as a key/value table, every quantity with its unit."""
    rows = _flatten(plan.get(root) or {}, root)
    return _kv((path[len(root) + 1 :], _Raw(escape(_plan_value(path, v)))) for path, v in rows)


class _Raw(str):
    """Text already escaped for HTML."""


def _value(v: Any) -> str:
    if isinstance(v, _Raw):
        return str(v)
    if isinstance(v, (list, tuple)):
        if all(isinstance(x, (str, int, float, bool)) or x is None for x in v):
            return escape(", ".join(str(x) for x in v))
        return "<br>".join(_value(x) for x in v)
    if isinstance(v, Mapping):
        return escape(_params(v))
    if isinstance(v, float):
        return f"{v:.6g}"
    return escape("" if v is None else str(v))


def _params(v: Any) -> str:
    """Configuration parameters (SI, as the compiler resolved them) in compact text."""
    if isinstance(v, Mapping):
        return ", ".join(f"{k}: {_params(x)}" for k, x in v.items() if x is not None)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_params(x) for x in v) + "]"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _provenance(report: ReportData) -> str:
    p = report.provenance
    return _kv(
        [
            ("Run id", p.run_id),
            ("Plan", p.plan_name),
            ("Plan hash", p.plan_hash),
            ("Standard", report.plan.get("standard", "ISO 18646-2:2024")),
            ("Robot", p.robot),
            ("Firmware", p.firmware),
            ("Backend", f"{p.backend} {p.backend_version}".strip()),
            ("isoplan version", p.isoplan_version),
            ("Host", p.host),
            ("Site", p.site),
            ("Started", p.started),
            ("Ended", p.ended),
            ("Status", p.status),
        ]
    )


def _robot(report: ReportData) -> str:
    lu_rows = "".join(
        f"<tr><td>{c.number}</td><td>{escape(c.title)}</td>"
        f'<td class="num">{", ".join(f"{lu * 1000:.0f} mm" for lu in c.length_units)}</td>'
        f"<td>{_value(_lu_reason(report.plan, c.clause))}</td></tr>"
        for c in report.clauses
    )
    return (
        _plan_kv(report.plan, "robot")
        + "<h3>Length unit L_U per test (ISO 18646-2 4.5)</h3>"
        + "<table><tr><th>Clause</th><th>Test</th><th>L_U</th><th>Reason if increased</th></tr>"
        + lu_rows
        + "</table>"
    )


def _lu_reason(plan: Mapping[str, Any], clause: str) -> Any:
    """Why L_U was increased for a clause: its own ``length_unit.reason``, else the plan's."""
    for holder in ((plan.get("tests") or {}).get(clause), plan):
        lu = holder.get("length_unit") if isinstance(holder, Mapping) else None
        if isinstance(lu, Mapping) and lu.get("reason"):
            return lu["reason"]
    return ""


def _conditions(report: ReportData) -> str:
    plan = report.plan
    rec = report.recorded_conditions
    recorded = "".join(
        f"<tr><td>{escape(k)}</td><td class='num'>{v['min']:.4g}</td><td class='num'>{v['max']:.4g}</td>"
        f"<td class='num'>{v['mean']:.4g}</td><td class='num'>{int(v['n'])}</td></tr>"
        for k, v in rec.items()
    )
    eligible = sum(t.eligible for t in report.trials)
    unmeasured = "".join(
        f"<li>{escape(key)}: not measured in {eligible - int(rec.get(key, {}).get('n', 0))} of "
        f"{eligible} trials</li>"
        for key in CONDITION_KEYS
        if int(rec.get(key, {}).get("n", 0)) < eligible
    )
    preparations = plan.get("preparations") or (plan.get("robot") or {}).get("preparations") or []
    return (
        "<h3>Declared environmental and surface conditions</h3>"
        + _plan_kv(plan, "conditions")
        + "<h3>Readiness (4.1)</h3>"
        + _plan_kv(plan, "readiness")
        + "<h3>Recorded during the trials</h3>"
        + (
            "<table><tr><th>Quantity</th><th>min</th><th>max</th><th>mean</th><th>trials</th></tr>"
            + recorded
            + "</table>"
            if recorded
            else "<p>no conditions were recorded by the backend</p>"
        )
        + (
            f"<p>Not measured (never the declared value in its place):</p><ul>{unmeasured}</ul>"
            if unmeasured
            else ""
        )
        + "<h3>Preparations for operation</h3>"
        + (
            "<ol>" + "".join(f"<li>{_value(x)}</li>" for x in preparations) + "</ol>"
            if preparations
            else "<p>none declared</p>"
        )
        + "<h3>Facility: measurement system, landmarks, surface</h3>"
        + _plan_kv(plan, "facility")
    )


def _findings(report: ReportData) -> str:
    groups: dict[tuple[str, str, str, str, bool], list[str]] = {}
    for f in report.findings:  # one row per finding, its trials listed together
        groups.setdefault((f.level, f.rule, f.clause, f.message, f.accepted), []).append(f.trial_id or "plan")  # fmt: skip
    rows = "".join(
        f'<tr><td class="{"fail" if level == "error" else "warn"}">{escape(level)}</td>'
        f"<td>{escape(rule)}</td><td>{escape(clause)}</td><td>{escape(_where(where))}</td>"
        f"<td>{escape(message)}</td><td>{'yes' if accepted else ''}</td></tr>"
        for (level, rule, clause, message, accepted), where in groups.items()
    )
    out = (
        "<table><tr><th>Level</th><th>Rule</th><th>Clause</th><th>Where</th><th>Finding</th>"
        f"<th>Accepted deviation</th></tr>{rows}</table>"
        if rows
        else "<p>No clause-4 findings: every checked test condition was met.</p>"
    )
    out += "<h3>Declared deviations</h3>"
    out += (
        "<table><tr><th>Rule</th><th>Deviation</th><th>Reason</th></tr>"
        + "".join(
            f"<tr><td>{escape(str(d.get('rule', '')))}</td><td>{escape(str(d.get('what', '')))}"
            f"</td><td>{escape(str(d.get('reason', '')))}</td></tr>"
            for d in report.deviations
        )
        + "</table>"
        if report.deviations
        else "<p>none declared</p>"
    )
    return out


def _where(trials: list[str]) -> str:
    if len(trials) <= 3:
        return ", ".join(trials)
    return f"{len(trials)} trials ({', '.join(trials[:2])}, …)"


def _defaults(report: ReportData) -> str:
    if not report.defaults_used:
        return "<p>No project [default] was used: every value came from the plan.</p>"
    rows = "".join(
        f"<tr><td><code>{escape(str(d))}</code></td>"
        f"<td>{escape(_default_value(report.plan, str(d)))}</td></tr>"
        for d in report.defaults_used
    )
    return (
        "<p>Values the standard does not fix and the plan did not set; "
        "the project's documented [default]s were used (any of them may be set in the plan):</p>"
        f"<table><tr><th>Plan field</th><th>Value used</th></tr>{rows}</table>"
    )


def _default_value(plan: Mapping[str, Any], path: str) -> str:
    """The value a [default] took, with its unit; a null one is derived by the compiler."""
    value = _at(plan, path)
    if value is None:
        return "derived (see the configuration parameters)"
    return _plan_value(path, value)


def _at(plan: Mapping[str, Any], path: Any) -> Any:
    """The value at a dotted plan path (``tests.pose.trials``); None if not in the plan."""
    node: Any = plan
    for part in str(path).split("."):
        if not isinstance(node, Mapping) or part not in node:
            return None
        node = node[part]
    return node


def _results(metrics: Sequence[MetricRow]) -> str:
    """The results of a clause, grouped by configuration (the configuration cell spans its
    rows; a note shared by all its metrics is shown once)."""
    if not metrics:
        return "<p>No results: no eligible trial.</p>"
    groups: dict[str, list[MetricRow]] = {}
    for m in metrics:
        groups.setdefault(m.configuration, []).append(m)
    rows = []
    for config, group in groups.items():
        notes = {_row_note(m) for m in group}
        shared = notes.pop() if len(notes) == 1 else None
        for i, m in enumerate(group):
            v, unit = display(m.value, m.unit, m.name)
            if not m.computed:
                v = f'<span class="fail">{escape(m.status)}</span>'
            ci = interval(m.ci_low, m.ci_high, m.unit, m.name)
            head = (
                f'<td rowspan="{len(group)}" class="config">{escape(config)}</td>' if i == 0 else ""
            )
            note = _row_note(m) if shared is None else (shared if i == 0 else None)
            note_cell = (
                f'<td rowspan="{len(group)}">{_note(shared)}</td>'
                if shared is not None and i == 0
                else ("" if shared is not None else f"<td>{_note(note)}</td>")
            )
            big_u, _ = display(m.U, m.unit)
            k = f" (k = {m.uncertainty['k']:.2f})" if m.uncertainty else ""
            rows.append(
                f'<tr>{head}<td>{escape(m.name)}</td><td class="num">{v}</td>'
                f'<td>{escape(unit)}</td><td class="num">{m.n}</td><td class="num">{ci}</td>'
                f'<td class="num">{big_u if m.uncertainty else "—"}{k}</td>'
                f"{note_cell}</tr>"
            )
    return (
        "<table class='results'><tr><th>Configuration</th><th>Result</th><th>Value</th>"
        "<th>Unit</th><th>n</th><th>95 % CI</th><th>U (95 %)</th><th>Note</th></tr>"
        + "".join(rows)
        + "</table>"
        + _budgets(metrics)
    )


BUDGET_SOURCES = ("statistical", "measurement system", "resolution", "averaging window")


def _budgets(metrics: Sequence[MetricRow]) -> str:
    """The uncertainty budget of every result that has one (GUM; docs/metrics.md): one
    column per contribution, then u_c, the effective degrees of freedom, k and U."""
    rows, bases = [], {}
    for m in metrics:
        if not m.uncertainty:
            continue
        by_source = {c["source"]: c for c in m.uncertainty["contributions"]}
        for c in by_source.values():
            bases.setdefault(c["source"], c["basis"])
        cells = "".join(
            f"<td class='num'>{display(by_source[src]['u'], m.unit)[0] if src in by_source else '—'}</td>"
            for src in BUDGET_SOURCES
        )
        u_c, unit = display(m.uncertainty["u_c"], m.unit)
        big_u, _ = display(m.uncertainty["U"], m.unit)
        dof = m.uncertainty.get("dof")
        rows.append(
            f"<tr><td>{escape(m.configuration)}</td><td>{escape(m.name)} ({escape(unit)})</td>"
            f"{cells}<td class='num'>{u_c}</td>"
            f"<td class='num'>{'∞' if dof is None else f'{dof:.0f}'}</td>"
            f"<td class='num'>{m.uncertainty['k']:.2f}</td><td class='num'>{big_u}</td></tr>"
        )
    if not rows:
        return ""
    legend = "; ".join(f"<i>{escape(k)}</i>: {escape(v)}" for k, v in bases.items())
    heads = "".join(f"<th>u {escape(src)}</th>" for src in BUDGET_SOURCES)
    return (
        "<h3>Measurement uncertainty (JCGM 100)</h3><table class='budget'><tr>"
        f"<th>Configuration</th><th>Result</th>{heads}<th>u_c</th><th>ν_eff</th><th>k</th>"
        f"<th>U (95 %)</th></tr>{''.join(rows)}</table><p class='sub'>Standard uncertainties "
        f"combined in quadrature, k from Student's t at ν_eff (Welch–Satterthwaite). {legend}.</p>"
    )


def _row_note(m: MetricRow) -> str | None:
    """The note of a result: why it was not computed, else its warning."""
    return m.warning if m.computed else f"{m.status}: {m.reason}"


def _note(text: str | None) -> str:
    return f'<span class="warn">{escape(text)}</span>' if text else ""


def _checks(checks: Sequence[Check]) -> str:
    if not checks:
        return ""
    rows = "".join(
        f"<tr><td>{escape(c.configuration)}</td><td>{escape(c.acceptance.metric)} "
        f"{escape(c.acceptance.text)}</td><td>{escape(c.acceptance.rule)}</td>"
        f'<td class="{VERDICT_CLASS[c.verdict]}">{VERDICT_TEXT[c.verdict]}</td>'
        f"<td>{escape(c.message)}</td></tr>"
        for c in checks
    )
    return (
        "<h3>Acceptance thresholds declared by the plan</h3><table><tr><th>Configuration</th>"
        "<th>Requirement</th><th>Decision rule</th><th>Verdict</th><th>Detail</th></tr>"
        f"{rows}</table>"
    )


VERDICT_CLASS = {"pass": "pass", "fail": "fail", "conditional": "warn"}
VERDICT_TEXT = {"pass": "met", "fail": "NOT MET", "conditional": "CONDITIONAL"}


def _clause(section: ClauseSection, figure_no: int, svgs: Iterator[str]) -> tuple[str, int]:
    """One clause's section; ``svgs`` yields the drawn figures in report order."""
    configs = "".join(
        f"<tr><td>{escape(c.key)}</td><td>{_value(dict(c.parameters))}</td>"
        f'<td class="num">{c.length_unit * 1000:.0f} mm</td><td class="num">{c.trials}</td>'
        f'<td class="num">{c.eligible}</td>'
        f"<td>{escape(', '.join(f'{k} {o}' for o, k in sorted(c.excluded.items())))}</td></tr>"
        for c in section.configurations
    )
    versions = sorted({m.version for m in section.metrics if m.version})
    out = [
        f'<p class="method"><b>Method:</b> {escape(CLAUSE_METHODS.get(section.clause, ""))}. '
        f"<b>Metric definitions:</b> {escape(', '.join(versions) or 'none computed')}.</p>",
        "<h3>Test configurations</h3><table><tr><th>Configuration</th><th>Parameters</th>"
        f"<th>L_U</th><th>Trials</th><th>Eligible</th><th>Excluded</th></tr>{configs}</table>",
        "<h3>Results</h3>",
        _results(section.metrics),
        _checks(check_section(section)),
    ]
    if section.figures:
        out.append("<h3>Plots</h3>")
    for fig in section.figures:
        figure_no += 1
        svg = _scope_ids(next(svgs), f"f{figure_no}-")
        out.append(
            f'<figure class="plot" id="figure-{figure_no}" data-kind="{fig.kind}">{svg}'
            f"<figcaption>Figure {figure_no}: {escape(fig.title)}</figcaption></figure>"
        )
        if fig.kind == "map_overlay":
            out.append(_feature_table(fig.data, figure_no))
    out.append("<h3>Excluded trials</h3>")
    out.append(
        _trial_table(section.excluded, reasons=True)
        if section.excluded
        else "<p>None: every trial entered the results.</p>"
    )
    return "".join(out), figure_no


def _feature_table(data: Mapping[str, Any], figure_no: int) -> str:
    """Clause 10: surveyed vs extracted position of each reference feature of one map."""
    rows = []
    for f in data["features"]:
        mapped = f.get("mapped")
        err = (
            f"{((mapped[0] - f['x']) ** 2 + (mapped[1] - f['y']) ** 2) ** 0.5 * 1000:.1f}"
            if mapped
            else "not found"
        )
        where = f"{mapped[0]:.3f}, {mapped[1]:.3f}" if mapped else "—"
        rows.append(
            f"<tr><td>{escape(f['id'])}</td><td>{escape(f['kind'])}</td>"
            f'<td class="num">{f["x"]:.3f}, {f["y"]:.3f}</td><td class="num">{where}</td>'
            f'<td class="num">{err}</td></tr>'
        )
    return (
        f"<table class='features'><caption>Features of figure {figure_no} (m; error in mm, "
        "after the declared registration)</caption><tr><th>Feature</th><th>Kind</th>"
        "<th>Surveyed x, y</th><th>Mapped x, y</th><th>Error</th></tr>" + "".join(rows) + "</table>"
    )


def _trial_table(trials: Sequence[Any], *, reasons: bool) -> str:
    rows = "".join(
        f'<tr class="trial {escape(t.outcome)}"><td><code>{escape(t.trial_id)}</code></td>'
        f"<td>{escape(t.clause)}</td><td>{escape(t.configuration_key)}</td>"
        f'<td class="num">{t.repetition}</td><td class="num">{t.attempts}</td>'
        f"<td>{escape(t.outcome)}</td><td>{escape(t.reason) if reasons else ''}"
        f"{'<br>' if t.reason and reasons and t.data else ''}{escape(t.data)}</td></tr>"
        for t in trials
    )
    return (
        "<table><tr><th>Trial</th><th>Clause</th><th>Configuration</th><th>Repetition</th>"
        f"<th>Attempts</th><th>Outcome</th><th>Reason</th></tr>{rows}</table>"
    )


_ID = re.compile(r'\bid="([^"]+)"')


def _scope_ids(svg: str, prefix: str) -> str:
    """Prefix every id of an SVG (and the references to it) so that inline SVGs never clash."""
    ids = set(_ID.findall(svg))
    if not ids:
        return svg
    svg = _ID.sub(lambda m: f'id="{prefix}{m.group(1)}"', svg)
    pattern = re.compile(
        r"#(" + "|".join(re.escape(i) for i in sorted(ids, key=len, reverse=True)) + r")\b"
    )
    return pattern.sub(lambda m: f"#{prefix}{m.group(1)}", svg)
