"""Submissions stored by one writer thread in group commits.

Each ``POST /jobs`` used to take a thread of the request pool and a commit of its
own.  Here the handler stays on the event loop and hands its job to one writer
thread, which stores everything that has queued up meanwhile in one transaction
and answers each waiting request when that transaction is committed: a 202 still
means the job is in the database, and under load one commit serves many jobs.
"""

from __future__ import annotations

import asyncio
import queue
import threading
from collections.abc import Callable

from viapoint.service.store import JobStore

__all__ = ["Submitter"]

#: Most jobs in one transaction.
GROUP_LIMIT = 256


class Submitter:
    """The writer thread of a store's job submissions; ``on_stored`` is called after each commit."""

    def __init__(self, store: JobStore, on_stored: Callable[[], None] = lambda: None) -> None:
        self._store = store
        self._on_stored = on_stored
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="viapoint-submitter", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        """Store what is queued, then end the thread."""
        self._queue.put(None)
        self._thread.join(timeout=10)

    async def add(self, request: dict, idempotency_key: str | None) -> tuple[dict, bool]:
        """``JobStore.add_job`` once the group holding this job has been committed."""
        loop = asyncio.get_running_loop()
        future = loop.create_future()
        self._queue.put((request, idempotency_key, loop, future))
        return await future

    def _run(self) -> None:
        while True:
            entry = self._queue.get()
            if entry is None:
                return
            group = [entry]
            while len(group) < GROUP_LIMIT:
                try:
                    entry = self._queue.get_nowait()
                except queue.Empty:
                    break
                if entry is None:
                    self._queue.put(None)  # finish this group first
                    break
                group.append(entry)
            try:
                outcomes = self._store.add_jobs([(request, key) for request, key, *_ in group])
            except Exception as error:  # the whole transaction failed: every request hears it
                outcomes = [error] * len(group)
            for (*_, loop, future), outcome in zip(group, outcomes, strict=True):
                loop.call_soon_threadsafe(_settle, future, outcome)
            self._on_stored()


def _settle(future: asyncio.Future, outcome) -> None:
    if future.done():  # the client went away
        return
    if isinstance(outcome, BaseException):
        future.set_exception(outcome)
    else:
        future.set_result(outcome)
