"""The job store: one SQLite file in WAL mode, shared by the service and its workers.

Jobs move queued → running → succeeded | failed | cancelled.  Worker processes
write only progress rows (guarded by the attempt number, so a stale attempt
cannot overwrite a newer one); the service writes states and results.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["STATES", "TERMINAL", "JobStore"]

STATES = ("queued", "running", "succeeded", "failed", "cancelled")
TERMINAL = ("succeeded", "failed", "cancelled")

_SCHEMA = """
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
CREATE INDEX IF NOT EXISTS jobs_batch ON jobs(batch_id, position);
"""

_SUMMARY = ("id, idempotency_key, batch_id, status, scenario, optimizer, progress, error, attempts, "
            "worker_deaths, completions, cancel_requested, worker, created, started, finished")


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


class JobStore:
    """Thread-safe access to the store (one connection, one lock)."""

    def __init__(self, path: str) -> None:
        self.path = path
        self._lock = threading.RLock()
        self._db = connect(path)
        self._db.executescript(_SCHEMA)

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
    def add_job(self, request: dict, *, idempotency_key: str | None = None, batch_id: str | None = None,
                position: int = 0) -> tuple[dict, bool]:
        """Store a queued job; returns (job, created). An existing key returns its job."""
        now = time.time()
        with self._transaction() as db:
            if idempotency_key is not None:
                row = db.execute(f"SELECT {_SUMMARY} FROM jobs WHERE idempotency_key = ?",
                                 (idempotency_key,)).fetchone()
                if row is not None:
                    return _decode(row), False
            job_id = uuid.uuid4().hex
            scenario = request["scenario"] if isinstance(request["scenario"], str) else \
                request["scenario"].get("name", "inline")
            db.execute(
                "INSERT INTO jobs (id, idempotency_key, batch_id, position, status, request, scenario, optimizer,"
                " created, updated) VALUES (?, ?, ?, ?, 'queued', ?, ?, ?, ?, ?)",
                (job_id, idempotency_key, batch_id, position, json.dumps(request), scenario,
                 request["optimizer"]["name"], now, now),
            )
        return self.job(job_id), True

    def add_batch(self, config: dict, requests: list[dict]) -> str:
        batch_id = uuid.uuid4().hex
        with self._transaction() as db:
            db.execute("INSERT INTO batches (id, config, created) VALUES (?, ?, ?)",
                       (batch_id, json.dumps(config), time.time()))
        for position, request in enumerate(requests):
            self.add_job(request, batch_id=batch_id, position=position)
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
               error: str | None = None) -> bool:
        """Record the end of attempt ``attempt``; False if that attempt is stale."""
        now = time.time()
        with self._transaction() as db:
            cursor = db.execute(
                "UPDATE jobs SET status = ?, result = ?, error = ?, finished = ?, updated = ?, "
                "completions = completions + ? WHERE id = ? AND attempts = ? AND status = 'running'",
                (status, None if result is None else json.dumps(result), error, now, now,
                 1 if status == "succeeded" else 0, job_id, attempt),
            )
            return cursor.rowcount == 1

    def requeue(self, job_id: str, attempt: int, *, worker_died: bool) -> None:
        with self._transaction() as db:
            db.execute("UPDATE jobs SET status = 'queued', worker_deaths = worker_deaths + ?, updated = ? "
                       "WHERE id = ? AND attempts = ? AND status = 'running'",
                       (int(worker_died), time.time(), job_id, attempt))

    def requeue_running(self) -> int:
        """Jobs left running by a service that died go back to the queue (attempts kept)."""
        with self._transaction() as db:
            return db.execute("UPDATE jobs SET status = 'queued', updated = ? WHERE status = 'running'",
                              (time.time(),)).rowcount

    def request_cancel(self, job_id: str) -> dict | None:
        now = time.time()
        with self._transaction() as db:
            db.execute("UPDATE jobs SET cancel_requested = 1, updated = ? WHERE id = ?", (now, job_id))
            db.execute("UPDATE jobs SET status = 'cancelled', finished = ?, error = 'cancelled before it ran' "
                       "WHERE id = ? AND status = 'queued'", (now, job_id))
        return self.job(job_id)

    # -- reads ------------------------------------------------------------------------
    def job(self, job_id: str, *, with_request: bool = False, with_result: bool = False) -> dict | None:
        columns = _SUMMARY + (", request" if with_request else "") + (", result" if with_result else "")
        with self._lock:
            row = self._db.execute(f"SELECT {columns}, updated FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return _decode(row)

    def jobs(self, *, status: str | None = None, scenario: str | None = None, optimizer: str | None = None,
             batch_id: str | None = None, limit: int = 50, offset: int = 0) -> tuple[list[dict], int]:
        clauses, values = [], []
        for column, value in (("status", status), ("scenario", scenario), ("optimizer", optimizer),
                              ("batch_id", batch_id)):
            if value is not None:
                clauses.append(f"{column} = ?")
                values.append(value)
        where = ("WHERE " + " AND ".join(clauses)) if clauses else ""
        with self._lock:
            total = self._db.execute(f"SELECT COUNT(*) FROM jobs {where}", values).fetchone()[0]
            rows = self._db.execute(f"SELECT {_SUMMARY} FROM jobs {where} ORDER BY created, position "
                                    "LIMIT ? OFFSET ?", [*values, limit, offset]).fetchall()
        return [_decode(r) for r in rows], int(total)

    def batch(self, batch_id: str) -> dict | None:
        with self._lock:
            row = self._db.execute("SELECT * FROM batches WHERE id = ?", (batch_id,)).fetchone()
            if row is None:
                return None
            jobs = self._db.execute(f"SELECT {_SUMMARY}, result FROM jobs WHERE batch_id = ? ORDER BY position",
                                    (batch_id,)).fetchall()
        return _decode(row) | {"jobs": [_decode(j) for j in jobs]}

    def counts(self) -> dict[str, int]:
        with self._lock:
            rows = self._db.execute("SELECT status, COUNT(*) FROM jobs GROUP BY status").fetchall()
        return {status: 0 for status in STATES} | {r[0]: r[1] for r in rows}

    def close(self) -> None:
        with self._lock:
            self._db.close()


def write_progress(connection: sqlite3.Connection, job_id: str, attempt: int, progress: dict,
                   worker: dict | None = None) -> bool:
    """From a worker: record progress; returns True when the job should stop (cancelled)."""
    now = time.time()
    connection.execute(
        "UPDATE jobs SET progress = ?, updated = ?, worker = COALESCE(?, worker) "
        "WHERE id = ? AND attempts = ? AND status = 'running'",
        (json.dumps(progress), now, None if worker is None else json.dumps(worker), job_id, attempt),
    )
    row = connection.execute("SELECT cancel_requested FROM jobs WHERE id = ?", (job_id,)).fetchone()
    return bool(row is None or row[0])
