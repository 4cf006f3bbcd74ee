"""``isoplan segments LOG --plan PLAN``: the trials found in a recording, before running it.

Reads LOG as the replay backend does (the lab profile's topics and pose source, ``-o``
settings), segments it against PLAN's schedule (docs/replay.md, "Automatic segmentation")
and prints one line per segment: trial, configuration, repetition, start and end times (s
since the first sample), start pose and the pose the robot came to rest at. ``--out``
writes the segments as a replay manifest to edit and run with ``--log``. Exit 1 when the
recording and the schedule disagree (what was found is still printed and written).
"""

from __future__ import annotations

from pathlib import Path

import click
from isoplan.runner.output import write_output
from isoplan.spec.errors import BackendUnavailable


@click.command(name="segments")
@click.argument("log", metavar="LOG")
@click.option("--plan", "plan_path", required=True, help="The plan whose schedule the recording follows.")  # fmt: skip
@click.option("--profile", help="Lab profile YAML (topics, frames, pose source).")
@click.option("--option", "-o", "options", multiple=True, metavar="KEY=VALUE", help="Replay setting, e.g. ground_truth=tf:map:base_link (repeatable).")  # fmt: skip
@click.option("--out", type=click.Path(dir_okay=False, writable=True), help="Write the segments as a manifest to FILE.")  # fmt: skip
def command(log: str, plan_path: str, profile: str | None, options: tuple[str, ...], out: str | None) -> int:  # fmt: skip
    """Print the trials found in LOG for PLAN's schedule; --out writes them as a manifest."""
    from isoplan.backends.base import BackendOptions
    from isoplan.backends.replay import ReplayBackend
    from isoplan.backends.replay.auto import find_segments, mismatch_message, segment_table
    from isoplan.backends.replay.manifest import manifest_text
    from isoplan.runner.settings import backend_settings
    from isoplan.spec.compiler import compile_plan
    from isoplan.spec.plan import load_plan

    plan = load_plan(plan_path)
    trials = sorted(compile_plan(plan).trials, key=lambda t: t.order)
    settings = backend_settings(None, log, profile, options) | {"schedule": trials}
    backend = ReplayBackend(BackendOptions(plan=plan, settings=settings))
    path = backend.log
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise BackendUnavailable(f"{path}: segments needs one continuous recording (a bag, .mcap, .db3, TUM or CSV file)")  # fmt: skip
    rec = backend.load(path)
    p = backend.profile
    found, problems = find_segments(rec, trials, p.start_tolerance, p.timeouts.ground_truth_gap)
    t0_ns = int(rec.ground_truth.t_ns[0])
    frames = " -> ".join(rec.ground_truth.frames) or rec.source
    click.echo(f"{rec.source}: {len(rec.ground_truth):,} poses ({frames}), t = 0 at {t0_ns / 1e9:.3f} s; {len(found)} of {len(trials)} scheduled trials found:")  # fmt: skip
    click.echo("\n".join(segment_table(found) or ["  none"]))
    if out:
        header = f"isoplan segments {log} --plan {plan_path}\n{len(found)} of {len(trials)} trials found"  # fmt: skip
        write_output(out, manifest_text(found, path, Path(out), t0_ns, header))
        click.echo(f"manifest written to {out}: edit it, then isoplan run {plan_path} --backend replay --log {out}")  # fmt: skip
    if problems:
        click.echo(mismatch_message(rec.source, trials, found, problems), err=True)
        return 1
    return 0
