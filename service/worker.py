"""What runs in a worker process (local pool or Dask worker): one job attempt."""

from __future__ import annotations

import os
import signal
import socket
import threading
import time

from viapoint.optimizers.solve import SolveRequest, solve
from viapoint.service.store import connect, write_overrun, write_progress

__all__ = ["run_job"]

#: Seconds between progress writes (and cancellation checks).
PROGRESS_INTERVAL = 0.25
#: An attempt still running this long after its time limit (an iteration that does not end)
#: is killed, with its whole process tree.
HARD_GRACE_S = 2.0


def _overrun(db_path: str, job_id: str, attempt: int, time_limit_s: float) -> None:
    """The hard limit: say why in the store, then end this process (its pools die with it)."""
    connection = connect(db_path)
    write_overrun(connection, job_id, attempt, f"time limit of {time_limit_s:g} s exceeded; the attempt was killed")
    connection.close()
    os.kill(os.getpid(), signal.SIGKILL)


def run_job(job_id: str, attempt: int, request: dict, db_path: str, time_limit_s: float) -> dict:
    """Solve one job; returns ``{"status", "result", "error"}`` for the service to store."""
    connection = connect(db_path)
    worker = {"pid": os.getpid(), "host": socket.gethostname()}
    write_progress(connection, job_id, attempt, {"iteration": 0, "evaluations": 0, "best_objective": None},
                   worker)
    started = time.monotonic()
    state = {"last": 0.0, "stop": None}
    watchdog = threading.Timer(time_limit_s + HARD_GRACE_S, _overrun, (db_path, job_id, attempt, time_limit_s))
    watchdog.daemon = True
    watchdog.start()

    def callback(progress) -> bool:
        now = time.monotonic()
        if now - started > time_limit_s:
            state["stop"] = f"time limit of {time_limit_s:g} s exceeded"
            return True
        if now - state["last"] >= PROGRESS_INTERVAL:
            state["last"] = now
            snapshot = {"iteration": progress.iteration, "evaluations": progress.evaluations,
                        "best_objective": progress.best_objective}
            if write_progress(connection, job_id, attempt, snapshot):
                state["stop"] = "cancelled"
                return True
        return False

    try:
        result = solve(SolveRequest.model_validate(request), callback=callback)
    finally:
        watchdog.cancel()
        connection.close()
    if state["stop"] == "cancelled":
        return {"status": "cancelled", "result": result, "error": "cancelled while running"}
    if state["stop"] is not None:
        return {"status": "failed", "result": result, "error": state["stop"]}
    return {"status": "succeeded", "result": result, "error": None}
