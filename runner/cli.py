"""The ``isoplan`` command line: a thin shell over the library.

Each sub-command lives in its own module ``isoplan.runner.commands.<name>`` exposing a
click command named ``command``; modules are imported only when their command runs, so
``isoplan validate`` never imports a simulator. Known errors (``IsoplanError``) print as
one line per issue and exit with their code (2 for bad input); anything else is a bug.
"""

from __future__ import annotations

import importlib
import sys

import click
from isoplan.spec.errors import IsoplanError

COMMANDS: dict[str, str] = {
    "validate": "Check a plan: schema, units and the clause-4 test conditions.",
    "compile": "Expand a plan into its trial schedule.",
    "schema": "Print the JSON Schema of the plan language.",
    "run": "Execute a plan's trials on a backend and store the results.",
    "results": "Print the clause results of a stored run.",
    "runs": "List the runs in the store.",
    "trial": "Show one stored trial; export its trajectory (TUM, CSV) or plot it.",
    "backends": "List the installed backends and their capabilities.",
    "report": "Write the ISO-style test report of a run (HTML, JSON, JUnit, CSV).",
    "verify": "Check an issued report (files, stored run, signature) against its manifest.",
    "diff": "Compare two runs metric by metric, with statistics; exit 1 on regression.",
    "bag": "Inspect (info) and repair (repair) MCAP bags, run bags cut short too.",
    "check": "Pre-flight check of a robot: keys alive, rates, latency, frames, goal interface.",
    "sim-robot": "Serve the simulated robot over Zenoh, as a real robot would appear.",
    "segments": "Show the trials found in a recording (and write them as a replay manifest).",
    "store": "Manage result stores: copy runs between SQLite and PostgreSQL.",
}


class LazyGroup(click.Group):
    """A group whose commands are imported on first use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS:
            return None
        try:
            module = importlib.import_module(f"isoplan.runner.commands.{name.replace('-', '_')}")
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.startswith("isoplan.runner.commands"):
                return _unavailable(name)
            raise
        return module.command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        with formatter.section("Commands"):
            formatter.write_dl(list(COMMANDS.items()))


def _unavailable(name: str) -> click.Command:
    @click.command(name=name, help=COMMANDS[name] + " (not available in this build)")
    def missing() -> None:
        raise click.UsageError(f"the '{name}' command is not available in this build")

    return missing


def _version(ctx: click.Context, param: click.Parameter, value: bool) -> None:
    """``--version``: the version is looked up only when asked for (``isoplan.__version__``)."""
    if value and not ctx.resilient_parsing:
        import isoplan

        click.echo(f"isoplan, version {isoplan.__version__}")
        ctx.exit()


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--version", is_flag=True, expose_value=False, is_eager=True, callback=_version, help="Show the version and exit.")  # fmt: skip
def cli() -> None:
    """isoplan: test plans and a runner for the navigation tests of ISO 18646-2:2024."""


def main(argv: list[str] | None = None) -> int:
    """Console-script entry point; returns the process exit code."""
    try:
        result = cli.main(args=argv, prog_name="isoplan", standalone_mode=False)
    except IsoplanError as exc:
        for line in str(exc).splitlines() or [type(exc).__name__]:
            click.echo(f"error: {line}", err=True)
        return exc.exit_code
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        return 130
    except click.ClickException as exc:
        exc.show()
        return exc.exit_code
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except BrokenPipeError:
        return 0
    return result if isinstance(result, int) else 0


if __name__ == "__main__":
    sys.exit(main())
