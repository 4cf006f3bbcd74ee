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
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, replace
from multiprocessing.connection import Connection, wait
from typing import Any

from isoplan.backends.base import Backend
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


Work = tuple[str, Backend | None]
"""What a worker gets per trial: the trial's JSON and, for a backend that ships its trials
(``Backend.ships``), the detached backend that executes it (``Backend.detach``)."""


class Shipper:
    """The driver's side of the work: for a backend that ships its trials, the one instance
    opened here (a replay backend reads its log once) and each trial detached from it."""

    def __init__(self, factory: BackendFactory) -> None:
        self.factory = factory
        self.source: Backend | None = None

    def open(self) -> None:
        if self.factory.backend_class().ships:
            self.source = _open(self.factory())

    def work(self, trial: Trial) -> Work:
        return trial.to_json(), None if self.source is None else self.source.detach(trial)

    def close(self) -> None:
        if self.source is not None:
            self.source.close()
            self.source = None


def open_worker_backend(factory: BackendFactory) -> tuple[Backend | None, OperatorLine]:
    """Open a backend in a worker (a ``--jobs`` process or a Ray task): nobody to ask, so
    the backend's own requests are confirmed at once (``auto``). None for a backend that
    ships its trials: each comes with its own."""
    line = OperatorLine(auto_asker("auto"))
    return None if factory.backend_class().ships else _open(factory(line)), line


def worker_results(
    backend: Backend | None,
    line: OperatorLine,
    factory: BackendFactory,
    settings: RunSettings,
    work: Iterable[Work],
) -> Iterator[TrialResult]:
    """Execute the trials of ``work`` one after the other in a worker, exactly as a serial
    run does (``execute_trial``: set-up auto-confirmed, retries, deadline), on ``backend``
    or on the one shipped with the trial; closes the backends."""
    confirm = auto_confirmer("auto")
    try:
        for text, shipped in work:
            trial = Trial.from_json(text)
            if shipped is None:
                assert backend is not None
                result, backend = execute_trial(backend, trial, settings, confirm, restart=lambda: _open(factory(line)), line=line)  # fmt: skip
            else:
                result, used = execute_trial(_open(shipped), trial, settings, confirm, restart=lambda s=shipped: _open(s), line=line)  # fmt: skip
                used.close()
            yield result
    finally:
        if backend is not None:
            backend.close()


def failure_text(exc: BaseException) -> str:
    """One line for an exception that stops a worker before its first trial."""
    return str(exc) or type(exc).__name__


def _received(conn: Connection) -> Iterator[Work]:
    while (message := conn.recv()) is not None:
        yield message


def _worker_main(conn: Connection, factory: BackendFactory, settings: RunSettings) -> None:
    """Worker process: open the backend, then execute trials until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides what Ctrl-C means
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        backend, line = open_worker_backend(factory)
    except Exception as exc:
        conn.send(("fatal", failure_text(exc)))
        return
    conn.send(("ready", None))
    try:
        for result in worker_results(backend, line, factory, settings, _received(conn)):
            conn.send(("result", result))
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        pass


class LostAttempts:
    """Attempts lost with their worker (it died, or was killed past its deadline).

    Each loss counts one ``infrastructure_error`` attempt of the trial it was running; the
    trial is retried while the plan's ``retries`` allow, and the lost attempts come first,
    renumbered, in the result that finally arrives (ISO 18646-2 campaigns keep every attempt).
    Shared by the ``--jobs`` pool and the Ray executor.
    """

    def __init__(self, retries: int) -> None:
        self.retries = retries
        self._lost: dict[str, list[Attempt]] = {}

    def lose(self, trial: Trial, reason: str) -> TrialResult | None:
        """Count a lost attempt; None: retry ``trial``, else its final result (no retry left)."""
        history = self._lost.setdefault(trial.trial_id, [])
        stamp = now()
        history.append(Attempt(len(history) + 1, Outcome.INFRASTRUCTURE_ERROR, reason, stamp, stamp))  # fmt: skip
        if len(history) <= self.retries:
            return None
        del self._lost[trial.trial_id]
        return TrialResult(
            trial, Outcome.INFRASTRUCTURE_ERROR, f"{reason} (after {len(history)} attempts)",
            stamp, stamp, attempts=history,
        )  # fmt: skip

    def merge(self, result: TrialResult) -> TrialResult:
        """``result`` with the attempts its trial lost before, all renumbered from 1."""
        attempts = self._lost.pop(result.trial.trial_id, []) + result.attempts
        result.attempts = [replace(a, attempt=i + 1) for i, a in enumerate(attempts)]
        return result


def lost_reason(kind: str, code: object) -> str:
    """Why a worker's trial was lost: ``died`` (with its exit code) or ``hung`` (killed)."""
    if kind == "died":
        return f"worker process died (exit code {code})"
    return "worker process stopped answering; killed"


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
        self._shipper = Shipper(factory)

    def __enter__(self) -> WorkerPool:
        for _ in range(self.settings.jobs):
            self._workers.append(self._spawn())
        try:
            self._shipper.open()  # while the workers start
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self._shipper.close()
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
        lost = LostAttempts(self.settings.retries)
        while True:
            if not controller.stop_requested:
                for w in self._workers:
                    if w.ready and w.trial is None and queue:
                        w.trial, w.since = queue.popleft(), time.monotonic()
                        observer.trial_started(w.trial)
                        w.conn.send(self._shipper.work(w.trial))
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
                    yield lost.merge(payload)
                else:
                    trial = w.trial
                    code = self._replace(w)
                    if trial is None:
                        raise BackendUnavailable(f"a worker process exited (code {code}) before it was ready")  # fmt: skip
                    final = lost.lose(trial, lost_reason(kind, code))
                    if final is None:
                        queue.appendleft(trial)
                    else:
                        yield final
