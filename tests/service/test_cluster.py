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
from viapoint.service.worker import HARD_GRACE_S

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


def _reported(client, jobs: list[str]) -> dict[str, dict]:
    """The jobs once each run's report has reached the store: a Dask worker's goes through the
    service's relay, which may write it after the outcome was taken."""
    def rows():
        found = {j: client.get(f"/jobs/{j}").json() for j in jobs}
        done = [row for row in found.values() if row["status"] == "succeeded"]
        return found if all(row["executions"] >= 1 for row in done) else None

    return wait_for(rows, timeout=60)


def _open_files(pid: int) -> set[str]:
    try:
        return {os.readlink(f"/proc/{pid}/fd/{fd}") for fd in os.listdir(f"/proc/{pid}/fd")}
    except OSError:
        return set()


class Cluster:
    """A scheduler and workers, each its own `dask` process in its own directory; a worker
    death is a failed task at once (allowed-failures 0), so the service does the retrying."""

    def __init__(self, folder: Path) -> None:
        self.folder, self.port = folder, free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.env = {k: v for k, v in os.environ.items() if not k.startswith("VIAPOINT_")}
        self.env["DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES"] = "0"
        self.processes: list[subprocess.Popen] = []
        self.folders: list[Path] = []

    def _start(self, *args: str) -> subprocess.Popen:
        folder = self.folder / f"{args[0]}-{len(self.processes)}"
        folder.mkdir()
        process = subprocess.Popen([DASK, *args], cwd=folder, env=self.env, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)
        self.processes.append(process)
        self.folders.append(folder)
        return process

    def start_scheduler(self) -> subprocess.Popen:
        return self._start("scheduler", "--host", "127.0.0.1", "--port", str(self.port), "--no-dashboard")

    def start_workers(self, count: int = 2, nanny: bool = False) -> list[subprocess.Popen]:
        """Workers as docs/api.md starts them (``nanny=True``: dask's default, a daemonic worker
        process under a nanny), or without a nanny (the worker is the process started)."""
        return [self._start("worker", self.address, "--nthreads", "1", *(() if nanny else ("--no-nanny",)),
                            "--no-dashboard") for _ in range(count)]

    def stop(self) -> None:
        # the workers first (a nanny stops its worker on SIGTERM), while the scheduler is there
        # to hear them go: with it gone first, a closing worker waits out its connect timeout
        kinds = [folder.name.split("-")[0] for folder in self.folders]
        workers = [p for p, kind in zip(self.processes, kinds, strict=True) if kind == "worker"]
        schedulers = [p for p, kind in zip(self.processes, kinds, strict=True) if kind != "worker"]
        for group in (workers, schedulers):
            for process in group:
                process.terminate()
            for process in group:
                try:
                    process.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait(timeout=30)


@pytest.fixture
def cluster(tmp_path):
    cluster = Cluster(tmp_path)
    cluster.start_scheduler()
    workers = cluster.start_workers()
    yield cluster.address, workers, cluster.folders[1:]
    cluster.stop()


@pytest.fixture
def bare_cluster(tmp_path):
    """A cluster the test starts (and restarts) itself."""
    cluster = Cluster(tmp_path / "cluster")
    cluster.folder.mkdir()
    yield cluster
    cluster.stop()


@pytest.mark.slow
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
        rows = _reported(client, jobs)
        watcher.join(timeout=60)
    assert rows[cancelled]["status"] == "cancelled"
    done = [j for j in jobs if j != cancelled]
    assert all(rows[j]["status"] == "succeeded" for j in done), {j: rows[j]["status"] for j in done}
    assert all(rows[j]["completions"] == 1 for j in done)  # none lost, none taken twice
    assert all(rows[j]["executions"] == 1 for j in done)  # none run to its end twice
    assert rows[victim_job]["worker_deaths"] == 1 and rows[victim_job]["attempts"] == 2
    assert batch["counts"]["succeeded"] == len(done)
    assert any(name == "progress" for name, _ in watched["events"])
    # the workers never had the service's database: not open, not created in their folders
    for pid in [w.pid for w in workers if w.poll() is None]:
        seen |= _open_files(pid)
    assert not [path for path in seen if "jobs.db" in path]
    assert not [p for folder in folders for p in folder.rglob("*.db*")]


def test_a_nanny_s_worker_runs_jobs_that_start_a_process_pool(server_factory, bare_cluster):
    """Issue 29, finding 2: under dask's default nanny the worker process is daemonic, and
    multiprocessing refused it children ("daemonic processes are not allowed to have
    children"): a CMA-ES job with two pool workers, and a random search that picks a pool
    itself, failed at once."""
    bare_cluster.start_scheduler()
    bare_cluster.start_workers(1, nanny=True)
    server = server_factory("--dask", bare_cluster.address)
    with server.client() as client:
        wait_for(lambda: client.get("/health").json()["slots"] == 1, timeout=60)
        jobs = [client.post("/jobs", json=request).json()["id"] for request in (
            {"scenario": "paper-elbow", "optimizer": {"name": "cmaes", "options": {"workers": 2}}, "budget": 300},
            {"scenario": "paper-elbow", "optimizer": {"name": "random", "options": {"workers": 2}}, "budget": 400})]
        rows = [wait_for(lambda j=j: (r := client.get(f"/jobs/{j}").json())["status"] in ("succeeded", "failed")
                         and r, timeout=300) for j in jobs]
    assert [row["status"] for row in rows] == ["succeeded", "succeeded"], [row["error"] for row in rows]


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
    assert version_mismatch({"tcp://a:1": __version__}, __version__) is None


def test_a_worker_of_another_version_stops_the_service_naming_it(bare_cluster, tmp_path):
    """A real worker whose viapoint reports 0.0.1 (its own metadata first on its path): `viapoint
    serve --dask` refuses to start and names that worker, and only that one."""
    from distributed import Client

    fake = tmp_path / "other-install" / "viapoint-0.0.1.dist-info"
    fake.mkdir(parents=True)
    (fake / "METADATA").write_text("Metadata-Version: 2.1\nName: viapoint\nVersion: 0.0.1\n")
    bare_cluster.start_scheduler()
    bare_cluster.start_workers(1)
    path = bare_cluster.env.get("PYTHONPATH")
    bare_cluster.env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(fake.parent), path]))
    bare_cluster.start_workers(1)
    bare_cluster.env.pop("PYTHONPATH")
    if path is not None:
        bare_cluster.env["PYTHONPATH"] = path
    deadline = time.monotonic() + 60
    while True:
        try:
            with Client(bare_cluster.address, set_as_default=False, timeout=10) as probe:
                probe.wait_for_workers(2, timeout=60)
                old = [w for w, v in probe.run(lambda: __import__("viapoint").__version__).items() if v == "0.0.1"]
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)
    assert len(old) == 1
    serve = subprocess.run([sys.executable, "-m", "viapoint.cli", "serve", "--port", str(free_port()),
                            "--db", str(tmp_path / "jobs.db"), "--dask", bare_cluster.address],
                           capture_output=True, text=True, timeout=120, env=bare_cluster.env)
    said = serve.stdout + serve.stderr
    assert serve.returncode != 0, said
    assert f"{old[0]} has 0.0.1" in said and said.count(" has ") == 1, said


def _running_with_progress(client, jobs: list[str]) -> list[str]:
    rows = [client.get(f"/jobs/{j}").json() for j in jobs]
    return [row["id"] for row in rows if row["status"] == "running" and (row["progress"] or {}).get("evaluations")]


@pytest.mark.slow  # `make test-slow`, which CI runs after `make test`
def test_a_scheduler_that_goes_away_and_comes_back_loses_no_job(server_factory, tmp_path, bare_cluster):
    """kill -9 of the scheduler mid-batch, back (with new workers, as a deployment restarts
    them) after longer than the service's Dask connect timeout: every job ends once."""
    scheduler = bare_cluster.start_scheduler()
    bare_cluster.start_workers()
    server = server_factory("--dask", bare_cluster.address, db=tmp_path / "jobs.db",
                            env={"DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "3s"})
    with server.client() as client:
        wait_for(lambda: client.get("/health").json()["slots"] == 2, timeout=60)
        batch_id = client.post("/batches", json=SLOW_JOBS).json()["id"]
        jobs = [row["id"] for row in client.get(f"/batches/{batch_id}").json()["jobs"]]
        wait_for(lambda: len(_running_with_progress(client, jobs)) == 2, timeout=120, interval=0.1)
        scheduler.kill()
        scheduler.wait(timeout=30)
        time.sleep(6)  # the client's reconnection (3 s) gives up: the service makes a new one
        assert client.get("/health").status_code == 200  # the service itself stays up
        assert all(client.get(f"/jobs/{j}").json()["status"] in ("queued", "running") for j in jobs)
        bare_cluster.start_scheduler()
        bare_cluster.start_workers()
        batch = wait_for(lambda: batch_finished(client, batch_id), timeout=300)
        rows = list(_reported(client, jobs).values())
    assert [row["status"] for row in rows] == ["succeeded"] * len(jobs)
    assert [row["completions"] for row in rows] == [1] * len(jobs)  # none lost, none taken twice
    assert [row["executions"] for row in rows] == [1] * len(jobs)  # none run to its end twice
    assert [row["worker_deaths"] for row in rows] == [0] * len(jobs)  # a lost scheduler is no worker's death
    assert batch["counts"]["succeeded"] == len(jobs)


@pytest.mark.slow
def test_the_time_limit_holds_on_a_worker_that_stops_answering(server_factory, tmp_path, bare_cluster):
    """A worker frozen mid-job (SIGSTOP: it cannot run its own watchdog) still has its job
    ended at the time limit, by the service; the other worker goes on with the queue."""
    bare_cluster.start_scheduler()
    workers = bare_cluster.start_workers()
    limit = 3.0
    server = server_factory("--dask", bare_cluster.address, db=tmp_path / "jobs.db",
                            env={"VIAPOINT_JOB_TIME_LIMIT": str(limit)})
    with server.client() as client:
        wait_for(lambda: client.get("/health").json()["slots"] == 2, timeout=60)
        slow = client.post("/jobs", json={"scenario": "paper-two-link", "variant": "test2", "samples": 1000,
                                          "optimizer": {"name": "random"}, "budget": 1_000_000}).json()["id"]
        pid = wait_for(lambda: (client.get(f"/jobs/{slow}").json()["worker"] or {}).get("pid"), timeout=120)
        frozen = next(w for w in workers if w.pid == pid)
        os.kill(frozen.pid, signal.SIGSTOP)
        try:
            # the claim: the service ends it at its limit plus the hard grace, whatever the worker does;
            # 10 s more for the runner's rounds and the store on a loaded machine, not 60
            row = wait_for(lambda: (r := client.get(f"/jobs/{slow}").json())["status"] != "running" and r,
                           timeout=limit + HARD_GRACE_S + 10, interval=0.2)
            quick = client.post("/jobs", json={"scenario": "paper-two-link", "variant": "test2",
                                               "optimizer": {"name": "random"}, "budget": 200}).json()["id"]
            after = wait_for(lambda: (r := client.get(f"/jobs/{quick}").json())["status"] not in
                             ("queued", "running") and r, timeout=120)
        finally:
            os.kill(frozen.pid, signal.SIGCONT)
    assert row["status"] == "failed" and row["error"].startswith(f"time limit of {limit:g} s exceeded"), row
    assert after["status"] == "succeeded" and after["worker"]["pid"] != frozen.pid
