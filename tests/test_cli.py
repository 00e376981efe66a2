"""The command line as a user runs it: a real subprocess, exit codes and messages."""

from __future__ import annotations

import subprocess
import sys


def run_cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "viapoint.cli", *args], capture_output=True, text=True, timeout=timeout
    )


def test_scenarios_lists_the_study_scenarios_with_initial_metrics():
    result = run_cli("scenarios", "--initial")
    assert result.returncode == 0, result.stderr
    assert "paper-two-link" in result.stdout and "paper-elbow" in result.stdout
    assert "energy=205.02 J" in result.stdout  # DESIGN §3: the two-link initial trajectory


def test_robots_lists_the_catalogue():
    result = run_cli("robots")
    assert result.returncode == 0
    for name in ("two-link-planar", "elbow-3r", "kuka-iiwa", "franka-panda"):
        assert name in result.stdout
