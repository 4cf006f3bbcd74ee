"""Where a run stands: a live bar on a terminal, a few plain lines otherwise.

Plain (a pipe, a log file): a line for the first trial of each clause, every tenth of the
run, every trial that did not complete (with its reason) and the last trial.

Shows trials done / total, the current clause and configuration, the ETA and the count
per outcome. Implements ``isoplan.runner.execute.Observer``.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO

from isoplan.runner.execute import Observer
from isoplan.runner.outcomes import Outcome, TrialResult
from isoplan.spec.trial import Trial

_SHORT = {
    Outcome.COMPLETED: "ok",
    Outcome.FAILED_BY_ROBOT: "robot",
    Outcome.INFRASTRUCTURE_ERROR: "infra",
    Outcome.INVALID_CONDITIONS: "cond",
    Outcome.SKIPPED: "skip",
}


def _counts_text(counts: Counter[str]) -> str:
    return " ".join(f"{_SHORT[o]}={counts[o.value]}" for o in Outcome if counts[o.value])


class PlainProgress(Observer):
    """Lines such as ``[ 12/200] pose straight/none #3: completed``: see the module."""

    STEPS = 10
    """Lines at every 1/STEPS of the run (besides new clauses, failures and the end)."""

    def __init__(self, out: TextIO) -> None:
        self.out = out
        self.counts: Counter[str] = Counter()
        self.total = 0
        self.done = 0
        self._t0 = time.monotonic()
        self._done_here = 0
        self._clause: str | None = None

    def start(self, total: int, counts: dict[str, int]) -> None:
        self.total = total
        self.counts.update({k: v for k, v in counts.items() if k != "pending"})
        self.done = sum(v for k, v in counts.items() if k not in ("pending", "skipped"))
        if self.done:
            self.note(f"resuming: {self.done} of {total} trials already stored")

    def trial_finished(self, result: TrialResult) -> None:
        self.counts[result.outcome.value] += 1
        self.done += result.outcome is not Outcome.SKIPPED
        self._done_here += 1
        t = result.trial
        step = max(1, -(-self.total // self.STEPS))
        new_clause, self._clause = t.clause != self._clause, t.clause
        if not (
            new_clause
            or result.outcome is not Outcome.COMPLETED
            or self.done % step == 0
            or self.done >= self.total
        ):
            return
        why = f" ({result.reason})" if result.reason else ""
        width = len(str(self.total))
        self._write(
            f"[{self.done:>{width}}/{self.total}] {t.clause} {t.configuration_key} "
            f"#{t.repetition}: {result.outcome.value}{why}  [{_counts_text(self.counts)}]  "
            f"eta {self.eta()}"
        )

    def _write(self, line: str) -> None:
        self.out = _write_line(self.out, line)  # type: ignore[assignment]

    def eta(self) -> str:
        if not self._done_here:
            return "?"
        rate = (time.monotonic() - self._t0) / self._done_here
        return _duration(rate * max(0, self.total - self.done))

    def note(self, text: str) -> None:
        self._write(text)

    @contextmanager
    def paused(self) -> Iterator[None]:
        yield


class LiveProgress(PlainProgress):
    """A rich live bar with the current trial, ETA and outcome counts (terminals only)."""

    def __init__(self, out: TextIO) -> None:
        super().__init__(out)
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.console = Console(file=out)
        self._bar = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TextColumn("eta"),
            TimeRemainingColumn(),
            TextColumn("{task.fields[counts]}"),
            console=self.console,
            transient=False,
        )
        self._task = self._bar.add_task("starting", total=1, counts="")

    def start(self, total: int, counts: dict[str, int]) -> None:
        super().start(total, counts)
        self._bar.update(
            self._task, total=total, completed=self.done, counts=_counts_text(self.counts)
        )
        self._bar.start()

    def trial_started(self, trial: Trial) -> None:
        self._bar.update(
            self._task, description=f"{trial.clause} {trial.configuration_key} #{trial.repetition}"
        )

    def trial_finished(self, result: TrialResult) -> None:
        self.counts[result.outcome.value] += 1
        self.done += result.outcome is not Outcome.SKIPPED
        self._done_here += 1
        if result.outcome is not Outcome.COMPLETED:
            t = result.trial
            self.console.print(
                f"{t.trial_id} {t.clause} {t.configuration_key} #{t.repetition}: "
                f"{result.outcome.value} {result.reason}",
                markup=False,
                highlight=False,
            )
        self._bar.update(self._task, completed=self.done, counts=_counts_text(self.counts))

    def note(self, text: str) -> None:
        self.console.print(text, markup=False, highlight=False)

    @contextmanager
    def paused(self) -> Iterator[None]:
        self._bar.stop()
        try:
            yield
        finally:
            self._bar.start()

    def stop(self) -> None:
        self._bar.stop()


class ScheduleProgress:
    """Lines while a run's schedule is being stored (``Store.create_run(progress=...)``):
    ``storing the schedule: 12,000 of 600,000 trials (2%), eta 0:41``, at most one every
    ``INTERVAL`` seconds, so a small schedule prints nothing; then ``schedule stored``."""

    INTERVAL = 1.0

    def __init__(self, out: TextIO, total: int, done: int = 0) -> None:
        self.out = out
        self.total = total
        self.done_before = done
        self._t0 = self._last = time.monotonic()
        self.lines = 0

    def __call__(self, stored: int) -> None:
        t = time.monotonic()
        if t - self._last < self.INTERVAL or stored >= self.total:
            return
        self._last = t
        rate = (t - self._t0) / max(stored - self.done_before, 1)
        eta = _duration(rate * (self.total - stored))
        self._write(f"storing the schedule: {stored:,} of {self.total:,} trials ({100 * stored // max(self.total, 1)}%), eta {eta}")  # fmt: skip

    def done(self) -> None:
        if self.lines:
            self._write(f"schedule stored: {self.total:,} trials in {_duration(time.monotonic() - self._t0)}")  # fmt: skip

    def _write(self, line: str) -> None:
        self.out = _write_line(self.out, line)  # type: ignore[assignment]
        self.lines += 1


def make_progress(out: TextIO | None = None, *, live: bool | None = None) -> PlainProgress:
    """A live bar when ``out`` is a terminal (or ``live``), plain lines otherwise."""
    out = out or sys.stdout
    if live is None:
        live = out.isatty()
    return LiveProgress(out) if live else PlainProgress(out)


def _write_line(out: TextIO | None, line: str) -> TextIO | None:
    """Print ``line`` wrapped to the output's width (at spaces, never inside a word); the
    output, or None once it is closed (e.g. ``| head``: a closed output never stops the run,
    and is not written to again)."""
    if out is None:
        return None
    from isoplan.runner.results_layout import output_width, wrap

    try:
        out.write("\n".join(wrap(line, output_width())) + "\n")
        out.flush()
    except (OSError, ValueError):
        return None
    return out


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"
