"""``--executor ray``: the trials of a parallel backend as Ray tasks (issue 13, docs/scale.md).

The driver (``isoplan run``) keeps the store; Ray only executes. Each task is a Ray
generator: it opens one backend, runs a batch of trials with the same ``worker_results``
loop as a ``--jobs`` worker (``execute_trial``: retries, deadline, auto-confirmation) and
yields each result the moment it ends, so the driver stores every trial as it ends. What is
shipped: the backend factory (the validated plan and the backend settings) once into the
object store, and each batch as trial JSON (``Trial.to_json``), with, for a backend that
ships its trials (replay: the driver reads the log once), each trial's detached backend
(``Backend.detach``: its slice of the log), so a worker needs no file of the driver's.

Guarantees, the same as local runs: only the driver writes the store, so a trial is stored
once; a worker that dies (or overruns its deadline and is killed) costs the trial it was
running one ``infrastructure_error`` attempt (``LostAttempts``, the plan's retries) and the
rest of its batch is queued again; Ray's own task retries are off (``max_retries=0``) so no
trial ever runs twice behind the driver's back. Results depend only on each trial's seed (the
simulator reseeds OMPL per request), hence equal ``--jobs 1``. A killed driver takes its
tasks with it (Ray fate-shares tasks with their owner); ``--resume`` reruns what is pending.

Batches amortise Ray's per-task cost (lease, argument transfer, backend set-up): guided
self-scheduling, ``remaining / (4 x slots)`` trials per task, capped so that one task lasts
about ``TASK_SECONDS`` at the trial durations measured so far, down to one trial at the tail.

Ray is an optional extra (``pip install 'isoplan[ray]'``), imported only here.
"""

from __future__ import annotations

import ipaddress
import math
import os
import socket
import time
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from isoplan.runner.execute import (
    BackendFactory,
    Observer,
    RunSettings,
    StopController,
    deadline_for,
)
from isoplan.runner.outcomes import TrialResult
from isoplan.runner.pool import (
    HARD_KILL_SLACK,
    LostAttempts,
    Shipper,
    Work,
    failure_text,
    lost_reason,
    open_worker_backend,
    worker_results,
)
from isoplan.spec.errors import BackendUnavailable, UsageError
from isoplan.spec.trial import Trial

INSTALL_HINT = "pip install 'isoplan[ray]'"
TASK_SECONDS = 2.0
"""Target duration of one task: long enough to amortise its cost, short enough to balance."""
FIRST_BATCH = 4
"""Trials per task before any trial duration is known."""
MAX_BATCH = 256
CONNECT_TIMEOUT = 5.0
"""Seconds an explicit cluster address has to accept a TCP connection."""
LOOPBACK_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
"""Ray reads it at import: "0" makes a local Ray use 127.0.0.1 for every address and port."""


def import_ray() -> Any:
    """The ``ray`` module, or a ``UsageError`` telling how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise UsageError(
            f"--executor ray needs Ray, an optional extra that is not installed: {INSTALL_HINT}"
        ) from exc
    return ray


def check_backend(cls: type) -> None:
    """Refuse a backend that cannot run anywhere: one physical robot, or an operator."""
    why = [text for text, on in (
        ("runs one trial at a time (one physical robot or resource)", not cls.parallel),
        ("needs an operator at the terminal", cls.operator),
    ) if on]  # fmt: skip
    if why:
        raise UsageError(
            f"backend '{cls.name}' {' and '.join(why)}; it cannot run on Ray workers (--executor ray). "
            "Run it with the local executor (--executor local, the default)."
        )


def connect(address: str | None, jobs: int) -> bool:
    """Join the Ray cluster at ``address``, or start a local Ray of ``jobs`` CPUs (0: all) on
    127.0.0.1; nothing when this process is connected already. True if it started one.

    Raises:
        BackendUnavailable: the address does not answer, or Ray cannot start.
    """
    where = f"the Ray cluster at {address}" if address else "a local Ray"
    if address == "auto" and os.environ.get("RAY_ADDRESS"):
        # Ray's own rule for 'auto', resolved here so that the address is checked like one given
        address = os.environ["RAY_ADDRESS"]
        where = f"the Ray cluster at {address} (RAY_ADDRESS, --address auto)"
    if address is None or _loopback(address):
        # a Ray of our own, or a head on 127.0.0.1: else Ray swaps 127.0.0.1 for the host's
        # address, where such a head does not listen, and retries for ever
        os.environ.setdefault(LOOPBACK_ENV, "0")
    ray = import_ray()
    if ray.is_initialized():
        return False
    kwargs: dict[str, Any] = {"log_to_driver": False, "configure_logging": False}
    if address is None:
        kwargs |= {"num_cpus": jobs or os.cpu_count() or 1, "include_dashboard": False}
    else:
        _check_reachable(address, where)
        if address.startswith("ray://"):
            kwargs = {}  # Ray Client takes neither: the worker logs stay on the cluster
    try:
        ray.init(address=address, **kwargs)
    except ImportError as exc:  # Ray Client's grpcio
        raise UsageError(f"{where}: Ray Client needs {exc.name or exc}: {INSTALL_HINT}") from exc
    except Exception as exc:  # Ray raises what its transport raises (grpc, OSError, ...)
        hint = " (Ray Client: see docs/scale.md, 'Addresses')" if address and address.startswith("ray://") else ""  # fmt: skip
        raise BackendUnavailable(
            f"cannot start or reach {where}: {_exit_detail(exc)}{hint}"
        ) from exc
    return True


def _host_port(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of ``HOST:PORT`` or ``ray://HOST:PORT``; None for what Ray resolves
    itself (``auto``, a name without a port) and reports on."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if address == "auto" or not sep or not port.isdigit():
        return None
    return host.strip("[]"), int(port)


def _loopback(address: str) -> bool:
    """True for an address on this host's loopback interface (127.0.0.1, ::1, localhost)."""
    where = _host_port(address)
    if where is None:
        return False
    try:
        return where[0] == "localhost" or ipaddress.ip_address(where[0]).is_loopback
    except ValueError:  # a host name
        return False


def _check_reachable(address: str, where: str) -> None:
    """Fail in seconds on an address that does not answer (Ray itself retries for minutes)."""
    host_port = _host_port(address)
    if host_port is None:
        return
    try:
        socket.create_connection(host_port, timeout=CONNECT_TIMEOUT).close()
    except OSError as exc:
        raise BackendUnavailable(
            f"cannot reach {where}: {exc.strerror or exc} (is the cluster up? `ray status` on its head)"
        ) from exc


def run_batch(factory: BackendFactory, settings: RunSettings, batch: list[Work]) -> Iterator[Any]:
    """The body of a Ray task: ``("ready", pid, versions)`` once the backend is open (or
    ``("fatal", text)``), then ``("result", TrialResult)`` per trial as it ends."""
    from isoplan import __version__

    try:
        backend, line = open_worker_backend(factory)
        version = str(factory.backend_class().version)
    except Exception as exc:
        yield ("fatal", failure_text(exc))
        return
    yield ("ready", os.getpid(), (__version__, version))
    for result in worker_results(backend, line, factory, settings, batch):
        yield ("result", result)


def run_batch_whole(factory: BackendFactory, settings: RunSettings, batch: list[Work]) -> list[Any]:  # fmt: skip
    """``run_batch`` for Ray Client (``ray://``), which has no streaming generators: the same
    messages, returned together when the task ends."""
    return list(run_batch(factory, settings, batch))


@dataclass
class _Task:
    """One batch in flight: its generator (or, under Ray Client, its one result) and the
    trials not yet received (the first runs)."""

    stream: Any
    waiting: deque[Trial]
    since: float = field(default_factory=time.monotonic)
    pid: int | None = None
    """The worker process, once its backend is open."""


class RayExecutor:
    """Runs trials as Ray tasks; a context manager (connects, or starts a local Ray)."""

    def __init__(self, factory: BackendFactory, settings: RunSettings) -> None:
        check_backend(factory.backend_class())
        self.factory = factory
        self.settings = settings
        self.started_local = False
        self.slots = 1
        self.whole = False
        """Ray Client: a task returns its batch's results at its end (not streamed)."""
        self._trial_seconds: float | None = None
        self._noted = False
        self._shipper = Shipper(factory)
        self._alone: set[str] = set()
        """Trials of a whole batch lost with its worker: which one was running is unknown,
        so each runs in a task of its own (and loses an attempt if that worker dies too)."""

    def __enter__(self) -> RayExecutor:
        self.ray = ray = import_ray()
        self.started_local = connect(self.settings.address, self.settings.jobs)
        self.whole = ray.util.client.ray.is_connected()
        try:
            cpus = int(ray.cluster_resources().get("CPU", 0))
            if cpus < 1:
                raise BackendUnavailable("the Ray cluster has no CPU to run trials on")
            self.slots = min(self.settings.jobs, cpus) if self.settings.jobs else cpus
            body = run_batch_whole if self.whole else run_batch
            self._remote = ray.remote(num_cpus=1, max_retries=0)(body)
            self._factory_ref = ray.put(self.factory)
            self._shipper.open()
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self._shipper.close()
        if self.started_local:
            self.ray.shutdown()

    def batch_size(self, remaining: int) -> int:
        """Trials for the next task (guided self-scheduling, capped by ``TASK_SECONDS``)."""
        cap = FIRST_BATCH
        if self._trial_seconds is not None:
            cap = int(TASK_SECONDS / max(self._trial_seconds, 1e-6))
        guided = math.ceil(remaining / (4 * self.slots))
        return max(1, min(remaining, guided, cap, MAX_BATCH))

    def _measured(self, seconds: float) -> None:
        """Running mean of the time between two results of one task (one trial)."""
        old = self._trial_seconds
        self._trial_seconds = seconds if old is None else 0.8 * old + 0.2 * seconds

    def _submit(self, queue: deque[Trial], observer: Observer) -> _Task:
        n = 1 if queue[0].trial_id in self._alone else self.batch_size(len(queue))
        batch = [queue.popleft() for _ in range(n)]
        stream = self._remote.remote(self._factory_ref, self.settings, [self._shipper.work(t) for t in batch])  # fmt: skip
        observer.trial_started(batch[0])
        return _Task(stream, deque(batch))

    def _overdue(self, task: _Task) -> bool:
        """Past the deadline of its running trial + ``HARD_KILL_SLACK``, timed from its
        backend's opening (a busy cluster may queue a task long); a whole batch, from its
        submission, past the deadlines of all its trials."""
        if self.whole:
            budget = sum(deadline_for(t, self.settings) for t in task.waiting)
        elif task.pid is not None and task.waiting:
            budget = deadline_for(task.waiting[0], self.settings)
        else:
            return False
        return time.monotonic() - task.since > budget + HARD_KILL_SLACK

    def run(
        self, trials: Sequence[Trial], controller: StopController, observer: Observer
    ) -> Iterator[TrialResult]:
        """Execute ``trials`` on the cluster; yield each result as it arrives."""
        ray = self.ray
        if not self._noted:  # once: the execution loop hands a run over in segments
            where = self.settings.address or "a local Ray started for the run"
            observer.note(f"executor: Ray, {self.slots} tasks at once on {where}")
            self._noted = True
        queue: deque[Trial] = deque(trials)
        lost = LostAttempts(self.settings.retries)
        tasks: list[_Task] = []
        try:
            while True:
                while queue and len(tasks) < self.slots and not controller.stop_requested:
                    tasks.append(self._submit(queue, observer))
                if not tasks:
                    return
                with controller.interruptible():
                    ready, _ = ray.wait([t.stream for t in tasks], num_returns=1, timeout=1.0)
                for task in list(tasks):
                    if task.stream in ready:
                        yield from self._receive(task, tasks, queue, lost, controller, observer)
                    elif self._overdue(task):
                        ray.cancel(task.stream, force=True)
                        tasks.remove(task)
                        yield from self._lost(task, lost_reason("hung", None), queue, lost)
        finally:
            for task in tasks:  # abandoned (second Ctrl-C, SIGTERM, error): they stay pending
                ray.cancel(task.stream, force=True)

    def _lost(self, task: _Task, reason: str, queue: deque[Trial], lost: LostAttempts) -> Iterator[TrialResult]:  # fmt: skip
        """A task ended without its trials. Streamed: its running trial loses an attempt.
        Whole batch of several: nobody knows which ran, so each is requeued to run alone."""
        if self.whole and len(task.waiting) > 1:
            self._alone.update(t.trial_id for t in task.waiting)
            queue.extendleft(reversed(task.waiting))
            return
        yield from _lose(task, reason, queue, lost)

    def _receive(
        self,
        task: _Task,
        tasks: list[_Task],
        queue: deque[Trial],
        lost: LostAttempts,
        controller: StopController,
        observer: Observer,
    ) -> Iterator[TrialResult]:
        ray = self.ray
        try:
            messages = ray.get(task.stream) if self.whole else [ray.get(next(task.stream))]
        except StopIteration:
            tasks.remove(task)
            yield from _lose(task, "Ray task ended before its batch", queue, lost)
            return
        except ray.exceptions.RayError as exc:
            tasks.remove(task)
            who = f"Ray worker (pid {task.pid})" if task.pid else "Ray worker"
            yield from self._lost(task, f"{who} died ({_exit_detail(exc)})", queue, lost)
            return
        if self.whole:
            tasks.remove(task)  # ended: everything it ran is in ``messages``
            self._measured((time.monotonic() - task.since) / max(len(task.waiting), 1))
        for message in messages:
            yield from self._message(task, message, lost)
        if self.whole:
            yield from _lose(task, "Ray task ended before its batch", queue, lost)
        elif controller.stop_requested and task.waiting:
            # Ctrl-C once: the trial that just ended was this task's current one; the rest
            # of its batch stays pending (rerun on --resume)
            ray.cancel(task.stream, force=True)
            tasks.remove(task)
        elif task.waiting and messages[0][0] == "result":
            observer.trial_started(task.waiting[0])

    def _message(self, task: _Task, message: Any, lost: LostAttempts) -> Iterator[TrialResult]:
        """One message of a task: the backend is open (versions checked), or a result."""
        kind, payload = message[0], message[1]
        stamp = time.monotonic()
        if kind == "fatal":
            raise BackendUnavailable(f"a Ray worker cannot open the backend: {payload}")
        if kind == "ready":
            task.pid = payload
            _check_versions(self.factory, message[2])
            task.since = stamp
            return
        result: TrialResult = payload
        task.waiting.popleft()
        if not self.whole:
            self._measured(stamp - task.since)
        task.since = stamp
        self._alone.discard(result.trial.trial_id)
        yield lost.merge(result)


def _lose(task: _Task, reason: str, queue: deque[Trial], lost: LostAttempts) -> Iterator[TrialResult]:  # fmt: skip
    """A task ended without its trials: the running one loses an attempt, the rest requeue."""
    if not task.waiting:
        return
    running, *rest = task.waiting
    queue.extendleft(reversed(rest))
    final = lost.lose(running, reason)
    if final is None:
        queue.appendleft(running)
    else:
        yield final


def _exit_detail(exc: BaseException) -> str:
    """A short cause for a worker lost under a task (Ray's own message, first line)."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def _check_versions(factory: BackendFactory, versions: tuple[str, str]) -> None:
    """The workers must run the driver's isoplan and backend, else results could differ."""
    from isoplan import __version__

    ours = (__version__, str(factory.backend_class().version))
    if tuple(versions) != ours:
        raise BackendUnavailable(
            f"the Ray workers run isoplan {versions[0]} with backend version {versions[1]}, "
            f"the driver isoplan {ours[0]} with {ours[1]}: install the same isoplan on the "
            "cluster (its image, or a runtime_env; docs/scale.md)"
        )
