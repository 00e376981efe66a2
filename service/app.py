"""The FastAPI application: job store, runner and routes, built from ``Settings``."""

from __future__ import annotations

import logging
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse

from viapoint import __version__
from viapoint.service.routes import batches, catalogue, jobs
from viapoint.service.runner import JobRunner, dask_executor, local_executor
from viapoint.service.settings import Settings
from viapoint.service.store import JobStore

__all__ = ["create_app"]

log = logging.getLogger("viapoint.service")


def create_app(settings: Settings | None = None) -> FastAPI:
    """The service; its lifespan opens the store, re-queues interrupted jobs and starts the runner."""
    settings = settings or Settings.from_env()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        store = JobStore(settings.db_path)
        requeued = store.requeue_running()
        if requeued:
            log.warning("%d jobs were running when the service stopped: queued again", requeued)
        if settings.dask_address:
            runner = JobRunner(store, settings, lambda: dask_executor(settings.dask_address))
        else:
            runner = JobRunner(store, settings, lambda: local_executor(settings.workers))
        app.state.store, app.state.runner, app.state.settings = store, runner, settings
        runner.start()
        try:
            yield
        finally:
            runner.stop()
            store.close()

    app = FastAPI(title="viapoint", version=__version__, lifespan=lifespan,
                  description="Robot trajectory optimisation jobs: submit, follow, fetch results and figures.")

    @app.middleware("http")
    async def limit_body(request: Request, call_next):
        length = request.headers.get("content-length")
        if length is not None and (not length.isdigit() or int(length) > settings.max_body_bytes):
            return JSONResponse({"detail": f"body larger than {settings.max_body_bytes} bytes"}, status_code=413)
        return await call_next(request)

    for module in (jobs, batches, catalogue):
        app.include_router(module.router)
    return app
