"""A real `viapoint serve` on a loopback port, started and stopped by the tests."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """One service process; ``restart`` keeps the port and the database."""

    def __init__(self, db: Path, *args: str, env: dict | None = None) -> None:
        self.db, self.args, self.port = db, args, free_port()
        self.env = {**os.environ, **(env or {})}
        self.url = f"http://127.0.0.1:{self.port}"
        self.process: subprocess.Popen | None = None
        self.start()

    def start(self) -> None:
        command = [sys.executable, "-m", "viapoint.cli", "serve", "--port", str(self.port), "--db", str(self.db),
                   *self.args]
        self.process = subprocess.Popen(command, env=self.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if httpx.get(self.url + "/health", timeout=1).status_code == 200:
                    return
            except httpx.HTTPError:
                time.sleep(0.2)
        self.stop(signal.SIGKILL)
        raise RuntimeError("the service did not start")

    def stop(self, sig: int = signal.SIGTERM) -> None:
        if self.process and self.process.poll() is None:
            self.process.send_signal(sig)
            try:
                self.process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()

    def restart(self, sig: int = signal.SIGTERM) -> None:
        self.stop(sig)
        time.sleep(0.5)  # let orphaned workers notice their parent is gone
        self.start()

    def client(self, **headers) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=60.0, headers=headers)


@pytest.fixture
def server_factory(tmp_path):
    servers: list[Server] = []

    def make(*args: str, env: dict | None = None, db: Path | None = None) -> Server:
        server = Server(db or tmp_path / f"jobs-{len(servers)}.db", *args, env=env)
        servers.append(server)
        return server

    yield make
    for server in servers:
        server.stop()


@pytest.fixture(scope="module")
def refusing_server(tmp_path_factory):
    """One server per test module for the tests whose requests are all refused: they store
    nothing (each asserts as much), so that they can share it instead of starting their own."""
    server = Server(tmp_path_factory.mktemp("refusing") / "jobs.db", "--workers", "1")
    yield server
    server.stop()


def follow_events(server: Server, job_id: str, timeout: float = 300) -> list[tuple[str, dict]]:
    """Read the job's event stream until it closes; returns (event, data) pairs."""
    events, name = [], None
    with httpx.stream("GET", f"{server.url}/jobs/{job_id}/events", timeout=timeout) as response:
        assert response.status_code == 200
        assert response.headers["content-type"].startswith("text/event-stream")
        for line in response.iter_lines():
            if line.startswith("event: "):
                name = line.removeprefix("event: ")
            elif line.startswith("data: "):
                events.append((name, json.loads(line.removeprefix("data: "))))
    return events


def wait_for(predicate, timeout: float = 300, interval: float = 0.3):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError("timed out waiting")


def batch_finished(client: httpx.Client, batch_id: str) -> dict | None:
    batch = client.get(f"/batches/{batch_id}").json()
    return batch if batch["status"] == "finished" else None
