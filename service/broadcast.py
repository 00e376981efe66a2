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
        self._queues: dict[str, set[asyncio.Queue]] = defaultdict(set)
        self._last: dict[str, tuple] = {}
        self._task: asyncio.Task | None = None

    def start(self) -> None:
        self._task = asyncio.get_running_loop().create_task(self._run())

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task

    def subscribe(self, job_id: str) -> asyncio.Queue:
        queue: asyncio.Queue = asyncio.Queue()
        self._queues[job_id].add(queue)
        if job_id in self._last:
            queue.put_nowait(self._last[job_id])
        return queue

    def unsubscribe(self, job_id: str, queue: asyncio.Queue) -> None:
        self._queues[job_id].discard(queue)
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
                        for queue in self._queues.get(job_id, ()):
                            queue.put_nowait(snapshot)
            await asyncio.sleep(TICK_S)
