"""Jobs: submit, list, inspect, cancel, follow (server-sent events), fetch outputs."""

from __future__ import annotations

import asyncio
import csv
import io
import json
from typing import Annotated, Literal

from fastapi import APIRouter, Header, HTTPException, Query, Request, Response
from fastapi.responses import JSONResponse, StreamingResponse

from viapoint.env import ScenarioError, list_scenarios
from viapoint.env.scenario import URDFRobotModel
from viapoint.optimizers.solve import SolveRequest
from viapoint.service.deps import ReadAccess, RunnerDep, StoreDep, WriteAccess, unprocessable
from viapoint.service.store import TERMINAL

router = APIRouter(prefix="/jobs", tags=["jobs"])

Status = Literal["queued", "running", "succeeded", "failed", "cancelled"]


def check_request(request: SolveRequest, field: str = "") -> None:
    """What the schema cannot see: the scenario and variant exist, no server files are read."""
    prefix = f"{field}." if field else ""
    if isinstance(request.scenario, str) and request.scenario not in list_scenarios():
        raise unprocessable(f"{prefix}scenario", f"unknown scenario {request.scenario!r}; choose from "
                            f"{list_scenarios()} or give an inline definition")
    try:
        scenario = request.load_scenario()
    except ScenarioError as error:
        raise unprocessable(f"{prefix}scenario", str(error)) from None
    if isinstance(scenario.robot, URDFRobotModel):
        raise unprocessable(f"{prefix}scenario.robot", "URDF files are not read over HTTP; use a catalogue robot")
    if request.variant is not None and request.variant not in scenario.variants:
        raise unprocessable(f"{prefix}variant", f"{request.variant!r} is not a variant of {scenario.name!r}; "
                            f"choose from {sorted(scenario.variants)}")


def _found(job: dict | None, job_id: str) -> dict:
    if job is None:
        raise HTTPException(404, f"no job {job_id}")
    return job


def _public(job: dict) -> dict:
    job = dict(job)
    job.pop("cancel_requested", None)
    job.pop("updated", None)
    return job


@router.post("", status_code=202, dependencies=[WriteAccess])
def submit(body: SolveRequest, store: StoreDep, runner: RunnerDep,
           idempotency_key: Annotated[str | None, Header(max_length=200)] = None) -> Response:
    """Queue one optimisation job. A repeated ``Idempotency-Key`` returns the first job (200)."""
    check_request(body)
    job, created = store.add_job(body.model_dump(), idempotency_key=idempotency_key)
    runner.notify()
    return JSONResponse({"id": job["id"], "status": job["status"]}, status_code=202 if created else 200)


@router.get("", dependencies=[ReadAccess])
def list_jobs(store: StoreDep, status: Status | None = None, scenario: str | None = None,
              optimizer: str | None = None, batch: str | None = None,
              limit: Annotated[int, Query(ge=1, le=200)] = 50, offset: Annotated[int, Query(ge=0)] = 0) -> dict:
    items, total = store.jobs(status=status, scenario=scenario, optimizer=optimizer, batch_id=batch,
                              limit=limit, offset=offset)
    return {"items": [_public(j) for j in items], "total": total, "limit": limit, "offset": offset}


@router.get("/{job_id}", dependencies=[ReadAccess])
def get_job(job_id: str, store: StoreDep) -> dict:
    return _public(_found(store.job(job_id, with_request=True, with_result=True), job_id))


@router.post("/{job_id}/cancel", status_code=202, dependencies=[WriteAccess])
def cancel(job_id: str, store: StoreDep) -> dict:
    job = _found(store.job(job_id), job_id)
    if job["status"] in TERMINAL:
        return {"id": job_id, "status": job["status"]}
    job = store.request_cancel(job_id)
    return {"id": job_id, "status": job["status"], "cancel_requested": True}


@router.get("/{job_id}/events", dependencies=[ReadAccess])
async def events(job_id: str, request: Request, store: StoreDep) -> StreamingResponse:
    """Server-sent events: ``state`` on every state change, ``progress`` while running."""
    _found(store.job(job_id), job_id)

    async def stream():
        last_status, last_progress, idle = None, None, 0.0
        while True:
            job = store.job(job_id)
            if job["status"] != last_status:
                last_status = job["status"]
                yield f"event: state\ndata: {json.dumps({'status': last_status, 'error': job['error']})}\n\n"
            if job["progress"] != last_progress and job["status"] == "running":
                last_progress = job["progress"]
                yield f"event: progress\ndata: {json.dumps(last_progress)}\n\n"
            if last_status in TERMINAL or await request.is_disconnected():
                return
            await asyncio.sleep(0.2)
            idle += 0.2
            if idle >= 10:
                idle = 0.0
                yield ": keep-alive\n\n"

    return StreamingResponse(stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"})


def _result(store: StoreDep, job_id: str) -> dict:
    job = _found(store.job(job_id, with_request=True, with_result=True), job_id)
    if job.get("result") is None:
        raise HTTPException(409, f"job {job_id} has no result yet (status {job['status']})")
    return job


@router.get("/{job_id}/trajectory.csv", dependencies=[ReadAccess], response_class=Response,
            responses={200: {"content": {"text/csv": {}}}})
def trajectory_csv(job_id: str, store: StoreDep) -> Response:
    samples = _result(store, job_id)["result"]["samples"]
    n = len(samples["q"][0])
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(["t"] + [f"{kind}{i + 1}" for kind in ("q", "qd", "qdd", "u") for i in range(n)])
    for row in zip(samples["t"], samples["q"], samples["qd"], samples["qdd"], samples["torque"], strict=True):
        writer.writerow([row[0], *row[1], *row[2], *row[3], *row[4]])
    return Response(buffer.getvalue(), media_type="text/csv")


@router.get("/{job_id}/figure.png", dependencies=[ReadAccess], response_class=Response,
            responses={200: {"content": {"image/png": {}}}})
def figure_png(job_id: str, store: StoreDep) -> Response:
    import numpy as np

    from viapoint.env.figures import trajectory_figure

    job = _result(store, job_id)
    request = SolveRequest.model_validate(job["request"])
    with request.problem() as problem:
        figure = trajectory_figure(problem, np.asarray(job["result"]["design_vector"]),
                                   f"{job['result']['scenario']} {job['result']['variant'] or ''}")
        buffer = io.BytesIO()
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        FigureCanvasAgg(figure)
        figure.savefig(buffer, format="png", dpi=100)
    return Response(buffer.getvalue(), media_type="image/png")


__all__ = ["check_request", "router"]
