"""Service settings in one place: defaults, environment variables, command-line flags."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Settings"]


def _env(name: str, default: str | None = None) -> str | None:
    return os.environ.get(f"VIAPOINT_{name}", default)


@dataclass(frozen=True)
class Settings:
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
        job_time_limit_s: Wall-clock limit per job.
        max_worker_deaths: A job whose worker dies this often fails.
        max_body_bytes: Largest request body accepted (announced or sent).
        max_batch_jobs: Most jobs one batch may expand into.
        max_weight_values: Most values one weight list of a batch may have.
        idempotency_ttl_s: How long an ``Idempotency-Key`` is remembered.
        retention_s: Finished jobs older than this are deleted (None: kept).
        cors_origins: Origins allowed to call the API from a browser.
    """

    host: str = "127.0.0.1"
    port: int = 8000
    db_path: str = "viapoint-jobs.db"
    workers: int = field(default_factory=lambda: os.cpu_count() or 1)
    worker_niceness: int = 10
    dask_address: str | None = None
    api_key: str | None = None
    job_time_limit_s: float = 600.0
    max_worker_deaths: int = 3
    max_body_bytes: int = 1_000_000
    max_batch_jobs: int = 500
    max_weight_values: int = 20
    idempotency_ttl_s: float = 86400.0
    retention_s: float | None = None
    cors_origins: tuple[str, ...] = ()

    @classmethod
    def from_env(cls, *, api_key_file: str | None = None, **overrides) -> Settings:
        """Defaults, then ``VIAPOINT_*`` environment variables, then ``overrides`` (not None).

        Raises:
            ValueError: A setting that is not a number where one is needed, or a key file
                that cannot be read (the message names it).
        """
        values: dict = {"db_path": _env("DB", cls.db_path), "dask_address": _env("DASK")}
        key_file = api_key_file or _env("API_KEY_FILE")
        values["api_key"] = _read_key(key_file) if key_file else _env("API_KEY")
        for name, variable in (("job_time_limit_s", "JOB_TIME_LIMIT"), ("idempotency_ttl_s", "IDEMPOTENCY_TTL"),
                               ("retention_s", "RETENTION"), ("max_body_bytes", "MAX_BODY"),
                               ("max_batch_jobs", "MAX_BATCH_JOBS"), ("max_weight_values", "MAX_WEIGHT_VALUES")):
            text = _env(variable)
            if text is not None:
                try:
                    number = float(text)
                except ValueError:
                    raise ValueError(f"VIAPOINT_{variable}: must be a number, got {text!r}") from None
                if not number > 0:
                    raise ValueError(f"VIAPOINT_{variable}: must be > 0, got {text!r}")
                values[name] = int(number) if name.startswith("max_") else number
        niceness = _env("WORKER_NICENESS")
        if niceness is not None:
            if not niceness.strip().isdigit() or int(niceness) > 19:
                raise ValueError(f"VIAPOINT_WORKER_NICENESS: must be an integer 0-19, got {niceness!r}")
            values["worker_niceness"] = int(niceness)
        origins = _env("CORS_ORIGINS")
        if origins:
            values["cors_origins"] = tuple(o.strip() for o in origins.split(",") if o.strip())
        values.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**values)


def _read_key(path: str) -> str:
    try:
        key = Path(path).read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError) as error:
        raise ValueError(f"--api-key-file: cannot read {path!r} ({error})") from None
    if not key:
        raise ValueError(f"--api-key-file: {path!r} is empty")
    return key
