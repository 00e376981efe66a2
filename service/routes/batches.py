"""Batches: a sweep config as JSON becomes one job per scenario × variant × optimiser × seed."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request

from viapoint.experiments.config import SweepConfig
from viapoint.experiments.report import comparison_rows
from viapoint.service.deps import ReadAccess, RunnerDep, SettingsDep, StoreDep, WriteAccess, unprocessable
from viapoint.service.routes.jobs import check_request
from viapoint.service.store import STATES

router = APIRouter(prefix="/batches", tags=["batches"])


@router.post("", status_code=202, dependencies=[WriteAccess])
def submit_batch(config: SweepConfig, store: StoreDep, runner: RunnerDep, settings: SettingsDep) -> dict:
    jobs = config.jobs()
    if len(jobs) > settings.max_batch_jobs:
        raise unprocessable("", f"the batch expands into {len(jobs)} jobs; at most {settings.max_batch_jobs}")
    for job in jobs:
        check_request(job.request)
    batch_id = store.add_batch(config.model_dump(), [job.request.model_dump() for job in jobs])
    runner.notify()
    return {"id": batch_id, "jobs": len(jobs), "status": "queued"}


@router.get("/{batch_id}", dependencies=[ReadAccess])
def get_batch(batch_id: str, store: StoreDep, request: Request) -> dict:
    batch = store.batch(batch_id)
    if batch is None:
        raise HTTPException(404, f"no batch {batch_id}")
    counts = {state: 0 for state in STATES}
    rows, results = [], []
    for job in batch["jobs"]:
        counts[job["status"]] += 1
        result = job.get("result")
        if result is not None and job["status"] == "succeeded":
            results.append(result)
        rows.append({
            "id": job["id"], "status": job["status"], "scenario": job["scenario"], "optimizer": job["optimizer"],
            "variant": result["variant"] if result else None, "seed": result["seed"] if result else None,
            "objective": result["objective"] if result else None, "error": job["error"],
            "attempts": job["attempts"],
        })
    done = counts["succeeded"] + counts["failed"] + counts["cancelled"]
    return {
        "id": batch_id, "config": batch["config"], "counts": counts,
        "status": "finished" if done == len(rows) else "running",
        "jobs": rows, "comparison": comparison_rows(results) if results else [],
    }
