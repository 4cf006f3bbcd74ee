"""``isoplan results RUN``: the clause results of a stored run in lab units.

By default a one-screen summary per clause (trials used, the worst headline results, every
acceptance criterion of ``tests.<clause>.accept`` with its verdict); ``--full`` adds every
result as a table first; ``--format json|csv`` prints every result as data. Units as the
report shows them (:mod:`isoplan.runner.output`): lengths in mm, angles in deg, times in s,
rates, shares and ratios in %, counts in 1. JSON: a list of ``{clause, configuration,
metric, value, unit, n, ci_low, ci_high, status, reason, excluded}``: one row per result the
schedule implies; ``status`` is ``computed``, ``not computed`` (``value`` null, ``reason``
says why, with counts) or ``not run`` (the plan skipped its trials, e.g. clause 9 stepping
down); ``excluded`` counts the configuration's trials left out of the results, per outcome.
The layout is in :mod:`isoplan.runner.results_layout`; this module gathers the data.

Exit status: 0; 3 when a scheduled result was not computed (``--allow-missing`` accepts
it); 4 when no result was computed at all; 2 bad input.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from typing import Any

import click
from isoplan.runner.output import scaled, shown_unit
from isoplan.runner.results_layout import FORMATS
from isoplan.runner.selection import Selection, recorded, select_report, selection_options
from isoplan.runner.store import DEFAULT_STORE, Store

COLUMNS = ("clause", "configuration", "metric", "value", "unit", "n", "ci_low", "ci_high", "status", "reason", "excluded")  # fmt: skip
"""The fields of ``--format json``."""
CSV_COLUMNS = COLUMNS[:-1]
"""The columns of ``--format csv`` (the excluded trials are in the JSON and the header)."""
SHOWN_REASONS = 1
"""Not-computed results listed under the summary (``--full`` lists every one)."""


def metric_rows(
    metrics: Iterable[Any], excluded: dict[tuple[str, str], dict[str, int]] | None = None
) -> list[dict[str, Any]]:
    """One record per scheduled result: the :data:`COLUMNS` in shown units, plus the stored
    value, unit and interval (``stored_*``) for the layout; ``excluded``: per (clause,
    configuration key) the trials left out of the results, per outcome."""
    from isoplan.runner.accounting import row_fields

    rows = []
    for m in metrics:
        unit, name = m.unit or "1", m.name
        rows.append(
            {
                "clause": m.clause,
                "configuration": m.configuration,
                "metric": name,
                "value": scaled(m.value, unit, name),
                "unit": shown_unit(unit, name).code,
                "n": int(m.n),
                "ci_low": scaled(m.ci_low, unit, name),
                "ci_high": scaled(m.ci_high, unit, name),
                "stored_value": m.value,
                "stored_unit": unit,
                "stored_ci_low": m.ci_low,
                "stored_ci_high": m.ci_high,
                **row_fields(m, excluded),
            }
        )
    return rows


def missing_lines(rows: list[dict[str, Any]], width: int, limit: int | None) -> list[str]:
    """The results that were not computed (or not run), each with its reason."""
    from isoplan.runner.results_layout import wrap

    lost = [r for r in rows if r["status"] != "computed"]
    out: list[str] = []
    for r in lost[:limit]:
        out += wrap(f"{r['configuration']} {r['metric']}: {r['status']}: {r['reason']}", width, "  ")  # fmt: skip
    if limit is not None and len(lost) > limit:
        out += wrap(f"  ... and {len(lost) - limit} more (--full lists every one)", width)
    return out


def summary_report(store: Store, run_id: str) -> Any:
    """The report data of a run without its records (enough for the summary)."""
    from isoplan.runner.report.assemble import from_store

    return from_store(store, run_id, records=False)


def render(
    store: Store,
    run_id: str,
    fmt: str | None,
    full: bool,
    width: int,
    selection: Selection | None = None,
    allow_missing: bool = False,
) -> str:
    """What ``results`` (and the end of ``run``) prints for ``run_id``: every scheduled
    result, a not-computed one with its reason."""
    from isoplan.runner import results_layout as layout
    from isoplan.runner.accounting import (
        EXIT_NOTHING,
        excluded_by_configuration,
        exit_code,
        missing_summary,
        run_results,
    )
    from isoplan.spec.accounting import NOT_RUN

    selection = selection or Selection()
    report = summary_report(store, run_id)
    if selection.failed and all(t.outcome == "completed" for t in report.trials):
        return f"every trial of run {run_id} completed: nothing failed"
    if selection:
        report = select_report(report, selection)
    kept = {(m.clause, m.configuration) for m in report.metrics}
    results = run_results(store, run_id)
    rows = [r for r in metric_rows(results, excluded_by_configuration(store, run_id)) if (r["clause"], r["configuration"]) in kept]  # fmt: skip
    if fmt == "json":
        return layout.json_text(rows, COLUMNS)
    if fmt == "csv":
        return layout.csv_text(rows, CSV_COLUMNS).rstrip("\n")
    lines: list[str] = []
    if full:
        lines += layout.table_lines(rows, width, fmt or "table")
        lines.append("")
    lost = sum(r["status"] != "computed" for r in rows)
    if lost:
        code = exit_code(results, allow_missing)
        note = missing_summary(results) or f"{lost} of {len(rows)} results not run"
        if code == EXIT_NOTHING:
            note = f"no scheduled result could be computed (exit 4): {note}"
        elif code:
            note += " (exit 3; --allow-missing accepts it)"
        elif allow_missing and missing_summary(results):
            note += " (accepted: --allow-missing)"
        not_run = sum(r["status"] == NOT_RUN for r in rows)
        if not_run and not_run < lost:
            note += f" and {not_run} not run"
        if not full:  # where the missing results are, per clause
            per = Counter(r["clause"] for r in rows if r["status"] != "computed")
            note += "; per clause: " + ", ".join(f"{c} {k}" for c, k in per.items())
        lines += layout.wrap(note + ":", width)
        lines += missing_lines(rows, width, None if full else SHOWN_REASONS)
        lines.append("")
    if selection.failed:
        lines += layout.trial_lines([t for t in report.trials if t.outcome != "completed"], width)
        lines.append("")
    hint = None if full else f"every result: isoplan results {run_id} --full (or --format csv)"
    lines += layout.summary_lines(report, width, hint=hint)
    return "\n".join(lines)


@click.command(name="results")
@click.argument("run", default="last")
@click.option("--store", "store_path", default=DEFAULT_STORE, envvar="ISOPLAN_STORE", show_default=True, show_envvar=True, help="The result store: an SQLite file or postgresql://USER@HOST[:PORT]/DB.")  # fmt: skip
@click.option("--full", is_flag=True, help="Every result as a table, then the summary.")
@click.option("--format", "fmt", type=click.Choice(FORMATS), default=None, help="plain/table: layout of --full (default: table where it fits); json/csv: every result as data.")  # fmt: skip
@click.option("--json", "as_json", is_flag=True, help="Same as --format json.")
@click.option("--width", type=click.IntRange(60), default=None, help="Columns to fit (default: the terminal, $COLUMNS, else 80).")  # fmt: skip
@selection_options
@click.option("--allow-missing", is_flag=True, help="Exit 0 even when a scheduled result was not computed.")  # fmt: skip
def command(
    run: str,
    store_path: str,
    full: bool,
    fmt: str | None,
    as_json: bool,
    width: int | None,
    clauses: tuple[str, ...],
    expression: str | None,
    failed: bool,
    allow_missing: bool,
) -> int:
    """Print the clause results of a stored run (RUN: id, unique prefix or 'last').

    --clause, -k and --failed show part of the run; --failed also lists the trials that did
    not complete, with their reasons (rerun them with 'isoplan run PLAN --failed').

    \b
    Every result the schedule implies is listed, with its value or why it was not computed.
    Exit status: 0; 3 a scheduled result was not computed (accepted by --allow-missing);
    4 no result was computed at all; 2 bad input.
    """
    from isoplan.runner.accounting import exit_code, run_results
    from isoplan.runner.results_layout import output_width, wrap

    selection = Selection.of(clauses, expression, failed)
    fmt = "json" if as_json else fmt
    cols = width or output_width()
    with Store(store_path, readonly=True) as store:
        row = store.run(run)
        counts = store.counts(row.id)
        if fmt not in ("json", "csv"):
            head = [
                f"run {row.id}: {row.robot or '?'} {row.firmware or ''} on {row.backend} ({row.status})",
                "trials: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())),
            ]
            chosen = recorded(row.options)
            if chosen:
                head.append(f"run of part of the plan: {chosen}")
            if selection:
                head.append(f"shown: {selection.describe()}")
            click.echo("\n".join(line for text in head for line in wrap(text, cols)))
        click.echo(render(store, row.id, fmt, full or fmt in ("plain", "table"), cols, selection, allow_missing))  # fmt: skip
        return exit_code(run_results(store, row.id), allow_missing)
