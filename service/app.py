"""The FastAPI application: job store, runner and routes, built from ``Settings``."""

from __future__ import annotations

import contextlib
import gc
import json
import logging
import math
import threading
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from viapoint import __version__
from viapoint.service.broadcast import Broadcaster
from viapoint.service.channels import DaskRelay, StoreChannel
from viapoint.service.guard import Guard
from viapoint.service.routes import batches, catalogue, jobs, ui
from viapoint.service.runner import DaskConnection, JobRunner, local_executor
from viapoint.service.settings import Settings
from viapoint.service.store import JobStore
from viapoint.service.submitter import Submitter

__all__ = ["create_app"]

log = logging.getLogger("viapoint.service")


def _freeze_what_lives() -> None:
    """What start-up built lives as long as the process: keep the collector from walking it again
    and again (a full pass over it paused every request in flight for 50-100 ms)."""
    gc.collect()
    gc.freeze()


def _import_nevergrad() -> None:
    with contextlib.suppress(ImportError):
        import nevergrad  # noqa: F401
    _freeze_what_lives()  # again: the import built more than the start-up had


def create_app(settings: Settings | None = None) -> FastAPI:
    """The service; its lifespan opens the store, re-queues interrupted jobs and starts the runner."""
    settings = settings or Settings.from_env()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        # Validating an ng:NAME request imports Nevergrad (1.5 s): a thread does it at start-up, so
        # that requests never pay it on the event loop (one in its first seconds waits for it)
        threading.Thread(target=_import_nevergrad, name="import-nevergrad", daemon=True).start()
        store = JobStore(settings.db_path, settings.idempotency_ttl_s)
        requeued = store.requeue_running()
        if requeued:
            log.warning("%d jobs were running when the service stopped: queued again", requeued)
        relay = None
        if settings.dask_address:
            connection = DaskConnection(settings.dask_address)
            relay = DaskRelay(store, connection)
            runner = JobRunner(store, settings, connection.executor, relay.channel, relay, connection.slots)
            relay.start()
        else:
            runner = JobRunner(store, settings, lambda: local_executor(settings.workers, settings.worker_niceness),
                               StoreChannel(settings.db_path))
        app.state.store, app.state.runner, app.state.settings = store, runner, settings
        app.state.broadcaster = Broadcaster(store)
        app.state.submitter = Submitter(store, runner.notify)
        runner.start()
        app.state.broadcaster.start()
        app.state.submitter.start()
        _freeze_what_lives()
        try:
            yield
        finally:
            await app.state.broadcaster.stop()
            app.state.submitter.stop()
            runner.stop()
            if relay is not None:
                relay.stop()
                relay.connection.close()
            store.close()

    app = FastAPI(title="viapoint", version=__version__, lifespan=lifespan,
                  description="Robot trajectory optimisation jobs: submit, follow, fetch results and figures.")

    app.add_middleware(Guard, api_key=settings.api_key, max_body=settings.max_body_bytes,
                       allowed_hosts=settings.host_names(), body_timeout_s=settings.body_timeout_s)
    if settings.cors_origins:
        app.add_middleware(CORSMiddleware, allow_origins=list(settings.cors_origins), allow_methods=["*"],
                           allow_headers=["*"])
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(StarletteHTTPException, _http_error)
    for module in (jobs, batches, catalogue, ui):
        app.include_router(module.router)
    app.include_router(jobs.streams)
    app.openapi = lambda: _openapi(app, keyed=settings.api_key is not None)
    return app


def _openapi(app: FastAPI, keyed: bool) -> dict:
    """FastAPI's schema, plus the sweep config that ``POST /batches`` reads itself (off the event loop);
    the ``X-API-Key`` scheme only when the service has a key (without one, nothing asks for it)."""
    if app.openapi_schema is None:
        from fastapi.openapi.utils import get_openapi

        from viapoint.experiments.config import SweepConfig

        schema = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
        config = SweepConfig.model_json_schema(ref_template="#/components/schemas/{model}")
        components = schema.setdefault("components", {}).setdefault("schemas", {})
        components.update(config.pop("$defs", {}))
        components["SweepConfig"] = config
        _add_links(schema)
        if not keyed:
            schema["components"].pop("securitySchemes", None)
            for operations in schema["paths"].values():
                for operation in operations.values():
                    operation.pop("security", None)
                    operation.get("responses", {}).pop("401", None)
        app.openapi_schema = schema
    return app.openapi_schema


#: OpenAPI links: where a response names a job or a batch, the operations that take its id.
_LINK_SOURCES = (
    ("/jobs", "post", ("202", "200"), "job_id", "$response.body#/id"),
    ("/batches", "post", ("202",), "batch_id", "$response.body#/id"),
    ("/batches/{batch_id}", "get", ("200",), "job_id", "$response.body#/jobs/0/id"),
)


def _add_links(schema: dict) -> None:
    """Link each response that names a job or a batch to every operation taking its id, so that a
    client (and schemathesis' stateful phase) can follow a created job to its routes."""
    paths = schema["paths"]
    for path, method, statuses, parameter, value in _LINK_SOURCES:
        targets = {operation["operationId"]: {"operationId": operation["operationId"],
                                              "parameters": {parameter: value}}
                   for route, operations in paths.items() if "{" + parameter + "}" in route
                   for operation in operations.values()}
        for status in statuses:
            response = paths[path][method]["responses"].get(status)
            if response is not None:
                response["links"] = targets


def _json_safe(value):
    """An error's echo of the input, made JSON: non-finite numbers become strings, objects their repr."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if value is None or isinstance(value, str | int | float | bool):
        return value
    return repr(value)


async def _validation_error(request: Request, error: RequestValidationError) -> JSONResponse:
    detail = [{"loc": list(e.get("loc", ())), "msg": str(e.get("msg", "")), "type": str(e.get("type", "")),
               **({"input": _json_safe(e["input"])} if "input" in e and e.get("type") != "missing" else {})}
              for e in error.errors()]
    return JSONResponse({"detail": _truncated(detail)}, status_code=422)


def _truncated(detail: list) -> list:
    """At most 20 errors, and no echo longer than 200 characters: a 422 never mirrors a huge body."""
    out = []
    for item in detail[:20]:
        if len(json.dumps(item.get("input"))) > 200:
            item = {k: v for k, v in item.items() if k != "input"}
        out.append(item)
    return out


async def _http_error(request: Request, error: StarletteHTTPException) -> JSONResponse:
    headers = dict(error.headers or {})
    if error.status_code == 405:  # every method of the path, not only the first route's
        methods = [m for m in ("GET", "POST", "PUT", "PATCH", "DELETE")
                   if any(route.matches({**request.scope, "method": m})[0] == Match.FULL
                          for route in request.app.router.routes)]
        headers["Allow"] = ", ".join(methods)
    return JSONResponse({"detail": error.detail}, status_code=error.status_code, headers=headers)
