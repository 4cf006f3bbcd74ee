"""``isoplan compile PLAN [--json]``: the trial schedule, per clause or in full."""

from __future__ import annotations

import json

import click
from isoplan.runner.output import write_output
from isoplan.spec.compiler import Schedule, compile_plan, estimated_seconds
from isoplan.spec.plan import load_plan
from isoplan.spec.trial import CLAUSE_NUMBERS


@click.command(name="compile")
@click.argument("plan", metavar="PLAN")
@click.option("--json", "as_json", is_flag=True, help="Write the full schedule as JSON.")
@click.option(
    "-o", "--output", type=click.Path(dir_okay=False, writable=True), help="Write to FILE."
)
def command(plan: str, as_json: bool, output: str | None) -> int:
    """Expand PLAN into its trial schedule.

    Without --json: a table per clause (configurations, trials per configuration, total
    trials, estimated robot time). With --json: the plan hash, the resolved plan, the
    [default]s used and every trial (trial_id, clause, configuration, repetition, seed,
    command_poses as [x_m, y_m, theta_deg], objects, set-up steps, time limit, ...).
    """
    schedule = compile_plan(load_plan(plan))
    text = json.dumps(schedule.to_json(), indent=1) + "\n" if as_json else _table(schedule, plan)
    if output:
        write_output(output, text)
    else:
        click.echo(text, nl=False)
    return 0


def _table(schedule: Schedule, plan: str) -> str:
    """The per-clause table as text (rendered by rich, 100 columns at least)."""
    import io

    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{plan}  (plan {schedule.plan_hash[:12]})")
    for col in ("clause", "test", "configurations", "trials/config", "trials", "robot time"):
        table.add_column(col, justify="left" if col in ("clause", "test") else "right")
    total_trials = 0
    total_time = 0.0
    for clause, trials in schedule.by_clause().items():
        configs: dict[str, int] = {}
        for t in trials:
            configs[t.configuration_key] = configs.get(t.configuration_key, 0) + 1
        seconds = sum(estimated_seconds(t) for t in trials)
        per = sorted(set(configs.values()))
        table.add_row(
            CLAUSE_NUMBERS[clause],
            clause,
            str(len(configs)),
            "/".join(map(str, per)),
            str(len(trials)),
            _duration(seconds),
        )
        total_trials += len(trials)
        total_time += seconds
    table.add_section()
    table.add_row("", "total", "", "", str(total_trials), _duration(total_time))
    buffer = io.StringIO()
    Console(file=buffer, width=max(Console().width, 100)).print(table)
    if schedule.defaults_used:
        buffer.write(f"{len(schedule.defaults_used)} [default] values used (see --json).\n")
    return buffer.getvalue()


def _duration(seconds: float) -> str:
    minutes, s = divmod(round(seconds), 60)
    h, m = divmod(minutes, 60)
    return f"{h}h{m:02d}m{s:02d}s" if h else f"{m}m{s:02d}s"
