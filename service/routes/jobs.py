"""Jobs: submit, list, inspect, cancel, follow (server-sent events), fetch outputs."""

from __future__ import annotations

import asyncio
import csv
import functools
import hashlib
import io
import json
import math
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Header, HTTPException, Query, Request, Response
from fastapi.responses import JSONResponse, StreamingResponse
from starlette.concurrency import run_in_threadpool

from viapoint.env import ScenarioError, list_scenarios, load_scenario
from viapoint.env.problem.problem import cost_grid_samples
from viapoint.env.problem.scenario import URDFRobotModel
from viapoint.optimizers import SolveRequest
from viapoint.service.deps import (
    ERRORS,
    ReadAccess,
    StoreDep,
    SubmitterDep,
    WriteAccess,
    unprocessable,
)
from viapoint.service.schemas import JobAccepted, JobCancel, JobDeleted, JobDetail, JobPage, SimulationSummary
from viapoint.service.store import TERMINAL, IdempotencyConflict

router = APIRouter(prefix="/jobs", tags=["jobs"], responses=ERRORS)

Status = Literal["queued", "running", "succeeded", "failed", "cancelled"]


@functools.lru_cache(maxsize=1)
def _shipped_names() -> tuple[str, ...]:
    return tuple(list_scenarios())


@functools.lru_cache(maxsize=64)
def _shipped(name: str):
    return load_scenario(name)


def non_finite(value: Any, path: str = "") -> str | None:
    """The path (``a.b.0``) of the first number in ``value`` that is not finite, or None."""
    if isinstance(value, float):
        return None if math.isfinite(value) else path
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list | tuple) else ()
    for key, item in items:
        found = non_finite(item, f"{path}.{key}" if path else str(key))
        if found is not None:
            return found
    return None


def check_request(request: SolveRequest, field: str = "") -> None:
    """What the schema cannot see, before a job is queued: the scenario and variant exist, no
    server files are read, an inline scenario can be planned (start, goal, limits), and an
    optimiser asks for no more processes than the machine has cores."""
    prefix = f"{field}." if field else ""
    where = non_finite(request.model_dump())
    if where is not None:  # JSON has no infinity: the store, SQLite's JSON and every client would choke
        raise unprocessable(prefix + where, "must be a finite number")
    if isinstance(request.scenario, str):
        if request.scenario not in _shipped_names():
            raise unprocessable(f"{prefix}scenario", f"unknown scenario {request.scenario!r}; choose from "
                                f"{list(_shipped_names())} or give an inline definition")
        scenario = _shipped(request.scenario)
    else:
        try:
            scenario = request.load_scenario()
        except ScenarioError as error:
            raise unprocessable(f"{prefix}scenario", str(error)) from None
        if isinstance(scenario.robot, URDFRobotModel):
            raise unprocessable(f"{prefix}scenario.robot", "URDF files are not read over HTTP; use a catalogue robot")
    if request.variant is not None and request.variant not in scenario.variants:
        raise unprocessable(f"{prefix}variant", f"{request.variant!r} is not a variant of {scenario.name!r}; "
                            f"choose from {sorted(scenario.variants)}")
    workers = request.optimizer.options.get("workers")
    if isinstance(workers, int) and workers > (os.cpu_count() or 1):
        raise unprocessable(f"{prefix}optimizer.options.workers",
                            f"at most {os.cpu_count() or 1} (the machine's cores), got {workers}")
    if not isinstance(request.scenario, str):
        _check_inline_grids(scenario, request, prefix)
        try:  # plan it now: a start outside the limits or an unreachable goal is the client's error
            request.problem().close()
        except (ScenarioError, ValueError) as error:
            raise unprocessable(f"{prefix}scenario", str(error).splitlines()[0]) from None


#: Largest grids an inline scenario may ask the API process to plan on (samples of the dense grid,
#: and of the collision grid times its obstacles): a shipped scenario's are 981 and about 800.
INLINE_DENSE_SAMPLES = 20_001
INLINE_COLLISION_WORK = 200_000
#: Inline scenarios planned at once (each can take seconds and hundreds of MB); more wait their turn.
INLINE_PLANNERS = 2
_planning: asyncio.Semaphore | None = None


def _check_inline_grids(scenario, request: SolveRequest, prefix: str) -> None:
    via_points = request.problem_via_points or max((v.via_points or 1 for v in scenario.variants.values()), default=1)
    # the cost grid's samples, the collision grid's base
    samples = request.samples or cost_grid_samples(scenario.samples, scenario.min_gap_fraction, via_points)
    dense = (max(request.samples or 0, scenario.samples) - 1) * scenario.dense_factor + 1
    if dense > INLINE_DENSE_SAMPLES:
        raise unprocessable(f"{prefix}scenario.dense_factor", f"the dense grid would have {dense} samples "
                            f"((samples - 1) x dense_factor + 1); an inline scenario may have {INLINE_DENSE_SAMPLES}")
    collision = ((samples - 1) * scenario.collision_oversampling + 1) * max(len(scenario.obstacles), 1)
    if collision > INLINE_COLLISION_WORK:
        raise unprocessable(f"{prefix}scenario.collision_oversampling",
                            f"the collision grid times the obstacles would be {collision}; an inline scenario "
                            f"may have {INLINE_COLLISION_WORK}")


async def plan_inline(request: SolveRequest) -> None:
    """``check_request`` for an inline scenario, off the event loop and at most ``INLINE_PLANNERS``
    at a time: planning is bounded in memory however many clients send one."""
    global _planning
    if _planning is None:
        _planning = asyncio.Semaphore(INLINE_PLANNERS)
    async with _planning:
        await run_in_threadpool(check_request, request)


def _found(job: dict | None, job_id: str) -> dict:
    if job is None or job.get("delete_requested"):  # a deleted job still running is gone already
        raise HTTPException(404, f"no job {job_id}")
    return job


def _public(job: dict) -> dict:
    job = dict(job)
    job.pop("cancel_requested", None)
    job.pop("delete_requested", None)
    job.pop("updated", None)
    return job


@router.post("", status_code=202, dependencies=[WriteAccess], response_model=JobAccepted,
             responses={200: {"description": "an Idempotency-Key seen with this body: its job",
                              "model": JobAccepted}})
async def submit(body: SolveRequest, submitter: SubmitterDep,
                 idempotency_key: Annotated[str | None, Header(max_length=200)] = None) -> Response:
    """Queue one optimisation job. An ``Idempotency-Key`` seen with the same body returns that
    job (200); with another body it is a 409."""
    if idempotency_key is not None and not idempotency_key.strip():
        raise HTTPException(422, [{"loc": ["header", "Idempotency-Key"], "msg": "must not be empty",
                                   "type": "value_error"}])
    if isinstance(body.scenario, str):
        check_request(body)  # dictionary look-ups only
    else:
        await plan_inline(body)
    try:
        job, created = await submitter.add(body.model_dump(), idempotency_key)
    except IdempotencyConflict:
        raise HTTPException(409, "Idempotency-Key already used with a different request") from None
    accepted = JobAccepted(id=job["id"], status=job["status"])
    return JSONResponse(accepted.model_dump(), status_code=202 if created else 200)


@router.get("", dependencies=[ReadAccess], response_model=JobPage)
def list_jobs(store: StoreDep, status: Status | None = None, scenario: str | None = None,
              optimizer: str | None = None, batch: str | None = None,
              limit: Annotated[int, Query(ge=1, le=200)] = 50,
              offset: Annotated[int, Query(ge=0, le=2**31)] = 0,
              order: Annotated[Literal["oldest", "newest"], Query(description="by submission")] = "oldest",
              ) -> Response:
    items, total = store.jobs(status=status, scenario=scenario, optimizer=optimizer, batch_id=batch,
                              limit=limit, offset=offset, newest_first=order == "newest")
    page = JobPage(items=[_public(j) for j in items], total=total, limit=limit, offset=offset)
    # validated once here and written by pydantic's own encoder: returned as a model, FastAPI would
    # validate the page again and encode it in Python (25 ms of a 200-job page's 35)
    return Response(page.model_dump_json(), media_type="application/json")


#: Most jobs one stream of ``GET /events`` may follow.
MAX_FOLLOWED = 200


#: ``GET /events``: outside ``/jobs``, where ``/jobs/events`` would also name a job.
streams = APIRouter(tags=["jobs"], responses=ERRORS)
_IDS = rf"^[0-9a-f]{{1,64}}(,[0-9a-f]{{1,64}}){{0,{MAX_FOLLOWED - 1}}}$"


SSE = {200: {"content": {"text/event-stream": {}}, "description": "server-sent events"}}


@streams.get("/events", dependencies=[ReadAccess], response_class=StreamingResponse, responses=SSE)
async def many_events(request: Request, jobs: Annotated[str, Query(pattern=_IDS, max_length=MAX_FOLLOWED * 65)],
                      ) -> StreamingResponse:
    """Server-sent ``job`` events for several jobs at once (``jobs``: ids separated by commas, at most
    200): ``{id, status, error, progress}`` whenever one of them changes (status ``gone`` for
    a job that does not exist or was deleted); the stream ends when every one of them has
    ended. A page following a table of jobs needs one connection, not one per row."""
    wanted = list(dict.fromkeys(jobs.split(",")))
    broadcaster = request.app.state.broadcaster

    async def stream():
        queue: asyncio.Queue = asyncio.Queue()
        ended: set[str] = set()
        for job_id in wanted:
            broadcaster.subscribe(job_id, queue)
        try:
            while True:
                try:
                    job_id, (status, error, progress) = await asyncio.wait_for(queue.get(), timeout=KEEP_ALIVE_S)
                except TimeoutError:
                    if await request.is_disconnected():
                        return
                    yield ": keep-alive\n\n"
                    continue
                data = {"id": job_id, "status": status, "error": error, "progress": progress}
                yield f"event: job\ndata: {json.dumps(data)}\n\n"
                if status in TERMINAL or status == "gone":
                    ended.add(job_id)
                    if len(ended) == len(wanted):
                        return
        finally:
            for job_id in wanted:
                broadcaster.unsubscribe(job_id, queue)

    return StreamingResponse(stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"})


@router.get("/{job_id}", dependencies=[ReadAccess])
def get_job(job_id: str, store: StoreDep) -> JobDetail:
    return JobDetail.model_validate(_public(_found(store.job(job_id, with_request=True, with_result=True), job_id)))


@router.post("/{job_id}/cancel", status_code=202, dependencies=[WriteAccess])
def cancel(job_id: str, store: StoreDep) -> JobCancel:
    job = _found(store.job(job_id), job_id)
    if job["status"] in TERMINAL:
        return JobCancel(id=job_id, status=job["status"])
    job = store.request_cancel(job_id)
    return JobCancel(id=job_id, status=job["status"], cancel_requested=True)


@router.delete("/{job_id}", dependencies=[WriteAccess])
def delete(job_id: str, store: StoreDep) -> JobDeleted:
    """Remove a job; a running one is cancelled first and removed when its worker lets go."""
    outcome = store.delete_job(job_id)
    if outcome is None:
        raise HTTPException(404, f"no job {job_id}")
    return JobDeleted(id=job_id, status=outcome)


@router.get("/{job_id}/events", dependencies=[ReadAccess], response_class=StreamingResponse, responses=SSE)
async def events(job_id: str, request: Request) -> StreamingResponse:
    """Server-sent events: ``state`` on every state change, ``progress`` while running.

    Every stream listens to the one broadcaster of the process: open streams cost no
    store queries of their own.
    """
    store, broadcaster = request.app.state.store, request.app.state.broadcaster
    if not await run_in_threadpool(store.snapshots, [job_id]):
        raise HTTPException(404, f"no job {job_id}")

    async def stream():
        queue = broadcaster.subscribe(job_id)
        last_status, last_progress = None, None
        try:
            while True:
                try:
                    status, error, progress = await asyncio.wait_for(queue.get(), timeout=KEEP_ALIVE_S)
                except TimeoutError:
                    if await request.is_disconnected():
                        return
                    yield ": keep-alive\n\n"
                    continue
                if status == "gone":
                    return
                if status != last_status:
                    last_status = status
                    yield f"event: state\ndata: {json.dumps({'status': status, 'error': error})}\n\n"
                if progress != last_progress and status == "running":
                    last_progress = progress
                    yield f"event: progress\ndata: {json.dumps(progress)}\n\n"
                if status in TERMINAL:
                    return
        finally:
            broadcaster.unsubscribe(job_id, queue)

    return StreamingResponse(stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"})


#: Seconds of silence before a stream sends a comment (and notices a client that left).
KEEP_ALIVE_S = 10.0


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
async def figure_png(job_id: str, store: StoreDep) -> Response:
    """Rendered once per result on its own thread (at most one at a time), then served from memory."""
    return Response(await _rendered(_result(store, job_id), "png"), media_type="image/png")


@router.get("/{job_id}/animation.gif", dependencies=[ReadAccess], response_class=Response,
            responses={200: {"content": {"image/gif": {}}}})
async def animation_gif(job_id: str, store: StoreDep) -> Response:
    """The motion as an animated GIF (48 frames in real time), rendered like the figure."""
    return Response(await _rendered(_result(store, job_id), "gif"), media_type="image/gif")


#: The 3-D view's page may run its own scripts but, even opened on its own, never as this origin.
VIEW_POLICY = ("sandbox allow-scripts; default-src 'none'; script-src 'unsafe-inline' 'unsafe-eval'; "
               "style-src 'unsafe-inline'; img-src data: blob:; connect-src data: blob:")


@router.get("/{job_id}/view.html", dependencies=[ReadAccess], response_class=Response,
            responses={200: {"content": {"text/html": {}}}})
async def view_html(job_id: str, store: StoreDep) -> Response:
    """The plan in 3-D in one page (meshcat's viewer, no CDN): the robot's collision shapes, the
    obstacles, the goal frame, the tool path and the motion with a time slider; built like the figure."""
    return Response(await _rendered(_result(store, job_id), "view"), media_type="text/html",
                    headers={"Content-Security-Policy": VIEW_POLICY})


@router.get("/{job_id}/robot.urdf", dependencies=[ReadAccess], response_class=Response,
            responses={200: {"content": {"application/xml": {}}}})
def robot_urdf(job_id: str, store: StoreDep) -> Response:
    """The URDF the result was planned with (for a DH robot the file generated from its table; for
    the Panda pybullet_data's with the published inertials written over), rebuilt from the request
    and served only when its SHA-256 is the one the result's provenance records (409 when the
    model has changed since; meshes are named relative to the robot's folder in pybullet_data)."""
    job = _result(store, job_id)
    recorded = ((job["result"].get("provenance") or {}).get("robot") or {}).get("urdf_sha256")
    if recorded is None:
        raise HTTPException(409, f"job {job_id}'s result records no robot model (computed before provenance)")
    scenario = SolveRequest.model_validate(job["request"]).load_scenario()
    text = scenario.robot_spec().urdf()[0].encode()
    if hashlib.sha256(text).hexdigest() != recorded:
        raise HTTPException(409, f"the robot model has changed since job {job_id} was computed "
                                 f"(its URDF's SHA-256 was {recorded[:16]}…): solve it again")
    name = f"{scenario.robot_spec().name}-{recorded[:16]}.urdf"
    return Response(text, media_type="application/xml",
                    headers={"Content-Disposition": f'attachment; filename="{name}"'})


#: The most numbers one HTTP export holds (instants × (1 + 4 joints)): about 40 MB of CSV.
EXPORT_NUMBERS = 2_000_000


@router.get("/{job_id}/export", dependencies=[ReadAccess], response_class=Response,
            responses={200: {"content": {"text/csv": {}, "application/json": {}}}})
async def export_job(job_id: str, store: StoreDep,
                     rate: Annotated[float, Query(ge=1.0, le=20000.0, description="samples per second")] = 1000.0,
                     kind: Annotated[Literal["csv", "json"],
                                     Query(alias="format", description="csv or a ROS JointTrajectory")] = "csv",
                     timing: Annotated[Literal["planned", "retimed"], Query()] = "planned") -> Response:
    """The result's trajectory at a controller rate, as ``viapoint export``: t, q, qd, qdd and tau
    per joint (CSV), or a ROS 2 ``trajectory_msgs/JointTrajectory`` (JSON); computed on the
    figures' thread, one at a time."""
    job = _result(store, job_id)
    metrics, dof = job["result"]["metrics"], len(job["result"]["samples"]["q"][0])
    duration = max(metrics["duration_s"], metrics.get("time_optimal_duration_s") or 0.0)
    if (duration * rate + 2) * (1 + 4 * dof) > EXPORT_NUMBERS:
        raise HTTPException(422, f"rate: {duration:.3g} s at {rate:g} Hz is more than {EXPORT_NUMBERS:,} numbers "
                                 f"for {dof} joints; ask a lower rate")
    if timing == "retimed" and metrics.get("time_optimal_duration_s") is None:
        raise HTTPException(422, "timing: this result's problem has no limits to retime under")
    try:
        body = await asyncio.get_running_loop().run_in_executor(_RENDERER, _export, job, rate, kind, timing)
    except ValueError as error:  # a jerk-bounded retiming longer than T_toppra, over the size
        raise HTTPException(422, f"{str(error).replace('rate_hz:', 'rate:')}; ask a lower rate") from None
    name = f"trajectory-{job_id}-{timing}-{rate:g}hz.{kind}"
    return Response(body, media_type="text/csv" if kind == "csv" else "application/json",
                    headers={"Content-Disposition": f'attachment; filename="{name}"'})


def _export(job: dict, rate: float, kind: str, timing: str) -> bytes:
    import numpy as np

    from viapoint.env.motion.export import export_trajectory

    with SolveRequest.model_validate(job["request"]).problem() as problem:
        points = EXPORT_NUMBERS // (1 + 4 * problem.dof)
        exported = export_trajectory(problem, np.asarray(job["result"]["design_vector"]), rate, timing,
                                     max_points=points)
    return (exported.csv() if kind == "csv" else exported.json()).encode()


@router.post("/{job_id}/simulate", dependencies=[WriteAccess])
async def simulate_job(job_id: str, store: StoreDep) -> SimulationSummary:
    """The result replayed in PyBullet's forward dynamics at 1 kHz, with feed-forward plus PD and
    with feed-forward only (as ``viapoint simulate``); computed once per result, like the figure."""
    return SimulationSummary.model_validate(json.loads(await _rendered(_result(store, job_id), "simulation")))


_RENDERER = ThreadPoolExecutor(max_workers=1, thread_name_prefix="viapoint-figures")
_RENDERED: dict[tuple, bytes] = {}
#: Bytes of rendered figures and animations kept in memory (oldest dropped first).
RENDER_CACHE_BYTES = 32_000_000


async def _rendered(job: dict, kind: str) -> bytes:
    key = (kind, job["id"], job["finished"])
    if key not in _RENDERED:
        _RENDERED[key] = await asyncio.get_running_loop().run_in_executor(_RENDERER, _render, job, kind)
        while sum(map(len, _RENDERED.values())) > RENDER_CACHE_BYTES and len(_RENDERED) > 1:
            _RENDERED.pop(next(iter(_RENDERED)))
    return _RENDERED[key]


def _render(job: dict, kind: str) -> bytes:
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from viapoint.env.motion.animate import write_gif
    from viapoint.env.motion.figures import trajectory_figure

    request = SolveRequest.model_validate(job["request"])
    result = job["result"]
    x = np.asarray(result["design_vector"])
    with request.problem() as problem:
        if kind == "gif":
            return write_gif(problem, x)
        if kind == "view":
            from viapoint.env.motion.view3d import standalone_html

            return standalone_html(problem, x, f"viapoint job {job['id']}").encode()
        if kind == "simulation":
            from viapoint.env.motion.simulate import simulate

            return json.dumps(simulate(problem, x).summary()).encode()
        figure = trajectory_figure(problem, x, " ".join(filter(None, [result["scenario"], result["variant"]])))
        buffer = io.BytesIO()
        FigureCanvasAgg(figure)
        figure.savefig(buffer, format="png", dpi=100)
    return buffer.getvalue()


__all__ = ["check_request", "non_finite", "router"]
