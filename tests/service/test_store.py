"""The job store's schema versions: SQLite's ``user_version`` and explicit migrations.

Stores as earlier releases wrote them are built here from their own DDL (not the
current code's), filled with jobs, then opened by the current ``JobStore``: every
job, result and batch must be there, and the schema current.
"""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys

import pytest

from viapoint.service.store import _TABLES, SCHEMA_VERSION, JobStore, SchemaTooNew, request_digest

REQUEST = {"scenario": "paper-two-link", "optimizer": {"name": "cmaes", "options": {}}, "seed": 3}
RESULT = {"objective": 1.25, "feasible": True, "wall_time_s": 0.5, "status": "succeeded"}


def _columns(path) -> set[str]:
    with sqlite3.connect(path) as db:
        return {row[1] for row in db.execute("PRAGMA table_info(jobs)")}


def _version(path) -> int:
    with sqlite3.connect(path) as db:
        return db.execute("PRAGMA user_version").fetchone()[0]


def _old_store(path, *, with_later_columns: bool) -> None:
    """A store of release 0.1 before versions: the first tables, and (as its last version
    wrote them) the two columns it added by ALTER TABLE; user_version 0."""
    db = sqlite3.connect(path)
    db.executescript(_TABLES)
    if with_later_columns:
        db.execute("ALTER TABLE jobs ADD COLUMN request_digest TEXT")
        db.execute("ALTER TABLE jobs ADD COLUMN delete_requested INTEGER NOT NULL DEFAULT 0")
    db.execute("INSERT INTO batches (id, config, created) VALUES ('b1', ?, 1.0)", (json.dumps({"name": "old"}),))
    for i, status in enumerate(("succeeded", "queued", "failed")):
        db.execute("INSERT INTO jobs (id, idempotency_key, batch_id, position, status, request, scenario, optimizer,"
                   " result, created, updated) VALUES (?, ?, 'b1', ?, ?, ?, 'paper-two-link', 'cmaes', ?, ?, ?)",
                   (f"job{i}", f"key{i}", i, status, json.dumps(REQUEST),
                    json.dumps(RESULT) if status == "succeeded" else None, 1e12 + i, 1e12 + i))
    db.commit()
    db.close()


def test_a_new_store_is_current(tmp_path):
    store = JobStore(str(tmp_path / "new.db"))
    assert store.opened_version == 0
    store.close()
    assert _version(tmp_path / "new.db") == SCHEMA_VERSION
    assert {"request_digest", "delete_requested"} <= _columns(tmp_path / "new.db")


@pytest.mark.parametrize("with_later_columns", [False, True], ids=["first-schema", "last-unversioned"])
def test_an_earlier_releases_store_opens_and_keeps_every_job(tmp_path, with_later_columns):
    path = tmp_path / "old.db"
    _old_store(path, with_later_columns=with_later_columns)
    store = JobStore(str(path), idempotency_ttl_s=1e13)
    try:
        assert store.opened_version == 0
        jobs, total = store.jobs(limit=10)
        assert total == 3 and sorted(j["id"] for j in jobs) == ["job0", "job1", "job2"]
        assert store.job("job0", with_result=True)["result"] == RESULT
        assert [j["id"] for j in store.batch("b1")["jobs"]] == ["job0", "job1", "job2"]
        # the digests were filled in: the old idempotency key finds its job, another request conflicts
        job, created = store.add_job(REQUEST, idempotency_key="key0")
        assert (job["id"], created) == ("job0", False)
        with pytest.raises(Exception, match="key0"):
            store.add_job({**REQUEST, "seed": 4}, idempotency_key="key0")
        assert store.delete_job("job2") == "deleted"
    finally:
        store.close()
    assert _version(path) == SCHEMA_VERSION
    with sqlite3.connect(path) as db:
        digests = dict(db.execute("SELECT id, request_digest FROM jobs").fetchall())
    assert digests == {"job0": request_digest(REQUEST), "job1": request_digest(REQUEST)}


def test_a_current_store_reopens_with_every_job(tmp_path):
    path = str(tmp_path / "current.db")
    store = JobStore(path)
    ids = [store.add_job({**REQUEST, "seed": seed})[0]["id"] for seed in range(5)]
    batch = store.add_batch({"name": "b"}, [REQUEST, {**REQUEST, "seed": 9}])
    claimed = store.claim(1)[0]
    store.finish(claimed["id"], claimed["attempts"], "succeeded", RESULT)
    store.close()
    again = JobStore(path)
    try:
        assert again.opened_version == SCHEMA_VERSION
        jobs, total = again.jobs(limit=50)
        assert total == 7 and set(ids) <= {j["id"] for j in jobs}
        assert again.job(claimed["id"], with_result=True)["result"] == RESULT
        assert len(again.batch(batch)["jobs"]) == 2
    finally:
        again.close()


def test_a_store_from_a_later_release_is_refused_untouched(tmp_path):
    path = tmp_path / "future.db"
    with sqlite3.connect(path) as db:
        db.execute("CREATE TABLE jobs (id TEXT)")
        db.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    with pytest.raises(SchemaTooNew, match="newer than this release"):
        JobStore(str(path))
    assert _version(path) == SCHEMA_VERSION + 1 and _columns(path) == {"id"}
    # and `viapoint serve` says so before it serves anything
    run = subprocess.run([sys.executable, "-m", "viapoint.cli", "serve", "--port", "1", "--db", str(path)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode != 0 and "newer than this release" in run.stderr


def test_reads_do_not_wait_for_a_write_and_deep_pages_are_the_same_rows(tmp_path):
    """While one thread holds a write transaction open, another thread's listing (a deep page),
    counts, batch listing and job lookups all answer from the last committed state; and every
    page equals the same rows read by a plain ORDER BY on a connection of the test's own."""
    import threading

    path = str(tmp_path / "jobs.db")
    store = JobStore(path)
    try:
        store.add_batch({"name": "b"}, [dict(REQUEST, seed=i) for i in range(40)])
        for i in range(260):
            store.add_job(dict(REQUEST, seed=1000 + i))
        with sqlite3.connect(path) as db:
            expected = [r[0] for r in db.execute("SELECT id FROM jobs ORDER BY created, position")]
        assert len(expected) == 300
        pages = [store.jobs(limit=70, offset=offset)[0] for offset in range(0, 300, 70)]
        assert [job["id"] for page in pages for job in page] == expected
        assert store.jobs(limit=70, offset=280)[1] == 300

        holding, release = threading.Event(), threading.Event()

        def writer():
            with store._transaction() as db:
                db.execute("UPDATE jobs SET status = 'running' WHERE id = ?", (expected[0],))
                holding.set()
                release.wait(30)

        answers = {}

        def reader():
            answers["page"] = store.jobs(limit=10, offset=285)
            answers["counts"] = store.counts()
            answers["batches"] = store.batches()
            answers["job"] = store.job(expected[0])

        held = threading.Thread(target=writer)
        held.start()
        assert holding.wait(10)
        try:
            reading = threading.Thread(target=reader)
            reading.start()
            reading.join(10)
            assert not reading.is_alive(), "a read waited for the write"
        finally:
            release.set()
            held.join(10)
        page, total = answers["page"]
        assert [job["id"] for job in page] == expected[285:295] and total == 300
        assert answers["counts"]["queued"] == 300  # the uncommitted update is not seen
        assert answers["job"]["status"] == "queued" and len(answers["batches"][0]) == 1
        assert store.job(expected[0])["status"] == "running"  # and once committed, it is
    finally:
        store.close()


def test_an_outcome_its_worker_recorded_is_taken_after_a_restart_not_run_again(tmp_path):
    """A worker records how its run ended beside its execution; a service that died before
    taking it (SIGKILL between the two) finishes that job with it on restart, while a job
    whose run had not ended goes back to the queue.  Once taken, the worker's copy is dropped,
    and an execution recorded after the service took the outcome keeps none."""
    from viapoint.service.store import connect, write_execution

    path = str(tmp_path / "jobs.db")
    store = JobStore(path)
    ended, unfinished = (store.add_job(REQUEST | {"seed": s})[0]["id"] for s in (1, 2))
    assert {j["id"] for j in store.claim(2)} == {ended, unfinished}
    worker = connect(path)  # the worker's own connection, as StoreChannel has it
    write_execution(worker, ended, 1, {"status": "succeeded", "result": RESULT, "error": None}, {"pid": 1})
    worker.close()
    store.close()  # the service dies here, before taking the outcome

    again = JobStore(path)
    assert again.requeue_running() == 1
    taken = again.job(ended, with_result=True)
    assert taken["status"] == "succeeded" and taken["result"] == RESULT
    assert taken["completions"] == 1 and taken["executions"] == 1 and taken["attempts"] == 1
    assert again.job(unfinished)["status"] == "queued"
    with sqlite3.connect(path) as db:
        assert db.execute("SELECT outcome FROM executions WHERE job_id = ?", (ended,)).fetchone()[0] is None
    claimed = again.claim(1)[0]
    assert claimed["id"] == unfinished and claimed["attempts"] == 2
    assert again.finish(unfinished, 2, "succeeded", RESULT)
    late = connect(path)  # a relayed execution that arrives after the service took the result
    write_execution(late, unfinished, 2, {"status": "succeeded", "result": RESULT, "error": None})
    late.close()
    with sqlite3.connect(path) as db:
        assert db.execute("SELECT outcome FROM executions WHERE job_id = ?", (unfinished,)).fetchone()[0] is None
    again.close()


def test_a_listings_count_and_page_read_index_entries_only(tmp_path):
    """A deep page and its count are planned on the indexes of the jobs not being deleted (schema
    6): SQLite need not read a row, with its result, to learn ``delete_requested``. The page is
    the same as the table's order picks, a deleted-while-running job left out."""
    path = str(tmp_path / "plan.db")
    store = JobStore(path)
    try:
        ids = [store.add_job({**REQUEST, "seed": seed})[0]["id"] for seed in range(30)]
        with store._transaction() as db:
            db.execute("UPDATE jobs SET delete_requested = 1 WHERE id = ?", (ids[3],))
        jobs, total = store.jobs(limit=5, offset=20)
        assert total == 29 and [j["id"] for j in jobs] == [i for i in ids if i != ids[3]][20:25]
        newest, _ = store.jobs(limit=3, newest_first=True)
        assert [j["id"] for j in newest] == ids[::-1][:3]
    finally:
        store.close()
    with sqlite3.connect(path) as db:
        for where in ("delete_requested = 0", "delete_requested = 0 AND status = 'queued'",
                      "delete_requested = 0 AND scenario = 'paper-two-link'",
                      "delete_requested = 0 AND optimizer = 'cmaes'"):
            count = db.execute(f"EXPLAIN QUERY PLAN SELECT COUNT(*) FROM jobs WHERE {where}").fetchall()
            page = db.execute(f"EXPLAIN QUERY PLAN SELECT rowid FROM jobs WHERE {where} "
                              "ORDER BY created, position LIMIT 5 OFFSET 20").fetchall()
            for plan in (count, page):
                detail = " ".join(row[3] for row in plan)
                assert "jobs_live_" in detail and "TEMP B-TREE" not in detail, (where, detail)
