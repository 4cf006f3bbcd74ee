"""The store's one schema and one set of migrations, for SQLite and PostgreSQL (docs/store.md).

Tables are SQLAlchemy Core objects, so each dialect gets its own DDL from one definition
(``BLOB``/``BYTEA``, ``DOUBLE``/``DOUBLE PRECISION``, an auto-numbered ``findings.id``).
``create`` and ``migrate`` run inside the caller's schema lock (``store_engine``).
"""

from __future__ import annotations

from collections.abc import Callable

from sqlalchemy import (
    BigInteger,
    Column,
    Connection,
    Double,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    MetaData,
    PrimaryKeyConstraint,
    Table,
    Text,
    inspect,
    text,
)

SCHEMA_VERSION = 5

TEXT = Text().with_variant(Text(collation="C"), "postgresql")
"""Text compared and sorted by code point on both databases (SQLite's ``BINARY``; on
PostgreSQL the ``C`` collation, whatever the server's locale), so run ids sort by time."""

metadata = MetaData()

schema_version = Table("schema_version", metadata, Column("version", Integer, nullable=False))
outcomes = Table(
    "outcomes",
    metadata,
    Column("name", TEXT, primary_key=True),
    Column("eligible", Integer, nullable=False),
    Column("description", TEXT, nullable=False),
)
runs = Table(
    "runs",
    metadata,
    Column("id", TEXT, primary_key=True),
    Column("plan_path", TEXT),
    Column("plan_text", TEXT, nullable=False),
    Column("plan_json", TEXT, nullable=False),
    Column("plan_hash", TEXT, nullable=False),
    Column("name", TEXT),
    Column("robot", TEXT),
    Column("firmware", TEXT),
    Column("site", TEXT),
    Column("backend", TEXT, nullable=False),
    Column("backend_version", TEXT),
    Column("isoplan_version", TEXT, nullable=False),
    Column("host", TEXT, nullable=False),
    Column("pid", BigInteger),
    Column("started", TEXT, nullable=False),
    Column("ended", TEXT),
    Column("status", TEXT, nullable=False),
    Column("options", TEXT, nullable=False, server_default="{}"),
    Column("resumes", Integer, nullable=False, server_default="0"),
)
trials = Table(
    "trials",
    metadata,
    Column("run_id", TEXT, ForeignKey("runs.id"), nullable=False),
    Column("trial_id", TEXT, nullable=False),
    Column("position", Integer, nullable=False),
    Column("clause", TEXT, nullable=False),
    Column("configuration_key", TEXT, nullable=False),
    Column("repetition", Integer, nullable=False),
    Column("seed", BigInteger, nullable=False),
    Column("outcome", TEXT, ForeignKey("outcomes.name")),
    Column("reason", TEXT),
    Column("attempts", Integer, nullable=False, server_default="0"),
    Column("started", TEXT),
    Column("ended", TEXT),
    Column("wall_s", Double),
    Column("trial_json", TEXT, nullable=False),
    PrimaryKeyConstraint("run_id", "trial_id"),
)
Index("trials_by_position", trials.c.run_id, trials.c.position)
trials_by_outcome = Index("trials_by_outcome", trials.c.run_id, trials.c.outcome)
"""Counting a run's trials per outcome reads this index, not the trial rows (each holds
its trial's JSON: a schedule of 10^6 trials is a gigabyte)."""
attempts = Table(
    "attempts",
    metadata,
    Column("run_id", TEXT, nullable=False),
    Column("trial_id", TEXT, nullable=False),
    Column("attempt", Integer, nullable=False),
    Column("outcome", TEXT, nullable=False),
    Column("reason", TEXT),
    Column("started", TEXT, nullable=False),
    Column("ended", TEXT, nullable=False),
    PrimaryKeyConstraint("run_id", "trial_id", "attempt"),
)


def _record_columns() -> list[Column]:
    return [
        Column("termination", TEXT, nullable=False),
        Column("duration_s", Double, nullable=False),
        Column("samples", Integer, nullable=False),
        Column("meta", TEXT, nullable=False),
        Column("arrays", LargeBinary, nullable=False),
    ]


records = Table(
    "records",
    metadata,
    Column("run_id", TEXT, nullable=False),
    Column("trial_id", TEXT, nullable=False),
    *_record_columns(),
    PrimaryKeyConstraint("run_id", "trial_id"),
)
attempt_records = Table(
    "attempt_records",
    metadata,
    Column("run_id", TEXT, nullable=False),
    Column("trial_id", TEXT, nullable=False),
    Column("attempt", Integer, nullable=False),
    *_record_columns(),
    PrimaryKeyConstraint("run_id", "trial_id", "attempt"),
)
confirmations = Table(
    "confirmations",
    metadata,
    Column("run_id", TEXT, nullable=False),
    Column("trial_id", TEXT, nullable=False),
    Column("attempt", Integer, nullable=False),
    Column("step_index", Integer, nullable=False),
    Column("step", TEXT, nullable=False),
    Column("confirmed_at", TEXT, nullable=False),
    Column("by", TEXT, nullable=False),
    Column("source", TEXT, nullable=False, server_default="setup"),
    PrimaryKeyConstraint("run_id", "trial_id", "attempt", "step_index"),
)


findings = Table(
    "findings",
    metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("run_id", TEXT, nullable=False),
    Column("trial_id", TEXT),
    Column("rule", TEXT),
    Column("clause", TEXT),
    Column("level", TEXT, nullable=False),
    Column("message", TEXT, nullable=False),
    Column("accepted", Integer, nullable=False, server_default="0"),
)
metrics = Table(
    "metrics",
    metadata,
    Column("run_id", TEXT, nullable=False),
    Column("clause", TEXT, nullable=False),
    Column("configuration", TEXT, nullable=False),
    Column("name", TEXT, nullable=False),
    Column("value", Double),
    Column("unit", TEXT),
    Column("n", Integer),
    Column("ci_low", Double),
    Column("ci_high", Double),
    Column("version", TEXT),
    Column("better", TEXT),
    Column("samples", TEXT),
    Column("warning", TEXT),
    Column("position", Integer, nullable=False),
    PrimaryKeyConstraint("run_id", "clause", "configuration", "name"),
)

RUN_TABLES: tuple[Table, ...] = (
    runs,
    trials,
    attempts,
    records,
    attempt_records,
    confirmations,
    findings,
    metrics,
)
"""Every table holding rows of a run (``runs.id`` or ``run_id``), parents first."""

_RUN_SUMMARY = """
CREATE VIEW run_summary AS
    SELECT r.id, r.robot, r.firmware, r.backend, r.status, r.started, r.ended,
           COUNT(t.trial_id) AS trials,
           SUM(CASE WHEN t.outcome IS NOT NULL AND t.outcome <> 'skipped' THEN 1 ELSE 0 END) AS done,
           SUM(CASE WHEN t.outcome = 'completed' THEN 1 ELSE 0 END) AS completed,
           SUM(CASE WHEN t.outcome = 'failed_by_robot' THEN 1 ELSE 0 END) AS failed_by_robot,
           SUM(CASE WHEN t.outcome = 'infrastructure_error' THEN 1 ELSE 0 END) AS infrastructure_error,
           SUM(CASE WHEN t.outcome = 'invalid_conditions' THEN 1 ELSE 0 END) AS invalid_conditions,
           SUM(CASE WHEN t.outcome = 'skipped' THEN 1 ELSE 0 END) AS skipped
    FROM runs r LEFT JOIN trials t ON t.run_id = r.id
    GROUP BY r.id, r.robot, r.firmware, r.backend, r.status, r.started, r.ended
"""


def create(conn: Connection, outcome_rows: list[dict[str, object]]) -> None:
    """Create every table and the ``run_summary`` view of version ``SCHEMA_VERSION``."""
    metadata.create_all(conn)
    conn.execute(text(_RUN_SUMMARY))
    conn.execute(schema_version.insert(), {"version": SCHEMA_VERSION})
    conn.execute(outcomes.insert(), outcome_rows)


def _columns(conn: Connection, table: str) -> set[str]:
    return {c["name"] for c in inspect(conn).get_columns(table)}


def _migrate_1(conn: Connection) -> None:
    """v1 -> v2: metrics gained ``warning`` and ``position`` (computation order)."""
    have = _columns(conn, "metrics")
    if "warning" not in have:
        conn.execute(text("ALTER TABLE metrics ADD COLUMN warning TEXT"))
    if "position" not in have:
        conn.execute(text("ALTER TABLE metrics ADD COLUMN position INTEGER NOT NULL DEFAULT 0"))


def _migrate_2(conn: Connection) -> None:
    """v2 -> v3: ``attempt_records`` (partial records of failed attempts) and
    ``confirmations.source`` (``setup`` step or ``backend`` request; v2 held set-up steps only)."""
    attempt_records.create(conn, checkfirst=True)
    if "source" not in _columns(conn, "confirmations"):
        conn.execute(
            text("ALTER TABLE confirmations ADD COLUMN source TEXT NOT NULL DEFAULT 'setup'")
        )


def _migrate_3(conn: Connection) -> None:
    """v3 -> v4: ``findings.id``, an auto-numbered key that keeps the insertion order on
    every database (v3 relied on SQLite's ``rowid``, which PostgreSQL lacks)."""
    conn.execute(text("ALTER TABLE findings RENAME TO findings_v3"))
    findings.create(conn)
    order = " ORDER BY rowid" if conn.dialect.name == "sqlite" else ""
    cols = "run_id, trial_id, rule, clause, level, message, accepted"
    conn.execute(text(f"INSERT INTO findings ({cols}) SELECT {cols} FROM findings_v3{order}"))
    conn.execute(text("DROP TABLE findings_v3"))


def _migrate_4(conn: Connection) -> None:
    """v4 -> v5: the ``trials_by_outcome`` index (counts per outcome without reading rows)."""
    trials_by_outcome.create(conn, checkfirst=True)


MIGRATIONS: dict[int, Callable[[Connection], None]] = {1: _migrate_1, 2: _migrate_2, 3: _migrate_3, 4: _migrate_4}  # fmt: skip
"""Forward migrations: ``MIGRATIONS[v]`` turns schema v into v + 1 (all in one transaction)."""
