"""Batches: a sweep config as JSON becomes one job per scenario × variant × optimiser × seed."""

from __future__ import annotations

import csv
import io
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Request, Response
from starlette.concurrency import run_in_threadpool

from viapoint.experiments.comparison import comparison_rows, excess_over_best, ranking_rows
from viapoint.experiments.config import ConfigError, parse_config
from viapoint.service.deps import ERRORS, ReadAccess, RunnerDep, SettingsDep, StoreDep, WriteAccess, unprocessable
from viapoint.service.routes.jobs import check_request, non_finite
from viapoint.service.runner import JobRunner
from viapoint.service.schemas import BatchAccepted, BatchDeleted, BatchDetail, BatchPage
from viapoint.service.settings import Settings
from viapoint.service.store import STATES, JobStore

__all__ = ["router"]

router = APIRouter(prefix="/batches", tags=["batches"], responses=ERRORS)


#: A batch the schema shows as its example (and schemathesis' examples phase submits: a real batch
#: whose id its stateful phase can follow, where generated configs mostly break cross-field rules).
EXAMPLE = {"name": "example", "scenarios": ["paper-two-link"], "variants": [{"name": "test1"}],
           "optimizers": [{"name": "random"}], "seeds": 1, "budget": 20}


@router.post("", status_code=202, dependencies=[WriteAccess], openapi_extra={"requestBody": {
    "required": True, "content": {"application/json": {"schema": {"$ref": "#/components/schemas/SweepConfig"},
                                                       "example": EXAMPLE}}}})
async def submit_batch(request: Request, store: StoreDep, runner: RunnerDep, settings: SettingsDep) -> BatchAccepted:
    """A sweep config as JSON: every scenario × variant × optimiser × seed becomes one job.

    Sizes are checked by counting before anything is expanded, and the work runs off the
    event loop: a hostile batch is refused without holding up other requests.
    """
    try:
        data = await request.json()
    except ValueError:
        raise unprocessable("", "the body is not valid JSON") from None
    return await run_in_threadpool(_accept, data, store, runner, settings)


def _accept(data: Any, store: JobStore, runner: JobRunner, settings: Settings) -> BatchAccepted:
    if isinstance(data, dict):
        for i, variant in enumerate(data.get("variants") or []):
            weights = variant.get("weights") if isinstance(variant, dict) else None
            for name, value in (weights or {}).items() if isinstance(weights, dict) else ():
                if isinstance(value, list) and len(value) > settings.max_weight_values:
                    raise unprocessable(f"variants.{i}.weights.{name}",
                                        f"{len(value)} values; at most {settings.max_weight_values}")
    try:
        config = parse_config(data, "body", shipped_only=True)
    except ConfigError as error:
        raise unprocessable("", str(error).splitlines()[0].removeprefix("body: ")) from None
    where = non_finite(config.model_dump())
    if where is not None:
        raise unprocessable(where, "must be a finite number")
    count = config.job_count()
    if count > settings.max_batch_jobs:
        raise unprocessable("", f"the batch expands into {count} jobs; at most {settings.max_batch_jobs}")
    jobs = config.jobs()
    for job in jobs:
        check_request(job.request)
    batch_id = store.add_batch(config.model_dump(), [job.request.model_dump() for job in jobs])
    runner.notify()
    return BatchAccepted(id=batch_id, jobs=len(jobs), status="queued")


@router.get("", dependencies=[ReadAccess])
def list_batches(store: StoreDep, limit: Annotated[int, Query(ge=1, le=200)] = 50,
                 offset: Annotated[int, Query(ge=0, le=2**31)] = 0) -> BatchPage:
    """Batches, newest first, with their jobs counted by state."""
    items, total = store.batches(limit, offset)
    return BatchPage(items=items, total=total, limit=limit, offset=offset)


#: Points of a convergence history kept in a batch's rows (the first, the last, and evenly between).
HISTORY_POINTS = 60


def _thinned(history: list) -> list:
    if len(history) <= HISTORY_POINTS:
        return history
    picks = sorted({round(i * (len(history) - 1) / (HISTORY_POINTS - 1)) for i in range(HISTORY_POINTS)})
    return [history[i] for i in picks]


@router.delete("/{batch_id}", dependencies=[WriteAccess])
def delete_batch(batch_id: str, store: StoreDep) -> BatchDeleted:
    """Remove a batch and its jobs (running ones are cancelled first and go when they stop)."""
    outcome = store.delete_batch(batch_id)
    if outcome is None:
        raise HTTPException(404, f"no batch {batch_id}")
    return BatchDeleted(id=batch_id, **outcome)


def _rows(batch_id: str, store: JobStore) -> tuple[dict, dict[str, int], list[dict], list[dict]]:
    """(the batch, its counts by state, a row per job, the succeeded jobs' results)."""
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
            "variant": job["variant"], "seed": job["seed"],  # the request's: known while the job waits
            "objective": result["objective"] if result else None, "error": job["error"],
            "attempts": job["attempts"],
            "feasible": result.get("feasible") if result else None,
            "evaluations": result.get("evaluations") if result else None,
            "wall_time_s": result.get("wall_time_s") if result else None,
            "duration_s": (result.get("metrics") or {}).get("duration_s") if result else None,
            "power_sq_integral": (result.get("metrics") or {}).get("power_sq_integral") if result else None,
            "history": _thinned(result.get("history") or []) if result else None,
        })
    return batch, counts, rows, results


@router.get("/{batch_id}", dependencies=[ReadAccess])
def get_batch(batch_id: str, store: StoreDep, request: Request) -> BatchDetail:
    batch, counts, rows, results = _rows(batch_id, store)
    done = counts["succeeded"] + counts["failed"] + counts["cancelled"]
    return BatchDetail(id=batch_id, config=batch["config"], counts=counts,
                       status="finished" if done == len(rows) else "running",
                       jobs=rows, comparison=comparison_rows(results) if results else [],
                       ranking=ranking_rows(results) if results else [])


#: The CSV's columns: a job's row without its history, and its excess over its problem's best.
CSV_COLUMNS = ("id", "scenario", "variant", "optimizer", "seed", "status", "feasible", "objective",
               "excess_over_problem_best", "evaluations", "wall_time_s", "duration_s", "power_sq_integral",
               "attempts", "error")


@router.get("/{batch_id}/jobs.csv", dependencies=[ReadAccess], response_class=Response,
            responses={200: {"content": {"text/csv": {}}}})
def batch_csv(batch_id: str, store: StoreDep) -> Response:
    """A row per job of the batch (``CSV_COLUMNS``), in the batch's order."""
    _, _, rows, _ = _rows(batch_id, store)
    excess = excess_over_best([row for row in rows if row["status"] == "succeeded"])
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(CSV_COLUMNS)
    for row in rows:
        full = row | {"excess_over_problem_best": excess.get(id(row))}
        writer.writerow([_cell(full[column]) for column in CSV_COLUMNS])
    return Response(buffer.getvalue(), media_type="text/csv",
                    headers={"Content-Disposition": f'attachment; filename="batch-{batch_id[:8]}.csv"'})


def _cell(value: Any) -> Any:
    """A CSV cell; text a spreadsheet would read as a formula is quoted as text (OWASP's rule)."""
    if isinstance(value, str) and value[:1] in ("=", "+", "-", "@", "\t", "\r"):
        return "'" + value
    return "" if value is None else value
