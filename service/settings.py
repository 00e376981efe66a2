"""Service settings in one place: defaults, environment variables, command-line flags."""

from __future__ import annotations

import os
from dataclasses import dataclass, field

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
        dask_address: Scheduler of a Dask cluster to run jobs on instead.
        api_key: If set, mutating requests need it in the ``X-API-Key`` header.
        protect_reads: If set with ``api_key``, reads need it too.
        job_time_limit_s: Wall-clock limit per job.
        max_worker_deaths: A job whose worker dies this often fails.
        max_body_bytes: Largest request body accepted.
        max_batch_jobs: Most jobs one batch may expand into.
    """

    host: str = "127.0.0.1"
    port: int = 8000
    db_path: str = "viapoint-jobs.db"
    workers: int = field(default_factory=lambda: os.cpu_count() or 1)
    dask_address: str | None = None
    api_key: str | None = None
    protect_reads: bool = False
    job_time_limit_s: float = 600.0
    max_worker_deaths: int = 3
    max_body_bytes: int = 1_000_000
    max_batch_jobs: int = 500

    @classmethod
    def from_env(cls, **overrides) -> Settings:
        """Defaults, then ``VIAPOINT_*`` environment variables, then ``overrides`` (not None)."""
        values = {
            "db_path": _env("DB", cls.db_path),
            "api_key": _env("API_KEY"),
            "dask_address": _env("DASK"),
            "protect_reads": (_env("PROTECT_READS", "0") or "0").lower() in ("1", "true", "yes"),
            "job_time_limit_s": float(_env("JOB_TIME_LIMIT", str(cls.job_time_limit_s))),
        }
        values.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**values)
