"""``isoplan check``: the pre-flight check of a robot before a run (issue 16.4).

::

    isoplan check --backend zenoh --connect tcp/192.0.2.10:7447 --profile lab.yaml [PLAN]

Per key of the lab profile: alive or not, rate (Hz, over ``--window`` s, as ``ros2 topic
hz``), latency (receive time minus header stamp) with clock warnings, frame_id and message
type; whether the goal interface answers; the fix for each problem found. With a PLAN, what
its trials need (clause 8's ground-truth rate, clause 10's map...) decides which problems fail
the check, and its first trial is offered on the emulated operator channel so that a
simulated robot builds its world. ``isoplan run`` performs the same check before its first
trial (:func:`before_run`). The check itself is the backend's (``Backend.preflight``; zenoh:
``backends/zenoh/preflight.py``); this module lays its report out.

Exit status: 0 everything the plan needs is fine (warnings allowed), 1 a problem was found,
2 bad input or the router unreachable.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import click
from isoplan.runner.results_layout import table_or_blocks, wrap
from isoplan.spec.errors import PreflightFailed, UsageError

FORMATS = ("plain", "table", "json")
EXIT_PROBLEMS = 1


def _figure(value: float | None, fmt: str, unit: str) -> str:
    """A figure of the report with its unit (``—`` when not measured)."""
    if value is None or not math.isfinite(value):
        return "—"
    return f"{format(value, fmt)} {unit}"


def _state(k: Any) -> str:
    if k.direction == "in":
        return "alive" if k.alive else "DEAD"
    if k.direction == "out":
        return "subscribed" if k.alive else "NO SUBSCRIBER"
    return "answers" if k.alive else "NO SERVER"


def _type(k: Any, hashes: bool) -> str:
    """Short type names (an action's is its row's); ``hashes``: with their first 8 digits."""
    if k.direction == "action" and not hashes:
        return "—"
    text = ", ".join(t.rsplit("/", 1)[-1] for t in k.types or []) or "—"
    if hashes and k.hashes:
        text += " " + ",".join(h.removeprefix("RIHS01_")[:8] for h in k.hashes)
    return text


def _rate(k: Any) -> str:
    if k.direction == "action":
        return "—"
    return _figure(k.rate_hz, ".1f", "Hz")


def render(report: Any, fmt: str | None, width: int) -> str:
    """The report as ``table`` (aligned where it fits, else ``plain``), ``plain`` or ``json``."""
    import json

    if fmt == "json":
        return json.dumps(report.to_json(), indent=2, sort_keys=True)
    lines = wrap(
        f"pre-flight of {report.link}, {report.convention} keys, {report.window_s:g} s window",
        width,
    )
    lines += wrap(report.needs.describe(), width)
    headers = ("key", "state", "rate", "latency", "frame", "type")
    cells = [
        (
            k.key.split(".", 1)[-1],
            _state(k),
            _rate(k),
            _figure(k.latency_ms, ".1f", "ms"),
            ",".join(k.frames) or "—",
            _type(k, fmt == "plain"),
        )
        for k in report.keys
    ]
    if fmt == "plain":
        lines += _plain(report.keys, cells, width)
    else:
        lines += table_or_blocks(headers, cells, width, right={2, 3})
    for p in report.problems:
        lines += wrap(f"{p.level} {p.key}: {p.what}", width)
        lines += wrap(f"fix: {p.fix}", width, "  ", "     ")
    lines += wrap(report.summary(), width)
    return "\n".join(lines)


def _plain(keys: Sequence[Any], cells: Sequence[Sequence[str]], width: int) -> list[str]:
    out: list[str] = []
    for k, (_, state, rate, latency, frame, kind) in zip(keys, cells, strict=True):
        parts = [state]
        if rate != "—":
            parts.append(
                f"{rate} ({k.rate_clock} clock, ±{k.rate_resolution_hz or 0:.2g} Hz, {k.samples} samples)"
            )
        if latency != "—":
            parts.append(f"latency {latency}")
        if frame != "—":
            parts.append(f"frame {frame}")
        if kind != "—":
            parts.append(f"type {kind}" + (f" ({k.type_source})" if k.type_source else ""))
        if k.detail:
            parts.append(k.detail)
        out += wrap(f"{k.key} ({k.zenoh_key}): " + "; ".join(parts), width, "", "    ")
    return out


def before_run(cls: type, plan: Any, settings: dict[str, Any], trials: Sequence[Any]) -> None:
    """``isoplan run``: the backend's pre-flight check before the first trial. A failing one
    prints its report and raises ``PreflightFailed`` (exit 2: nothing is recorded); a passing
    one prints its summary and each warning with its fix."""
    from isoplan.backends.base import BackendOptions
    from isoplan.runner.results_layout import output_width

    report = cls.preflight(BackendOptions(plan=plan, settings=settings), trials)
    if report is None:
        return
    width = output_width()
    if not report.ok:
        click.echo(render(report, None, width))
        raise PreflightFailed(
            f"{report.summary()}\nthe run is not started: fix the problems above "
            "(isoplan check shows them again), or pass --no-check to run anyway"
        )
    lines = wrap(report.summary(), width)
    for p in report.problems:
        lines += wrap(f"{p.level} {p.key}: {p.what} (fix: {p.fix})", width, "  ")
    click.echo("\n".join(lines))


@click.command(name="check")
@click.argument("plan_path", metavar="[PLAN]", required=False)
@click.option(
    "--backend", default="zenoh", show_default=True, help="Backend name, or module:Class."
)
@click.option("--connect", help="Backend endpoint, e.g. tcp/127.0.0.1:7447.")
@click.option("--profile", help="Lab profile YAML (topics, frames) [plan's zenoh: section].")
@click.option(
    "--option",
    "-o",
    "options",
    multiple=True,
    metavar="KEY=VALUE",
    help="Backend setting (repeatable).",
)
@click.option(
    "--window",
    type=click.FloatRange(min=0.2),
    default=None,
    help="Sampling window, wall-clock s [3].",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(FORMATS),
    default=None,
    help="table (where it fits, else plain), plain or json.",
)
@click.option(
    "--width",
    type=click.IntRange(60),
    default=None,
    help="Columns to fit (default: the terminal, $COLUMNS, else 80).",
)
def command(
    plan_path: str | None,
    backend: str,
    connect: str | None,
    profile: str | None,
    options: tuple[str, ...],
    window: float | None,
    fmt: str | None,
    width: int | None,
) -> int:
    """Check a robot before a run: every key of the lab profile alive, its rate, latency,
    frame and type, the goal interface answering; a fix for each problem.

    \b
    With PLAN, its trials decide what is needed (e.g. 10 Hz ground truth for clause 8).
    Exit status: 0 ready (warnings allowed), 1 a problem was found, 2 bad input or the
    router unreachable.
    """
    from isoplan.backends.base import BackendOptions
    from isoplan.backends.registry import load_backend
    from isoplan.runner.results_layout import output_width
    from isoplan.runner.settings import backend_settings

    settings = backend_settings(connect, None, profile, options)
    plan, trials = None, ()
    if plan_path is not None:
        from isoplan.spec.compiler import stream_plan
        from isoplan.spec.plan import load_plan

        plan = load_plan(plan_path)
        trials = stream_plan(plan).configuration_trials()  # as run checks: one per configuration
    cls = load_backend(backend)
    report = cls.preflight(BackendOptions(plan=plan, settings=settings), trials, window=window)
    if report is None:
        raise UsageError(f"backend '{cls.name}' has no pre-flight check (the zenoh backend has)")
    click.echo(render(report, fmt, width or output_width()))
    return 0 if report.ok else EXIT_PROBLEMS
