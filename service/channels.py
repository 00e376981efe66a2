"""How a job attempt talks to the service: progress out, cancellation in, an overrun's reason out.

A local worker process shares the service's machine, so it can use the job store's
SQLite file (``StoreChannel``).  A Dask worker may be on another host with no
shared disk, and SQLite over a network file system is a known way to corrupt a
database: ``DaskChannel`` sends everything through the Dask scheduler instead (a
``distributed.Queue`` of messages read by the service's ``DaskRelay``, and one
``distributed.Event`` per attempt for its cancellation), so only the service
writes its store.
"""

from __future__ import annotations

import logging
import threading
import uuid

from viapoint.service.store import JobStore, connect, write_execution, write_overrun, write_progress

__all__ = ["DaskChannel", "DaskRelay", "StoreChannel", "cancel_event_name"]

log = logging.getLogger("viapoint.service")


def cancel_event_name(job_id: str, attempt: int) -> str:
    return f"viapoint-cancel-{job_id}-{attempt}"


class StoreChannel:
    """Through the store's SQLite file (worker processes on the service's machine)."""

    def __init__(self, db_path: str) -> None:
        self.db_path = db_path
        self._connection = None

    def open(self) -> None:
        self._connection = connect(self.db_path)

    def progress(self, job_id: str, attempt: int, snapshot: dict, worker: dict | None = None) -> bool:
        """Record progress; True when the job should stop (cancelled)."""
        return write_progress(self._connection, job_id, attempt, snapshot, worker)

    def overrun(self, job_id: str, attempt: int, message: str) -> None:
        """From the watchdog thread, just before the attempt kills itself: the reason."""
        connection = connect(self.db_path)
        write_overrun(connection, job_id, attempt, message)
        connection.close()

    def executed(self, job_id: str, attempt: int, outcome: dict, worker: dict) -> None:
        """The attempt's run has ended with ``outcome`` (``store.write_execution``)."""
        write_execution(self._connection, job_id, attempt, outcome, worker)

    def close(self) -> None:
        if self._connection is not None:
            self._connection.close()


class DaskChannel:
    """Through the Dask scheduler: the worker needs no file of the service's."""

    def __init__(self, queue_name: str) -> None:
        self.queue_name = queue_name
        self._client = self._queue = None

    def open(self) -> None:
        from distributed import Queue, get_client

        self._client = get_client()  # the worker's own client
        self._queue = Queue(self.queue_name, client=self._client)

    def progress(self, job_id: str, attempt: int, snapshot: dict, worker: dict | None = None) -> bool:
        from distributed import Event

        self._queue.put({"job": job_id, "attempt": attempt, "progress": snapshot, "worker": worker})
        return Event(cancel_event_name(job_id, attempt), client=self._client).is_set()

    def overrun(self, job_id: str, attempt: int, message: str) -> None:
        self._queue.put({"job": job_id, "attempt": attempt, "overrun": message})

    def executed(self, job_id: str, attempt: int, outcome: dict, worker: dict) -> None:
        self._queue.put({"job": job_id, "attempt": attempt, "executed": outcome, "worker": worker})

    def close(self) -> None:
        pass


class DaskRelay:
    """The service's end of ``DaskChannel``: one thread writing the workers' messages into the
    store and setting the cancel event of every attempt whose job was asked to stop.

    Args:
        store: The job store.
        connection: Gives the current Dask client (``DaskConnection``); the queue is made
            again on a new client or after an error (a restarted scheduler has none).
    """

    def __init__(self, store: JobStore, connection) -> None:
        self.store, self.connection = store, connection
        self.channel = DaskChannel(f"viapoint-progress-{uuid.uuid4().hex}")
        self._lock = threading.Lock()
        self._queue = self._queue_client = None  # made on first use, by whichever thread pumps first
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._run, name="viapoint-dask-relay", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stopping.set()
        self._thread.join(timeout=5)

    def drain(self) -> None:
        """Handle every message waiting now (before the runner judges a lost attempt)."""
        self._pump(timeout=None)

    def _run(self) -> None:
        while not self._stopping.is_set():
            try:
                self._pump(timeout=0.5)
            except Exception as error:  # the scheduler went away: try again when it is back
                with self._lock:
                    self._queue = None
                if not self._stopping.is_set():
                    log.warning("progress relay: %s: %s", type(error).__name__, error)
                    self._stopping.wait(1.0)

    def _pump(self, timeout: float | None) -> None:
        from distributed import Event, Queue

        with self._lock:
            client = self.connection.client
            if self._queue is None or self._queue_client is not client:
                self._queue, self._queue_client = Queue(self.channel.queue_name, client=client), client
            queue, messages = self._queue, []
            if timeout is not None:
                try:
                    messages.append(queue.get(timeout=timeout))
                except TimeoutError:
                    return
            messages += queue.get(batch=True)
            for message in messages:
                job_id, attempt = message["job"], message["attempt"]
                if "overrun" in message:
                    self.store.record_overrun(job_id, attempt, message["overrun"])
                elif "executed" in message:
                    self.store.record_execution(job_id, attempt, message["executed"], message.get("worker"))
                elif self.store.record_progress(job_id, attempt, message["progress"], message.get("worker")):
                    Event(cancel_event_name(job_id, attempt), client=client).set()
