"""Run bags that survive a killed writer (issue 17 item 2): every complete trial of an MCAP
cut at any point is recovered, replayed, shown by ``isoplan bag info`` and rewritten by
``isoplan bag repair``."""

from __future__ import annotations

import os
import random
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fakes import fake_record, make_schedule, small_plan
from isoplan.backends.base import BackendOptions
from isoplan.backends.logs.mcap_recover import scan
from isoplan.backends.replay import ReplayBackend
from isoplan.runner.cli import main
from isoplan.runner.commands.bag import inspect

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
N = 8
SAMPLES = 4000
"""Ground-truth samples per trial: several 256 KiB chunks per trial, so kills land mid-trial."""

WRITER = f"""
import sys
sys.path.insert(0, {str(TESTS)!r})
from test_bag_recovery import long_record
from fakes import make_schedule
from isoplan.runner.bag import RunBag
from isoplan.runner.outcomes import Outcome, TrialResult
bag = RunBag(sys.argv[1], "2026-12-14T10:00:00Z")
for t in make_schedule({N}):
    sys.stdin.readline()
    bag.write_trial(TrialResult(t, Outcome.COMPLETED, "", "2026-12-14T10:00:01Z", "2026-12-14T10:00:02Z", long_record(t)))
    print(bag.path.stat().st_size, flush=True)
bag.close()
"""


def long_record(trial):  # type: ignore[no-untyped-def]
    """fake_record with a long ground truth (deterministic per trial)."""
    rec = fake_record(trial)
    t = np.linspace(0.0, 5.0, SAMPLES)
    rec.ground_truth = np.column_stack([t, np.interp(t, rec.ground_truth[:, 0], rec.ground_truth[:, 1]), np.interp(t, rec.ground_truth[:, 0], rec.ground_truth[:, 2]), np.full(SAMPLES, float(trial.seed % 90))])  # fmt: skip
    rec.odometry = None
    return rec


def write_cut_bag(path: Path, trials: list, cut: int) -> bytes:  # type: ignore[type-arg]
    """A run bag of ``trials`` (long records) with its last ``cut`` bytes (summary and
    footer) removed; returns the complete file's bytes."""
    from isoplan.runner.bag import RunBag
    from isoplan.runner.outcomes import Outcome, TrialResult

    bag = RunBag(path, "2026-12-14T10:00:00Z")
    for t in trials:
        bag.write_trial(TrialResult(t, Outcome.COMPLETED, "", "2026-12-14T10:00:01Z", "2026-12-14T10:00:02Z", long_record(t)))  # fmt: skip
    bag.close()
    full = path.read_bytes()
    path.write_bytes(full[: len(full) - cut])
    return full


def complete_trials(path: Path) -> list[str]:
    """Trial ids with both markers in the readable part (what ``isoplan bag info`` lists)."""
    return [t["trial_id"] for t in inspect(path)["trials"] if t.get("complete")]


def replayed_ground_truth(path: Path, trials: list) -> dict[str, np.ndarray]:  # type: ignore[type-arg]
    backend = ReplayBackend(BackendOptions(plan=None, settings={"log": str(path)}))
    backend.open()
    return {t.trial_id: backend.execute(t, deadline=10.0).ground_truth for t in trials}


def check_recovered(path: Path, at_least: int, at_most: int) -> list[str]:
    """The complete trials are a prefix of the schedule, of length in [at_least, at_most],
    and each replays with exactly the ground truth written."""
    trials = make_schedule(N)
    ids = complete_trials(path)
    assert ids == [t.trial_id for t in trials[: len(ids)]]
    assert at_least <= len(ids) <= at_most, (ids, at_least, at_most)
    if ids:
        got = replayed_ground_truth(path, trials[: len(ids)])
        for t in trials[: len(ids)]:
            np.testing.assert_allclose(got[t.trial_id], long_record(t).ground_truth, rtol=0, atol=1e-9)  # fmt: skip
    return ids


@pytest.mark.parametrize("seed", range(4))
def test_a_writer_killed_at_random_points_leaves_every_complete_trial(tmp_path: Path, seed: int) -> None:  # fmt: skip
    rng = random.Random(seed)
    path = tmp_path / "run.mcap"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=ROOT)  # fmt: skip
    assert proc.stdin is not None and proc.stdout is not None
    k = rng.randrange(0, N)
    sizes = []
    for _ in range(k):
        proc.stdin.write("\n")
        proc.stdin.flush()
        sizes.append(int(proc.stdout.readline()))
    # one more trial begins; the kill lands before, inside or after it (bytes measured so far)
    proc.stdin.write("\n")
    proc.stdin.flush()
    before = path.stat().st_size if path.exists() else 0
    target = before + rng.randrange(0, 400_000)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not select.select([proc.stdout], [], [], 0.001)[0]:
        if path.exists() and path.stat().st_size >= target:
            break
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    if not path.exists():
        assert k == 0
        return
    check_recovered(path, k, k + 1)


def test_a_finished_bag_cut_at_random_bytes(tmp_path: Path) -> None:
    from isoplan.runner.bag import RunBag
    from isoplan.runner.outcomes import Outcome, TrialResult
    from mcap.reader import make_reader

    path = tmp_path / "run.mcap"
    bag = RunBag(path, "2026-12-14T10:00:00Z")
    trials = make_schedule(N)
    for t in trials:
        bag.write_trial(TrialResult(t, Outcome.COMPLETED, "", "2026-12-14T10:00:01Z", "2026-12-14T10:00:02Z", long_record(t)))  # fmt: skip
    bag.close()
    data = path.read_bytes()
    # independent expectation from the complete file's own index: a trial is whole in a cut
    # file when the chunk holding its end marker ends before the cut
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        marker_channel = next(i for i, c in summary.channels.items() if c.topic == "/isoplan/trial")
        ends = sorted(m.log_time for _, c, m in reader.iter_messages(topics=["/isoplan/trial"]) if b'"end"' in m.data)  # fmt: skip
        chunk_end = [
            next(ci.chunk_start_offset + ci.chunk_length for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
                 if marker_channel in ci.message_index_offsets and ci.message_start_time <= e <= ci.message_end_time)
            for e in ends
        ]  # fmt: skip
    assert inspect(path)["truncated"] is False
    rng = random.Random(17)
    cuts = [rng.randrange(8, len(data)) for _ in range(12)] + [chunk_end[2], chunk_end[2] - 1, len(data) - 1]  # fmt: skip
    for b in cuts:
        cut = tmp_path / f"cut-{b}.mcap"
        cut.write_bytes(data[:b])
        expected = sum(1 for e in chunk_end if e <= b)
        ids = check_recovered(cut, expected, expected)
        rec = scan(cut)
        assert rec.truncated and rec.readable_bytes <= b
        if ids:
            assert "recovered" in rec.describe() and str(rec.messages) in rec.describe()


def test_bag_repair_rewrites_a_valid_mcap_and_keeps_the_original(tmp_path: Path, capsys) -> None:
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    path = tmp_path / "run.mcap"
    full = write_cut_bag(path, make_schedule(3), 3000)  # the summary and footer are gone
    before = scan(path)
    assert before.truncated and before.messages > 0
    real = main
    assert real(["bag", "info", str(path)]) == 0
    assert "cut short" in capsys.readouterr().out
    code = real(["bag", "repair", str(path)])
    out = capsys.readouterr().out
    assert code == 0 and f"recovered {before.messages} messages" in out
    assert (tmp_path / "run.mcap.cut").read_bytes() == full[: len(full) - 3000]
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics.message_count == before.messages
    with AnyReader([path]) as reader:  # rosbags opens it (footer and summary are valid)
        assert sum(1 for _ in reader.messages()) == before.messages
    assert real(["bag", "repair", str(path)]) == 0
    assert "nothing to repair" in capsys.readouterr().out
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap at all")
    assert real(["bag", "info", str(tmp_path / "junk.mcap")]) == 2
    assert "not a readable MCAP" in capsys.readouterr().err
    assert real(["bag", "repair", str(tmp_path / "missing.mcap")]) == 2


def test_replay_of_a_killed_and_resumed_run_uses_every_trial(tmp_path: Path) -> None:
    plan = small_plan(tmp_path, trials=6)
    store = tmp_path / "s.db"
    env = {**os.environ, "PYTHONPATH": str(TESTS)}
    cmd = [sys.executable, "-m", "isoplan.runner.cli", "run", str(plan), "--backend", "fakes:FakeBackend", "--store", str(store), "-o", "sleep=0.05"]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    runs = tmp_path / "s-runs"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:  # kill once a few trials are in
        bags = list(runs.glob("*.mcap"))
        if bags and bags[0].stat().st_size > 20_000:
            break
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate()
    assert proc.returncode == -signal.SIGKILL  # killed mid-run, not finished
    resumed = subprocess.run([*cmd, "--resume", "last"], cwd=ROOT, env=env, capture_output=True, text=True)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    replay = subprocess.run([sys.executable, "-m", "isoplan.runner.cli", "run", str(plan), "--backend", "replay", "--log", str(runs), "--store", str(tmp_path / "r.db")], cwd=ROOT, capture_output=True, text=True)  # fmt: skip
    # every trial replays (the fake's records have no standstill, so no pose result: exit 4)
    assert replay.returncode in (0, 4), replay.stdout + replay.stderr
    assert "run completed: 12 completed" in replay.stdout


def test_replaying_a_recovered_bag_says_so_once_on_the_terminal(tmp_path: Path, capsys) -> None:  # fmt: skip
    """The recovery note is in every record's notes, and printed once on stderr."""
    path = tmp_path / "run.mcap"
    trials = make_schedule(3)
    write_cut_bag(path, trials, 3000)  # the summary and footer are gone
    recovered = scan(path)
    assert recovered.truncated and recovered.messages > 0
    backend = ReplayBackend(BackendOptions(plan=None, settings={"log": str(path)}))
    backend.open()
    records = [backend.execute(t, deadline=10.0) for t in trials]
    err = capsys.readouterr().err
    line = f"recovered {recovered.messages} messages from {recovered.chunks} complete chunks"
    assert err.count(line) == 1 and err.count("warning:") == 1, err
    assert f"warning: {path}: MCAP cut short" in err
    assert all(any(line in n for n in r.extras["replay"]["notes"]) for r in records)
    ReplayBackend(BackendOptions(plan=None, settings={"log": str(tmp_path)})).open()  # a directory
    assert capsys.readouterr().err.count(line) == 1
    backend.close()


def test_a_complete_bag_prints_no_warning(tmp_path: Path, capsys) -> None:
    path = tmp_path / "run.mcap"
    write_cut_bag(path, make_schedule(1), 0)
    ReplayBackend(BackendOptions(plan=None, settings={"log": str(path)})).open()
    assert capsys.readouterr().err == ""
