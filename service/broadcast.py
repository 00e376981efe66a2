"""One poller per service process for every event stream: a single store query per tick,
whatever the number of open streams, fanned out to each stream's queue."""

from __future__ import annotations

import asyncio
import contextlib
from collections import defaultdict

from starlette.concurrency import run_in_threadpool

from viapoint.service.store import JobStore

__all__ = ["Broadcaster"]

#: Seconds between looks at the store while any stream is open.
TICK_S = 0.2


class Broadcaster:
    """Tells subscribers of a job each new ``(status, error, progress)`` snapshot."""

    def __init__(self, store: JobStore) -> None:
        self.store = store
        #: job id -> the queues following it, each with whether it follows several jobs (then
        #: it receives ``(job_id, snapshot)``, else the snapshot alone)
        self._queues: dict[str, dict[asyncio.Queue, bool]] = defaultdict(dict)
        self._last: dict[str, tuple] = {}
        self._task: asyncio.Task | None = None

    def start(self) -> None:
        self._task = asyncio.get_running_loop().create_task(self._run())

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task

    def subscribe(self, job_id: str, queue: asyncio.Queue | None = None) -> asyncio.Queue:
        """A queue of ``job_id``'s snapshots; given a queue, add this job to it, tagged
        ``(job_id, snapshot)`` (one stream following several jobs)."""
        tagged = queue is not None
        queue = queue if tagged else asyncio.Queue()
        self._queues[job_id][queue] = tagged
        if job_id in self._last:
            queue.put_nowait((job_id, self._last[job_id]) if tagged else self._last[job_id])
        return queue

    def unsubscribe(self, job_id: str, queue: asyncio.Queue) -> None:
        self._queues[job_id].pop(queue, None)
        if not self._queues[job_id]:
            del self._queues[job_id]
            self._last.pop(job_id, None)

    async def _run(self) -> None:
        while True:
            ids = list(self._queues)
            if ids:
                snapshots = await run_in_threadpool(self.store.snapshots, ids)
                for job_id in ids:
                    snapshot = snapshots.get(job_id, ("gone", None, None))
                    if snapshot != self._last.get(job_id):
                        self._last[job_id] = snapshot
                        for queue, tagged in list(self._queues.get(job_id, {}).items()):
                            queue.put_nowait((job_id, snapshot) if tagged else snapshot)
            await asyncio.sleep(TICK_S)
