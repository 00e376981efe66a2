"""Dependencies shared by the routes: the store, the runner, settings and access checks."""

from __future__ import annotations

import secrets
from typing import Annotated

from fastapi import Depends, Header, HTTPException, Request

from viapoint.service.runner import JobRunner
from viapoint.service.settings import Settings
from viapoint.service.store import JobStore

__all__ = ["ReadAccess", "RunnerDep", "SettingsDep", "StoreDep", "WriteAccess", "unprocessable"]


def get_store(request: Request) -> JobStore:
    return request.app.state.store


def get_runner(request: Request) -> JobRunner:
    return request.app.state.runner


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


StoreDep = Annotated[JobStore, Depends(get_store)]
RunnerDep = Annotated[JobRunner, Depends(get_runner)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


def _check(settings: Settings, key: str | None) -> None:
    if settings.api_key and not (key and secrets.compare_digest(key, settings.api_key)):
        raise HTTPException(401, "missing or wrong X-API-Key", headers={"WWW-Authenticate": "X-API-Key"})


def require_write(settings: SettingsDep, x_api_key: Annotated[str | None, Header()] = None) -> None:
    _check(settings, x_api_key)


def require_read(settings: SettingsDep, x_api_key: Annotated[str | None, Header()] = None) -> None:
    if settings.protect_reads:
        _check(settings, x_api_key)


WriteAccess = Depends(require_write)
ReadAccess = Depends(require_read)


def unprocessable(field: str, message: str) -> HTTPException:
    """A 422 shaped like FastAPI's own validation errors."""
    location = ["body", *field.split(".")] if field else ["body"]
    return HTTPException(422, [{"loc": location, "msg": message, "type": "value_error"}])
