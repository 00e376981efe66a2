"""The job store: one SQLite file in WAL mode, shared by the service and its workers.

Jobs move queued → running → succeeded | failed | cancelled.  Worker processes
write only progress rows (guarded by the attempt number, so a stale attempt
cannot overwrite a newer one); the service writes states and results.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = [
    "MIGRATIONS",
    "SCHEMA_VERSION",
    "STATES",
    "TERMINAL",
    "IdempotencyConflict",
    "JobStore",
    "SchemaTooNew",
    "connect",
    "migrate",
    "request_digest",
    "write_execution",
    "write_overrun",
    "write_progress",
]

STATES = ("queued", "running", "succeeded", "failed", "cancelled")
TERMINAL = ("succeeded", "failed", "cancelled")

#: The first schema (release 0.1's first stores).  Later steps change it; none edits this text.
_TABLES = """
CREATE TABLE IF NOT EXISTS batches (
    id TEXT PRIMARY KEY, config TEXT NOT NULL, created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    idempotency_key TEXT UNIQUE,
    batch_id TEXT REFERENCES batches(id),
    position INTEGER NOT NULL DEFAULT 0,
    status TEXT NOT NULL,
    request TEXT NOT NULL,
    scenario TEXT NOT NULL,
    optimizer TEXT NOT NULL,
    progress TEXT,
    result TEXT,
    error TEXT,
    attempts INTEGER NOT NULL DEFAULT 0,
    worker_deaths INTEGER NOT NULL DEFAULT 0,
    completions INTEGER NOT NULL DEFAULT 0,
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    worker TEXT,
    created REAL NOT NULL,
    started REAL,
    finished REAL,
    updated REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS jobs_status ON jobs(status, created);
CREATE INDEX IF NOT EXISTS jobs_finished ON jobs(finished);
CREATE INDEX IF NOT EXISTS jobs_batch ON jobs(batch_id, position);
"""


def _create_tables(db: sqlite3.Connection) -> None:
    """Version 1: the tables (already there in a store written before versions were kept)."""
    for statement in _TABLES.split(";"):
        if statement.strip():
            db.execute(statement)


def _add_digest_and_deletion(db: sqlite3.Connection) -> None:
    """Version 2: a request's digest (for idempotency keys, filled in for the jobs already stored)
    and the flag of a deletion asked while the job runs.  A store written before versions were
    kept may have them already."""
    columns = {row[1] for row in db.execute("PRAGMA table_info(jobs)")}
    if "request_digest" not in columns:
        db.execute("ALTER TABLE jobs ADD COLUMN request_digest TEXT")
    if "delete_requested" not in columns:
        db.execute("ALTER TABLE jobs ADD COLUMN delete_requested INTEGER NOT NULL DEFAULT 0")
    missing = db.execute("SELECT id, request FROM jobs WHERE request_digest IS NULL").fetchall()
    db.executemany("UPDATE jobs SET request_digest = ? WHERE id = ?",
                   [(request_digest(json.loads(row[1])), row[0]) for row in missing])


def _add_listing_order(db: sqlite3.Connection) -> None:
    """Version 3: the listing's order as an index, so that a deep page walks index entries
    instead of sorting the table (and its results) to skip them."""
    db.execute("CREATE INDEX IF NOT EXISTS jobs_order ON jobs(created, position)")


def _add_executions(db: sqlite3.Connection) -> None:
    """Version 4: every run of a job to its end, as its worker reports it, whether or not the
    service still takes that attempt's outcome (``completions`` counts only the ones it took)."""
    db.execute("CREATE TABLE IF NOT EXISTS executions (job_id TEXT NOT NULL, attempt INTEGER NOT NULL, "
               "status TEXT NOT NULL, worker TEXT, recorded REAL NOT NULL)")
    db.execute("CREATE INDEX IF NOT EXISTS executions_job ON executions(job_id)")


def _add_execution_outcomes(db: sqlite3.Connection) -> None:
    """Version 5: the outcome a worker's run ended with (status, result, error as JSON), written
    by the worker beside its execution: a service that died before taking it takes it on
    restart instead of running the attempt again."""
    db.execute("ALTER TABLE executions ADD COLUMN outcome TEXT")


def _add_live_listing_order(db: sqlite3.Connection) -> None:
    """Version 6: the listing's order over the jobs not being deleted, unfiltered and by each
    filter, as partial indexes: a listing's count and its deep page read index entries only,
    where the indexes of version 3 made SQLite read each row to learn ``delete_requested``
    (33,500 jobs with 15 kB results: 110 ms a page, 65 of it the count)."""
    db.execute("CREATE INDEX IF NOT EXISTS jobs_live_order ON jobs(created, position) WHERE delete_requested = 0")
    for column in ("status", "scenario", "optimizer"):
        db.execute(f"CREATE INDEX IF NOT EXISTS jobs_live_{column} ON jobs({column}, created, position) "
                   "WHERE delete_requested = 0")


#: Step k takes a store from schema version k - 1 (SQLite's ``user_version``) to k.
MIGRATIONS = (_create_tables, _add_digest_and_deletion, _add_listing_order, _add_executions, _add_execution_outcomes,
              _add_live_listing_order)
SCHEMA_VERSION = len(MIGRATIONS)


class SchemaTooNew(ValueError):
    """A store written by a later release than this one."""


def migrate(db: sqlite3.Connection, path: str) -> int:
    """Bring the store to ``SCHEMA_VERSION``, each step in its own transaction; returns the version
    it had.

    Raises:
        SchemaTooNew: If a later release wrote it (nothing is changed).
    """
    version = db.execute("PRAGMA user_version").fetchone()[0]
    if version > SCHEMA_VERSION:
        raise SchemaTooNew(f"{path}: job store schema {version} is newer than this release's "
                           f"({SCHEMA_VERSION}); use the viapoint release that wrote it")
    for step in range(version, SCHEMA_VERSION):
        db.execute("BEGIN IMMEDIATE")
        try:
            MIGRATIONS[step](db)
            db.execute(f"PRAGMA user_version = {step + 1}")
            db.execute("COMMIT")
        except BaseException:
            db.execute("ROLLBACK")
            raise
    return version


_SUMMARY = ("id, idempotency_key, batch_id, status, scenario, optimizer, progress, error, attempts, "
            "worker_deaths, completions, cancel_requested, worker, created, started, finished")


#: What a job's request names (known before it runs).
_REQUESTED = "COALESCE(request ->> '$.label', request ->> '$.variant') AS variant, request ->> '$.seed' AS seed"
#: A listing's row: the summary, what the request names and what the result scored.
_LISTING = _SUMMARY + (f", {_REQUESTED}, result ->> '$.objective' AS objective, "
                       "result ->> '$.feasible' AS feasible, result ->> '$.wall_time_s' AS wall_time_s, "
                       "result ->> '$.evaluations' AS evaluations")
#: The fields of a result that a batch's comparison needs, as a JSON object built by SQLite.
_RESULT_SUMMARY = "CASE WHEN result IS NULL THEN NULL ELSE json_object(" + ", ".join(
    f"'{field}', result -> '$.{field}'" for field in
    ("scenario", "variant", "optimizer", "seed", "status", "feasible", "violations", "objective", "evaluations",
     "wall_time_s", "history")) + ", 'metrics', json_object('duration_s', result -> '$.metrics.duration_s', " \
    "'power_sq_integral', result -> '$.metrics.power_sq_integral')) END"


def connect(path: str) -> sqlite3.Connection:
    connection = sqlite3.connect(path, timeout=30.0, isolation_level=None, check_same_thread=False)
    connection.row_factory = sqlite3.Row
    connection.execute("PRAGMA journal_mode=WAL")
    connection.execute("PRAGMA synchronous=NORMAL")
    connection.execute("PRAGMA busy_timeout=30000")
    return connection


def _decode(row: sqlite3.Row | None) -> dict[str, Any] | None:
    if row is None:
        return None
    out = dict(row)
    for key in ("request", "progress", "result", "worker", "config"):
        if out.get(key) is not None:
            out[key] = json.loads(out[key])
    return out


class IdempotencyConflict(Exception):
    """An ``Idempotency-Key`` already used with a different request."""


def request_digest(request: dict) -> str:
    return hashlib.sha256(json.dumps(request, sort_keys=True).encode()).hexdigest()


def _strict(value: Any) -> str:
    """JSON text of a request or config; a non-finite number is refused (ValueError), never stored:
    SQLite's JSON functions reject the ``Infinity`` json.dumps would write, and every listing with it."""
    return json.dumps(value, allow_nan=False)


class JobStore:
    """Thread-safe access to the store: writes on one connection under one lock; reads on a
    connection of each reading thread's own, which WAL lets read the last committed state
    while a write is under way, so that a listing never holds a submission or ``/health`` up.

    Args:
        path: The SQLite file.
        idempotency_ttl_s: How long a job's ``Idempotency-Key`` is remembered.
    """

    def __init__(self, path: str, idempotency_ttl_s: float = 86400.0) -> None:
        self.path = path
        self.idempotency_ttl_s = idempotency_ttl_s
        self._lock = threading.RLock()
        self._db = connect(path)
        #: The schema version the file had when it was opened (0: new, or from before versions).
        self.opened_version = migrate(self._db, path)
        self._local = threading.local()
        self._readers: list[sqlite3.Connection] = []
        self._readers_lock = threading.Lock()

    @property
    def _read(self) -> sqlite3.Connection:
        """This thread's read-only connection (opened on its first read)."""
        reader = getattr(self._local, "db", None)
        if reader is None:
            reader = connect(self.path)
            reader.execute("PRAGMA query_only = 1")
            self._local.db = reader
            with self._readers_lock:
                self._readers.append(reader)
        return reader

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                yield self._db
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise

    # -- writes -------------------------------------------------------------------------
    def add_job(self, request: dict, *, idempotency_key: str | None = None) -> tuple[dict, bool]:
        """Store a queued job; returns (job, created).

        A live ``idempotency_key`` seen with the same request returns that job; with another
        request it raises ``IdempotencyConflict``; an expired one is forgotten.
        """
        outcome = self.add_jobs([(request, idempotency_key)])[0]
        if isinstance(outcome, IdempotencyConflict):
            raise outcome
        return outcome

    def add_jobs(self, entries: list[tuple[dict, str | None]]) -> list[tuple[dict, bool] | IdempotencyConflict]:
        """``add_job`` for many (request, idempotency key) pairs in one transaction (one commit):
        per entry its (job summary, created) or the ``IdempotencyConflict`` it raised."""
        now = time.time()
        with self._transaction() as db:
            return [self._insert_job(db, request, key, now) for request, key in entries]

    def _insert_job(self, db: sqlite3.Connection, request: dict, idempotency_key: str | None,
                    now: float) -> tuple[dict, bool] | IdempotencyConflict:
        digest = request_digest(request)
        if idempotency_key is not None:
            row = db.execute(f"SELECT {_SUMMARY}, request_digest FROM jobs WHERE idempotency_key = ?",
                             (idempotency_key,)).fetchone()
            if row is not None and row["created"] >= now - self.idempotency_ttl_s:
                if row["request_digest"] != digest:
                    return IdempotencyConflict(idempotency_key)
                return {k: v for k, v in _decode(row).items() if k != "request_digest"}, False
            if row is not None:
                db.execute("UPDATE jobs SET idempotency_key = NULL WHERE id = ?", (row["id"],))
        job_id = uuid.uuid4().hex
        scenario = request["scenario"] if isinstance(request["scenario"], str) else \
            request["scenario"].get("name", "inline")
        db.execute(
            "INSERT INTO jobs (id, idempotency_key, position, status, request, scenario, optimizer,"
            " created, updated, request_digest) VALUES (?, ?, 0, 'queued', ?, ?, ?, ?, ?, ?)",
            (job_id, idempotency_key, _strict(request), scenario, request["optimizer"]["name"], now, now, digest),
        )
        return {"id": job_id, "status": "queued", "scenario": scenario, "optimizer": request["optimizer"]["name"],
                "created": now}, True

    def add_batch(self, config: dict, requests: list[dict]) -> str:
        """A batch and its jobs, in one transaction."""
        batch_id, now = uuid.uuid4().hex, time.time()
        rows = [(uuid.uuid4().hex, batch_id, position, _strict(r), r["scenario"] if isinstance(r["scenario"], str)
                 else r["scenario"].get("name", "inline"), r["optimizer"]["name"], now, now, request_digest(r))
                for position, r in enumerate(requests)]
        with self._transaction() as db:
            db.execute("INSERT INTO batches (id, config, created) VALUES (?, ?, ?)",
                       (batch_id, _strict(config), now))
            db.executemany("INSERT INTO jobs (id, batch_id, position, status, request, scenario, optimizer, created,"
                           " updated, request_digest) VALUES (?, ?, ?, 'queued', ?, ?, ?, ?, ?, ?)", rows)
        return batch_id

    def claim(self, limit: int) -> list[dict]:
        """Mark up to ``limit`` queued jobs running (oldest first) and return them."""
        now = time.time()
        with self._transaction() as db:
            rows = db.execute("SELECT id FROM jobs WHERE status = 'queued' AND cancel_requested = 0 "
                              "ORDER BY created, position LIMIT ?", (limit,)).fetchall()
            for row in rows:
                db.execute("UPDATE jobs SET status = 'running', attempts = attempts + 1, started = ?, "
                           "updated = ?, progress = NULL, worker = NULL WHERE id = ?", (now, now, row["id"]))
            ids = [row["id"] for row in rows]
        return [self.job(i, with_request=True) for i in ids]

    def finish(self, job_id: str, attempt: int, status: str, result: dict | None = None,
               error: str | None = None, *, worker_died: bool = False) -> bool:
        """Record the end of attempt ``attempt``; False if that attempt is stale."""
        with self._transaction() as db:
            return self._finish(db, job_id, attempt, status, None if result is None else json.dumps(result), error,
                                worker_died)

    @staticmethod
    def _finish(db: sqlite3.Connection, job_id: str, attempt: int, status: str, result: str | None,
                error: str | None, worker_died: bool) -> bool:
        now = time.time()
        cursor = db.execute(
            "UPDATE jobs SET status = ?, result = ?, error = ?, finished = ?, updated = ?, "
            "completions = completions + ?, worker_deaths = worker_deaths + ? "
            "WHERE id = ? AND attempts = ? AND status = 'running'",
            (status, result, error, now, now, 1 if status == "succeeded" else 0, int(worker_died), job_id, attempt),
        )
        # the outcome is the job's now (or stale): the worker's copy is not kept twice
        db.execute("UPDATE executions SET outcome = NULL WHERE job_id = ? AND attempt = ?", (job_id, attempt))
        db.execute("DELETE FROM jobs WHERE id = ? AND delete_requested = 1", (job_id,))
        return cursor.rowcount == 1

    def _adopt_outcomes(self, db: sqlite3.Connection, job_id: str | None = None, worker_died: bool = False) -> int:
        """Finish running jobs (all, or ``job_id``) whose current attempt's worker recorded how its
        run ended (``write_execution``): its outcome is taken, not run again."""
        rows = db.execute(
            "SELECT j.id, j.attempts, e.outcome FROM jobs AS j JOIN executions AS e "
            "ON e.job_id = j.id AND e.attempt = j.attempts WHERE j.status = 'running' AND e.outcome IS NOT NULL"
            + ("" if job_id is None else " AND j.id = ?"), () if job_id is None else (job_id,)).fetchall()
        adopted = 0
        for row in rows:
            outcome = json.loads(row["outcome"])
            result = outcome.get("result")
            adopted += self._finish(db, row["id"], row["attempts"], outcome["status"],
                                    None if result is None else json.dumps(result), outcome.get("error"), worker_died)
        return adopted

    def requeue(self, job_id: str, attempt: int, *, worker_died: bool) -> None:
        """An attempt that lost its worker: finished with the outcome its worker recorded, if it
        did; else queued again, or cancelled if that was asked for."""
        now = time.time()
        with self._transaction() as db:
            self._adopt_outcomes(db, job_id, worker_died)
            db.execute("UPDATE jobs SET status = 'queued', worker_deaths = worker_deaths + ?, updated = ? "
                       "WHERE id = ? AND attempts = ? AND status = 'running'",
                       (int(worker_died), now, job_id, attempt))
            self._settle_cancelled(db, now)

    def requeue_running(self) -> int:
        """Jobs left running by a service that died: finished with the outcome their worker
        recorded, if it did (the service died before taking it); the others go back to the
        queue (attempts kept), or end cancelled where that was asked for.  Returns how many
        were queued again."""
        now = time.time()
        with self._transaction() as db:
            self._adopt_outcomes(db)
            count = db.execute("UPDATE jobs SET status = 'queued', updated = ? WHERE status = 'running'",
                               (now,)).rowcount
            self._settle_cancelled(db, now)
            return count

    @staticmethod
    def _settle_cancelled(db: sqlite3.Connection, now: float) -> None:
        db.execute("UPDATE jobs SET status = 'cancelled', finished = ?, updated = ?, "
                   "error = COALESCE(error, 'cancelled; its worker was lost') "
                   "WHERE status = 'queued' AND cancel_requested = 1", (now, now))
        db.execute("DELETE FROM jobs WHERE delete_requested = 1 AND status IN ('succeeded', 'failed', 'cancelled')")

    def delete_job(self, job_id: str) -> str | None:
        """Delete a job: at once unless it is running (then it is cancelled and goes when it stops).
        Returns ``"deleted"``, ``"deleting"`` or None if there is no such job."""
        now = time.time()
        with self._transaction() as db:
            row = db.execute("SELECT status FROM jobs WHERE id = ?", (job_id,)).fetchone()
            if row is None:
                return None
            if row["status"] == "running":
                db.execute("UPDATE jobs SET cancel_requested = 1, delete_requested = 1, updated = ? WHERE id = ?",
                           (now, job_id))
                return "deleting"
            db.execute("DELETE FROM jobs WHERE id = ?", (job_id,))
            return "deleted"

    def delete_batch(self, batch_id: str) -> dict | None:
        """Delete a batch and its jobs (running ones as ``delete_job``); None if there is no such batch."""
        with self._lock:
            if self._db.execute("SELECT 1 FROM batches WHERE id = ?", (batch_id,)).fetchone() is None:
                return None
            ids = [r[0] for r in self._db.execute("SELECT id FROM jobs WHERE batch_id = ?", (batch_id,))]
            outcomes = [self.delete_job(i) for i in ids]
            with self._transaction() as db:  # its running jobs go when they stop
                db.execute("DELETE FROM batches WHERE id = ?", (batch_id,))
        return {"deleted": outcomes.count("deleted"), "deleting": outcomes.count("deleting")}

    def prune(self, older_than_s: float) -> int:
        """Delete finished jobs older than the retention, and batches left empty; returns the jobs deleted."""
        cutoff = time.time() - older_than_s
        with self._transaction() as db:
            count = db.execute("DELETE FROM jobs WHERE status IN ('succeeded', 'failed', 'cancelled') "
                               "AND finished < ?", (cutoff,)).rowcount
            db.execute("DELETE FROM batches WHERE created < ? AND NOT EXISTS "
                       "(SELECT 1 FROM jobs WHERE jobs.batch_id = batches.id)", (cutoff,))
        return count

    def request_cancel(self, job_id: str) -> dict | None:
        now = time.time()
        with self._transaction() as db:
            db.execute("UPDATE jobs SET cancel_requested = 1, updated = ? WHERE id = ?", (now, job_id))
            db.execute("UPDATE jobs SET status = 'cancelled', finished = ?, error = 'cancelled before it ran' "
                       "WHERE id = ? AND status = 'queued'", (now, job_id))
        return self.job(job_id)

    # -- reads ------------------------------------------------------------------------
    def job(self, job_id: str, *, with_request: bool = False, with_result: bool = False) -> dict | None:
        columns = (_SUMMARY + ", delete_requested" + (", request" if with_request else "")
                   + (", result" if with_result else ""))
        row = self._read.execute(f"SELECT {columns}, updated, (SELECT COUNT(*) FROM executions AS e "
                                 "WHERE e.job_id = jobs.id) AS executions FROM jobs WHERE id = ?",
                                 (job_id,)).fetchone()
        return _decode(row)

    def jobs(self, *, status: str | None = None, scenario: str | None = None, optimizer: str | None = None,
             batch_id: str | None = None, limit: int = 50, offset: int = 0,
             newest_first: bool = False) -> tuple[list[dict], int]:
        clauses, values = ["delete_requested = 0"], []  # a job deleted while running is gone already
        for column, value in (("status", status), ("scenario", scenario), ("optimizer", optimizer),
                              ("batch_id", batch_id)):
            if value is not None:
                clauses.append(f"{column} = ?")
                values.append(value)
        where = "WHERE " + " AND ".join(clauses)
        db = self._read
        db.execute("BEGIN")  # the count and the page from one snapshot
        try:
            total = db.execute(f"SELECT COUNT(*) FROM jobs {where}", values).fetchone()[0]
            # the page's rows picked on the index first, then only those read whole
            order = "created DESC, position DESC" if newest_first else "created, position"
            rows = db.execute(f"SELECT {_LISTING} FROM jobs WHERE rowid IN (SELECT rowid FROM jobs {where} "
                              f"ORDER BY {order} LIMIT ? OFFSET ?) ORDER BY {order}",
                              [*values, limit, offset]).fetchall()
        finally:
            db.execute("COMMIT")
        items = [_decode(r) for r in rows]
        for item in items:
            item["feasible"] = None if item["feasible"] is None else bool(item["feasible"])
        return items, int(total)

    def batch(self, batch_id: str) -> dict | None:
        """A batch with its jobs; each job's ``result`` holds only what a comparison reads
        (SQLite picks the fields out: the samples of a big result are never loaded)."""
        db = self._read
        db.execute("BEGIN")
        try:
            row = db.execute("SELECT * FROM batches WHERE id = ?", (batch_id,)).fetchone()
            if row is None:
                return None
            jobs = db.execute(f"SELECT {_SUMMARY}, {_REQUESTED}, {_RESULT_SUMMARY} AS result FROM jobs "
                              "WHERE batch_id = ? AND delete_requested = 0 ORDER BY position", (batch_id,)).fetchall()
        finally:
            db.execute("COMMIT")
        return _decode(row) | {"jobs": [_decode(j) for j in jobs]}

    def batches(self, limit: int = 50, offset: int = 0) -> tuple[list[dict], int]:
        """Batches, newest first, each with its name and its jobs counted by state."""
        db = self._read
        db.execute("BEGIN")
        try:
            total = db.execute("SELECT COUNT(*) FROM batches").fetchone()[0]
            rows = db.execute(
                "SELECT b.id, b.created, b.config ->> '$.name' AS name, j.status, COUNT(j.id) AS count "
                "FROM (SELECT * FROM batches ORDER BY created DESC LIMIT ? OFFSET ?) AS b "
                "LEFT JOIN jobs AS j ON j.batch_id = b.id AND j.delete_requested = 0 "
                "GROUP BY b.id, j.status ORDER BY b.created DESC",
                (limit, offset)).fetchall()
        finally:
            db.execute("COMMIT")
        out: dict[str, dict] = {}
        for row in rows:
            entry = out.setdefault(row["id"], {"id": row["id"], "name": row["name"], "created": row["created"],
                                               "counts": {state: 0 for state in STATES}})
            if row["status"] is not None:
                entry["counts"][row["status"]] = row["count"]
        return list(out.values()), int(total)

    def snapshots(self, job_ids: list[str]) -> dict[str, tuple]:
        """``(status, error, progress)`` of each job that exists, in one query (for the event streams)."""
        marks = ",".join("?" * len(job_ids))
        rows = self._read.execute(f"SELECT id, status, error, progress FROM jobs WHERE id IN ({marks}) "
                                  "AND delete_requested = 0", job_ids).fetchall()
        return {r["id"]: (r["status"], r["error"], None if r["progress"] is None else json.loads(r["progress"]))
                for r in rows}

    def record_progress(self, job_id: str, attempt: int, progress: dict, worker: dict | None = None) -> bool:
        """``write_progress`` on the service's own connection (progress relayed from a remote worker)."""
        with self._lock:
            return write_progress(self._db, job_id, attempt, progress, worker)

    def record_overrun(self, job_id: str, attempt: int, message: str) -> None:
        with self._lock:
            write_overrun(self._db, job_id, attempt, message)

    def record_execution(self, job_id: str, attempt: int, outcome: dict, worker: dict | None = None) -> None:
        """``write_execution`` on the service's own connection (relayed from a remote worker)."""
        with self._lock:
            write_execution(self._db, job_id, attempt, outcome, worker)

    def counts(self) -> dict[str, int]:
        rows = self._read.execute("SELECT status, COUNT(*) FROM jobs GROUP BY status").fetchall()
        return {status: 0 for status in STATES} | {r[0]: r[1] for r in rows}

    def close(self) -> None:
        with self._readers_lock:
            for reader in self._readers:
                reader.close()
            self._readers.clear()
        with self._lock:
            self._db.close()


def write_progress(connection: sqlite3.Connection, job_id: str, attempt: int, progress: dict,
                   worker: dict | None = None) -> bool:
    """From a worker: record progress; returns True when the job should stop (cancelled).

    The first report names the worker and is stamped ``began`` on this machine's clock,
    from which the service holds a silent attempt to its time limit.
    """
    now = time.time()
    if worker is not None:
        worker = {**worker, "began": now}
    connection.execute(
        "UPDATE jobs SET progress = ?, updated = ?, worker = COALESCE(?, worker) "
        "WHERE id = ? AND attempts = ? AND status = 'running'",
        (json.dumps(progress), now, None if worker is None else json.dumps(worker), job_id, attempt),
    )
    row = connection.execute("SELECT cancel_requested FROM jobs WHERE id = ?", (job_id,)).fetchone()
    return bool(row is None or row[0])


def write_execution(connection: sqlite3.Connection, job_id: str, attempt: int, outcome: dict,
                    worker: dict | None = None) -> None:
    """From a worker whose run of an attempt has ended, with the outcome it returns (status,
    result, error): counted whatever the service then makes of it, so that a job run twice
    shows twice, and kept, so that a service that dies before taking it takes it on restart."""
    connection.execute(  # kept only while the service has not taken an outcome of that attempt
        "INSERT INTO executions (job_id, attempt, status, worker, recorded, outcome) VALUES (?, ?, ?, ?, ?, "
        "CASE WHEN EXISTS (SELECT 1 FROM jobs WHERE id = ? AND attempts = ? AND status = 'running') "
        "THEN ? END)",
        (job_id, attempt, outcome["status"], None if worker is None else json.dumps(worker), time.time(),
         job_id, attempt, json.dumps(outcome)))


def write_overrun(connection: sqlite3.Connection, job_id: str, attempt: int, message: str) -> None:
    """From a worker about to kill itself at the hard time limit: the reason, for the service."""
    connection.execute("UPDATE jobs SET error = ?, updated = ? WHERE id = ? AND attempts = ? AND status = 'running'",
                       (message, time.time(), job_id, attempt))
