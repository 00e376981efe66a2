"""Shared fixtures: problems are built once per session (a PyBullet scene each)."""

from __future__ import annotations

import pytest

from viapoint.env import Problem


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
