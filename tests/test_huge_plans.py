"""Plans of any allowed size (issue 17 item 4): the schedule is streamed (compile --json and
--jsonl, the run's start-up into the store), Ctrl-C stops the start-up at every phase and
leaves a run that resumes, in bounded memory."""

from __future__ import annotations

import json
import os
import queue
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import yaml
from isoplan.runner.cli import main
from isoplan.spec.compiler import compile_plan, stream_plan
from isoplan.spec.plan import load_plan

ROOT = Path(__file__).resolve().parents[1]
TESTS = ROOT / "tests"


def big_plan(tmp_path: Path, trials: int) -> Path:
    """plans/full.yaml reduced to clause 5 (6 configurations) with ``trials`` each."""
    data = yaml.safe_load((ROOT / "plans" / "full.yaml").read_text())
    data["tests"] = {"pose": {"trials": trials}}
    path = tmp_path / "big.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_stream_json_and_jsonl_equal_the_in_memory_schedule(tmp_path: Path, capsys) -> None:
    for plan in (ROOT / "plans" / "full.yaml", big_plan(tmp_path, 500)):
        schedule = compile_plan(load_plan(plan))
        expected = schedule.to_json()
        assert [t.to_json() for t in stream_plan(load_plan(plan))] == expected["trials"]
        assert main(["compile", str(plan), "--json"]) == 0
        assert json.loads(capsys.readouterr().out) == expected
        out = tmp_path / "s.jsonl"
        assert main(["compile", str(plan), "--jsonl", "-o", str(out)]) == 0
        head, *lines = out.read_text().splitlines()
        header = json.loads(head)
        assert header["trials"] == len(lines) == len(schedule.trials)
        assert {k: header[k] for k in ("plan_hash", "plan", "defaults_used")} == {k: expected[k] for k in ("plan_hash", "plan", "defaults_used")}  # fmt: skip
        assert [json.loads(x) for x in lines] == expected["trials"]
    assert main(["compile", str(plan), "--json", "--jsonl"]) == 2


class _Run:
    """``isoplan run`` of a plan on the fake backend as a subprocess: its stdout lines with the
    time each arrived, SIGINT, and the exit code, wall time and peak RSS."""

    def __init__(self, plan: Path, store: Path, *extra: str) -> None:
        env = {**os.environ, "PYTHONPATH": str(TESTS)}
        cmd = [sys.executable, "-m", "isoplan.runner.cli", "run", str(plan), "--backend", "fakes:FakeBackend", "--store", str(store), "--accept-deviations", "--no-bag", *extra]  # fmt: skip
        self.proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
        self.lines: queue.Queue[tuple[float, str]] = queue.Queue()
        self.out: list[str] = []
        self.peak_kb = 0
        threading.Thread(target=self._read, daemon=True).start()
        threading.Thread(target=self._watch_memory, daemon=True).start()

    def _watch_memory(self) -> None:
        """The child's peak RSS (``VmHWM``, its own address space: ``wait4``'s ``ru_maxrss``
        would also count this process, from which the child was forked)."""
        status = Path(f"/proc/{self.proc.pid}/status")
        while self.proc.returncode is None:
            try:
                text = status.read_text()
            except OSError:
                return
            for line in text.splitlines():
                if line.startswith("VmHWM:"):
                    self.peak_kb = max(self.peak_kb, int(line.split()[1]))
            time.sleep(0.01)

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put((time.monotonic(), line))

    def wait_for(self, text: str, count: int = 1, timeout: float = 600) -> list[tuple[float, str]]:
        """The first ``count`` lines containing ``text`` (time, line), as they arrive."""
        seen: list[tuple[float, str]] = []
        deadline = time.monotonic() + timeout
        while len(seen) < count:
            stamp, line = self.lines.get(timeout=max(0.0, deadline - time.monotonic()))
            self.out.append(line)
            if text in line:
                seen.append((stamp, line))
        return seen

    def interrupt(self, timeout: float = 120) -> tuple[int, float, float, str]:
        """SIGINT; (exit code, seconds to exit, peak RSS MB, stderr)."""
        sent = time.monotonic()
        self.proc.send_signal(signal.SIGINT)
        while True:
            pid, status = os.waitpid(self.proc.pid, os.WNOHANG)
            if pid:
                break
            assert time.monotonic() - sent < timeout, "the run did not stop"
            time.sleep(0.01)
        stopped = time.monotonic() - sent
        self.proc.returncode = os.waitstatus_to_exitcode(status)
        assert self.proc.stderr is not None
        err = self.proc.stderr.read()
        time.sleep(0.2)  # the reader thread drains what was written before the exit
        while not self.lines.empty():
            self.out.append(self.lines.get()[1])
        return self.proc.returncode, stopped, self.peak_kb / 1024, err


def _teardown_seconds() -> float:
    """Wall time of a fresh interpreter importing what ``isoplan run`` imports and exiting
    (best of 3): how slow start-up and exit are on this machine right now."""
    code = "import isoplan.runner.commands.run, isoplan.runner.execute, fakes"
    env = {**os.environ, "PYTHONPATH": str(TESTS)}
    best = float("inf")
    for _ in range(3):
        t0 = time.monotonic()
        subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, check=True)
        best = min(best, time.monotonic() - t0)
    return best


def _seconds_per_batch(lines: list[tuple[float, str]]) -> float:
    """The storing rate two progress lines show: seconds per 1,000 trials stored."""
    (t0, a), (t1, b) = lines[-2:]
    n0, n1 = (int(x.split(": ")[1].split(" of ")[0].replace(",", "")) for x in (a, b))
    return (t1 - t0) / max(n1 - n0, 1) * 1000


def test_the_maximum_plan_starts_in_bounded_memory_and_stops_on_sigint_at_each_phase(tmp_path: Path) -> None:  # fmt: skip
    """``trials: 100000`` x 6 configurations: SIGINT while the schedule is stored leaves a
    hidden not-started run that --resume completes; SIGINT at the first trials leaves a
    resumable interrupted run; each stop within 2 s (or a few batches on a slow machine),
    peak RSS <= 500 MB, the store sound."""
    plan = big_plan(tmp_path, 100_000)
    store = tmp_path / "s.db"
    first = _Run(plan, store)
    progress = first.wait_for("storing the schedule: ", count=2)
    # 2 s; on a loaded machine the measured time of a few batches, or of an interpreter's exit
    limit = max(2.0, 4 * _seconds_per_batch(progress), 3 * _teardown_seconds())
    code, stopped, rss, err = first.interrupt()
    assert code == 130 and "Traceback" not in err, err
    assert stopped < limit, (stopped, limit)
    assert rss <= 500, rss
    (line,) = [x for x in first.out if x.startswith("interrupted while storing the schedule")]
    run_id = line.split("run ")[1].split(" ")[0]
    with sqlite3.connect(store) as db:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        assert db.execute("SELECT id, status FROM runs").fetchall() == [(run_id, "not_started")]
        stored, last = db.execute("SELECT COUNT(*), MAX(position) FROM trials").fetchone()
    assert 0 < stored < 600_000 and stored % 1000 == 0 and last == stored - 1
    resumed = _Run(plan, store, "--resume", run_id)
    resumed.wait_for(f"{stored:,} of its 600,000 trials were stored; storing the rest")
    resumed.wait_for("schedule stored: 600,000 trials")
    resumed.wait_for("[     1/600000] pose")  # the first trial ran
    limit = max(2.0, 3 * _teardown_seconds())
    code, stopped, rss, err = resumed.interrupt()
    assert code == 130 and "Traceback" not in err, err
    assert stopped < limit, (stopped, limit)
    assert rss <= 500, rss
    assert any("run interrupted:" in x for x in resumed.out), resumed.out
    with sqlite3.connect(store) as db:
        assert db.execute("SELECT status FROM runs").fetchall() == [("interrupted",)]
        assert db.execute("SELECT COUNT(*), COUNT(DISTINCT position), MAX(position) FROM trials").fetchone() == (600_000, 600_000, 599_999)  # fmt: skip
        done = db.execute("SELECT COUNT(*) FROM trials WHERE outcome IS NOT NULL").fetchone()[0]
    assert done >= 1
    ids = [t.trial_id for t in stream_plan(load_plan(plan))]  # the same schedule, in order
    with sqlite3.connect(store) as db:
        assert [r[0] for r in db.execute("SELECT trial_id FROM trials ORDER BY position")] == ids
