"""What runs in a worker process (local pool or Dask worker): one job attempt."""

from __future__ import annotations

import math
import multiprocessing
import os
import signal
import socket
import threading
import time

from viapoint.optimizers import ProblemCache, SolveRequest, solve
from viapoint.service.channels import DaskChannel, StoreChannel

__all__ = ["HARD_GRACE_S", "run_job"]

#: Seconds between progress writes (and cancellation checks).
PROGRESS_INTERVAL = 0.1
#: Each worker thread's last problems (a PyBullet client serves one thread): a warm worker
#: skips a problem's set-up.
_LOCAL = threading.local()
#: An attempt still running this long after its time limit (an iteration that does not end)
#: is killed, with its whole process tree.
HARD_GRACE_S = 2.0


def _overrun(channel: StoreChannel | DaskChannel, job_id: str, attempt: int, time_limit_s: float) -> None:
    """The hard limit: tell the service why, then end this process (its pools die with it)."""
    channel.overrun(job_id, attempt, f"time limit of {time_limit_s:g} s exceeded; the attempt was killed")
    os.kill(os.getpid(), signal.SIGKILL)


def _allow_pools() -> None:
    """A Dask nanny starts its worker as a daemonic process, and multiprocessing refuses children
    to those, for fear they outlive it; a job's pools cannot (``optimizers.pool`` ties each worker
    to its parent), so the flag is cleared for this process."""
    process = multiprocessing.current_process()
    if process.daemon:
        process.daemon = False


def _problems() -> ProblemCache:
    if not hasattr(_LOCAL, "problems"):
        _LOCAL.problems = ProblemCache(size=2)
    return _LOCAL.problems


def _finite(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def _snapshot(progress) -> dict:
    """A progress report as stored and streamed: JSON numbers only (no Infinity)."""
    return {"iteration": progress.iteration, "evaluations": progress.evaluations,
            "best_objective": _finite(progress.best_objective), "stage": progress.stage,
            "stage_share": round(progress.stage_share, 4), "stage_best": _finite(progress.stage_best)}


def run_job(job_id: str, attempt: int, request: dict, channel: StoreChannel | DaskChannel,
            time_limit_s: float) -> dict:
    """Solve one job, reporting through ``channel``; returns ``{"status", "result", "error"}``
    for the service to store."""
    _allow_pools()
    channel.open()
    worker = {"pid": os.getpid(), "host": socket.gethostname()}
    channel.progress(job_id, attempt, {"iteration": 0, "evaluations": 0, "best_objective": None}, worker)
    started = time.monotonic()
    state = {"last": 0.0, "stop": None}
    watchdog = threading.Timer(time_limit_s + HARD_GRACE_S, _overrun, (channel, job_id, attempt, time_limit_s))
    watchdog.daemon = True
    watchdog.start()

    def callback(progress) -> bool:
        now = time.monotonic()
        if now - started > time_limit_s:
            state["stop"] = f"time limit of {time_limit_s:g} s exceeded"
            return True
        if now - state["last"] >= PROGRESS_INTERVAL:
            state["last"] = now
            if channel.progress(job_id, attempt, _snapshot(progress)):
                state["stop"] = "cancelled"
                return True
        return False

    try:
        parsed = SolveRequest.model_validate(request)
        result = solve(parsed, callback=callback, problem=_problems().get(parsed))
        if state["stop"] == "cancelled":
            outcome = {"status": "cancelled", "result": result, "error": "cancelled while running"}
        elif state["stop"] is not None:
            outcome = {"status": "failed", "result": result, "error": state["stop"]}
        else:
            outcome = {"status": "succeeded", "result": result, "error": None}
        channel.executed(job_id, attempt, outcome, worker)
    finally:
        watchdog.cancel()
        channel.close()
    return outcome
