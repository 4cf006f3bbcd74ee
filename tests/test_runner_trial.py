"""``isoplan trial RUN TRIAL_ID``: the record of one trial, its trajectory exported as TUM or
CSV (round-tripping through the replay backend to the same results) and its plot."""

from __future__ import annotations

import json
import math
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from fakes import small_plan
from isoplan.runner.cli import main
from isoplan.runner.store import Store

FAKE = "fakes:FakeBackend"


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def fake_run(tmp_path: Path, capsys) -> tuple[Path, str, list[str]]:
    store = tmp_path / "s.db"
    script = json.dumps({"order:0": ["abort"], "order:1": ["robot"], "order:4": ["abort"] * 3})
    assert main(["run", str(small_plan(tmp_path)), "--backend", FAKE, "--store", str(store), "--no-bag", "-o", f"script={script}"]) == 0  # fmt: skip
    capsys.readouterr()
    with sqlite3.connect(store) as db:
        rid = db.execute("SELECT id FROM runs").fetchone()[0]
        ids = [t for (t,) in db.execute("SELECT trial_id FROM trials ORDER BY position")]
    return store, rid, ids


def test_trial_shows_outcome_attempts_record_poses_conditions_events(fake_run, capsys) -> None:
    store, rid, ids = fake_run
    code, out, err = run_cli(capsys, "trial", rid, ids[0][:6], "--store", str(store))
    assert code == 0, err
    with Store(store, readonly=True) as db:
        record = db.record(rid, ids[0])
        trial = next(r for r in db.trials(rid) if r.trial_id == ids[0]).trial()
    lines = out.splitlines()
    assert lines[0] == f"trial {ids[0]} of run {rid}"
    assert "outcome: completed, 2 attempts" in out
    assert "attempt 1: infrastructure_error" in out and "attempt 2: completed" in out
    got, cmd = record.attained[0], trial.command_poses[0]
    error_mm = math.hypot(got[0] - cmd[0], got[1] - cmd[1]) * 1000
    assert f"attained ({got[0]:.4f} m, {got[1]:.4f} m, {got[2]:.3f}°)" in out
    assert f"error {error_mm:.2f} mm" in out
    assert "conditions: humidity 40 %, illuminance 450 lx, temperature 22 °C" in out
    assert f"{record.events[0].t:.3f} s goal_reached" in out
    assert f"{len(record.ground_truth)} ground-truth samples" in out
    assert all(len(line) <= 80 for line in lines)

    code, out, _ = run_cli(capsys, "trial", rid, ids[0], "--store", str(store), "--json")
    doc = json.loads(out)
    assert [a["outcome"] for a in doc["attempts"]] == ["infrastructure_error", "completed"]
    assert doc["record"]["poses"][0]["position_error"] == pytest.approx(error_mm / 1000)

    code, out, _ = run_cli(capsys, "trial", rid, ids[1], "--store", str(store))
    out = " ".join(line.strip() for line in out.splitlines())  # undo the wrapping
    assert "outcome: failed_by_robot (robot reported: localisation lost), 1 attempt" in out
    assert "attained: none (no ground truth was recorded)" in out  # the results' reason
    assert "s aborted_by_robot: robot reported: localisation lost" in out


def test_a_trial_without_a_record_and_bad_references(fake_run, capsys, tmp_path: Path) -> None:
    store, rid, ids = fake_run
    code, out, _ = run_cli(capsys, "trial", rid, ids[4], "--store", str(store))
    assert code == 0 and "outcome: infrastructure_error" in out and "record: none stored" in out
    code, _, err = run_cli(capsys, "trial", rid, ids[4], "--store", str(store), "--export", "tum")
    assert code == 2 and "has no stored record (infrastructure_error)" in err
    code, _, err = run_cli(capsys, "trial", rid, "zzzz", "--store", str(store))
    assert code == 2 and f"run {rid} has no trial 'zzzz'" in err
    code, _, err = run_cli(capsys, "trial", rid, ids[0], "--store", str(store), "--plot", str(tmp_path / "x.pdf"))  # fmt: skip
    assert code == 2 and "write a .png or .svg file" in err
    code, _, err = run_cli(capsys, "trial", rid, ids[0], "--store", str(store), "-o", "x.txt")
    assert code == 2 and "add --export" in err
    code, _, err = run_cli(capsys, "trial", rid, ids[0], "--store", str(store), "--export", "csv", "-o", "/proc/x.csv")  # fmt: skip
    assert code == 2 and "cannot write /proc/x.csv" in err


def test_exports_are_the_stored_ground_truth(fake_run, capsys, tmp_path: Path) -> None:
    store, rid, ids = fake_run
    with Store(store, readonly=True) as db:
        gt = db.record(rid, ids[0]).ground_truth
    code, out, _ = run_cli(capsys, "trial", rid, ids[0], "--store", str(store), "--export", "tum")
    assert code == 0
    tum = np.loadtxt(out.splitlines(), comments="#")
    assert tum.shape == (len(gt), 8)
    assert np.allclose(tum[:, :3], gt[:, :3], atol=1e-9) and np.all(tum[:, 3:6] == 0)
    yaw = np.degrees(2 * np.arctan2(tum[:, 6], tum[:, 7]))
    assert np.allclose(yaw, gt[:, 3], atol=1e-9)
    target = tmp_path / "t.csv"
    assert main(["trial", rid, ids[0], "--store", str(store), "--export", "csv", "-o", str(target)]) == 0  # fmt: skip
    table = np.loadtxt(target, delimiter=",", comments="#", skiprows=2)
    assert target.read_text().splitlines()[1] == "t,x,y,theta_deg"
    assert np.array_equal(table, gt)  # full precision


def test_plot_draws_the_trajectory_against_the_commanded_path(fake_run, capsys, tmp_path: Path) -> None:  # fmt: skip
    store, rid, ids = fake_run
    svg, png = tmp_path / "t.svg", tmp_path / "t.png"
    for path in (svg, png):
        code, _, err = run_cli(capsys, "trial", rid, ids[0], "--store", str(store), "--plot", str(path))  # fmt: skip
        assert code == 0 and f"wrote {path}" in err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = svg.read_text()
    for label in ("commanded path", "ground truth", "attained pose", "P1"):
        assert label in text


def _replay_manifest(store: Path, rid: str, out: Path, fmt: str) -> Path:
    """Export every trial of the run as ``fmt`` and list them in a replay manifest."""
    entries = []
    for tid in [r.trial_id for r in Store(store, readonly=True).trials(rid)]:
        path = out / f"{tid}.{'txt' if fmt == 'tum' else 'csv'}"
        assert main(["trial", rid, tid, "--store", str(store), "--export", fmt, "-o", str(path)]) == 0  # fmt: skip
        with Store(store, readonly=True) as db:
            rec = db.record(rid, tid)
        entries.append(f"- {{trial: '{tid}', file: {path.name}, termination: {rec.termination}, duration: {rec.duration!r}}}")  # fmt: skip
    manifest = out / "manifest.yaml"
    manifest.write_text("\n".join(entries) + "\n")
    return manifest


@pytest.mark.drake
@pytest.mark.parametrize("fmt", ["tum", "csv"])
def test_an_export_replays_to_the_same_results(tmp_path: Path, capsys, fmt: str) -> None:
    """Simulated trials, exported one by one, replayed: the same clause-5 results."""
    plan = str(small_plan(tmp_path, trials=3))
    live, replayed = tmp_path / "live.db", tmp_path / "replay.db"
    assert main(["run", plan, "--store", str(live), "--no-bag"]) == 0
    rid = Store(live, readonly=True).runs()[0].id
    manifest = _replay_manifest(live, rid, tmp_path, fmt)
    assert main(["run", plan, "--backend", "replay", "--log", str(manifest), "--store", str(replayed), "--no-bag"]) == 0  # fmt: skip
    capsys.readouterr()
    with Store(live, readonly=True) as a, Store(replayed, readonly=True) as b:
        ma = {(m.configuration, m.name): m for m in a.metrics(rid)}
        mb = {(m.configuration, m.name): m for m in b.metrics(b.runs()[0].id)}
    assert set(ma) == set(mb) and len(ma) == 8
    for key, m in ma.items():
        assert mb[key].value == pytest.approx(m.value, rel=1e-6, abs=1e-9), key
        assert mb[key].n == m.n


def test_matplotlib_is_imported_only_to_plot(fake_run, tmp_path: Path) -> None:
    import subprocess
    import sys

    store, rid, ids = fake_run
    code = (
        "import sys\n"
        "from isoplan.runner.cli import main\n"
        f"rc = main(['trial', {rid!r}, {ids[0]!r}, '--store', {str(store)!r}, '--export', 'tum', '-o', 'x.txt'])\n"  # fmt: skip
        "rc += main(['results', 'last', '--store', " + repr(str(store)) + "])\n"
        "print('RESULT', rc, 'matplotlib' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, check=True)  # fmt: skip
    assert out.stdout.splitlines()[-1] == "RESULT 0 False", out.stdout + out.stderr
