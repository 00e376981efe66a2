"""Worker processes that each hold their own copy of a problem (own PyBullet client)."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from viapoint.env import Problem
from viapoint.optimizers.objective import safe_costs

__all__ = ["evaluate_in_worker", "problem_pool"]

_WORKER_PROBLEM: Problem | None = None


def _install(problem: Problem) -> None:
    global _WORKER_PROBLEM
    _WORKER_PROBLEM = problem  # unpickling rebuilt it, with a scene of its own


def evaluate_in_worker(Z: np.ndarray, weights: dict | None = None) -> tuple[np.ndarray, list[dict]]:
    """Scores of a chunk of box points on the worker's problem, and each one's metrics."""
    assert _WORKER_PROBLEM is not None, "evaluate_in_worker runs only in a problem_pool worker"
    values, batches = safe_costs(_WORKER_PROBLEM, Z, weights)
    return values, [batch.item(row).metrics if batch is not None else {} for batch, row in batches]


def problem_pool(problem: Problem, workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` processes, each with a rebuilt copy of ``problem``.

    Workers are spawned, not forked, so that a pool is safe to start from a
    threaded process (the job service) and never shares a PyBullet client.
    """
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_install,
        initargs=(problem,),
    )
