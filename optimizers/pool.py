"""Worker processes: tied to their parent, each holding its own copy of a problem (own PyBullet client)."""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from viapoint.env import Problem
from viapoint.env.core.threads import kernel_threads, one_blas_thread, set_kernel_threads
from viapoint.optimizers.scoring import safe_costs

__all__ = ["die_with_parent", "evaluate_in_worker", "lower_priority", "problem_pool", "spawned_pool"]

_WORKER_PROBLEM: Problem | None = None


def die_with_parent() -> None:
    """Pool initializer: the worker is killed when its parent dies (Linux PR_SET_PDEATHSIG), so
    no pool outlives the job, sweep or service that started it, however that one ends."""
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)


def lower_priority(niceness: int) -> None:
    """Pool initializer: run at this scheduling niceness (children inherit it)."""
    os.setpriority(os.PRIO_PROCESS, 0, max(niceness, os.getpriority(os.PRIO_PROCESS, 0)))


def spawned_pool(workers: int, initializer=None, initargs: tuple = ()) -> ProcessPoolExecutor:
    """A pool of spawned (not forked: safe from a threaded process) workers that die with their parent,
    each splitting its batches among its share of this process's kernel threads."""
    threads = max(1, kernel_threads() // workers)
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_start_worker, initargs=(os.getpid(), threads, initializer, initargs))


def _start_worker(parent: int, threads: int, initializer, initargs: tuple) -> None:
    die_with_parent()
    set_kernel_threads(threads)
    one_blas_thread().__enter__()  # for the worker's life: its BLAS calls share the cores with others
    # A worker still starting when its parent died was handed to another parent before it
    # could ask for the signal: it leaves now (checked after asking, so nothing slips between).
    if os.getppid() != parent:
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), name="viapoint-parent-watch", daemon=True).start()
    if initializer is not None:
        initializer(*initargs)


def _watch_parent(parent: int) -> None:
    """The death signal is tied to the thread that started the worker, and not every platform has
    it: a worker also leaves as soon as it has been handed to another parent."""
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)


def _install(problem: Problem) -> None:
    global _WORKER_PROBLEM
    _WORKER_PROBLEM = problem  # unpickling rebuilt it, with a scene of its own


def evaluate_in_worker(Z: np.ndarray, weights: dict | None = None) -> tuple[np.ndarray, list[dict]]:
    """Scores of a chunk of box points on the worker's problem, and each one's metrics."""
    assert _WORKER_PROBLEM is not None, "evaluate_in_worker runs only in a problem_pool worker"
    values, batches = safe_costs(_WORKER_PROBLEM, Z, weights)
    return values, [batch.item(row).metrics if batch is not None else {} for batch, row in batches]


@contextlib.contextmanager
def problem_pool(problem: Problem, workers: int) -> Iterator[ProcessPoolExecutor]:
    """A pool of ``workers`` processes, each with a rebuilt copy of ``problem``, ended at once on exit.

    Workers are spawned, not forked, so that a pool is safe to start from a
    threaded process (the job service) and never shares a PyBullet client.  They hold
    nothing but that copy, so on exit they are terminated rather than asked to wind
    down (an orderly exit of each interpreter took about a second: a cancelled job waited on it).
    """
    pool = spawned_pool(workers, _install, (problem,))
    try:
        yield pool
    finally:
        _terminate(pool)


def _terminate(pool: ProcessPoolExecutor) -> None:
    processes = list((pool._processes or {}).values())  # the executor offers no public handle on them
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(timeout=10)
