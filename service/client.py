"""`viapoint sweep --service URL` (a sweep as a batch) and `viapoint benchmark --service URL` (its jobs)."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import httpx

from viapoint.experiments.config import Job, SweepConfig
from viapoint.experiments.runner import load_results, result_path, write_json

__all__ = ["run_remote_jobs", "run_remote_sweep"]


def _client(url: str, api_key: str | None) -> httpx.Client:
    key = api_key or os.environ.get("VIAPOINT_API_KEY")
    return httpx.Client(base_url=url.rstrip("/"), headers={"X-API-Key": key} if key else {}, timeout=60.0)


def _status(line: str | None) -> None:
    """One progress line, rewritten in place on a terminal; None ends it."""
    tty = sys.stderr.isatty()
    if line is None:
        sys.stderr.write("\n" if tty else "")
    else:
        sys.stderr.write(("\r" + line.ljust(90)) if tty else line + "\n")


def run_remote_sweep(url: str, config: SweepConfig, out_dir: str | Path, api_key: str | None = None,
                     poll_s: float = 1.0) -> tuple[list[dict], list[tuple[Job, str]]]:
    """Submit ``config`` as a batch, follow it, and write each result as the local runner does."""
    out_dir = Path(out_dir)
    jobs = config.jobs()
    with _client(url, api_key) as client:
        response = client.post("/batches", json=config.model_dump(mode="json"))
        if response.status_code >= 400:
            raise ValueError(f"--service: the service refused the batch ({response.status_code}): {response.text}")
        batch_id = response.json()["id"]
        while True:
            batch = client.get(f"/batches/{batch_id}").raise_for_status().json()
            counts = batch["counts"]
            line = (f"batch {batch_id[:8]}: " + ", ".join(f"{k} {v}" for k, v in counts.items() if v)
                    + f" of {len(batch['jobs'])}")
            _status(line)
            if batch["status"] == "finished":
                break
            time.sleep(poll_s)
        _status(None)
        failures = []
        for job, row in zip(jobs, batch["jobs"], strict=True):
            if row["status"] == "succeeded":
                document = client.get(f"/jobs/{row['id']}").raise_for_status().json()
                write_json(result_path(out_dir, job), document["result"])
            else:
                failures.append((job, f"{row['status']}: {row['error']}"))
    return load_results(out_dir, jobs), failures


def run_remote_jobs(url: str, jobs: list[Job], out_dir: str | Path, api_key: str | None = None,
                    poll_s: float = 1.0) -> tuple[list[dict], list[tuple[Job, str]]]:
    """Submit each job not yet in ``out_dir`` (``Idempotency-Key`` = its key, so a rerun finds the
    jobs it queued before), follow them, and write each result as the local runner does."""
    out_dir = Path(out_dir)
    failures: list[tuple[Job, str]] = []
    with _client(url, api_key) as client:
        pending = {}
        for job in jobs:
            if result_path(out_dir, job).is_file():
                continue
            response = client.post("/jobs", json=job.request.model_dump(mode="json"),
                                   headers={"Idempotency-Key": job.key})
            if response.status_code >= 400:
                failures.append((job, f"refused ({response.status_code}): {response.text}"))
                continue
            pending[response.json()["id"]] = job
        total = len(pending)
        while pending:
            for job_id, job in list(pending.items()):
                document = client.get(f"/jobs/{job_id}").raise_for_status().json()
                if document["status"] == "succeeded":
                    write_json(result_path(out_dir, job), document["result"])
                elif document["status"] in ("failed", "cancelled"):
                    failures.append((job, f"{document['status']}: {document.get('error')}"))
                else:
                    continue
                del pending[job_id]
            _status(f"service: {total - len(pending)} of {total} jobs finished")
            if pending:
                time.sleep(poll_s)
        _status(None)
    return load_results(out_dir, jobs), failures
