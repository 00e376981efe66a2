"""A batch's rows on several cores: the compiled kernels release the GIL (``nogil``), so threads
of one process run them side by side, with no copy of the scene and no start-up.

Each row of ``evaluate_trajectories`` is computed on its own (its distance guesses are reset
per row), so splitting a batch changes no bit of any result.  A process that is itself one of
several workers sharing the cores (``optimizers.pool``) sets its share with
``set_kernel_threads``.

The BLAS libraries (numpy's and scipy's OpenBLAS) are held to one thread while an optimiser
runs (``one_blas_thread``): their matrices here are at most a few dozen wide (SLSQP's
subproblems, CMA-ES's eigendecomposition), where a second thread never pays, and where several
processes share the cores, a BLAS call that waits for its other, descheduled thread stalls for a
time slice (measured: SLSQP's subproblem calls of 0.03 ms took 10–45 ms on a loaded machine,
40 % of an MBM run).
"""

from __future__ import annotations

import atexit
import functools
import itertools
import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import AbstractContextManager

import numpy as np

__all__ = ["kernel_threads", "one_blas_thread", "set_kernel_threads", "split_rows"]

#: Fewest rows a thread is given: a chunk costs a dispatch and a hand-over (tens of µs), a row
#: of a 7-DoF scene 0.3–1 ms.
MIN_ROWS = 2

_threads: int | None = None
_pool: ThreadPoolExecutor | None = None
_lock = threading.Lock()


@functools.cache
def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def kernel_threads() -> int:
    """Threads a batch is split among: as set, else the cores this process may run on (read once:
    every evaluation asks)."""
    return _threads if _threads is not None else _cores()


def set_kernel_threads(threads: int | None) -> None:
    """Split batches among ``threads`` (None: the process's cores; 1: never split)."""
    global _threads
    if threads is not None and threads < 1:
        raise ValueError(f"threads: must be >= 1, got {threads}")
    _threads = threads


@functools.cache
def _blas_controller():
    # scanning the loaded libraries takes about 15 ms; a limit from the scan, 0.03 ms
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def one_blas_thread() -> AbstractContextManager:
    """A context in which the BLAS libraries loaded at the first call run on one thread (the
    previous limits come back at its exit).  The setting is the process's, not the thread's."""
    import scipy.linalg  # noqa: F401  (scipy's own OpenBLAS, which SLSQP calls, is loaded with it)

    return _blas_controller().limit(limits=1, user_api="blas")


def _executor(threads: int) -> ThreadPoolExecutor:
    global _pool
    with _lock:
        if _pool is None or _pool._max_workers < threads:
            if _pool is not None:
                _pool.shutdown(wait=False)
            _pool = ThreadPoolExecutor(threads, thread_name_prefix="viapoint-kernel")
        return _pool


@atexit.register
def _shutdown() -> None:
    if _pool is not None:
        _pool.shutdown(wait=False)


def split_rows(kernel: Callable, rows: int, sliced: Callable[[slice], Sequence]) -> list:
    """``kernel(*sliced(part))`` on consecutive parts of ``rows`` rows, one per thread, in order.

    ``sliced(part)`` gives the kernel's arguments for the rows ``part``; the results come back
    as a list, one per part (a single part, run on the calling thread, when the batch is small
    or one thread is set)."""
    threads = min(kernel_threads(), rows // MIN_ROWS)
    if threads <= 1:
        return [kernel(*sliced(slice(0, rows)))]
    bounds = np.linspace(0, rows, threads + 1).round().astype(int)
    parts = [slice(int(a), int(b)) for a, b in itertools.pairwise(bounds)]
    executor = _executor(threads)
    futures = [executor.submit(kernel, *sliced(part)) for part in parts[1:]]
    first = kernel(*sliced(parts[0]))  # the calling thread takes a part too
    return [first, *(future.result() for future in futures)]
