"""``--jobs N``: worker processes, each with its own backend instance, for parallel backends.

Each worker opens one backend and runs the trials the parent sends it, one at a time, with
the same ``execute_trial`` (set-up and the backend's own requests auto-confirmed, retries,
deadline) as a serial run; the parent alone writes the store. Only backends without an
operator may run here: nobody could answer a prompt in a worker. Results depend only on each trial (its seed), so a run
with ``--jobs 2`` stores the same records and metrics as with ``--jobs 1``. A worker that
dies or overruns its deadline is replaced and its trial counts an infrastructure attempt.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import threading
import time
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from multiprocessing.connection import Connection, wait
from typing import Any

from isoplan.runner.execute import (
    BackendFactory,
    Observer,
    RunSettings,
    StopController,
    _open,
    deadline_for,
    execute_trial,
)
from isoplan.runner.outcomes import Attempt, Outcome, TrialResult
from isoplan.runner.prompts import OperatorLine, auto_asker, auto_confirmer
from isoplan.runner.store import now
from isoplan.spec.errors import BackendUnavailable, UsageError
from isoplan.spec.trial import Trial

HARD_KILL_SLACK = 30.0
"""Seconds past a trial's deadline after which the parent kills an unresponsive worker."""


def _worker_main(conn: Connection, factory: BackendFactory, settings: RunSettings) -> None:
    """Worker process: open the backend, then execute trials until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides what Ctrl-C means
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    line = OperatorLine(auto_asker("auto"))
    try:
        backend = _open(factory(line))
    except Exception as exc:
        conn.send(("fatal", f"{type(exc).__name__}: {exc}" if not str(exc) else str(exc)))
        return
    confirm = auto_confirmer("auto")
    conn.send(("ready", None))
    try:
        while True:
            message = conn.recv()
            if message is None:
                break
            trial = Trial.from_json(message)
            result, backend = execute_trial(
                backend, trial, settings, confirm, restart=lambda: _open(factory(line)), line=line
            )
            conn.send(("result", result))
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        pass
    finally:
        backend.close()


@dataclass
class _Worker:
    process: Any
    conn: Connection
    trial: Trial | None = None
    since: float = 0.0
    ready: bool = False


class WorkerPool:
    """N spawned worker processes (context manager; exiting terminates any still running)."""

    def __init__(self, factory: BackendFactory, settings: RunSettings) -> None:
        if factory.backend_class().operator:
            raise UsageError(
                f"backend '{factory.backend_class().name}' needs an operator; it cannot run in "
                f"--jobs {settings.jobs} worker processes"
            )
        self.factory = factory
        self.settings = settings
        self._ctx = mp.get_context("spawn")
        self._workers: list[_Worker] = []

    def __enter__(self) -> WorkerPool:
        for _ in range(self.settings.jobs):
            self._workers.append(self._spawn())
        return self

    def __exit__(self, *exc: object) -> None:
        for w in self._workers:
            if w.process.is_alive():
                try:
                    if w.trial is None:
                        w.conn.send(None)
                except (OSError, BrokenPipeError):
                    pass
        deadline = time.monotonic() + 5.0
        for w in self._workers:
            if w.trial is not None:
                w.process.terminate()  # abandoning its trial: it stays pending
            w.process.join(max(0.0, deadline - time.monotonic()))
            if w.process.is_alive():
                w.process.kill()
                w.process.join()
            w.conn.close()
        self._workers.clear()

    def _spawn(self) -> _Worker:
        parent, child = self._ctx.Pipe()
        process = self._ctx.Process(
            target=_worker_main, args=(child, self.factory, self.settings), daemon=True
        )
        # a Ctrl-C at the terminal reaches the whole process group: the worker inherits an
        # ignored SIGINT from its first instruction on (the parent decides what it means)
        main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            process.start()
        finally:
            if main:
                signal.signal(signal.SIGINT, previous)
        child.close()
        return _Worker(process, parent)

    def _replace(self, w: _Worker) -> int | None:
        """Replace a dead or hung worker; return the old one's exit code."""
        w.process.join(1.0)
        if w.process.is_alive():
            w.process.kill()
            w.process.join()
        w.conn.close()
        self._workers[self._workers.index(w)] = self._spawn()
        return w.process.exitcode

    def run(
        self, trials: Sequence[Trial], controller: StopController, observer: Observer
    ) -> Iterator[TrialResult]:
        """Execute ``trials`` on the workers; yield each result as it arrives."""
        queue: deque[Trial] = deque(trials)
        lost: dict[str, list[Attempt]] = {}
        while True:
            if not controller.stop_requested:
                for w in self._workers:
                    if w.ready and w.trial is None and queue:
                        w.trial, w.since = queue.popleft(), time.monotonic()
                        observer.trial_started(w.trial)
                        w.conn.send(w.trial.to_json())
            busy = [w for w in self._workers if w.trial is not None or not w.ready]
            if not busy or (
                controller.stop_requested and all(w.trial is None for w in self._workers)
            ):
                return
            with controller.interruptible():
                ready = wait(
                    [w.conn for w in busy] + [w.process.sentinel for w in busy], timeout=1.0
                )
            for w in list(busy):
                if w.conn in ready:
                    try:
                        kind, payload = w.conn.recv()
                    except (EOFError, OSError):
                        kind, payload = "died", None
                elif w.process.sentinel in ready:
                    kind, payload = "died", None
                elif w.trial is not None and time.monotonic() - w.since > deadline_for(w.trial, self.settings) + HARD_KILL_SLACK:  # fmt: skip
                    kind, payload = "hung", None
                else:
                    continue
                if kind == "ready":
                    w.ready = True
                elif kind == "fatal":
                    raise BackendUnavailable(payload)
                elif kind == "result":
                    w.trial = None
                    result: TrialResult = payload
                    result.attempts = lost.pop(result.trial.trial_id, []) + result.attempts
                    result.attempts = [
                        replace(a, attempt=i + 1) for i, a in enumerate(result.attempts)
                    ]
                    yield result
                else:
                    trial = w.trial
                    code = self._replace(w)
                    if trial is None:
                        raise BackendUnavailable(f"a worker process exited (code {code}) before it was ready")  # fmt: skip
                    reason = (
                        f"worker process died (exit code {code})"
                        if kind == "died"
                        else "worker process stopped answering; killed"
                    )
                    history = lost.setdefault(trial.trial_id, [])
                    history.append(Attempt(len(history) + 1, Outcome.INFRASTRUCTURE_ERROR, reason, now(), now()))  # fmt: skip
                    if len(history) <= self.settings.retries:
                        queue.appendleft(trial)
                    else:
                        del lost[trial.trial_id]
                        stamp = now()
                        yield TrialResult(
                            trial, Outcome.INFRASTRUCTURE_ERROR,
                            f"{reason} (after {len(history)} attempts)", stamp, stamp,
                            attempts=history,
                        )  # fmt: skip
