"""A Dask cluster of separate processes (the `dask` command line), with no file shared with
the service: progress, cancellation and results travel through Dask, and a worker killed
mid-batch loses nothing."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.service.conftest import batch_finished, follow_events, free_port, wait_for

DASK = str(Path(sys.executable).with_name("dask"))
#: Each job runs a few seconds on one core (N = 1000 samples per evaluation).
SLOW_JOBS = {
    "name": "cluster",
    "scenarios": ["paper-two-link"],
    "variants": [{"name": "test2"}],
    "optimizers": [{"name": "random", "options": {"batch": 16}}],
    "seeds": 6,
    "budget": 3000,
    "samples": 1000,
}


def _open_files(pid: int) -> set[str]:
    try:
        return {os.readlink(f"/proc/{pid}/fd/{fd}") for fd in os.listdir(f"/proc/{pid}/fd")}
    except OSError:
        return set()


@pytest.fixture
def cluster(tmp_path):
    """A scheduler and two workers, each its own process in its own directory; a worker
    death is a failed task at once (allowed-failures 0), so the service does the retrying."""
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("VIAPOINT_")}
    env["DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES"] = "0"
    processes = []

    def start(name: str, *args: str) -> subprocess.Popen:
        folder = tmp_path / name
        folder.mkdir()
        process = subprocess.Popen([DASK, *args], cwd=folder, env=env, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)
        processes.append(process)
        return process

    address = f"tcp://127.0.0.1:{port}"
    start("scheduler", "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard")
    workers = [start(f"worker-{i}", "worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard")
               for i in range(2)]
    yield address, workers, [tmp_path / "worker-0", tmp_path / "worker-1"]
    for process in processes:
        process.kill()
        process.wait(timeout=30)


def test_a_batch_on_a_cluster_of_processes_shares_no_file(server_factory, tmp_path, cluster):
    address, workers, folders = cluster
    db = tmp_path / "service" / "jobs.db"
    db.parent.mkdir()
    server = server_factory("--dask", address, db=db)
    with server.client() as client:
        wait_for(lambda: client.get("/health").json()["slots"] == 2, timeout=60)
        batch_id = client.post("/batches", json=SLOW_JOBS).json()["id"]
        jobs = [row["id"] for row in client.get(f"/batches/{batch_id}").json()["jobs"]]
        watched: dict = {}
        watcher = threading.Thread(target=lambda: watched.update(events=follow_events(server, jobs[0])))
        watcher.start()
        seen: set[str] = set()
        running = wait_for(lambda: [j for j in jobs if client.get(f"/jobs/{j}").json()["status"] == "running"
                                    and (client.get(f"/jobs/{j}").json()["progress"] or {}).get("evaluations")],
                           timeout=120, interval=0.1)
        for pid in [w.pid for w in workers]:
            seen |= _open_files(pid)
        # cancel one running job, then kill -9 the worker running another one
        cancelled = running[0]
        assert client.post(f"/jobs/{cancelled}/cancel").status_code == 202
        victim_job = wait_for(lambda: [j for j in jobs if j != cancelled and
                                       client.get(f"/jobs/{j}").json()["status"] == "running"], interval=0.1)[0]
        host_pid = client.get(f"/jobs/{victim_job}").json()["worker"]["pid"]
        victim = next(w for w in workers if w.pid == host_pid)
        os.kill(victim.pid, signal.SIGKILL)
        batch = wait_for(lambda: batch_finished(client, batch_id), timeout=300)
        rows = {j: client.get(f"/jobs/{j}").json() for j in jobs}
        watcher.join(timeout=60)
    assert rows[cancelled]["status"] == "cancelled"
    done = [j for j in jobs if j != cancelled]
    assert all(rows[j]["status"] == "succeeded" for j in done), {j: rows[j]["status"] for j in done}
    assert all(rows[j]["completions"] == 1 for j in done)  # none lost, none twice
    assert rows[victim_job]["worker_deaths"] == 1 and rows[victim_job]["attempts"] == 2
    assert batch["counts"]["succeeded"] == len(done)
    assert any(name == "progress" for name, _ in watched["events"])
    # the workers never had the service's database: not open, not created in their folders
    for pid in [w.pid for w in workers if w.poll() is None]:
        seen |= _open_files(pid)
    assert not [path for path in seen if "jobs.db" in path]
    assert not [p for folder in folders for p in folder.rglob("*.db*")]


def test_workers_must_run_this_version(cluster):
    """The service checks the workers' viapoint when it connects: this cluster runs the same
    install and is accepted; a worker with another version is named in the refusal."""
    from viapoint import __version__
    from viapoint.service.runner import dask_client, version_mismatch

    address, *_ = cluster
    deadline = time.monotonic() + 60
    while True:
        try:
            client = dask_client(address)
            client.wait_for_workers(2, timeout=60)
            break
        except OSError:  # not up yet
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)
    client.close()
    assert version_mismatch({"tcp://a:1": __version__, "tcp://b:2": "0.0.9"}, __version__) == (
        f"every worker needs viapoint {__version__}; tcp://b:2 has 0.0.9")
    assert version_mismatch({"tcp://a:1": __version__}, __version__) is None
