"""A hostile client against a real `viapoint serve`: every finding of the service audit, reproduced."""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
from pathlib import Path

import httpx
import pytest

from tests.service.conftest import wait_for

BODY = {"scenario": "paper-two-link", "optimizer": {"name": "random"}, "budget": 10}


@pytest.fixture
def server(server_factory):
    return server_factory("--workers", "1")


def test_a_huge_batch_is_refused_without_holding_up_the_server(refusing_server):
    """Four weight lists of 20 values: 160,000 variants. Refused by counting, off the event loop."""
    hostile = {"name": "x", "scenarios": ["paper-two-link"], "optimizers": [{"name": "random"}],
               "variants": [{"name": "v", "weights": {k: [0.1 * i for i in range(1, 21)]
                                                      for k in ("obstacle", "time", "power", "position")}}]}
    answers: list[int] = []

    def poll():  # the server answers others meanwhile (a bound, not a speed test: make bench times it)
        with httpx.Client(base_url=refusing_server.url, timeout=60) as client:
            for _ in range(20):
                answers.append(client.get("/health").status_code)

    with refusing_server.client() as client:
        poller = threading.Thread(target=poll)
        poller.start()
        response = client.post("/batches", json=hostile)
        poller.join()
        assert response.status_code == 422 and "160000 jobs" in response.text
        too_many = hostile | {"variants": [{"name": "v", "weights": {"power": list(range(1, 30))}}]}
        response = client.post("/batches", json=too_many)
        assert response.status_code == 422 and '"variants","0","weights","power"' in response.text
    assert answers == [200] * 20


@pytest.mark.parametrize("path", ["/etc/passwd", "/no/such/file.yaml", __file__])
def test_batch_scenarios_are_names_never_server_paths(refusing_server, path):
    batch = {"name": "x", "scenarios": [path], "variants": [{"name": "test2"}], "optimizers": [{"name": "random"}]}
    with refusing_server.client() as client:
        response = client.post("/batches", json=batch)
    assert response.status_code == 422
    assert f"unknown scenario {path!r}" in response.text  # the same answer whether the file exists or not
    assert "codec" not in response.text


def test_a_chunked_body_is_held_to_the_limit(refusing_server):
    def chunks():
        for _ in range(20):
            yield b" " * 1_000_000

    with refusing_server.client() as client:
        response = client.post("/jobs", content=chunks(), headers={"content-type": "application/json"})
        assert response.status_code == 413
        assert client.get("/jobs").json()["total"] == 0


def test_without_the_key_nothing_is_read(server_factory):
    """The 401 comes while the body is still unsent: 20 bytes of a declared 50 MB, then the
    client waits; a server that read the body first would answer nothing (or a 413)."""
    server = server_factory("--workers", "1", env={"VIAPOINT_API_KEY": "s3cret"})
    head = (f"POST /jobs HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nContent-Type: application/json\r\n"
            "Content-Length: 50000000\r\n\r\n").encode()
    with socket.create_connection(("127.0.0.1", server.port), timeout=30) as connection:
        connection.sendall(head + b" " * 20)
        answer = connection.recv(65536)
    assert answer.startswith(b"HTTP/1.1 401"), answer[:200]
    with server.client() as client:
        assert client.get("/jobs", headers={"X-API-Key": "ключ".encode()}).status_code == 401  # not a 500


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ('{"scenario": "paper-two-link", "weights": {"time": NaN}}', "time"),
        ('{"scenario": "paper-two-link", "weights": {"time": Infinity}}', "time"),
        ('{"scenario": "paper-two-link", "budget": NaN}', "budget"),
        ('{"scenario": "paper-two-link", "weights": {"power": 1e400}}', "power"),
        ('{"scenario": "paper-two-link", "optimizer": {"name": "cmaes", "options": {"sigma0": NaN}}}', "optimizer"),
        ('{"scenario": "paper-two-link", "budget": "10"}', "budget"),
        ('{"scenario": "paper-two-link", "budget": true}', "budget"),
        ('{"scenario": "paper-two-link", "optimizer": {"name": "cmaes", "options": {"workers": 999}}}', "workers"),
        ('{"scenario": "paper-two-link", "optimizer": {"name": "cmaes", "options": {"popsize": "8"}}}',
         "cmaes.popsize: Input should be a valid integer"),
        ('{"scenario": "paper-two-link", "optimizer": {"name": "cmaes", "options": {"popsize": true}}}',
         "cmaes.popsize: Input should be a valid integer"),
        ('{"scenario": "paper-two-link", "optimizer": {"name": "cmaes-bfgs", "options": {"rounds": 2.5}}}',
         "cmaes-bfgs.rounds: Input should be a valid integer"),
        ('{"scenario": "paper-two-link", "budget": 10.0}', "budget"),
    ],
)
def test_non_numbers_and_hostile_numbers_are_422(refusing_server, text, field):
    with refusing_server.client() as client:
        response = client.post("/jobs", content=text.encode(), headers={"content-type": "application/json"})
        assert response.status_code == 422, response.text
        assert field in response.text


def test_inline_scenarios_are_planned_at_submission(refusing_server):
    scenario = {"name": "bad-start", "robot": "two-link-planar", "start": {"configuration": [3.0, 0.0]},
                "goal": [0.0, 1.99, 0.0], "reference_duration": 5.0}
    unreachable = scenario | {"start": {"configuration": [0.0, 0.5]}, "goal": [5.0, 5.0, 0.0]}
    with refusing_server.client() as client:
        for inline in (scenario, unreachable):
            response = client.post("/jobs", json={"scenario": inline})
            assert response.status_code == 422, response.text
        assert client.get("/jobs").json()["total"] == 0


def test_paging_bounds_allow_and_the_schema(refusing_server):
    with refusing_server.client() as client:
        assert client.get("/jobs", params={"offset": 2**63}).status_code == 422
        response = client.put("/jobs")
        assert response.status_code == 405 and "GET" in response.headers["allow"]
        schema = client.get("/openapi.json").json()  # this server has no key: nothing asks for one
        assert "securitySchemes" not in schema["components"]
        responses = set(schema["paths"]["/jobs/{job_id}"]["get"]["responses"])
        assert {"404", "422"} <= responses and "401" not in responses
        assert "SweepConfig" in schema["components"]["schemas"]


def test_delete_jobs_and_batches(server):
    batch = {"name": "b", "scenarios": ["paper-two-link"], "variants": [{"name": "test2"}],
             "optimizers": [{"name": "random"}], "budget": 10, "seeds": 2}
    with server.client() as client:
        job_id = client.post("/jobs", json=BODY).json()["id"]
        wait_for(lambda: client.get(f"/jobs/{job_id}").json()["status"] == "succeeded", timeout=120)
        assert client.delete(f"/jobs/{job_id}").json()["status"] == "deleted"
        assert client.get(f"/jobs/{job_id}").status_code == 404
        batch_id = client.post("/batches", json=batch).json()["id"]
        assert client.delete(f"/batches/{batch_id}").status_code == 200
        wait_for(lambda: client.get("/jobs").json()["total"] == 0, timeout=120)
        assert client.get(f"/batches/{batch_id}").status_code == 404
        assert client.delete("/jobs/nope").status_code == 404


def test_retention_keeps_the_store_bounded(server_factory):
    server = server_factory("--workers", "2", env={"VIAPOINT_RETENTION": "1"})
    with server.client() as client:
        for seed in range(12):
            client.post("/jobs", json=BODY | {"seed": seed})
        wait_for(lambda: client.get("/health").json()["jobs"]["queued"] == 0, timeout=120)
        wait_for(lambda: client.get("/jobs").json()["total"] == 0, timeout=60)  # all finished, all pruned


def test_cancel_then_a_dead_worker_ends_cancelled(server):
    body = {"scenario": "paper-elbow", "optimizer": {"name": "cmaes"}, "budget": 100000}
    with server.client() as client:
        job_id = client.post("/jobs", json=body).json()["id"]
        worker = wait_for(lambda: client.get(f"/jobs/{job_id}").json()["worker"], timeout=120)
        os.kill(worker["pid"], signal.SIGSTOP)  # it can no longer see the cancellation
        client.post(f"/jobs/{job_id}/cancel")
        os.kill(worker["pid"], signal.SIGKILL)
        job = wait_for(lambda: (j := client.get(f"/jobs/{job_id}").json())["status"] != "running" and j, timeout=60)
        assert job["status"] == "cancelled"
        # a job submitted after it, done: the runner has dispatched since, and a job queued again
        # (created earlier) would have been claimed first
        later = client.post("/jobs", json=BODY).json()["id"]
        wait_for(lambda: client.get(f"/jobs/{later}").json()["status"] == "succeeded", timeout=120)
        job = client.get(f"/jobs/{job_id}").json()
        assert job["status"] == "cancelled" and job["attempts"] == 1  # never queued again


def test_a_killed_service_leaves_no_worker_or_pool_behind(server):
    """A job whose optimiser runs its own pool; kill -9 the service: every process of it goes."""
    body = {"scenario": "paper-elbow", "optimizer": {"name": "cmaes", "options": {"workers": 2}}, "budget": 100000}
    with server.client() as client:
        job_id = client.post("/jobs", json=body).json()["id"]
        wait_for(lambda: (client.get(f"/jobs/{job_id}").json()["progress"] or {}).get("evaluations"), timeout=120)
    descendants = _descendants(server.process.pid)
    assert len(descendants) >= 3  # the service's worker and the job's two pool workers
    workers = [pid for pid in descendants if b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()]
    assert len(workers) >= 3 and all(os.getpriority(os.PRIO_PROCESS, pid) == 10 for pid in workers)
    server.stop(signal.SIGKILL)
    wait_for(lambda: not any(_running(pid) for pid in descendants), timeout=30, interval=0.5)


def _descendants(pid: int) -> list[int]:
    children = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            children.setdefault(int(fields[1]), []).append(int(entry))
    out, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


def _running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except OSError:
        return False


def test_the_time_limit_holds_inside_a_long_iteration(server_factory):
    """One iteration far longer than the limit (4096 iiwa candidates at 2000 samples): the attempt is
    killed at the limit plus a grace, and the job fails saying so, instead of running on."""
    server = server_factory("--workers", "1", env={"VIAPOINT_JOB_TIME_LIMIT": "1"})
    body = {"scenario": "iiwa-reach", "samples": 2000, "optimizer": {"name": "random", "options": {"batch": 4096}},
            "budget": 1_000_000}
    with server.client() as client:
        started = time.monotonic()
        job_id = client.post("/jobs", json=body).json()["id"]
        job = wait_for(lambda: (j := client.get(f"/jobs/{job_id}").json())["status"] == "failed" and j, timeout=120)
        assert "time limit of 1 s exceeded; the attempt was killed" in job["error"] and job["worker_deaths"] == 0
        assert time.monotonic() - started < 60  # the iteration alone would take minutes
        assert client.get("/health").json()["status"] == "ok"


@pytest.mark.slow
def test_a_stopped_worker_is_held_to_the_limit_by_the_service(server_factory):
    """A local worker frozen mid-job (SIGSTOP: its own watchdog cannot run) is killed by the
    service after the limit and its grace; the job fails saying so and the pool is replaced."""
    server = server_factory("--workers", "1", env={"VIAPOINT_JOB_TIME_LIMIT": "2"})
    body = {"scenario": "paper-two-link", "optimizer": {"name": "random"}, "budget": 1_000_000, "samples": 1000}
    with server.client() as client:
        job_id = client.post("/jobs", json=body).json()["id"]
        pid = wait_for(lambda: (client.get(f"/jobs/{job_id}").json()["worker"] or {}).get("pid"), timeout=60)
        os.kill(pid, signal.SIGSTOP)
        job = wait_for(lambda: (j := client.get(f"/jobs/{job_id}").json())["status"] != "running" and j, timeout=60)
        assert job["status"] == "failed" and "so the service did" in job["error"], job
        wait_for(lambda: not _running(pid), timeout=30)
        after = client.post("/jobs", json={"scenario": "paper-two-link", "optimizer": {"name": "random"},
                                           "budget": 100}).json()["id"]
        done = wait_for(lambda: (j := client.get(f"/jobs/{after}").json())["status"] not in ("queued", "running")
                        and j, timeout=120)
    assert done["status"] == "succeeded" and done["worker"]["pid"] != pid


def test_many_open_event_streams_share_one_poller(server):
    """60 streams on one job: each sees it finish, and /health answers while they are open."""
    from tests.service.conftest import follow_events

    with server.client() as client:
        job_id = client.post("/jobs", json={"scenario": "paper-elbow", "optimizer": {"name": "cmaes"},
                                            "budget": 3000}).json()["id"]
        finals: list[str] = []
        lock = threading.Lock()

        def follow():
            events = follow_events(server, job_id, timeout=120)
            with lock:
                finals.append(events[-1][1]["status"])

        threads = [threading.Thread(target=follow) for _ in range(60)]
        for thread in threads:
            thread.start()
        assert client.get("/health").status_code == 200
        for thread in threads:
            thread.join()
    assert finals == ["succeeded"] * 60
