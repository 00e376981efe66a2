"""Dependencies shared by the routes: the store, the runner, settings and access checks."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, Request, Security
from fastapi.security import APIKeyHeader

from viapoint.service.runner import JobRunner
from viapoint.service.settings import Settings
from viapoint.service.store import JobStore
from viapoint.service.submitter import Submitter

__all__ = [
    "ERRORS",
    "ReadAccess",
    "RunnerDep",
    "SettingsDep",
    "StoreDep",
    "SubmitterDep",
    "WriteAccess",
    "unprocessable",
]


async def get_store(request: Request) -> JobStore:
    return request.app.state.store


async def get_runner(request: Request) -> JobRunner:
    return request.app.state.runner


async def get_submitter(request: Request) -> Submitter:
    return request.app.state.submitter


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


StoreDep = Annotated[JobStore, Depends(get_store)]
RunnerDep = Annotated[JobRunner, Depends(get_runner)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
SubmitterDep = Annotated[Submitter, Depends(get_submitter)]


#: The key itself is checked by ``guard.Guard`` before a body is read; this declares it in OpenAPI.
API_KEY = APIKeyHeader(name="X-API-Key", auto_error=False, description="needed when the service has a key")


async def _documented(key: Annotated[str | None, Security(API_KEY)] = None) -> None:
    return None


WriteAccess = Depends(_documented)
ReadAccess = Depends(_documented)

#: The error responses every route may give, for the OpenAPI schema.
ERRORS = {
    400: {"description": "the body is not JSON text (not UTF-8, not JSON, too deep, a lone surrogate), "
                         "or the Host is not one of the service's names"},
    401: {"description": "an API key is set and X-API-Key is missing or wrong"},
    404: {"description": "no such job or batch"},
    409: {"description": "no result yet, or an Idempotency-Key reused with another body"},
    408: {"description": "the body did not arrive within the body timeout"},
    413: {"description": "body over the limit"},
    415: {"description": "a body not sent as application/json"},
    422: {"description": "a field is wrong: the detail names it"},
}


def unprocessable(field: str, message: str) -> HTTPException:
    """A 422 shaped like FastAPI's own validation errors."""
    location = ["body", *field.split(".")] if field else ["body"]
    return HTTPException(422, [{"loc": location, "msg": message, "type": "value_error"}])
