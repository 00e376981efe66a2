"""Dispatches queued jobs to a ``concurrent.futures.Executor`` and records outcomes.

The runner depends only on the Executor interface: a local ``ProcessPoolExecutor``
by default, a Dask ``Client.get_executor()`` with ``--dask``.  A worker that dies
(a killed process breaks the whole local pool) sends its job back to the queue,
counting the death against that job only; the pool is then replaced.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import CancelledError, Executor, Future
from concurrent.futures.process import BrokenProcessPool

from viapoint import __version__
from viapoint.optimizers.pool import lower_priority, spawned_pool
from viapoint.service.channels import DaskChannel, DaskRelay, StoreChannel
from viapoint.service.settings import Settings
from viapoint.service.store import JobStore
from viapoint.service.worker import run_job

__all__ = ["JobRunner", "dask_client", "dask_executor", "local_executor"]

log = logging.getLogger("viapoint.service")
#: How long a broken pool's worker is given to report its exit code.
EXIT_WAIT_S = 2.0
#: How often finished jobs past the retention are deleted.
PRUNE_INTERVAL_S = 5.0


def local_executor(workers: int, niceness: int = 0) -> tuple[Executor, int]:
    return spawned_pool(workers, lower_priority, (niceness,)), workers


def dask_client(address: str):
    """A client of the scheduler at ``address``, refused (ValueError) unless every worker runs
    this version of viapoint."""
    from distributed import Client

    client = Client(address, set_as_default=False, timeout=30)
    try:
        versions = client.run(_viapoint_version)
    except Exception as error:
        client.close()
        raise ValueError(f"--dask {address}: the workers cannot run viapoint ({type(error).__name__}: {error})") \
            from None
    if not versions:
        log.warning("--dask %s: no workers yet; those that join later are not checked", address)
    problem = version_mismatch(versions, __version__)
    if problem:
        client.close()
        raise ValueError(f"--dask {address}: {problem}")
    return client


def version_mismatch(versions: dict[str, str], expected: str) -> str | None:
    """What is wrong with the workers' viapoint versions (worker address -> version), if anything."""
    wrong = {worker: v for worker, v in versions.items() if v != expected}
    if wrong:
        return f"every worker needs viapoint {expected}; " + ", ".join(f"{w} has {v}" for w, v in sorted(wrong.items()))
    return None


def _viapoint_version() -> str:
    import viapoint

    return viapoint.__version__


def dask_executor(client) -> tuple[Executor, int]:
    return client.get_executor(pure=False), max(1, sum(client.nthreads().values()))


def _worker_died(executor: Executor, job: dict | None) -> bool:
    """Whether the process that ran ``job`` died (rather than being stopped with its broken pool).

    A local pool knows its processes: one that was killed has a negative exit code
    other than SIGTERM's, which is what the pool sends the innocent ones when it breaks
    (they may also still be running). Where the pool cannot tell, /proc decides.
    """
    worker = (job or {}).get("worker") or {}
    pid = worker.get("pid")
    if pid is None:
        return True  # it died before it reported: count it
    process = (getattr(executor, "_processes", None) or {}).get(pid)
    if process is not None:
        # the pool can notice the break a moment before the kernel reports the exit
        deadline = time.monotonic() + EXIT_WAIT_S
        while process.exitcode is None and time.monotonic() < deadline:
            time.sleep(0.05)
        code = process.exitcode
        return code is not None and code != -signal.SIGTERM
    return not _worker_alive(pid)


def _worker_alive(pid: int) -> bool:
    """Whether process ``pid`` still lives (a zombie counts as dead)."""
    try:
        with open(f"/proc/{pid}/stat") as handle:
            state = handle.read().rsplit(")", 1)[1].split()[0]
        return state not in ("Z", "X")
    except FileNotFoundError:
        return False
    except OSError:  # no /proc: ask the kernel
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True


class JobRunner:
    """Keeps the executor busy with queued jobs.

    Args:
        store: The job store.
        settings: Limits (time limit, worker deaths).
        make_executor: Builds ``(executor, slots)``; called again after a pool breaks.
    """

    def __init__(self, store: JobStore, settings: Settings, make_executor: Callable[[], tuple[Executor, int]],
                 channel: StoreChannel | DaskChannel, relay: DaskRelay | None = None) -> None:
        self.store, self.settings, self._make = store, settings, make_executor
        self.channel, self.relay = channel, relay
        self._executor, self._slots = make_executor()
        self._inflight: dict[Future, tuple[str, int, Executor]] = {}
        self._completed: list[Future] = []
        self._wake = threading.Condition()
        self._stopping = False
        self._broken = False
        self._thread = threading.Thread(target=self._loop, name="viapoint-dispatch", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def notify(self) -> None:
        with self._wake:
            self._wake.notify_all()

    def _loop(self) -> None:
        pruned = 0.0
        while True:
            if self.settings.retention_s is not None and time.monotonic() - pruned > PRUNE_INTERVAL_S:
                pruned = time.monotonic()
                removed = self.store.prune(self.settings.retention_s)
                if removed:
                    log.info("pruned %d finished jobs older than %g s", removed, self.settings.retention_s)
            with self._wake:
                if self._stopping:
                    return
                if self._broken and not self._inflight:
                    self._replace_executor()
                free = 0 if self._broken else self._slots - len(self._inflight)
            with self._wake:
                completed, self._completed = self._completed, []
            for future in completed:
                self._settle(future)
            if free > 0 and not completed:
                for job in self.store.claim(free):
                    self._submit(job)
            with self._wake:
                if not self._completed and not completed:
                    self._wake.wait(timeout=0.5)

    def _replace_executor(self) -> None:
        log.warning("replacing the broken worker pool")
        self._executor.shutdown(wait=False, cancel_futures=True)
        self._executor, self._slots = self._make()
        self._broken = False

    def _submit(self, job: dict) -> None:
        attempt, executor = job["attempts"], self._executor
        try:
            future = self._executor.submit(run_job, job["id"], attempt, job["request"], self.channel,
                                           self.settings.job_time_limit_s)
        except (BrokenProcessPool, RuntimeError) as error:
            log.warning("could not submit %s (%s); queued again", job["id"], error)
            self.store.requeue(job["id"], attempt, worker_died=False)
            with self._wake:
                self._broken = True
            return
        with self._wake:
            self._inflight[future] = (job["id"], attempt, executor)
        future.add_done_callback(self._done)

    def _done(self, future: Future) -> None:
        """Done callback: runs on the executor's own thread (Dask's event loop, the pool's
        manager), which must not wait on anything, so the outcome is settled by the loop."""
        with self._wake:
            self._completed.append(future)
            self._wake.notify_all()

    def _settle(self, future: Future) -> None:
        with self._wake:
            job_id, attempt, executor = self._inflight.pop(future)
        try:
            outcome = future.result()
        except (BrokenProcessPool, CancelledError) as error:
            self._lost_worker(job_id, attempt, error, executor=executor)
        except Exception as error:
            if type(error).__name__ == "KilledWorker":  # dask gave up after its own retries
                self._lost_worker(job_id, attempt, error, died=True)
            else:
                self.store.finish(job_id, attempt, "failed", error=f"{type(error).__name__}: {error}")
        else:
            self.store.finish(job_id, attempt, outcome["status"], outcome["result"], outcome["error"])
        self.notify()

    def _lost_worker(self, job_id: str, attempt: int, error: BaseException, died: bool | None = None,
                     executor: Executor | None = None) -> None:
        if self._stopping:
            return  # shutting down: the job stays running and is queued again at the next start
        if isinstance(error, BrokenProcessPool):
            with self._wake:
                self._broken = True
        if self.relay is not None:
            with contextlib.suppress(Exception):
                self.relay.drain()  # an overrun's reason may still be on its way
        job = self.store.job(job_id)
        if job is not None and (job.get("error") or "").startswith("time limit"):
            self.store.finish(job_id, attempt, "failed", error=job["error"])  # killed at the hard limit
            return
        died = _worker_died(executor or self._executor, job) if died is None else died
        deaths = (job or {}).get("worker_deaths", 0) + int(died)
        if deaths >= self.settings.max_worker_deaths:
            self.store.finish(job_id, attempt, "failed", worker_died=died,
                              error=f"its worker process died {deaths} times (killed by a signal or out of memory)")
        else:
            log.warning("job %s lost its worker (%s); queued again", job_id, type(error).__name__)
            self.store.requeue(job_id, attempt, worker_died=died)

    def stop(self) -> None:
        """Stop dispatching; running attempts are left to be queued again at the next start."""
        with self._wake:
            self._stopping = True
            self._wake.notify_all()
        self._thread.join(timeout=5)
        self._executor.shutdown(wait=False, cancel_futures=True)
        requeued = self.store.requeue_running()
        if requeued:
            log.info("%d running jobs queued again for the next start", requeued)

    @property
    def slots(self) -> int:
        return self._slots
