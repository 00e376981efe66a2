"""Shared fixtures (problems are built once per session) and the suite's last check: no orphans."""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import pytest

from viapoint.env import Problem

_STARTED = time.time()


@pytest.fixture(scope="session")
def two_link() -> Problem:
    with Problem("paper-two-link", variant="test2") as problem:
        yield problem


@pytest.fixture(scope="session")
def elbow() -> Problem:
    with Problem("paper-elbow", variant="test2") as problem:
        yield problem


@pytest.fixture(scope="session")
def iiwa() -> Problem:
    with Problem("iiwa-reach", variant="balanced") as problem:
        yield problem


def _orphans() -> list[tuple[int, str]]:
    """Processes of this interpreter that lost their parent (PID 1 adopted them) during the session."""
    ticks, boot = os.sysconf("SC_CLK_TCK"), None
    with open("/proc/stat") as handle:
        boot = next(float(line.split()[1]) for line in handle if line.startswith("btime"))
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            arguments = (entry / "cmdline").read_bytes().split(b"\0")
            command = arguments[0].decode()
        except OSError:
            continue
        started = boot + int(fields[19]) / ticks
        alive = fields[0] not in ("Z", "X")  # PID 1 here does not reap: the dead stay as zombies
        if alive and fields[1] == "1" and command == sys.executable and started >= _STARTED - 1:
            found.append((int(entry.name), b" ".join(arguments).decode(errors="replace")[:200]))
    return found


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    if not sys.platform.startswith("linux"):
        return
    time.sleep(1.0)  # a parent that died at the very end hands its children to PID 1 now
    deadline = time.time() + 10  # and a pool or server stopped at the very end may still be exiting
    orphans = _orphans()
    while orphans and time.time() < deadline:
        time.sleep(0.5)
        orphans = _orphans()
    if orphans:
        for pid, _ in orphans:
            os.kill(pid, signal.SIGKILL)
        print(f"\nprocesses outlived the suite (killed now): {orphans}", file=sys.stderr)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
