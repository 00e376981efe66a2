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
from concurrent.futures import CancelledError, Executor, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from viapoint import __version__
from viapoint.optimizers import lower_priority, spawned_pool
from viapoint.service.channels import DaskChannel, DaskRelay, StoreChannel
from viapoint.service.settings import Settings
from viapoint.service.store import JobStore
from viapoint.service.worker import HARD_GRACE_S, run_job

__all__ = ["DaskConnection", "JobRunner", "dask_client", "local_executor"]

log = logging.getLogger("viapoint.service")
#: How long a broken pool's worker is given to report its exit code.
EXIT_WAIT_S = 2.0
#: How often finished jobs past the retention are deleted.
PRUNE_INTERVAL_S = 5.0
#: How long past its own hard limit an attempt may stay silent before the service abandons it
#: (its worker is stopped, swapping, or cut off and cannot enforce the limit itself).
SERVICE_GRACE_S = 3.0
#: How often running attempts are checked against the time limit.
DEADLINE_INTERVAL_S = 1.0


def local_executor(workers: int, niceness: int = 0) -> tuple[Executor, int]:
    return spawned_pool(workers, lower_priority, (niceness,)), workers


def dask_client(address: str):
    """A client of the scheduler at ``address``, refused (ValueError) unless every worker runs
    this version of viapoint."""
    from distributed import Client

    client = Client(address, set_as_default=False)  # timeout: distributed.comm.timeouts.connect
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


class DaskConnection:
    """The service's client of a Dask scheduler.

    When the scheduler goes away, Dask's client cancels every future (the runner queues those
    jobs again) and keeps reconnecting for ``distributed.comm.timeouts.connect``; if the
    scheduler is away longer, the client closes and the next ``executor()`` makes a new one,
    which fails (and is tried again by the runner) until the scheduler is back.
    """

    def __init__(self, address: str) -> None:
        self.address = address
        self._lock = threading.Lock()
        self._client = dask_client(address)

    @property
    def client(self):
        with self._lock:
            if self._client.status not in ("running", "connecting", "newly-created"):
                log.warning("the Dask client gave up on %s; connecting again", self.address)
                self._client = dask_client(self.address)
            return self._client

    def executor(self) -> tuple[Executor, int]:
        """An executor on a connected client (futures given to a reconnecting client can be
        lost when it gives up, so this waits until it is connected or has been made again)."""
        while self.client.status == "connecting":
            time.sleep(0.1)  # at most Dask's connect timeout, after which the client is closed
        return self.client.get_executor(pure=False), self.slots() or 1

    def slots(self) -> int | None:
        """The cluster's worker threads now (workers come and go); None while disconnected."""
        client = self._client
        if client.status != "running":
            return None
        try:
            return max(1, sum(client.nthreads().values()))
        except Exception:
            return None

    def close(self) -> None:
        with self._lock:
            self._client.close()


def _discard(executor: Executor) -> None:
    """Shut down without waiting, dropping the work not yet started."""
    if isinstance(executor, ProcessPoolExecutor):
        executor.shutdown(wait=False, cancel_futures=True)
    else:  # Dask's ClientExecutor cancels its futures (its client may be closed already)
        with contextlib.suppress(Exception):
            executor.shutdown(wait=False)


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
        channel: How the attempts report (given to each one).
        relay: The service's end of a ``DaskChannel``.
        count_slots: How many jobs may run now, asked every second (a Dask cluster's
            threads); None keeps the count ``make_executor`` gave.
    """

    def __init__(self, store: JobStore, settings: Settings, make_executor: Callable[[], tuple[Executor, int]],
                 channel: StoreChannel | DaskChannel, relay: DaskRelay | None = None,
                 count_slots: Callable[[], int | None] | None = None) -> None:
        self.store, self.settings, self._make, self._count_slots = store, settings, make_executor, count_slots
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
        pruned = checked = 0.0
        while True:
            if self.settings.retention_s is not None and time.monotonic() - pruned > PRUNE_INTERVAL_S:
                pruned = time.monotonic()
                removed = self.store.prune(self.settings.retention_s)
                if removed:
                    log.info("pruned %d finished jobs older than %g s", removed, self.settings.retention_s)
            if time.monotonic() - checked > DEADLINE_INTERVAL_S:
                checked = time.monotonic()
                self._abandon_overdue()
                slots = self._count_slots() if self._count_slots is not None else None
                if slots:
                    with self._wake:
                        self._slots = slots
            with self._wake:
                if self._stopping:
                    return
                replace = self._broken and not self._inflight
            if replace:  # outside the lock: making a Dask client may wait for its scheduler
                self._replace_executor()
            with self._wake:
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
        _discard(self._executor)
        try:
            executor, slots = self._make()
        except Exception as error:  # e.g. the Dask scheduler is still away: the loop tries again
            log.warning("no worker pool yet: %s: %s", type(error).__name__, error)
            with self._wake:
                self._wake.wait(timeout=1.0)
            return
        with self._wake:
            self._executor, self._slots, self._broken = executor, slots, False

    def _abandon_overdue(self) -> None:
        """The hard limit for an attempt whose worker cannot enforce it (stopped, swapping, cut
        off): failed by the service, its future cancelled, a local process killed."""
        limit = self.settings.job_time_limit_s
        with self._wake:
            inflight = list(self._inflight.items())
        for future, (job_id, attempt, executor) in inflight:
            worker = (self.store.job(job_id) or {}).get("worker") or {}
            began = worker.get("began")
            if began is None or time.time() - began <= limit + HARD_GRACE_S + SERVICE_GRACE_S:
                continue
            error = f"time limit of {limit:g} s exceeded; its worker did not end it, so the service did"
            log.warning("job %s: %s", job_id, error)
            self.store.finish(job_id, attempt, "failed", error=error)
            with self._wake:
                self._inflight.pop(future, None)
            future.cancel()
            process = (getattr(executor, "_processes", None) or {}).get(worker.get("pid"))
            if process is not None:
                with contextlib.suppress(OSError):
                    os.kill(process.pid, signal.SIGKILL)  # a stopped local process: the pool is replaced

    def _submit(self, job: dict) -> None:
        attempt, executor = job["attempts"], self._executor
        try:
            future = self._executor.submit(run_job, job["id"], attempt, job["request"], self.channel,
                                           self.settings.job_time_limit_s)
        except Exception as error:  # a broken pool, a shut-down executor, a closed Dask client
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
            entry = self._inflight.pop(future, None)
        if entry is None:
            return  # abandoned at the time limit
        job_id, attempt, executor = entry
        try:
            outcome = future.result()
        except BrokenProcessPool as error:
            self._lost_worker(job_id, attempt, error, executor=executor)
        except CancelledError as error:
            if self.relay is None:
                self._lost_worker(job_id, attempt, error, executor=executor)
            else:  # Dask cancels every future when its scheduler goes away (a worker's death is
                # KilledWorker): start again on a connected client once all have come back
                with self._wake:
                    self._broken = True
                self._lost_worker(job_id, attempt, error, died=False)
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
        elif attempt >= self.settings.max_attempts:  # lost every time, if not always by a death that counts
            self.store.finish(job_id, attempt, "failed", worker_died=died,
                              error=f"its worker was lost on each of {attempt} attempts (stopped or killed)")
        else:
            log.warning("job %s lost its worker (%s); queued again", job_id, type(error).__name__)
            self.store.requeue(job_id, attempt, worker_died=died)

    def stop(self) -> None:
        """Stop dispatching; running attempts are left to be queued again at the next start."""
        with self._wake:
            self._stopping = True
            self._wake.notify_all()
        self._thread.join(timeout=5)
        _discard(self._executor)
        requeued = self.store.requeue_running()
        if requeued:
            log.info("%d running jobs queued again for the next start", requeued)

    @property
    def slots(self) -> int:
        return self._slots
