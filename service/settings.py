"""Service settings in one place: defaults, ``VIAPOINT_*`` environment variables, command-line flags.

``Settings`` is a pydantic-settings model: each field reads its own variable
(``VIAPOINT_DB`` for ``db_path``, ...; see ``ENVIRONMENT``), flags given to
``from_env`` override both, and a bad value is refused before the service starts
with a message that names the variable and the reason.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field, ValidationError, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

__all__ = ["ENVIRONMENT", "Settings"]

#: The environment variable of each setting that has one.
ENVIRONMENT = {
    "db_path": "VIAPOINT_DB",
    "dask_address": "VIAPOINT_DASK",
    "api_key": "VIAPOINT_API_KEY",
    "api_key_file": "VIAPOINT_API_KEY_FILE",
    "job_time_limit_s": "VIAPOINT_JOB_TIME_LIMIT",
    "idempotency_ttl_s": "VIAPOINT_IDEMPOTENCY_TTL",
    "retention_s": "VIAPOINT_RETENTION",
    "max_body_bytes": "VIAPOINT_MAX_BODY",
    "max_batch_jobs": "VIAPOINT_MAX_BATCH_JOBS",
    "max_weight_values": "VIAPOINT_MAX_WEIGHT_VALUES",
    "worker_niceness": "VIAPOINT_WORKER_NICENESS",
    "cors_origins": "VIAPOINT_CORS_ORIGINS",
    "allowed_hosts": "VIAPOINT_ALLOWED_HOSTS",
    "body_timeout_s": "VIAPOINT_BODY_TIMEOUT",
}
_POSITIVE = ("job_time_limit_s", "idempotency_ttl_s", "retention_s", "max_body_bytes", "max_batch_jobs",
             "max_weight_values", "body_timeout_s")
#: Names a loopback service answers to, whatever else is allowed.
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")
_WILDCARDS = ("0.0.0.0", "::", "")


def _from(name: str, default: Any) -> Any:
    """A field read from its own variable, or passed by its name."""
    return Field(default, validation_alias=ENVIRONMENT[name])


class Settings(BaseSettings):
    """How the job service runs.

    Attributes:
        host: Interface to bind (loopback by default).
        port: TCP port.
        db_path: SQLite file of the job store.
        workers: Local worker processes (ignored with ``dask_address``).
        worker_niceness: Scheduling niceness (0-19) of the local worker processes: jobs
            take the cores the API does not need, so submissions and reads stay quick
            while jobs run.
        dask_address: Scheduler of a Dask cluster to run jobs on instead.
        api_key: If set, every request but ``/health`` needs it in the ``X-API-Key`` header.
        api_key_file: A file holding the key (read at start-up; it wins over ``api_key``).
        job_time_limit_s: Wall-clock limit per job.
        max_worker_deaths: A job whose worker dies this often fails.
        max_attempts: A job whose worker is lost this often, however (a SIGTERM is not counted
            as a death: a broken pool sends it to the innocent workers), fails.
        max_body_bytes: Largest request body accepted (announced or sent).
        max_batch_jobs: Most jobs one batch may expand into.
        max_weight_values: Most values one weight list of a batch may have.
        idempotency_ttl_s: How long an ``Idempotency-Key`` is remembered.
        retention_s: Finished jobs older than this are deleted (None: kept).
        cors_origins: Origins allowed to call the API from a browser.
        allowed_hosts: Host names the service answers to besides the loopback names and
            ``host`` (``*``: any); a service bound to every interface answers to any unless
            this names some.
        body_timeout_s: Longest a request body may take to arrive.
    """

    # the fields without a variable of their own read VIAPOINT_HOST, VIAPOINT_PORT, VIAPOINT_WORKERS,
    # VIAPOINT_MAX_WORKER_DEATHS and VIAPOINT_MAX_ATTEMPTS
    model_config = SettingsConfigDict(frozen=True, extra="forbid", populate_by_name=True, env_prefix="VIAPOINT_")

    host: str = "127.0.0.1"
    port: int = 8000
    db_path: str = _from("db_path", "viapoint-jobs.db")
    workers: int = Field(default_factory=lambda: os.cpu_count() or 1)
    worker_niceness: int = _from("worker_niceness", 10)
    dask_address: str | None = _from("dask_address", None)
    api_key: str | None = _from("api_key", None)
    api_key_file: str | None = _from("api_key_file", None)
    job_time_limit_s: float = _from("job_time_limit_s", 600.0)
    max_worker_deaths: int = 3
    max_attempts: int = Field(10, ge=1, le=1000)
    max_body_bytes: int = _from("max_body_bytes", 1_000_000)
    max_batch_jobs: int = _from("max_batch_jobs", 500)
    max_weight_values: int = _from("max_weight_values", 20)
    idempotency_ttl_s: float = _from("idempotency_ttl_s", 86400.0)
    retention_s: float | None = _from("retention_s", None)
    cors_origins: Annotated[tuple[str, ...], NoDecode] = _from("cors_origins", ())
    allowed_hosts: Annotated[tuple[str, ...], NoDecode] = _from("allowed_hosts", ())
    body_timeout_s: float = _from("body_timeout_s", 30.0)

    @field_validator(*_POSITIVE, mode="before")
    @classmethod
    def _positive(cls, value: Any, info) -> Any:
        if value is None or not isinstance(value, str):
            return value
        try:
            number = float(value)
        except ValueError:
            raise ValueError(f"must be a number, got {value!r}") from None
        if not number > 0:
            raise ValueError(f"must be > 0, got {value!r}")
        return int(number) if info.field_name.startswith("max_") else number

    @field_validator("worker_niceness", mode="before")
    @classmethod
    def _niceness(cls, value: Any) -> Any:
        text = str(value)
        if not text.strip().isdigit() or int(text) > 19:
            raise ValueError(f"must be an integer 0-19, got {value!r}")
        return int(text)

    @field_validator("cors_origins", "allowed_hosts", mode="before")
    @classmethod
    def _origins(cls, value: Any) -> Any:
        if isinstance(value, str):
            return tuple(o.strip() for o in value.split(",") if o.strip())
        return value

    def host_names(self) -> frozenset[str] | None:
        """The Host names the service answers to (None: any)."""
        if "*" in self.allowed_hosts or (self.host in _WILDCARDS and not self.allowed_hosts):
            return None
        return frozenset((*LOOPBACK_NAMES, self.host.lower(), *(h.lower() for h in self.allowed_hosts)))

    @classmethod
    def from_env(cls, **overrides: Any) -> Settings:
        """Defaults, then ``VIAPOINT_*`` environment variables, then ``overrides`` (not None);
        a key file (``api_key_file`` or ``VIAPOINT_API_KEY_FILE``) gives the API key.

        Raises:
            ValueError: A setting that is not a number where one is needed, or a key file
                that cannot be read (the message names the variable or flag).
        """
        try:
            settings = cls(**{k: v for k, v in overrides.items() if v is not None})
        except ValidationError as error:
            first = error.errors()[0]
            where = str(first["loc"][0]) if first["loc"] else ""
            reason = str(first.get("ctx", {}).get("error", first["msg"]))
            raise ValueError(f"{ENVIRONMENT.get(where, where)}: {reason}") from None
        if settings.api_key_file:
            return settings.model_copy(update={"api_key": _read_key(settings.api_key_file)})
        return settings


def _read_key(path: str) -> str:
    try:
        key = Path(path).read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError) as error:
        raise ValueError(f"--api-key-file: cannot read {path!r} ({error})") from None
    if not key:
        raise ValueError(f"--api-key-file: {path!r} is empty")
    return key
