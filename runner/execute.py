"""The execution loop: set-up, execute, classify, retry, store (docs/design.md, Outcomes).

For each trial attempt: the set-up steps are confirmed (``prompts``), the backend prepares
it (``Backend.prepare``, no deadline), executes it under a wall-clock deadline, and the
attempt is classified as ``completed``, ``failed_by_robot`` or ``infrastructure_error``;
infrastructure errors are retried (plan ``retries``, default 2). The backend may ask the
operator mid-trial through ``BackendOptions.operator``; the deadline stops meanwhile. A
partial record an aborted attempt leaves (``exc.record``) is kept with that attempt. The recorded conditions are then checked against clause 4 (``invalid_conditions``) and
the trial is stored in its own transaction. Ctrl-C once finishes the current trial and
stops; a second Ctrl-C or SIGTERM abandons it (it stays pending, rerun on resume).
"""

from __future__ import annotations

import functools
import math
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple, Protocol

import numpy as np
from isoplan.backends.base import Backend, BackendOptions
from isoplan.runner import stepping
from isoplan.runner.outcomes import ELIGIBLE, Attempt, Confirmation, Outcome, TrialResult
from isoplan.runner.prompts import (
    Asker,
    Confirmer,
    OperatorLine,
    SkipTrial,
    StopRun,
    auto_asker,
    auto_confirmer,
)
from isoplan.runner.store import Store, now
from isoplan.spec.errors import (
    BackendError,
    BackendProtocolError,
    BackendUnavailable,
    IsoplanError,
    RobotFailure,
    TrialAborted,
)
from isoplan.spec.trial import Event, Trial, TrialRecord

ROBOT_TERMINATIONS = frozenset({"time_limit", "aborted_by_robot"})
"""Record terminations that mean the robot failed the trial (ISO 18646-2 clauses 5-10)."""

TIME_LIMIT_TOLERANCE = 1e-6


@dataclass(frozen=True)
class BackendFactory:
    """Builds backend instances in this or a worker process (picklable)."""

    target: str
    """``module:Class`` of the backend."""
    options: BackendOptions

    def backend_class(self) -> type[Backend]:
        from isoplan.backends.registry import load_backend

        return load_backend(self.target)

    def __call__(self, operator: OperatorLine | None = None) -> Backend:
        """A new backend; ``operator`` becomes its ``BackendOptions.operator`` (in-process only)."""
        options = self.options if operator is None else replace(self.options, operator=operator)
        return self.backend_class()(options)


@dataclass(frozen=True)
class RunSettings:
    """How the loop runs: retries per trial, fail-fast, job count, deadline slack, executor."""

    retries: int = 2
    fail_fast: bool = False
    jobs: int = 1
    deadline_grace: float = 10.0
    """Seconds added to ``Trial.time_limit`` to get the wall-clock deadline of one attempt."""
    executor: str = "local"
    """``local`` (this process, or ``jobs`` worker processes) or ``ray`` (docs/scale.md)."""
    address: str | None = None
    """``--executor ray``: the cluster (``auto``, ``HOST:PORT``, ``ray://HOST:10001``);
    None starts a local Ray of ``jobs`` CPUs (0: all of them) for the run."""


@dataclass
class RunSummary:
    """What ``run_schedule`` did: final status, counts per outcome, computed metrics."""

    run_id: str
    status: str
    counts: dict[str, int] = field(default_factory=dict)
    metrics: list[Any] = field(default_factory=list)
    message: str = ""


def deadline_for(trial: Trial, settings: RunSettings) -> float:
    """The wall-clock seconds one attempt of ``trial`` may take."""
    return float(trial.time_limit) + settings.deadline_grace


# -- the deadline guard ------------------------------------------------------------------------


class DeadlineExceeded(BaseException):
    """Raised inside ``Backend.execute`` when the wall-clock deadline passes.

    A BaseException so that a backend's ``except Exception`` does not swallow it.
    """


@dataclass
class DeadlineClock:
    """The running deadline of one attempt: ``paused`` s spent asking the operator so far."""

    paused: float = 0.0
    armed: bool = False


_ACTIVE: DeadlineClock | None = None
"""The deadline running in this process (SIGALRM is per process, so there is one at most)."""


@contextmanager
def deadline_guard(seconds: float) -> Iterator[DeadlineClock]:
    """Interrupt the block after ``seconds`` (SIGALRM; main thread only, else a no-op).

    The time inside ``deadline_paused()`` blocks does not count (``DeadlineClock.paused``).
    """
    global _ACTIVE
    clock = DeadlineClock()
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "SIGALRM"):
        yield clock
        return

    def expire(signum: int, frame: object) -> None:
        raise DeadlineExceeded()

    previous = signal.signal(signal.SIGALRM, expire)
    outer, _ACTIVE, clock.armed = _ACTIVE, clock, True
    signal.setitimer(signal.ITIMER_REAL, max(seconds, 1e-3))
    try:
        yield clock
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        _ACTIVE, clock.armed = outer, False


@contextmanager
def deadline_paused() -> Iterator[None]:
    """Stop the running attempt's deadline while a person is asked (no-op without one)."""
    clock = _ACTIVE
    if clock is None or not clock.armed:
        yield
        return
    remaining, _ = signal.setitimer(signal.ITIMER_REAL, 0)
    began = time.monotonic()
    try:
        yield
    finally:
        clock.paused += time.monotonic() - began
        if clock.armed:
            signal.setitimer(signal.ITIMER_REAL, max(remaining, 1e-3))


# -- interruption ---------------------------------------------------------------------------


class Abandon(BaseException):
    """Raised by the stop controller to abandon the trial in progress (never stored)."""


class StopController:
    """SIGINT / SIGTERM handling of a run.

    First Ctrl-C: stop after the current trial. Second Ctrl-C, or SIGTERM: abandon the
    current trial at once. ``Abandon`` is raised only inside ``interruptible()`` blocks
    (backend calls, prompts, waiting on workers), never while a trial is being stored.
    """

    def __init__(self, out: Callable[[str], None] | None = None) -> None:
        self.stop_requested = False
        self.abandon_requested = False
        self.signal_name: str | None = None
        self._out = out
        self._interruptible = False
        self._immediate = False
        self._previous: dict[int, Any] = {}

    def install(self) -> StopController:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def __enter__(self) -> StopController:
        return self.install()

    def __exit__(self, *exc: object) -> None:
        self.restore()

    def _handle(self, signum: int, frame: object) -> None:
        self.signal_name = signal.Signals(signum).name
        if signum == signal.SIGINT and not self.stop_requested and not self._immediate:
            self.stop_requested = True
            if self._out:
                self._out(
                    "interrupt: stopping after the current trial (Ctrl-C again to abandon it)"
                )
            return
        self.stop_requested = True
        self.abandon_requested = True
        if self._interruptible:
            raise Abandon()

    def request_stop(self) -> None:
        self.stop_requested = True

    @contextmanager
    def interruptible(self, *, immediate: bool = False) -> Iterator[None]:
        """A block that may be abandoned; ``immediate``: the first Ctrl-C abandons it too."""
        if self.abandon_requested:
            raise Abandon()
        previous = self._interruptible, self._immediate
        self._interruptible, self._immediate = True, immediate or self._immediate
        try:
            yield
        finally:
            self._interruptible, self._immediate = previous


# -- one trial --------------------------------------------------------------------------------


def failure_record(trial: Trial, reason: str) -> TrialRecord:
    """The record of a trial the robot failed without observations (``RobotFailure``)."""
    return TrialRecord(
        trial_id=trial.trial_id,
        ground_truth=np.empty((0, 4)),
        attained=np.full((len(trial.command_poses), 3), np.nan),
        termination="aborted_by_robot",
        duration=0.0,
        events=(Event(0.0, "aborted_by_robot", reason),),
    )


def classify(trial: Trial, record: TrialRecord) -> tuple[Outcome, str]:
    """The outcome of an attempt that returned a record (ISO 18646-2 clauses 5-10).

    Malformed records are infrastructure errors; a robot that timed out or aborted failed.
    """
    gt = np.asarray(record.ground_truth)
    if record.trial_id != trial.trial_id:
        return Outcome.INFRASTRUCTURE_ERROR, (
            f"backend returned the record of trial {record.trial_id}, not {trial.trial_id}"
        )
    if gt.ndim != 2 or gt.shape[1] != 4:
        return Outcome.INFRASTRUCTURE_ERROR, f"ground truth has shape {gt.shape}, not (N, 4)"
    if np.asarray(record.attained).shape != (len(trial.command_poses), 3):
        return Outcome.INFRASTRUCTURE_ERROR, (
            f"attained poses have shape {np.asarray(record.attained).shape}, "
            f"not ({len(trial.command_poses)}, 3)"
        )
    if record.termination in ROBOT_TERMINATIONS:
        details = [e.detail for e in record.events if e.kind == "aborted_by_robot" and e.detail]
        return Outcome.FAILED_BY_ROBOT, "; ".join([record.termination, *details])
    if math.isfinite(record.duration) and record.duration > trial.time_limit + TIME_LIMIT_TOLERANCE:
        return Outcome.FAILED_BY_ROBOT, (
            f"took {record.duration:.1f} s, over the time limit of {trial.time_limit:.1f} s"
        )
    return Outcome.COMPLETED, ""


class AttemptEnd(NamedTuple):
    """How one attempt ended: its outcome, the record (eligible outcomes only), the partial
    record of a failed attempt, and whether the backend needs a restart."""

    outcome: Outcome
    reason: str
    record: TrialRecord | None = None
    partial: TrialRecord | None = None
    broken: bool = False


def _carried(exc: BaseException) -> TrialRecord | None:
    record = getattr(exc, "record", None)
    return record if isinstance(record, TrialRecord) else None


def _attempt(backend: Backend, trial: Trial, deadline: float) -> AttemptEnd:
    """One attempt: ``prepare`` (no deadline), then ``execute`` within ``deadline`` s."""
    infra = Outcome.INFRASTRUCTURE_ERROR
    try:
        backend.prepare(trial)
        t0 = time.monotonic()
        with deadline_guard(deadline) as clock:
            record = backend.execute(trial, deadline=deadline)
    except DeadlineExceeded:
        return AttemptEnd(infra, f"no answer within the {deadline:.1f} s wall-clock deadline", broken=True)  # fmt: skip
    except RobotFailure as exc:
        return AttemptEnd(Outcome.FAILED_BY_ROBOT, str(exc), _carried(exc) or failure_record(trial, str(exc)))  # fmt: skip
    except TrialAborted as exc:
        return AttemptEnd(infra, str(exc) or "trial aborted", partial=_carried(exc))
    except BackendProtocolError as exc:
        return AttemptEnd(infra, f"protocol error: {exc}", partial=_carried(exc))
    except BackendError as exc:
        return AttemptEnd(infra, f"{type(exc).__name__}: {exc}", partial=_carried(exc), broken=True)  # fmt: skip
    except Exception as exc:  # a backend bug must not end a campaign: recorded, retried
        return AttemptEnd(infra, f"backend raised {type(exc).__name__}: {exc}", partial=_carried(exc), broken=True)  # fmt: skip
    elapsed = time.monotonic() - t0 - clock.paused
    if not isinstance(record, TrialRecord):
        return AttemptEnd(infra, f"backend returned {type(record).__name__}, not a TrialRecord")
    if elapsed > deadline:
        return AttemptEnd(infra, f"backend returned after {elapsed:.1f} s, past its {deadline:.1f} s deadline", partial=record)  # fmt: skip
    outcome, reason = classify(trial, record)
    if outcome is infra:
        return AttemptEnd(outcome, reason, partial=record)
    return AttemptEnd(outcome, reason, record)


def execute_trial(
    backend: Backend,
    trial: Trial,
    settings: RunSettings,
    confirm: Confirmer,
    restart: Callable[[], Backend] | None = None,
    line: OperatorLine | None = None,
) -> tuple[TrialResult, Backend]:
    """Run one trial with its set-up steps and retries; return its result and the backend.

    ``restart`` replaces a backend that overran its deadline or failed unexpectedly
    (closed first); the new instance is returned. A skip by the operator yields ``skipped``.
    ``line`` is the backend's ``BackendOptions.operator``: what it asks during an attempt is
    recorded with that attempt's confirmations.
    """
    started = now()
    attempts: list[Attempt] = []
    confirmations: list[Confirmation] = []
    record: TrialRecord | None = None
    outcome, reason = Outcome.INFRASTRUCTURE_ERROR, ""
    deadline = deadline_for(trial, settings)
    for number in range(1, settings.retries + 2):
        a_start = now()
        try:
            confirmations += confirm(trial, number)
        except SkipTrial as exc:
            outcome, reason = Outcome.SKIPPED, str(exc)
            attempts.append(Attempt(number, outcome, reason, a_start, now()))
            break
        if line is None:
            end = _attempt(backend, trial, deadline)
        else:
            with line.attempt(trial, number) as asked:
                end = _attempt(backend, trial, deadline)
            confirmations += asked
        outcome, reason, record = end.outcome, end.reason, end.record
        attempts.append(Attempt(number, outcome, reason, a_start, now(), end.partial))
        if end.broken and restart is not None:
            backend.close()
            backend = restart()
        if outcome is not Outcome.INFRASTRUCTURE_ERROR:
            break
    if outcome is Outcome.INFRASTRUCTURE_ERROR and len(attempts) > 1:
        reason = f"{reason} (after {len(attempts)} attempts)"
    result = TrialResult(trial, outcome, reason, started, now(), record, attempts, confirmations)
    return result, backend


# -- the run ----------------------------------------------------------------------------------

ConditionsCheck = Callable[[Trial, TrialRecord], Sequence[Any]]
"""Clause-4 check of a record's conditions: returns Findings (rule, clause, level, message)."""


def apply_conditions(result: TrialResult, check: ConditionsCheck | None) -> TrialResult:
    """Turn an eligible result into ``invalid_conditions`` when clause 4 is violated."""
    if check is None or result.record is None or result.outcome not in ELIGIBLE:
        return result
    findings = list(check(result.trial, result.record))
    result.findings = [
        {"rule": getattr(f, "rule", None), "clause": getattr(f, "clause", None),
         "level": getattr(f, "level", "error"), "message": getattr(f, "message", str(f))}
        for f in findings
    ]  # fmt: skip
    errors = [f["message"] for f in result.findings if f["level"] == "error"]
    if errors:
        result.outcome = Outcome.INVALID_CONDITIONS
        result.reason = "; ".join(errors)
    return result


class Observer:
    """Receives the run's progress (the progress display implements it)."""

    def start(self, total: int, counts: dict[str, int]) -> None: ...
    def trial_started(self, trial: Trial) -> None: ...
    def trial_finished(self, result: TrialResult) -> None: ...
    def note(self, text: str) -> None: ...
    def stop(self) -> None: ...


def run_schedule(
    store: Store,
    run_id: str,
    factory: BackendFactory,
    settings: RunSettings,
    *,
    confirm: Confirmer | None = None,
    ask: Asker | None = None,
    check: ConditionsCheck | None = None,
    evaluator: Callable[[Sequence[tuple[Trial, TrialRecord]]], list[Any]] | None = None,
    observer: Observer | None = None,
    controller: StopController | None = None,
    bag: Any | None = None,
) -> RunSummary:
    """Execute the run's pending trials, store each as it ends, then compute the results.

    The schedule is read from the store (``create_run`` put it there), so a fresh run and a
    resumed one take the same path; committed trials are skipped. The pending trials are
    streamed from the store in segments (``stepping.segments``), so a schedule of any
    allowed size runs in bounded memory; one executor (this process, ``jobs`` workers or
    Ray) serves every segment, opened at the first trial to run. Returns the summary;
    the run's status is ``completed``, ``interrupted`` (signal or operator) or ``stopped``
    (fail-fast). ``confirm`` confirms the set-up steps and ``ask`` answers the backend's own
    requests (``BackendOptions.operator``); both confirm automatically (``auto``) by default.
    """
    observer = observer or Observer()
    controller = controller or StopController()
    confirm = confirm or auto_confirmer("auto")
    ask = ask or auto_asker("auto")
    counts = store.counts(run_id)
    observer.start(sum(counts.values()), counts)
    pending = (r.trial() for r in store.iter_trials(run_id, to_run=True))
    stairs = functools.cache(lambda: stepping.Staircases(r.trial() for r in store.iter_trials(run_id, clause="narrow_passage")))  # fmt: skip
    status, message = "completed", ""
    try:
        with ExitStack() as opened:
            executor = None
            segments = stepping.segments(pending)  # clause 9: widest first
            # asked before the next segment is read: a stop never waits for its trials
            while not controller.stop_requested and (segment := next(segments, None)):
                todo = _step_down(store, run_id, segment, stairs, observer)
                if not todo:
                    continue
                if executor is None:
                    executor = opened.enter_context(_executor(factory, settings, confirm, ask))  # fmt: skip
                for result in executor.run(todo, controller, observer):
                    result = apply_conditions(result, check)
                    store.store_trial(run_id, result)
                    if bag is not None:
                        bag.write_trial(result)
                    observer.trial_finished(result)
                    if settings.fail_fast and result.outcome is not Outcome.COMPLETED:
                        status = "stopped"
                        message = f"fail-fast: trial {result.trial.trial_id} ended {result.outcome.value}"  # fmt: skip
                        controller.request_stop()
        if controller.stop_requested and status == "completed":
            status = "interrupted"
            message = f"interrupted by {controller.signal_name or 'request'}"
    except Abandon:
        status = "interrupted"
        message = f"interrupted by {controller.signal_name or 'signal'}; the trial in progress was abandoned"
    except StopRun as exc:
        status, message = "interrupted", str(exc)
    finally:
        observer.stop()
    counts = store.counts(run_id)
    summary = RunSummary(run_id, status, counts, [], message)
    if counts.get("pending", 0) == 0 and not any(not stepping.is_stepped_over(r.outcome, r.reason) for r in store.iter_trials(run_id, to_run=True)):  # fmt: skip
        summary.status = "completed"  # every trial is stored, however the loop ended
        summary.metrics = compute_results(store, run_id, evaluator)
    elif status == "completed":
        summary.status = "incomplete"
    store.finish_run(run_id, summary.status)
    return summary


class Executor(Protocol):
    """Executes trials and yields each result as it ends (``WorkerPool``, ``RayExecutor``
    and :class:`SerialExecutor` are ones); a context manager open for the whole run."""

    def run(self, trials: Sequence[Trial], controller: StopController, observer: Observer) -> Iterator[TrialResult]: ...  # fmt: skip


@contextmanager
def _executor(factory: BackendFactory, settings: RunSettings, confirm: Confirmer, ask: Asker) -> Iterator[Executor]:  # fmt: skip
    """The run's executor: this process, ``settings.jobs`` worker processes, or Ray tasks."""
    if settings.executor == "ray":
        from isoplan.runner.ray_executor import RayExecutor

        with RayExecutor(factory, settings) as ray:
            yield ray
    elif settings.jobs > 1:
        from isoplan.runner.pool import WorkerPool

        with WorkerPool(factory, settings) as pool:
            yield pool
    else:
        with SerialExecutor(factory, settings, confirm, ask) as serial:
            yield serial


def _step_down(store: Store, run_id: str, segment: Sequence[Trial], stairs: Callable[[], stepping.Staircases], observer: Observer) -> list[Trial]:  # fmt: skip
    """Store the segment's trials that clause-9 stepping down leaves out (``skipped`` with the
    reason); return the others, to run. ``stairs`` indexes the schedule's staircases (built
    the first time a segment has a staircase trial)."""
    if not any(stepping.staircase(t) for t in segment):
        return list(segment)

    def lookup(trial_id: str) -> tuple[Trial, str | None, str, TrialRecord | None]:
        row = store.trial(run_id, trial_id)
        record = store.record(run_id, trial_id) if row.outcome else None
        return row.trial(), row.outcome, row.reason or "", record

    decide = stepping.StepDown(stairs(), lookup)
    todo = []
    for trial in segment:
        reason = decide.reason(trial)
        if reason is None:
            todo.append(trial)
            continue
        t = now()
        result = TrialResult(trial, Outcome.SKIPPED, reason, t, t)
        store.store_trial(run_id, result)
        observer.trial_finished(result)
    return todo


def compute_results(
    store: Store,
    run_id: str,
    evaluator: Callable[[Sequence[tuple[Trial, TrialRecord]]], list[Any]] | None = None,
) -> list[Any]:
    """Compute the clause results from the stored eligible records and store them.

    Every result the schedule implies is stored: computed, or as ``not computed`` with its
    reason (:func:`isoplan.spec.accounting.account`).
    """
    from isoplan.spec.accounting import account

    if evaluator is None:
        from isoplan.spec.evaluate import evaluate as evaluator
    pairs = store.eligible(run_id)
    rows = store.trials(run_id)
    outcomes = {r.trial_id: (r.outcome, r.reason or "") for r in rows}
    metrics = account([r.trial() for r in rows], outcomes, list(evaluator(pairs)), pairs)
    store.store_metrics(run_id, metrics)
    return metrics


class SerialExecutor:
    """Trials executed in this process by one backend, opened at the first trial and kept
    for every segment of the run; the operator confirms the set-up and answers the
    backend's requests (``confirm``, ``ask``)."""

    def __init__(self, factory: BackendFactory, settings: RunSettings, confirm: Confirmer, ask: Asker) -> None:  # fmt: skip
        self.factory = factory
        self.settings = settings
        self.confirm = confirm
        self.ask = ask
        self.controller = StopController()
        self.line = OperatorLine(self._request)
        self.backend: Backend | None = None

    def __enter__(self) -> SerialExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.backend is not None:
            self.backend.close()

    def run(self, trials: Sequence[Trial], controller: StopController, observer: Observer) -> Iterator[TrialResult]:  # fmt: skip
        """Execute ``trials`` one after the other; yield each result as it ends."""
        self.controller = controller
        if self.backend is None:
            self.backend = self.factory(self.line)
            _open(self.backend)
        for trial in trials:
            if controller.stop_requested:
                return
            observer.trial_started(trial)
            with controller.interruptible():
                result, self.backend = execute_trial(
                    self.backend,
                    trial,
                    self.settings,
                    self._prompt,
                    restart=lambda: _open(self.factory(self.line)),
                    line=self.line,
                )
            yield result

    def _prompt(self, trial: Trial, attempt: int) -> list[Confirmation]:
        # nothing runs yet while the operator is asked: the first Ctrl-C abandons the trial
        with self.controller.interruptible(immediate=True):
            return self.confirm(trial, attempt)

    def _request(self, text: str) -> str | None:
        # a backend waits for a person: its deadline stops, the first Ctrl-C abandons
        with deadline_paused(), self.controller.interruptible(immediate=True):
            return self.ask(text)


def _open(backend: Backend) -> Backend:
    try:
        backend.open()
    except IsoplanError:
        raise
    except Exception as exc:
        raise BackendUnavailable(
            f"cannot open backend {getattr(backend, 'name', '?')}: {type(exc).__name__}: {exc}"
        ) from exc
    return backend
