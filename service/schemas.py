"""What every route answers, as pydantic models: the OpenAPI document shows them and FastAPI
checks each answer against its model.

Models of stored rows allow extra keys, so that a field added to the store reaches the
client before its model names it; every field named here is always present.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

__all__ = [
    "BatchAccepted",
    "BatchDeleted",
    "BatchDetail",
    "BatchJob",
    "BatchPage",
    "BatchSummary",
    "Health",
    "JobAccepted",
    "JobCancel",
    "JobDeleted",
    "JobDetail",
    "JobPage",
    "JobSummary",
    "OptimizerInfo",
    "ReplaySummary",
    "RobotInfo",
    "ScenarioInfo",
    "SimulationSummary",
]

JobStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]


class _Row(BaseModel):
    model_config = ConfigDict(extra="allow")


class JobAccepted(BaseModel):
    """A job queued (202), or the job an ``Idempotency-Key`` already named (200)."""

    id: str
    status: JobStatus


class _JobState(_Row):
    id: str
    idempotency_key: str | None
    batch_id: str | None
    status: JobStatus
    scenario: str
    optimizer: str
    progress: dict[str, Any] | None = Field(description="the last progress report of the running attempt")
    error: str | None
    attempts: int
    worker_deaths: int
    completions: int
    worker: dict[str, Any] | None = Field(description="where the attempt runs (host, pid, began)")
    created: float
    started: float | None
    finished: float | None


class JobSummary(_JobState):
    """A row of the job listing: its state, what the request names and what the result scored."""

    variant: str | None
    seed: int | None
    objective: float | None
    feasible: bool | None
    wall_time_s: float | None
    evaluations: int | None = Field(description="the result's evaluations (a running job's: its progress)")


class JobPage(BaseModel):
    items: list[JobSummary]
    total: int
    limit: int
    offset: int


class JobDetail(_JobState):
    """One job whole: its state, its request and, once it has one, its result (docs/results.md)."""

    executions: int = Field(description="runs of the job to their end that its workers reported, taken or "
                                        "not (completions counts the successful ones the service took)")
    request: dict[str, Any]
    result: dict[str, Any] | None


class JobCancel(BaseModel):
    id: str
    status: JobStatus
    cancel_requested: bool | None = Field(None, description="true when the job was still queued or running")


class JobDeleted(BaseModel):
    id: str
    status: Literal["deleted", "deleting"] = Field(description="deleting: it runs, and goes when it stops")


class BatchAccepted(BaseModel):
    id: str
    jobs: int
    status: Literal["queued"]


class BatchSummary(_Row):
    id: str
    name: str | None
    created: float
    counts: dict[str, int]


class BatchPage(BaseModel):
    items: list[BatchSummary]
    total: int
    limit: int
    offset: int


class BatchJob(_Row):
    """One job of a batch, with what a comparison reads of its result."""

    id: str
    status: JobStatus
    scenario: str
    optimizer: str
    variant: str | None
    seed: int | None
    objective: float | None
    error: str | None
    attempts: int
    feasible: bool | None
    evaluations: int | None
    wall_time_s: float | None
    duration_s: float | None
    power_sq_integral: float | None
    history: list[Any] | None


class BatchDetail(BaseModel):
    id: str
    config: dict[str, Any]
    counts: dict[str, int]
    status: Literal["running", "finished"]
    jobs: list[BatchJob]
    comparison: list[dict[str, Any]] = Field(description="a row per (scenario, variant, optimiser)")
    ranking: list[dict[str, Any]] = Field(description="a row per optimiser over every problem, scale-free")


class BatchDeleted(BaseModel):
    id: str
    deleted: int
    deleting: int


class ScenarioInfo(BaseModel):
    name: str
    description: str
    robot: str
    obstacles: int
    variants: dict[str, dict[str, Any]]


class RobotInfo(BaseModel):
    name: str
    kind: str
    description: str


class OptimizerInfo(BaseModel):
    name: str
    description: str
    default_budget: int
    stochastic: bool
    default: bool = Field(False, description="what runs where a job names no optimiser")
    options: dict[str, Any] = Field(description="the options' JSON schema")


class Health(BaseModel):
    status: Literal["ok"]
    version: str
    jobs: dict[str, int]
    slots: int
    api_key_required: bool


class ReplaySummary(_Row):
    """One replay: tracking errors per joint, peak torques against the limits, saturation, contact."""

    rms_error_rad: list[float]
    max_error_rad: list[float]
    final_error_rad: list[float]
    ee_error_m: float
    peak_torque_Nm: list[float]
    torque_over_limit: list[float] | None
    saturated: bool
    saturated_share: float
    first_contact_s: float | None


class SimulationSummary(BaseModel):
    """The result replayed in PyBullet: the JSON of ``viapoint simulate --out``."""

    rate_hz: float
    pd_frequency_hz: float
    torque_limits_Nm: list[float] | None
    feed_forward_and_pd: ReplaySummary
    open_loop: ReplaySummary
