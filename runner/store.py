"""The result store: runs, trials, records and metrics in SQLite or PostgreSQL (docs/store.md).

Durability contract: SQLite in WAL mode with ``synchronous=FULL``, PostgreSQL with its
default durable commits; every trial is stored in its own transaction when it ends
(``store_trial``), so a crash or SIGKILL loses at most the trial in progress and never
leaves one half-stored. A trial row exists from ``create_run`` on with ``outcome`` NULL
(pending); ``store_trial`` fills it once, so resuming can never duplicate a trial. What an
attempt observed before it failed (``TrialAborted.record``) is kept in ``attempt_records``,
apart from the records the results are computed from. Readers (report, diff, replay) use
the read methods and ``Store(location, readonly=True)``, which also opens stores on
read-only media. The schema (``store_schema``) is one for both databases.
"""

from __future__ import annotations

import io
import json
import os
import secrets
import socket
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from dataclasses import fields as dataclass_fields
from datetime import UTC, datetime
from itertools import islice
from typing import Any

import numpy as np
from isoplan.runner import store_schema as schema
from isoplan.runner.outcomes import ELIGIBLE, OUTCOME_DESCRIPTIONS, TrialResult
from isoplan.runner.store_engine import Database, reason
from isoplan.runner.store_schema import SCHEMA_VERSION
from isoplan.runner.store_url import DEFAULT_STORE
from isoplan.spec.errors import StoreError
from isoplan.spec.trial import Event, OccupancyGrid, Trial, TrialRecord
from sqlalchemy import Connection, exc, select, text

from isoplan import __version__

__all__ = [
    "DEFAULT_STORE", "NOT_STARTED", "SCHEMA_VERSION", "RunRow", "ScheduleInterrupted", "Store",
    "TrialRow", "decode_record", "encode_record", "new_run_id", "now",
]  # fmt: skip

_FILL = (
    "UPDATE trials SET outcome = :outcome, reason = :reason, attempts = :attempts,"
    " started = :started, ended = :ended, wall_s = :wall_s"
    " WHERE run_id = :run_id AND trial_id = :trial_id AND "
)
_FILL_PENDING = text(_FILL + "outcome IS NULL")
_FILL_SKIPPED = text(_FILL + "outcome = 'skipped'")

_SELECT_TRIALS = (
    "SELECT trial_id, position, clause, configuration_key, repetition, seed, outcome, reason,"
    " attempts, started, ended, wall_s, trial_json FROM trials"
)
TRIAL_BATCH = 1000
"""Trials inserted per transaction when a schedule is stored (bounded memory), and read
per query when one is read back."""
NOT_STARTED = "not_started"
"""Status of a run nothing ran in yet: its schedule is being stored, or its backend never
opened; ``isoplan runs`` hides it."""


def now() -> str:
    """The current UTC time as stored: ISO 8601 with milliseconds and ``Z``."""
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z"


def new_run_id() -> str:
    """A short, unique, sortable run id: ``YYYYMMDDTHHMMSS-xxxx`` (UTC).

    The 4 hex digits are the millisecond times 16 plus a random digit, so ids sort by
    creation time; ``create_run`` draws again on the rare collision.
    """
    t = datetime.now(UTC)
    suffix = (t.microsecond // 1000) * 16 + secrets.randbelow(16)
    return f"{t.strftime('%Y%m%dT%H%M%S')}-{suffix:04x}"


class ScheduleInterrupted(KeyboardInterrupt):
    """Ctrl-C while ``create_run`` stored the schedule: run ``run_id`` stays ``not_started``
    with the batches stored so far (``store_schedule`` can add the rest)."""

    def __init__(self, run_id: str) -> None:
        super().__init__(run_id)
        self.run_id = run_id


@dataclass(frozen=True)
class RunRow:
    """One row of ``runs``; ``findings`` are the plan-level validator findings."""

    id: str
    plan_path: str | None
    plan_text: str
    plan_json: str
    plan_hash: str
    name: str | None
    robot: str | None
    firmware: str | None
    site: str | None
    backend: str
    backend_version: str | None
    isoplan_version: str
    host: str
    pid: int | None
    started: str
    ended: str | None
    status: str
    options: dict[str, Any]
    resumes: int
    findings: list[dict[str, Any]]


@dataclass(frozen=True)
class TrialRow:
    """One row of ``trials``; ``outcome`` is None while the trial is pending."""

    trial_id: str
    position: int
    clause: str
    configuration_key: str
    repetition: int
    seed: int
    outcome: str | None
    reason: str | None
    attempts: int
    started: str | None
    ended: str | None
    wall_s: float | None
    trial_json: str

    def trial(self) -> Trial:
        return Trial.from_json(json.loads(self.trial_json))


class Store:
    """The result store (context manager): an SQLite file or a PostgreSQL database.

    Args:
        location: the SQLite file, or ``postgresql://USER@HOST[:PORT]/DB``.
        readonly: open for reading only; the store must exist; nothing is ever written.
        create: create the store when missing (ignored when ``readonly``): the SQLite
            file, or the tables of an existing PostgreSQL database (created on first use).

    Raises:
        StoreError: missing, unreadable or read-only store, not a database, not an isoplan
            store, or a schema newer than this isoplan. Nothing is written in that case.
    """

    def __init__(self, location: str | os.PathLike[str], *, readonly: bool = False, create: bool = True):  # fmt: skip
        self.location = str(location)
        self.readonly = readonly
        self._db = Database(self.location, readonly=readonly, create=create)
        self.name = self._db.name
        self.path = self.name  # older callers' name for the store as shown in messages
        try:
            self._prepare(create)
        except exc.DBAPIError as e:
            self._db.close()
            raise StoreError(f"cannot use store {self.name}: {reason(e)}") from e
        except BaseException:
            self._db.close()
            raise

    def _prepare(self, create: bool) -> None:
        tables = self._db.tables()
        known = {t.name for t in schema.metadata.sorted_tables}
        if "schema_version" not in tables:
            if tables and (self._db.dialect == "sqlite" or tables & known):
                raise StoreError(
                    f"{self.name} is a database but not an isoplan store "
                    f"(it has {', '.join(sorted(tables)[:5])} but no schema_version table)"
                )
            if self.readonly or (self._db.dialect == "postgresql" and not create):
                what = "an empty database" if not tables else "a database without isoplan tables"
                raise StoreError(f"{self.name} is {what}, not an isoplan store")
            with self._db.schema_lock() as conn:
                if "schema_version" not in self._db.tables():  # another process may have won
                    schema.create(conn, [
                        {"name": o.value, "eligible": int(o in ELIGIBLE), "description": d}
                        for o, d in OUTCOME_DESCRIPTIONS.items()
                    ])  # fmt: skip
        version = self._version(self._db.conn)
        if version > SCHEMA_VERSION:
            raise StoreError(
                f"store {self.name} has schema v{version}, newer than this isoplan's "
                f"v{SCHEMA_VERSION}: upgrade isoplan"
            )
        if version < SCHEMA_VERSION:
            if self.readonly:
                raise StoreError(
                    f"store {self.name} has schema v{version}; open it once read-write to migrate"
                )
            with self._db.schema_lock() as conn:
                version = self._version(conn)  # another process may have migrated it
                for v in range(version, SCHEMA_VERSION):
                    schema.MIGRATIONS[v](conn)
                conn.execute(schema.schema_version.update().values(version=SCHEMA_VERSION))

    def _version(self, conn: Connection) -> int:
        row = conn.execute(text("SELECT version FROM schema_version")).fetchone()
        if row is None:
            raise StoreError(f"store {self.name} has an empty schema_version table")
        return int(row[0])

    @property
    def dialect(self) -> str:
        """``sqlite`` or ``postgresql``."""
        return self._db.dialect

    # -- lifecycle -------------------------------------------------------------------------

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _tx(self) -> Any:
        return self._db.transaction()

    def _rows(self, sql: str, **params: Any) -> list[dict[str, Any]]:
        try:
            return [dict(r) for r in self._db.conn.execute(text(sql), params).mappings()]
        except exc.DBAPIError as e:
            raise StoreError(f"cannot read store {self.name}: {reason(e)}") from e

    # -- writing ---------------------------------------------------------------------------

    def create_run(
        self,
        *,
        trials: Iterable[Trial],
        plan_text: str,
        plan_json: str,
        plan_hash: str,
        backend: str,
        backend_version: str | None = None,
        plan_path: str | None = None,
        name: str | None = None,
        robot: str | None = None,
        firmware: str | None = None,
        site: str | None = None,
        findings: Iterable[dict[str, Any]] = (),
        options: dict[str, Any] | None = None,
        run_id: str | None = None,
        progress: Callable[[int], None] | None = None,
    ) -> str:
        """Insert a run and all its trials (pending); return the run id.

        The run is recorded as ``not_started`` and its schedule (``trials``, any iterable:
        a streamed schedule) stored by ``store_schedule``, a transaction per batch; only
        then is it ``running``. A Ctrl-C meanwhile (``KeyboardInterrupt``) leaves a
        ``not_started`` run holding the first batches (``--resume`` stores the rest); any
        other error removes the run. A drawn run id that another writer took meanwhile is
        drawn again.
        """
        findings = list(findings)
        row = {
            "plan_path": plan_path, "plan_text": plan_text, "plan_json": plan_json,
            "plan_hash": plan_hash, "name": name, "robot": robot, "firmware": firmware,
            "site": site, "backend": backend, "backend_version": backend_version,
            "isoplan_version": __version__, "host": socket.gethostname(), "pid": os.getpid(),
            "started": now(), "status": NOT_STARTED,
            "options": json.dumps(options or {}, sort_keys=True),
        }  # fmt: skip
        for _ in range(100):
            rid = run_id or new_run_id()
            try:
                with self._tx() as conn:
                    conn.execute(schema.runs.insert(), {"id": rid, **row})
                    self._insert_findings(conn, rid, None, findings)
                break
            except StoreError as e:
                taken = isinstance(e.__cause__, exc.IntegrityError) and self._exists(rid)
                if run_id is not None or not taken:
                    raise
        else:
            raise StoreError(f"cannot draw a free run id in {self.name}")
        try:
            self.store_schedule(rid, trials, progress=progress)
        except KeyboardInterrupt as e:
            raise ScheduleInterrupted(rid) from e
        except Exception:
            self._delete_run(rid)
            raise
        self.finish_run(rid, "running", ended=False)
        return rid

    def _exists(self, rid: str) -> bool:
        return bool(self._rows("SELECT 1 AS x FROM runs WHERE id = :rid", rid=rid))

    def _delete_run(self, rid: str) -> None:
        with self._tx() as conn:
            for table in reversed(schema.RUN_TABLES):
                key = table.c.id if table is schema.runs else table.c.run_id
                conn.execute(table.delete().where(key == rid))

    def store_schedule(self, run_id: str, trials: Iterable[Trial], *, start: int = 0, progress: Callable[[int], None] | None = None) -> int:  # fmt: skip
        """Insert ``trials`` as pending rows of ``run_id`` at positions ``start``, ``start + 1``,
        ... in batches of ``TRIAL_BATCH``, each committed on its own (memory, transaction
        and a Ctrl-C's wait all bounded by a batch), calling ``progress`` with the count
        stored after each; return the count.

        Raises:
            StoreError: the schedule holds a trial id twice.
        """
        seen: set[str] = set()
        position = start
        it: Iterator[Trial] = iter(trials)
        while batch := list(islice(it, TRIAL_BATCH)):
            rows = []
            for t in batch:
                if t.trial_id in seen:
                    raise StoreError(f"the schedule holds duplicate trial id {t.trial_id}")
                seen.add(t.trial_id)
                rows.append({
                    "run_id": run_id, "trial_id": t.trial_id, "position": position,
                    "clause": t.clause, "configuration_key": t.configuration_key,
                    "repetition": t.repetition, "seed": t.seed,
                    "trial_json": json.dumps(t.to_json(), sort_keys=True),
                })  # fmt: skip
                position += 1
            with self._tx() as conn:
                conn.execute(schema.trials.insert(), rows)
            if progress is not None:
                progress(position - start)
        return position - start

    def resume_run(self, run_id: str) -> None:
        """Mark a run as running again in this process (``--resume``)."""
        with self._tx() as conn:
            cur = conn.execute(
                text(
                    "UPDATE runs SET status = 'running', ended = NULL, host = :host, pid = :pid,"
                    " resumes = resumes + 1 WHERE id = :rid"
                ),
                {"host": socket.gethostname(), "pid": os.getpid(), "rid": run_id},
            )
            if cur.rowcount != 1:
                raise StoreError(f"no run {run_id} in {self.name}")

    def store_trial(self, run_id: str, result: TrialResult) -> None:
        """Store one finished trial (outcome, attempts, record, confirmations) atomically.

        An attempt carrying a ``partial`` record (``Attempt.partial``) has it stored
        in ``attempt_records``; one that cannot be encoded is named in the attempt's reason.

        Raises:
            StoreError: the trial is not pending in this run (it was stored already).
        """
        t = result.trial
        key = {"run_id": run_id, "trial_id": t.trial_id}
        reasons = {a.attempt: a.reason for a in result.attempts}
        partials = []
        for a in result.attempts:
            partial = a.partial
            if partial is None:
                continue
            try:
                meta, blob = encode_record(partial)
            except (TypeError, ValueError) as e:
                reasons[a.attempt] = f"{a.reason}; partial record not storable: {e}"
                continue
            partials.append({
                **key, "attempt": a.attempt, "termination": str(partial.termination),
                "duration_s": _float(partial.duration) or 0.0,
                "samples": int(len(np.asarray(partial.ground_truth))), "meta": meta, "arrays": blob,
            })  # fmt: skip
        n_steps = len(t.setup_steps)
        with self._db.transaction(pipelined=True) as conn:
            values = {
                **key, "outcome": result.outcome.value, "reason": result.reason,
                "attempts": len(result.attempts), "started": result.started,
                "ended": result.ended, "wall_s": _seconds_between(result.started, result.ended),
            }  # fmt: skip
            # A pending trial has no rows elsewhere yet; a skipped one may (a resumed run
            # stores it anew), so only then are its earlier rows cleared first.
            if self._db.rowcount(_FILL_PENDING, values) != 1:
                if self._db.rowcount(_FILL_SKIPPED, values) != 1:
                    raise StoreError(f"trial {t.trial_id} is not pending in run {run_id}")
                for table in (schema.attempts, schema.attempt_records, schema.records,
                              schema.confirmations, schema.findings):  # fmt: skip
                    conn.execute(
                        table.delete().where(
                            table.c.run_id == run_id, table.c.trial_id == t.trial_id
                        )
                    )
            _insert(conn, schema.attempts, [
                {**key, "attempt": a.attempt, "outcome": a.outcome.value,
                 "reason": reasons[a.attempt], "started": a.started, "ended": a.ended}
                for a in result.attempts
            ])  # fmt: skip
            _insert(conn, schema.attempt_records, partials)
            _insert(conn, schema.confirmations, [
                {**key, "attempt": c.attempt, "step_index": c.step_index, "step": c.step,
                 "confirmed_at": c.confirmed_at, "by": c.by,
                 "source": "setup" if c.step_index < n_steps else "backend"}
                for c in result.confirmations
            ])  # fmt: skip
            self._insert_findings(conn, run_id, t.trial_id, result.findings)
            if result.record is not None:
                meta, blob = encode_record(result.record)
                conn.execute(schema.records.insert(), {
                    **key, "termination": result.record.termination,
                    "duration_s": float(result.record.duration),
                    "samples": int(len(result.record.ground_truth)), "meta": meta, "arrays": blob,
                })  # fmt: skip

    def store_metrics(self, run_id: str, metrics: Iterable[Any]) -> None:
        """Replace the run's metrics with ``metrics`` (``Metric`` objects) in one transaction."""
        rows = []
        for position, m in enumerate(metrics):
            samples = getattr(m, "samples", None)
            rows.append({
                "run_id": run_id, "clause": m.clause, "configuration": m.configuration,
                "name": m.name, "value": _float(m.value), "unit": m.unit, "n": m.n,
                "ci_low": _float(m.ci_low), "ci_high": _float(m.ci_high), "version": m.version,
                "better": m.better,
                "samples": None if samples is None else json.dumps([_float(s) for s in samples]),
                "warning": getattr(m, "warning", None), "position": position,
            })  # fmt: skip
        with self._tx() as conn:
            conn.execute(schema.metrics.delete().where(schema.metrics.c.run_id == run_id))
            _insert(conn, schema.metrics, rows)

    def finish_run(self, run_id: str, status: str, *, ended: bool = True) -> None:
        """Set the run's final status (completed, interrupted, stopped, error) and end time
        (none with ``ended=False``)."""
        with self._tx() as conn:
            conn.execute(
                schema.runs.update()
                .where(schema.runs.c.id == run_id)
                .values(status=status, ended=now() if ended else None)
            )

    def mark_rerun(self, run_id: str, trial_ids: Sequence[str], selection: dict[str, Any]) -> None:
        """Set stored trials back to ``skipped`` so the run executes them again (``run --failed
        --resume``); their outcome, reason and attempts before are kept in the run's
        ``options.reruns`` (one entry per rerun: time, selection, trials)."""
        if not trial_ids:
            return
        ids = list(trial_ids)
        t = schema.trials
        with self._tx() as conn:
            row = conn.execute(select(schema.runs.c.options).where(schema.runs.c.id == run_id)).fetchone()  # fmt: skip
            if row is None:
                raise StoreError(f"no run {run_id} in {self.name}")
            options = json.loads(row[0] or "{}")
            before = [
                {
                    "trial_id": r.trial_id,
                    "outcome": r.outcome,
                    "reason": r.reason,
                    "attempts": r.attempts,
                }  # fmt: skip
                for r in conn.execute(
                    select(t.c.trial_id, t.c.outcome, t.c.reason, t.c.attempts)
                    .where(t.c.run_id == run_id, t.c.trial_id.in_(ids))
                    .order_by(t.c.position)
                )
            ]
            options.setdefault("reruns", []).append({"at": now(), "selection": selection, "trials": before})  # fmt: skip
            conn.execute(
                schema.runs.update()
                .where(schema.runs.c.id == run_id)
                .values(options=json.dumps(options, sort_keys=True))
            )
            conn.execute(
                t.update()
                .where(t.c.run_id == run_id, t.c.trial_id.in_(ids))
                .values(outcome="skipped", reason="rerun requested (--failed)")
            )

    @staticmethod
    def _insert_findings(
        conn: Connection, run_id: str, trial_id: str | None, findings: Iterable[dict[str, Any]]
    ) -> None:
        _insert(conn, schema.findings, [
            {"run_id": run_id, "trial_id": trial_id, "rule": f.get("rule"),
             "clause": f.get("clause"), "level": f.get("level", "error"),
             "message": f.get("message", ""), "accepted": int(bool(f.get("accepted", False)))}
            for f in findings
        ])  # fmt: skip

    # -- reading ---------------------------------------------------------------------------

    def runs(self) -> list[RunRow]:
        """Every run, oldest first."""
        return [self.run(r["id"]) for r in self._rows("SELECT id FROM runs ORDER BY started, id")]

    def resolve(self, ref: str) -> str:
        """A run id from ``ref``: an exact id, ``last``, or a unique prefix of an id."""
        if ref == "last":
            rows = self._rows("SELECT id FROM runs ORDER BY started DESC, id DESC LIMIT 1")
            if not rows:
                raise StoreError(f"no runs in {self.name}")
            return str(rows[0]["id"])
        ids = [
            r["id"]
            for r in self._rows(
                "SELECT id FROM runs WHERE substr(id, 1, :n) = :ref", n=len(ref), ref=ref
            )
        ]
        if ref in ids:
            return ref
        if len(ids) == 1:
            return str(ids[0])
        if not ids:
            raise StoreError(f"no run {ref} in {self.name}")
        raise StoreError(f"run id {ref} is ambiguous in {self.name}: {', '.join(sorted(ids))}")

    def run(self, ref: str) -> RunRow:
        """One run by id, unique id prefix, or ``last``. Raises StoreError if unknown."""
        rid = self.resolve(ref)
        d = self._rows("SELECT * FROM runs WHERE id = :rid", rid=rid)[0]
        d["options"] = json.loads(d["options"] or "{}")
        d["findings"] = self.findings(rid, trial_level=False)
        return RunRow(**d)

    def trials(self, run_id: str) -> list[TrialRow]:
        """The run's trials in schedule order (pending ones have outcome None)."""
        return list(self.iter_trials(run_id))

    def iter_trials(self, run_id: str, *, clause: str | None = None, to_run: bool = False) -> Iterator[TrialRow]:  # fmt: skip
        """The run's trials in schedule order, read ``TRIAL_BATCH`` positions at a time
        (bounded memory and short queries for any schedule size); only ``clause``'s, or with
        ``to_run`` only those the run still executes (pending or ``skipped``).

        Each batch is its own query, so the caller may write the store between two trials.
        """
        sql = _SELECT_TRIALS + " WHERE run_id = :rid AND position >= :low AND position < :high"
        if clause is not None:
            sql += " AND clause = :clause"
        if to_run:
            sql += " AND (outcome IS NULL OR outcome = 'skipped')"
        sql += " ORDER BY position"
        rid = self.resolve(run_id)
        last = self._rows("SELECT MAX(position) AS p FROM trials WHERE run_id = :rid", rid=rid)[0]["p"]  # fmt: skip
        for low in range(0, -1 if last is None else last + 1, TRIAL_BATCH):
            rows = self._rows(sql, rid=rid, low=low, high=low + TRIAL_BATCH, clause=clause)
            yield from (TrialRow(**r) for r in rows)

    def trial(self, run_id: str, trial_id: str) -> TrialRow:
        """One trial of the run. Raises StoreError if the run has no such trial."""
        rows = self._rows(
            _SELECT_TRIALS + " WHERE run_id = :rid AND trial_id = :tid",
            rid=self.resolve(run_id), tid=trial_id,
        )  # fmt: skip
        if not rows:
            raise StoreError(f"no trial {trial_id} in run {run_id} of {self.name}")
        return TrialRow(**rows[0])

    def unfinished(self, run_id: str) -> dict[str, str | None]:
        """trial id -> stored outcome (None: pending) of the run's trials that did not
        complete (``--failed``), without the trials themselves."""
        sql = (
            "SELECT trial_id, outcome FROM trials WHERE run_id = :rid"
            " AND (outcome IS NULL OR outcome <> 'completed')"
        )
        rows = self._rows(sql, rid=self.resolve(run_id))
        return {r["trial_id"]: r["outcome"] for r in rows}

    def schedule(self, run_id: str) -> list[Trial]:
        """The run's trials as ``Trial`` objects, in schedule order."""
        return [row.trial() for row in self.trials(run_id)]

    def record(self, run_id: str, trial_id: str) -> TrialRecord | None:
        """The stored record of one trial, or None (pending, or no record was made)."""
        rows = self._rows(
            "SELECT termination, duration_s, meta, arrays FROM records"
            " WHERE run_id = :rid AND trial_id = :tid",
            rid=self.resolve(run_id), tid=trial_id,
        )  # fmt: skip
        if not rows:
            return None
        r = rows[0]
        return decode_record(trial_id, r["termination"], r["duration_s"], r["meta"], r["arrays"])

    def attempt_record(self, run_id: str, trial_id: str, attempt: int) -> TrialRecord | None:
        """What one failed attempt observed before it ended (``attempt_records``), or None.

        Never part of the results: only ``record`` (the trial's final record) is.
        """
        rows = self._rows(
            "SELECT termination, duration_s, meta, arrays FROM attempt_records"
            " WHERE run_id = :rid AND trial_id = :tid AND attempt = :a",
            rid=self.resolve(run_id), tid=trial_id, a=attempt,
        )  # fmt: skip
        if not rows:
            return None
        r = rows[0]
        return decode_record(trial_id, r["termination"], r["duration_s"], r["meta"], r["arrays"])

    def eligible(self, run_id: str) -> list[tuple[Trial, TrialRecord]]:
        """(trial, record) pairs of the trials that enter the results, in schedule order."""
        pairs = []
        for row in self.trials(run_id):
            if row.outcome in {o.value for o in ELIGIBLE}:
                record = self.record(run_id, row.trial_id)
                if record is not None:
                    pairs.append((row.trial(), record))
        return pairs

    def metrics(self, run_id: str) -> list[Any]:
        """The run's stored ``Metric`` objects (with samples), in the order they were computed."""
        from isoplan.spec.metrics.common import Metric

        accepted = {f.name for f in dataclass_fields(Metric)}
        out = []
        for d in self._rows(
            "SELECT clause, configuration, name, value, unit, n, ci_low, ci_high, version, better,"
            " samples, warning FROM metrics WHERE run_id = :rid ORDER BY position",
            rid=self.resolve(run_id),
        ):
            d["value"] = _nan(d["value"])
            d["samples"] = tuple(_nan(s) for s in json.loads(d["samples"])) if d["samples"] else ()
            out.append(Metric(**{k: v for k, v in d.items() if k in accepted}))
        return out

    def confirmations(self, run_id: str) -> list[dict[str, Any]]:
        """Every recorded operator confirmation of the run, in time order."""
        return self._rows(
            "SELECT trial_id, attempt, step_index, step, confirmed_at, by, source FROM confirmations"
            " WHERE run_id = :rid ORDER BY confirmed_at, trial_id, attempt, step_index",
            rid=self.resolve(run_id),
        )

    def attempts(self, run_id: str, trial_id: str | None = None) -> list[dict[str, Any]]:
        """Every attempt of the run's trials (or of one trial); ``partial_samples`` is the
        ground-truth row count of its partial record (``attempt_record``), None without one."""
        sql = (
            "SELECT a.trial_id, a.attempt, a.outcome, a.reason, a.started, a.ended,"
            " p.samples AS partial_samples FROM attempts a LEFT JOIN attempt_records p"
            " ON p.run_id = a.run_id AND p.trial_id = a.trial_id AND p.attempt = a.attempt"
            " WHERE a.run_id = :rid"
        )
        if trial_id is not None:
            sql += " AND a.trial_id = :tid"
        return self._rows(sql + " ORDER BY a.started, a.attempt", rid=self.resolve(run_id), tid=trial_id)  # fmt: skip

    def findings(self, run_id: str, *, trial_level: bool | None = None) -> list[dict[str, Any]]:
        """Validator findings: plan-level (``trial_level=False``), per trial (True) or all."""
        sql = "SELECT trial_id, rule, clause, level, message, accepted FROM findings WHERE run_id = :rid"  # fmt: skip
        if trial_level is True:
            sql += " AND trial_id IS NOT NULL"
        elif trial_level is False:
            sql += " AND trial_id IS NULL"
        return self._rows(sql + " ORDER BY id", rid=self.resolve(run_id))

    def counts(self, run_id: str) -> dict[str, int]:
        """Number of trials per outcome (``pending`` for those without one)."""
        rows = self._rows(
            "SELECT COALESCE(outcome, 'pending') AS k, COUNT(*) AS n FROM trials"
            " WHERE run_id = :rid GROUP BY COALESCE(outcome, 'pending')",
            rid=self.resolve(run_id),
        )
        return {str(r["k"]): int(r["n"]) for r in rows}

    def integrity_check(self) -> str:
        """SQLite's ``PRAGMA integrity_check``: ``ok`` for a sound file."""
        if self.dialect != "sqlite":
            raise StoreError(
                "integrity_check is SQLite's; a PostgreSQL server checks its own pages "
                "(initdb --data-checksums, pg_amcheck)"
            )
        return str(self._rows("PRAGMA integrity_check")[0]["integrity_check"])


def _insert(conn: Connection, table: Any, rows: list[dict[str, Any]]) -> None:
    """``executemany`` of ``rows`` into ``table`` (nothing for no rows)."""
    if rows:
        conn.execute(table.insert(), rows)


def _float(value: Any) -> float | None:
    if value is None:
        return None
    v = float(value)
    return v if np.isfinite(v) else None


def _nan(value: Any) -> float:
    return float("nan") if value is None else float(value)


def _seconds_between(start: str, end: str) -> float:
    def parse(s: str) -> datetime:
        return datetime.fromisoformat(s.replace("Z", "+00:00"))

    return round((parse(end) - parse(start)).total_seconds(), 3)


# -- record codec: arrays in one npz blob, the rest as JSON -----------------------------------


def encode_record(record: TrialRecord) -> tuple[str, bytes]:
    """(meta JSON, npz bytes) of a record; arrays keep their float64 values exactly."""
    arrays: dict[str, np.ndarray] = {
        "ground_truth": np.asarray(record.ground_truth, dtype=np.float64),
        "attained": np.asarray(record.attained, dtype=np.float64),
    }
    if record.odometry is not None:
        arrays["odometry"] = np.asarray(record.odometry, dtype=np.float64)
    meta: dict[str, Any] = {
        "events": [[e.t, e.kind, e.detail] for e in record.events],
        "conditions": record.conditions,
        "extras": record.extras,
    }
    if record.occupancy_map is not None:
        arrays["map"] = np.asarray(record.occupancy_map.data, dtype=np.int8)
        meta["map"] = {
            "resolution": record.occupancy_map.resolution,
            "origin": list(record.occupancy_map.origin),
        }
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return json.dumps(meta, sort_keys=True, allow_nan=True), buf.getvalue()


def decode_record(
    trial_id: str, termination: str, duration: float, meta_text: str, blob: bytes
) -> TrialRecord:
    """The inverse of ``encode_record``."""
    meta = json.loads(meta_text)
    with np.load(io.BytesIO(blob), allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    grid = None
    if "map" in arrays:
        m = meta["map"]
        grid = OccupancyGrid(arrays["map"], float(m["resolution"]), tuple(m["origin"]))
    return TrialRecord(
        trial_id=trial_id,
        ground_truth=arrays["ground_truth"],
        attained=arrays["attained"],
        termination=termination,
        duration=float(duration),
        odometry=arrays.get("odometry"),
        events=tuple(Event(float(t), str(k), str(d)) for t, k, d in meta["events"]),
        occupancy_map=grid,
        conditions={str(k): float(v) for k, v in meta["conditions"].items()},
        extras=meta["extras"],
    )
