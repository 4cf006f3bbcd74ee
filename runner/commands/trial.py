"""``isoplan trial RUN TRIAL_ID``: one stored trial — its record, its trajectory, a plot.

Shows the trial's identity and configuration, its outcome with every attempt, the record
(termination, duration, samples), the command poses with the attained poses and their
errors (clause 5 averaging, lengths in mm), the recorded conditions and the events.
``--export tum|csv`` writes the ground-truth trajectory (facility frame F): TUM as evo and
the replay backend read it (``t x y z qx qy qz qw``, t in s from the trial's start), CSV as
``t,x,y,theta_deg``; a manifest entry naming the trial replays it to the same results
(docs/replay.md). ``--plot FILE`` draws it against the commanded path (PNG or SVG; the
only place that imports matplotlib).
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import Any

import click
import numpy as np
from isoplan.runner.output import quantity, write_output
from isoplan.runner.store import DEFAULT_STORE, Store, TrialRow
from isoplan.spec.errors import UsageError
from isoplan.spec.trial import CLAUSE_NUMBERS, Trial, TrialRecord

PLOT_SUFFIXES = (".png", ".svg")


def find_trial(store: Store, run_id: str, ref: str) -> TrialRow:
    """The trial of ``run_id`` whose id is ``ref`` or starts with it (unique)."""
    rows = store.trials(run_id)
    exact = [r for r in rows if r.trial_id == ref]
    found = exact or [r for r in rows if r.trial_id.startswith(ref)]
    if len(found) == 1:
        return found[0]
    if not found:
        raise UsageError(f"run {run_id} has no trial {ref!r} ({len(rows)} trials; 'isoplan results {run_id} --failed' or 'isoplan compile PLAN' lists ids)")  # fmt: skip
    raise UsageError(f"{ref!r} is the start of {len(found)} trial ids of run {run_id}: {', '.join(r.trial_id for r in found[:5])}")  # fmt: skip


def _labels(trial: Trial) -> list[str]:
    from isoplan.spec.metrics.pose import pose_labels

    try:
        return pose_labels(trial)
    except (ValueError, KeyError, IndexError):
        return [f"G{i + 1}" for i in range(len(trial.command_poses))]


def _pose(p: Any) -> str:
    return f"({p[0]:.4f} m, {p[1]:.4f} m, {p[2]:.3f}°)"


def trial_document(row: TrialRow, record: TrialRecord | None, attempts: list[dict[str, Any]]) -> dict[str, Any]:  # fmt: skip
    """Everything ``trial`` shows, as JSON-ready data (SI: m, deg, s); a measured goal
    without an attained pose carries why (``no_attained_pose``, as in the results)."""
    from isoplan.spec.accounting import attained_gap

    t = row.trial()
    doc: dict[str, Any] = {
        "trial_id": t.trial_id,
        "clause": t.clause,
        "configuration": t.configuration_key,
        "repetition": t.repetition,
        "seed": t.seed,
        "outcome": row.outcome or "pending",
        "reason": row.reason or "",
        "attempts": [
            {
                k: a.get(k)
                for k in ("attempt", "outcome", "reason", "started", "ended", "partial_samples")
            }  # fmt: skip
            for a in attempts
        ],
        "start": list(t.start),
        "command_poses": [list(p) for p in t.command_poses],
        "record": None,
    }
    if record is None:
        return doc
    gt = np.asarray(record.ground_truth, float)
    poses = []
    attained = np.asarray(record.attained, float).reshape(-1, 3) if record.attained is not None else np.empty((0, 3))  # fmt: skip
    for i, (label, cmd) in enumerate(zip(_labels(t), t.command_poses, strict=False)):
        got = attained[i] if i < len(attained) else np.full(3, np.nan)
        ok = bool(np.all(np.isfinite(got)))
        poses.append(
            {
                "label": label,
                "command": list(cmd),
                "measured": bool(t.measured[i]) if i < len(t.measured) else False,
                "attained": [float(v) for v in got] if ok else None,
                "position_error": float(math.hypot(got[0] - cmd[0], got[1] - cmd[1]))
                if ok
                else None,  # fmt: skip
                "orientation_error": float((got[2] - cmd[2] + 180.0) % 360.0 - 180.0)
                if ok
                else None,  # fmt: skip
                "no_attained_pose": attained_gap(t, record, i)
                if not ok and i < len(t.measured) and t.measured[i]
                else None,  # fmt: skip
            }
        )
    doc["record"] = {
        "termination": record.termination,
        "duration": float(record.duration),
        "samples": int(len(gt)),
        "t_first": float(gt[0, 0]) if len(gt) else None,
        "t_last": float(gt[-1, 0]) if len(gt) else None,
        "odometry_samples": int(len(record.odometry)) if record.odometry is not None else 0,
        "map": record.occupancy_map is not None,
        "poses": poses,
        "conditions": dict(record.conditions),
        "events": [{"t": e.t, "kind": e.kind, "detail": e.detail} for e in record.events],
    }
    return doc


_CONDITIONS = {
    "temperature_degC": ("temperature", "°C"),
    "humidity_pct": ("humidity", "%"),
    "illuminance_lx": ("illuminance", "lx"),
    "battery_pct": ("battery", "%"),
}


def trial_lines(doc: dict[str, Any], run_id: str, width: int) -> list[str]:
    """The record of one trial as text that fits ``width``."""
    from isoplan.runner.results_layout import wrap

    n = len(doc["attempts"])
    text = [
        f"trial {doc['trial_id']} of run {run_id}",
        f"clause {CLAUSE_NUMBERS.get(doc['clause'], '?')} {doc['clause']}: {doc['configuration']}, repetition {doc['repetition']}, seed {doc['seed']}",  # fmt: skip
        f"outcome: {doc['outcome']}"
        + (f" ({doc['reason']})" if doc["reason"] else "")
        + f", {n} attempt{'s' if n != 1 else ''}",  # fmt: skip
    ]
    text += [f"  attempt {a['attempt']}: {a['outcome']} {a['started']} – {a['ended']}" + (f": {a['reason']}" if a["reason"] else "") for a in doc["attempts"]]  # fmt: skip
    rec = doc["record"]
    if rec is None:
        text.append("record: none stored (only completed and failed_by_robot trials keep one)")
        return [line for t in text for line in wrap(t, width)]
    odo = (
        f"{rec['odometry_samples']} odometry samples" if rec["odometry_samples"] else "no odometry"
    )
    text.append(
        f"record: {rec['termination']}, {rec['duration']:.3f} s, {rec['samples']} ground-truth samples"
        + (f" (t {rec['t_first']:.3f} to {rec['t_last']:.3f} s)" if rec["samples"] else "")
        + f", {odo}" + (", a map" if rec["map"] else "")
    )  # fmt: skip
    text.append(f"start: {_pose(doc['start'])}")
    for p in rec["poses"]:
        line = f"{p['label']}: command {_pose(p['command'])}"
        if p["attained"] is not None:
            line += (
                f" attained {_pose(p['attained'])}; error {quantity(p['position_error'], 'm')},"
                f" {quantity(p['orientation_error'], 'deg')}"
            )
        elif p["measured"]:
            line += f" attained: none ({p['no_attained_pose']})"
        text.append(line)
    conds = ", ".join(
        " ".join((*_CONDITIONS.get(k, (k, ""))[:1], f"{v:.4g}", _CONDITIONS.get(k, (k, ""))[1])).rstrip()
        for k, v in sorted(rec["conditions"].items())
    )  # fmt: skip
    text.append(f"conditions: {conds or 'none recorded'}")
    text.append(f"events: {len(rec['events'])}" if rec["events"] else "events: none")
    text += [f"  {e['t']:.3f} s {e['kind']}" + (f": {e['detail']}" if e["detail"] else "") for e in rec["events"]]  # fmt: skip
    return [line for t in text for line in wrap(t, width)]


def tum_text(record: TrialRecord, header: str) -> str:
    """The ground truth as TUM lines: ``t x y z qx qy qz qw`` (yaw about z, z = 0)."""
    gt = np.asarray(record.ground_truth, float)
    half = np.radians(gt[:, 3]) / 2.0
    buf = io.StringIO()
    buf.write(f"# {header}\n# t x y z qx qy qz qw (facility frame F; t in s, x y z in m)\n")
    for t, x, y, h in zip(gt[:, 0], gt[:, 1], gt[:, 2], half, strict=True):
        buf.write(f"{t:.9f} {x:.9f} {y:.9f} 0 0 0 {math.sin(h):.12f} {math.cos(h):.12f}\n")
    return buf.getvalue()


def csv_text(record: TrialRecord, header: str) -> str:
    """The ground truth as CSV: ``t,x,y,theta_deg`` (s, m, m, deg), full precision."""
    gt = np.asarray(record.ground_truth, float)
    rows = "".join(f"{t!r},{x!r},{y!r},{th!r}\n" for t, x, y, th in gt.tolist())
    return f"# {header}\nt,x,y,theta_deg\n{rows}"


def plot_trial(trial: Trial, record: TrialRecord, path: str, title: str) -> None:
    """Draw the ground truth against the commanded path (start → command poses) in F, the
    attained poses and the goal tolerance; PNG or SVG by the file's suffix."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    gt = np.asarray(record.ground_truth, float)
    commanded = np.array([trial.start, *trial.command_poses], float)
    fig, ax = plt.subplots(figsize=(7, 6))
    try:
        ax.plot(commanded[:, 0], commanded[:, 1], "--", color="0.4", label="commanded path")
        ax.plot(gt[:, 1], gt[:, 2], color="tab:blue", lw=1.2, label="ground truth")
        for label, (x, y, _) in zip(_labels(trial), trial.command_poses, strict=False):
            ax.add_patch(plt.Circle((x, y), trial.goal_tolerance, fill=False, color="0.7", lw=0.8))
            ax.annotate(label, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=8)
        att = np.asarray(record.attained, float).reshape(-1, 3)
        ok = np.all(np.isfinite(att), axis=1)
        if ok.any():
            ax.plot(att[ok, 0], att[ok, 1], "x", color="tab:red", ms=8, label="attained pose")
        ax.plot(*trial.start[:2], "o", color="0.2", ms=5, label="start")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x in F (m)")
        ax.set_ylabel("y in F (m)")
        ax.set_title(title, fontsize=9)
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=8, loc="best")
        fig.savefig(path, format=Path(path).suffix[1:])
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)


@click.command(name="trial")
@click.argument("run")
@click.argument("trial_ref", metavar="TRIAL_ID")
@click.option("--store", "store_path", default=DEFAULT_STORE, envvar="ISOPLAN_STORE", show_default=True, show_envvar=True, help="The result store: an SQLite file or postgresql://USER@HOST[:PORT]/DB.")  # fmt: skip
@click.option("--json", "as_json", is_flag=True, help="Print the record as JSON (SI units).")
@click.option("--export", "export", type=click.Choice(["tum", "csv"]), default=None, help="Write the ground-truth trajectory as TUM (evo) or CSV.")  # fmt: skip
@click.option("-o", "--out", "out", metavar="FILE", help="File for --export [default: stdout].")
@click.option("--plot", "plot", metavar="FILE", help="Draw the trajectory against the commanded path (.png or .svg).")  # fmt: skip
@click.option("--width", type=click.IntRange(60), default=None, help="Columns to fit (default: the terminal, $COLUMNS, else 80).")  # fmt: skip
def command(run: str, trial_ref: str, store_path: str, as_json: bool, export: str | None, out: str | None, plot: str | None, width: int | None) -> None:  # fmt: skip
    """Show one trial of RUN (id, prefix or 'last'): outcome, attempts, record, attained poses.

    TRIAL_ID may be a unique prefix. --export writes its trajectory, --plot draws it.
    """
    from isoplan.runner.results_layout import output_width

    if plot is not None and Path(plot).suffix.lower() not in PLOT_SUFFIXES:
        raise UsageError(f"--plot {plot}: write a .png or .svg file")
    if out is not None and export is None:
        raise UsageError("-o names the file of --export; add --export tum or --export csv")
    with Store(store_path, readonly=True) as store:
        run_id = store.run(run).id
        row = find_trial(store, run_id, trial_ref)
        record = store.record(run_id, row.trial_id)
        attempts = store.attempts(run_id, row.trial_id)
    if (export or plot) and record is None:
        raise UsageError(f"trial {row.trial_id} of run {run_id} has no stored record ({row.outcome or 'pending'}): nothing to export or plot")  # fmt: skip
    header = f"isoplan trial {row.trial_id} of run {run_id}: {row.clause} {row.configuration_key} #{row.repetition}"  # fmt: skip
    if export is not None:
        assert record is not None
        text = tum_text(record, header) if export == "tum" else csv_text(record, header)
        if out is None:
            click.echo(text, nl=False)
        else:
            write_output(out, text)
            click.echo(f"wrote {out}", err=True)
    if plot is not None:
        assert record is not None
        plot_trial(row.trial(), record, plot, header)
        click.echo(f"wrote {plot}", err=True)
    if export is not None or plot is not None:
        return
    doc = trial_document(row, record, attempts)
    if as_json:
        click.echo(json.dumps(doc, indent=2, allow_nan=False))
        return
    click.echo("\n".join(trial_lines(doc, run_id, width or output_width())))
