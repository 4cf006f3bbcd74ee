"""``isoplan run PLAN``: execute a plan's trials on a backend, store them, print the results.

Before the first trial: the plan is validated against clause 4 of ISO 18646-2 (errors
refuse the run unless ``--accept-deviations``, which records them), the backend is checked
for every clause and observation the schedule needs, and a resumed run must have the same
plan and backend. The last line printed is always ``run: <RUN_ID>``.
"""

from __future__ import annotations

import functools
import itertools
import math
import os
import shlex
import signal
import socket
import sys
import threading
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import click
from isoplan.backends.base import Backend, BackendOptions
from isoplan.backends.registry import backend_target, check_capabilities, load_backend
from isoplan.runner.accounting import exit_code, run_results
from isoplan.runner.bag import RunBag, bag_dir, segment_path
from isoplan.runner.commands.check import before_run
from isoplan.runner.commands.results import render
from isoplan.runner.execute import BackendFactory, RunSettings, StopController, run_schedule
from isoplan.runner.outcomes import Outcome, TrialResult
from isoplan.runner.plan_diff import plan_changes
from isoplan.runner.progress import ScheduleProgress, make_progress
from isoplan.runner.prompts import Asker, Confirmer, TerminalConfirmer, auto_asker, auto_confirmer
from isoplan.runner.selection import Selection, recorded
from isoplan.runner.settings import backend_settings
from isoplan.runner.store import DEFAULT_STORE, NOT_STARTED, RunRow, ScheduleInterrupted, Store
from isoplan.spec.errors import IsoplanError, Issue, PlanError, UsageError

EXIT_STOPPED = 1
EXIT_INTERRUPTED = 130


@dataclass(frozen=True)
class Prepared:
    """A plan loaded, compiled and validated, ready to run; ``schedule`` is a
    ``TrialStream``: its trials are generated as the run's start-up stores them."""

    plan: Any
    schedule: Any
    plan_text: str
    plan_json: str
    findings: list[dict[str, Any]]


def _finding(f: Any, accepted: bool) -> dict[str, Any]:
    return {
        "rule": getattr(f, "rule", None),
        "clause": getattr(f, "clause", None),
        "level": getattr(f, "level", "error"),
        "message": getattr(f, "message", str(f)),
        "accepted": accepted,
    }


def prepare(plan_path: str, accept_deviations: bool) -> Prepared:
    """Load, compile and validate the plan (ISO 18646-2 clause 4 checks before the run).

    Raises:
        PlanError: unreadable plan, or clause-4 errors without ``accept_deviations``.
    """
    from isoplan.spec.compiler import stream_plan
    from isoplan.spec.plan import load_plan
    from isoplan.spec.validator import validate_plan

    plan = load_plan(plan_path)
    schedule = stream_plan(plan)
    findings = list(validate_plan(plan))
    errors = [f for f in findings if getattr(f, "level", "error") == "error"]
    if errors and not accept_deviations:
        issues = [Issue(f"{_finding(f, False)['message']}", field=f"clause {f.clause} {f.rule}") for f in errors]  # fmt: skip
        issues.append(Issue("the run is refused; pass --accept-deviations to run anyway and record them"))  # fmt: skip
        raise PlanError(issues)
    text = Path(plan_path).read_text(encoding="utf-8")
    recorded = [_finding(f, getattr(f, "level", "") == "error") for f in findings]
    return Prepared(plan, schedule, text, schedule.plan_json, recorded)


def _check_backend(cls: type[Backend], trials: Any, jobs: int, yes: bool, executor: str = "local", address: str | None = None) -> None:  # fmt: skip
    check_capabilities(cls, trials)
    if executor == "ray":
        from isoplan.runner.ray_executor import check_backend, connect

        check_backend(cls)
        if address is None and jobs > (os.cpu_count() or 1):
            raise UsageError(f"--jobs {jobs}: a local Ray on this machine has at most {os.cpu_count()} CPUs")  # fmt: skip
        # a missing extra or an unreachable cluster is reported before the run is recorded
        connect(address, jobs)
        return
    elif address is not None:
        raise UsageError("--address names a Ray cluster; it needs --executor ray")
    cpus = os.cpu_count() or 1
    if jobs > cpus:
        raise UsageError(f"--jobs {jobs}: this machine has {cpus} CPUs; use at most --jobs {cpus}")
    if jobs > 1 and (not cls.parallel or cls.operator):
        why = "needs an operator at the terminal" if cls.operator else "runs one trial at a time"
        raise UsageError(f"backend '{cls.name}' {why}; --jobs {jobs} is not allowed")
    if cls.operator and not yes and not sys.stdin.isatty():
        raise UsageError(
            f"backend '{cls.name}' needs an operator to confirm the set-up steps: "
            "run on a terminal or pass --yes"
        )


def _check_resume(store: Store, ref: str, prepared: Prepared, backend: str) -> RunRow:
    run = store.run(ref)
    if run.plan_hash != prepared.schedule.plan_hash:
        changes = plan_changes(run.plan_json, prepared.plan_json) or ["(the plan hash differs)"]
        raise UsageError(
            f"the plan changed since run {run.id}; refusing to resume. Changes:\n  "
            + "\n  ".join(changes)
        )
    if run.backend != backend:
        raise UsageError(f"run {run.id} ran on backend '{run.backend}', not '{backend}'")
    if run.status == "running" and run.host == socket.gethostname() and run.pid and run.pid != os.getpid():  # fmt: skip
        try:
            os.kill(run.pid, 0)
        except ProcessLookupError:
            pass
        else:
            raise UsageError(f"run {run.id} is still running in process {run.pid}")
    return run


def _resume_hint(plan_path: str, run_id: str, store_path: str, backend: str, settings: dict[str, Any], flags: dict[str, Any]) -> str:  # fmt: skip
    """The command that resumes the run: the same backend, settings and run options."""
    parts = ["isoplan", "run", plan_path, "--resume", run_id]
    if backend != "drake":
        parts += ["--backend", backend]
    if store_path != DEFAULT_STORE:
        parts += ["--store", store_path]
    for key, value in settings.items():
        if key in ("connect", "log", "profile"):
            parts += [f"--{key}", str(value)]
        else:
            parts += ["--option", f"{key}={value}"]
    for name, value in flags.items():
        if value is True:
            parts.append(f"--{name}")
        elif value is not None and value is not False:
            parts += [f"--{name}", str(value)]
    return shlex.join(parts)


class _StartWatch:
    """Observer proxy that notes whether any trial started (a backend that never opened
    leaves a run nothing happened in)."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.started = False

    def trial_started(self, trial: Any) -> None:
        self.started = True
        self.inner.trial_started(trial)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


@click.command(name="run")
@click.argument("plan_path", metavar="PLAN")
@click.option("--backend", default="drake", show_default=True, help="Backend name, or module:Class.")  # fmt: skip
@click.option("--store", "store_path", default=DEFAULT_STORE, envvar="ISOPLAN_STORE", show_default=True, show_envvar=True, help="The result store: an SQLite file or postgresql://USER@HOST[:PORT]/DB.")  # fmt: skip
@click.option("--resume", metavar="RUN_ID", help="Continue a run (id or 'last'): skip stored trials.")  # fmt: skip
@click.option("--jobs", "-j", type=click.IntRange(1), default=None, help="Worker processes (parallel backends) [default: 1]; with --executor ray, tasks at once [default: the cluster's CPUs].")  # fmt: skip
@click.option("--executor", type=click.Choice(["local", "ray"]), default="local", show_default=True, help="Where trials run: this machine, or Ray tasks (pip install 'isoplan[ray]'; docs/scale.md).")  # fmt: skip
@click.option("--address", metavar="auto|HOST:PORT|ray://HOST:10001", help="--executor ray: the Ray cluster [default: a local Ray started for the run].")  # fmt: skip
@click.option("--yes", "-y", is_flag=True, help="Confirm every operator set-up step and backend request automatically.")  # fmt: skip
@click.option("--fail-fast", is_flag=True, help="Stop at the first trial that is not completed.")
@click.option("--accept-deviations", is_flag=True, help="Run despite clause-4 errors; record them.")  # fmt: skip
@click.option("--retries", type=click.IntRange(0), default=None, help="Retries per infrastructure error [plan: defaults.retries].")  # fmt: skip
@click.option("--deadline-grace", type=click.FloatRange(0), default=10.0, show_default=True, help="Seconds added to a trial's time limit for its wall-clock deadline.")  # fmt: skip
@click.option("--connect", help="Backend endpoint (zenoh), e.g. tcp/127.0.0.1:7447.")
@click.option("--log", help="Recording to replay (replay backend).")
@click.option("--profile", help="Backend profile (lab or robot profile).")
@click.option("--option", "-o", "options", multiple=True, metavar="KEY=VALUE", help="Backend setting (repeatable).")  # fmt: skip
@click.option("--no-bag", is_flag=True, help="Do not write the run bag (MCAP).")
@click.option("--clause", "clauses", multiple=True, metavar="CLAUSE", help="Run only this clause (name or number; repeatable).")  # fmt: skip
@click.option("-k", "--configuration", "expression", metavar="EXPRESSION", help="Run only the trials matching this pytest -k style expression over clause, configuration key and trial id, e.g. 'load=rated and not straight'.")  # fmt: skip
@click.option("--failed", is_flag=True, help="Rerun only the trials whose last attempt did not complete: of the --resume run (into it), else of --from into a new run.")  # fmt: skip
@click.option("--full", is_flag=True, help="Print every result as a table before the summary.")
@click.option("--from", "from_run", metavar="RUN_ID", help="The run whose failed trials --failed reruns [default: the last run of this plan].")  # fmt: skip
@click.option("--allow-missing", is_flag=True, help="Exit 0 even when a scheduled result could not be computed.")  # fmt: skip
@click.option("--no-check", is_flag=True, help="Skip the robot's pre-flight check (isoplan check) before the first trial.")  # fmt: skip
def command(
    plan_path: str,
    backend: str,
    store_path: str,
    resume: str | None,
    jobs: int | None,
    executor: str,
    address: str | None,
    yes: bool,
    fail_fast: bool,
    accept_deviations: bool,
    retries: int | None,
    deadline_grace: float,
    connect: str | None,
    log: str | None,
    profile: str | None,
    options: tuple[str, ...],
    no_bag: bool,
    clauses: tuple[str, ...],
    expression: str | None,
    failed: bool,
    full: bool,
    from_run: str | None,
    allow_missing: bool,
    no_check: bool,
) -> int:
    """Execute a plan's trials on a backend and store the results.

    \b
    Every trial is committed to the store as it ends. Ctrl-C once: finish the current
    trial, then stop; twice, or SIGTERM: abandon it (it reruns on --resume).
    Exit status: 0 every trial stored and every scheduled result computed (results
    printed), 1 stopped by --fail-fast, 2 bad input (plan, store, backend, changed plan on
    --resume), 3 a scheduled result could not be computed (--allow-missing accepts it),
    4 no result could be computed at all (e.g. every trial an infrastructure error),
    130 interrupted.
    A backend with a pre-flight check (zenoh: 'isoplan check') runs it before the first
    trial; a failing check starts nothing and records no run (exit 2; --no-check skips it).
    --clause, -k and --failed run part of the plan (recorded with the run, shown by
    'isoplan runs'); --failed --resume RUN reruns RUN's failed trials in RUN itself.
    The last line is always "run: <RUN_ID>".
    """
    if threading.current_thread() is threading.main_thread():  # Ctrl-C stops the start-up
        signal.signal(signal.SIGINT, signal.default_int_handler)  # (even if the shell ignored it)
    if not math.isfinite(deadline_grace):
        raise UsageError(
            f"--deadline-grace must be a finite number of seconds, not {deadline_grace}"
        )
    settings_map = backend_settings(connect, log, profile, options)
    selection = Selection.of(clauses, expression, failed)
    if from_run is not None and not failed:
        raise UsageError("--from names the run whose failed trials --failed reruns; add --failed")
    if resume is not None and (clauses or expression) and not failed:
        raise UsageError("--clause and -k select the trials of a new run; with --resume use --failed")  # fmt: skip
    prepared = prepare(plan_path, accept_deviations)
    cls = load_backend(backend)
    stream = prepared.schedule
    trials: Callable[[], Iterable[Any]] = functools.partial(iter, stream)  # the trials to store
    count, samples = stream.count, stream.configuration_trials()
    if jobs is None:
        jobs = 0 if executor == "ray" else 1  # ray: as many tasks as the cluster has CPUs
    plan = prepared.plan
    chosen: dict[str, Any] = {}
    if selection and resume is None:
        trials, count, samples, chosen = _select_new(store_path, prepared, selection, from_run)
        if not count:
            click.echo(f"nothing to rerun: {chosen['why']}")
            return 0
    _check_backend(cls, samples, jobs, yes, executor, address)
    cls(BackendOptions(plan=plan, settings=settings_map))  # checks settings (Backend.__init__)
    flags = {"yes": yes, "jobs": jobs if jobs != 1 and executor == "local" else None, "fail-fast": fail_fast,
             "accept-deviations": accept_deviations, "retries": retries,
             "deadline-grace": deadline_grace if deadline_grace != 10.0 else None, "no-bag": no_bag,
             "executor": executor if executor != "local" else None, "address": address, "no-check": no_check}  # fmt: skip
    if resume is None and not no_check:  # before anything is recorded (exit 2 if it fails)
        before_run(cls, plan, settings_map, samples)

    def hint_of(run_id: str) -> str:
        return _resume_hint(plan_path, run_id, store_path, backend, settings_map, flags)

    with Store(store_path, create=resume is None) as store:
        if resume is not None:
            run = _check_resume(store, resume, prepared, backend)
            if not no_check:  # with the settings of the first session (e.g. --connect)
                before_run(
                    cls, plan, settings_map or dict(run.options.get("settings", {})), samples
                )
            if run.status == NOT_STARTED:  # a Ctrl-C may have cut its schedule short
                _complete_schedule(store, run, prepared, store_path, hint_of(run.id))
            if selection:
                _select_rerun(store, run, selection)
            previous: str | None = run.status
            store.resume_run(run.id)
            run = store.run(run.id)
            if not settings_map:  # the backend settings of the first session (e.g. --connect)
                settings_map = dict(run.options.get("settings", {}))
            interrupted = False
        else:
            options = {
                "jobs": jobs,
                "executor": executor,
                "address": address,
                "settings": settings_map,
                "yes": yes,
                "fail_fast": fail_fast,
                "defaults_used": list(stream.defaults_used),
                **({"selection": chosen["selection"]} if chosen else {}),
                "world": cls.world,
            }
            rid, interrupted = _create_run(store, trials(), count, plan_path, prepared, backend, str(cls.version), options, hint_of)  # fmt: skip
            run, previous = store.run(rid), None
        hint = hint_of(run.id)
        try:
            if interrupted:
                raise KeyboardInterrupt
            return _execute(store, run, prepared, cls, backend, plan_path, store_path, jobs, yes,
                            fail_fast, retries, deadline_grace, settings_map, no_bag, hint, previous, full, allow_missing, executor, address)  # fmt: skip
        except KeyboardInterrupt:  # Ctrl-C before the execution loop took over the signal
            if store.run(run.id).status != "running":
                raise
            store.finish_run(run.id, "interrupted")
            click.echo(f"run interrupted before its first trial: nothing of this session ran\nresume with: {hint}\nrun: {run.id}")  # fmt: skip
            return EXIT_INTERRUPTED


def _create_run(store: Store, trials: Iterable[Any], count: int, plan_path: str, prepared: Prepared, backend: str, version: str, options: dict[str, Any], hint_of: Callable[[str], str]) -> tuple[str, bool]:  # fmt: skip
    """Record a new run and store its schedule (streamed in batches, progress shown); return
    the run id and whether a Ctrl-C came too late to stop the storing (the run is stored
    whole: it is then marked interrupted, nothing of it ran).

    Raises:
        ScheduleInterrupted: Ctrl-C while the schedule was stored (at the next batch): the
            run is left ``not_started`` with part of its schedule; ``--resume`` stores the rest.
    """
    plan = prepared.plan
    with _storing(count, 0) as (stored, requested):
        try:
            rid = store.create_run(
                trials=trials,
                plan_path=plan_path,
                plan_text=prepared.plan_text,
                plan_json=prepared.plan_json,
                plan_hash=prepared.schedule.plan_hash,
                name=getattr(plan, "name", None),
                robot=_get(plan, "robot", "model"),
                firmware=_get(plan, "robot", "firmware"),
                site=_get(plan, "facility", "site"),
                backend=backend,
                backend_version=version,
                findings=prepared.findings,
                options=options,
                progress=stored,
            )
        except ScheduleInterrupted as exc:
            _interrupted_storing(store, exc.run_id, count, hint_of(exc.run_id))
            raise
    return rid, bool(requested)


def _complete_schedule(store: Store, run: RunRow, prepared: Prepared, store_path: str, hint: str) -> None:  # fmt: skip
    """Store the rest of a ``not_started`` run's schedule that a Ctrl-C cut short (the same
    trials: the plan hash is the same, the selection is the recorded one)."""
    chosen = run.options.get("selection")
    if chosen:
        trials, count, _, _ = _select_new(store_path, prepared, Selection.from_json(chosen), chosen.get("failed_of"))  # fmt: skip
    else:
        trials, count = functools.partial(iter, prepared.schedule), prepared.schedule.count
    done = sum(store.counts(run.id).values())
    if done >= count:
        return
    click.echo(f"run {run.id}: {done:,} of its {count:,} trials were stored; storing the rest")
    with _storing(count, done) as (stored, _):
        try:
            store.store_schedule(run.id, itertools.islice(trials(), done, None), start=done, progress=stored)  # fmt: skip
        except KeyboardInterrupt:
            _interrupted_storing(store, run.id, count, hint)
            raise


@contextmanager
def _storing(total: int, done: int) -> Iterator[tuple[Callable[[int], None], list[int]]]:
    """While a schedule is stored: progress lines, and Ctrl-C takes effect at the next batch
    (a ``KeyboardInterrupt`` from the progress callback), never inside a commit; the list
    yielded holds a Ctrl-C that came after the last batch."""
    progress = ScheduleProgress(sys.stdout, total, done)
    requested: list[int] = []

    def stored(n: int) -> None:
        if requested:
            raise KeyboardInterrupt
        progress(done + n)

    main = threading.current_thread() is threading.main_thread()
    before = signal.signal(signal.SIGINT, lambda signum, frame: requested.append(signum)) if main else None  # fmt: skip
    try:
        yield stored, requested
    finally:
        if main:
            signal.signal(signal.SIGINT, before)
    progress.done()


def _interrupted_storing(store: Store, run_id: str, total: int, hint: str) -> None:
    done = sum(store.counts(run_id).values())
    click.echo(f"interrupted while storing the schedule: run {run_id} not started, {done:,} of {total:,} trials stored "  # fmt: skip
               f"(listed by 'isoplan runs --all' only)\nresume with: {hint}\nrun: {run_id}")  # fmt: skip


def _select_new(store_path: str, prepared: Prepared, selection: Selection, from_run: str | None) -> tuple[Callable[[], Iterator[Any]], int, list[Any], dict[str, Any]]:  # fmt: skip
    """The trials of a new run that ``selection`` keeps (a generator factory: the schedule
    is streamed), their count, the first kept trial of each configuration, and what to
    record."""
    outcomes: dict[str, str | None] = {}
    source = None
    if selection.failed:
        with Store(store_path, readonly=True) as store:
            source = _failed_source(store, prepared, from_run)
            outcomes = store.unfinished(source.id)

    def kept() -> Iterator[Any]:
        for t in prepared.schedule:
            if (not selection.failed or t.trial_id in outcomes) and selection.keeps(t, outcomes.get(t.trial_id)):  # fmt: skip
                yield t

    count, samples = 0, {}
    for t in kept():  # counted before the run is recorded: a selection of nothing records none
        count += 1
        samples.setdefault((t.clause, t.configuration_key), t)
    record = {**selection.to_json(), "trials": count, "of": prepared.schedule.count}
    if source is not None:
        record["failed_of"] = source.id
    if count:
        why = ""
    elif source is not None:
        why = f"every selected trial of run {source.id} completed"
    else:
        raise UsageError(f"{selection.describe()} matches none of the {prepared.schedule.count} trials of the plan")  # fmt: skip
    return kept, count, list(samples.values()), {"selection": record, "why": why}


def _failed_source(store: Store, prepared: Prepared, from_run: str | None) -> RunRow:
    if from_run is not None:
        run = store.run(from_run)
    else:
        same = [r for r in store.runs() if r.plan_hash == prepared.schedule.plan_hash]
        if not same:
            raise UsageError(f"--failed: no earlier run of this plan in {store.path}; name one with --from")  # fmt: skip
        run = same[-1]
    if run.plan_hash != prepared.schedule.plan_hash:
        changes = plan_changes(run.plan_json, prepared.plan_json) or ["(the plan hash differs)"]
        raise UsageError(f"--failed: the plan changed since run {run.id}:\n  " + "\n  ".join(changes))  # fmt: skip
    return run


def _select_rerun(store: Store, run: RunRow, selection: Selection) -> None:
    """``--failed --resume RUN``: RUN's selected trials that did not complete run again."""
    again = [r.trial_id for r in store.iter_trials(run.id) if r.outcome not in (None, "completed", "skipped") and selection.keeps(r, r.outcome)]  # fmt: skip
    store.mark_rerun(run.id, again, selection.to_json())


def _after_failed_resume(previous: str) -> str:
    """The status a resumed run keeps when its backend does not open (nothing ran)."""
    return "interrupted" if previous == "running" else previous


def _get(obj: Any, *names: str) -> Any:
    for name in names:
        obj = getattr(obj, name, None)
        if obj is None:
            return None
    return str(obj)


def _execute(store: Store, run: RunRow, prepared: Prepared, cls: type[Backend], backend: str, plan_path: str, store_path: str, jobs: int, yes: bool, fail_fast: bool, retries: int | None, deadline_grace: float, settings_map: dict[str, Any], no_bag: bool, hint: str, previous: str | None, full: bool = False, allow_missing: bool = False, executor: str = "local", address: str | None = None) -> int:  # fmt: skip
    out = sys.stdout
    from isoplan.spec.validator import validate_conditions

    plan = prepared.plan
    defaults = getattr(plan, "defaults", None)
    n_retries = retries if retries is not None else int(getattr(defaults, "retries", 2) or 0)
    settings = RunSettings(retries=n_retries, fail_fast=fail_fast, jobs=jobs, deadline_grace=deadline_grace, executor=executor, address=address)  # fmt: skip
    run_dir = bag_dir(store_path) / run.id
    factory = BackendFactory(
        backend_target(backend),
        BackendOptions(plan=plan, settings=settings_map, run_dir=str(run_dir)),
    )
    progress = _StartWatch(make_progress(out))
    confirm: Confirmer
    ask: Asker
    if not cls.operator or yes:
        by = "yes" if cls.operator else "auto"
        confirm, ask = auto_confirmer(by), auto_asker(by)
    else:
        terminal = TerminalConfirmer(out, pause=progress.paused)
        confirm, ask = terminal, terminal.ask
    bag = None if no_bag else RunBag(segment_path(store_path, run.id), run.started)
    if bag is not None and run.resumes:
        missing = [r for r in store.iter_trials(run.id) if r.outcome not in (None, Outcome.SKIPPED.value) and r.trial_id not in bag.in_earlier_segments]  # fmt: skip
        if missing:
            bag.backfill(
                TrialResult(
                    r.trial(),
                    Outcome(r.outcome),
                    r.reason or "",
                    r.started or "",
                    r.ended or "",
                    store.record(run.id, r.trial_id),
                )  # fmt: skip
                for r in missing
            )
            progress.note(f"run bag: {len(missing)} stored trials missing from earlier segments written to {bag.path.name}")  # fmt: skip
    for f in prepared.findings:
        if f["level"] != "error" or f["accepted"]:
            progress.note(f"{f['level']}: clause {f['clause']} {f['rule']}: {f['message']}")
    if run.backend_version and run.backend_version != str(cls.version):
        progress.note(f"warning: run {run.id} began on {backend} {run.backend_version}; resuming on {cls.version}")  # fmt: skip
    total = sum(store.counts(run.id).values())  # not the whole schedule read back
    chosen = recorded(store.run(run.id).options)
    if chosen:
        progress.note(f"selection: {chosen}")
    progress.note(f"run {run.id}: {total} trial{'s' if total != 1 else ''} of {plan_path} on {backend} {cls.version}, store {store_path}")  # fmt: skip

    def check(trial: Any, record: Any) -> list[Any]:
        return list(validate_conditions(plan, record.conditions))

    controller = StopController(out=progress.note)
    try:
        with controller:
            summary = run_schedule(store, run.id, factory, settings, confirm=confirm, ask=ask, check=check,
                                   observer=progress, controller=controller, bag=bag)  # fmt: skip
    except Exception as exc:  # IsoplanError (one line) or a bug (traceback): resumable
        if not progress.started:  # the backend never opened: nothing of this session ran
            store.finish_run(run.id, NOT_STARTED if previous is None else _after_failed_resume(previous))  # fmt: skip
            if previous is None:
                click.echo(f"run {run.id} not started: the backend did not open; nothing was run "
                           f"(listed by 'isoplan runs --all' only)", err=True)  # fmt: skip
                raise
        else:
            store.finish_run(run.id, "error")
        if not isinstance(exc, IsoplanError):
            click.echo(f"internal error: {type(exc).__name__}: {exc}", err=True)
        click.echo(f"resume with: {hint}")
        click.echo(f"run: {run.id}")
        raise
    finally:
        if bag is not None:
            bag.close()
    if bag is not None and bag.error:
        click.echo(f"warning: {bag.error}", err=True)
    counts = ", ".join(f"{v} {k}" for k, v in sorted(summary.counts.items()))
    click.echo(f"run {summary.status}: {counts}" + (f" ({summary.message})" if summary.message else ""))  # fmt: skip
    code = 0
    if summary.status in ("completed",):
        from isoplan.runner.results_layout import output_width

        click.echo(render(store, run.id, None, full, output_width(), allow_missing=allow_missing))  # fmt: skip
        code = exit_code(run_results(store, run.id), allow_missing)
    else:
        click.echo(f"resume with: {hint}")
    click.echo(f"run: {run.id}")
    if summary.status == "stopped":
        return EXIT_STOPPED
    if summary.status == "interrupted":
        return EXIT_INTERRUPTED
    return code
