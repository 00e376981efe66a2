"""One optimisation job, from request to the result JSON (docs/results.md).

The CLI, the sweep runner and the job service all run jobs through ``solve``.
"""

from __future__ import annotations

import contextlib
import os
import platform
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, WithJsonSchema, field_validator

from viapoint.env import CRITERIA, Evaluation, Problem, Scenario, list_scenarios, load_scenario, parse_scenario
from viapoint.optimizers.objective import Progress
from viapoint.optimizers.registry import minimize, optimizer_spec, validate_options

__all__ = ["OptimizerChoice", "SolveRequest", "machine_info", "result_document", "software_versions", "solve"]


class OptimizerChoice(BaseModel):
    """An optimiser by name with its options."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    name: str = "bfgs"
    options: dict[str, Any] = Field(default_factory=dict)

    @field_validator("name")
    @classmethod
    def _known(cls, value: str) -> str:
        optimizer_spec(value)
        return value

    def model_post_init(self, _context: Any) -> None:
        validate_options(self.name, self.options)


class SolveRequest(BaseModel):
    """Everything that defines one job; equal requests give equal results."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    scenario: Annotated[str, WithJsonSchema({"type": "string", "enum": list_scenarios()})] | dict[str, Any] = Field(
        description="a shipped scenario's name or an inline definition")
    variant: str | None = Field(None, description="one of the scenario's variants (GET /scenarios lists them)")
    label: str | None = Field(None, max_length=200, description="name reported as the result's variant")
    weights: dict[str, Annotated[float, Field(ge=0, allow_inf_nan=False)]] | None = None
    via_points: int | None = Field(None, ge=0, le=20, strict=True)
    samples: int | None = Field(None, ge=3, le=2000, strict=True)
    final: Literal["on-goal", "free"] = Field("on-goal", description="final configuration moved onto the goal's "
                                              "IK set before evaluation (on-goal), or used as it is (free)")
    optimizer: OptimizerChoice = Field(default_factory=OptimizerChoice)
    seed: int = Field(0, ge=0, le=2**31 - 1, strict=True)
    budget: int | None = Field(None, ge=1, le=1_000_000, strict=True, description="evaluations; default per optimizer")

    @field_validator("weights")
    @classmethod
    def _known_criteria(cls, value: dict[str, float] | None) -> dict[str, float] | None:
        if value is not None:
            unknown = sorted(set(value) - set(CRITERIA))
            if unknown:
                raise ValueError(f"unknown criterion {unknown[0]!r}; choose from {list(CRITERIA)}")
        return value

    @property
    def scenario_name(self) -> str:
        """A short name of the scenario: a shipped one's, a file's stem or an inline one's ``name``."""
        if isinstance(self.scenario, dict):
            return str(self.scenario.get("name", "inline"))
        return Path(self.scenario).stem

    def load_scenario(self) -> Scenario:
        if isinstance(self.scenario, str):
            return load_scenario(self.scenario)
        return parse_scenario(self.scenario, "scenario")

    def problem(self) -> Problem:
        """The job's problem, its kernels warmed up (``Problem.warm_up``: part of the set-up)."""
        problem = Problem(
            self.load_scenario(),
            variant=self.variant,
            weights=self.weights,
            via_points=self.via_points,
            samples=self.samples,
            final=self.final,
        )
        problem.warm_up()
        return problem


def machine_info() -> dict:
    """The CPU model, core count and platform, with the software versions."""
    cpu = "unknown"
    with contextlib.suppress(OSError, StopIteration), open("/proc/cpuinfo") as info:
        cpu = next(line.split(":", 1)[1].strip() for line in info if line.startswith("model name"))
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(), **software_versions()}


def software_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in ("viapoint", "pybullet", "numpy", "scipy", "cma", "gymnasium", "nevergrad"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "unknown"
    return out


def _metrics_document(evaluation: Evaluation) -> dict:
    """Dense-grid metrics; their cost is labelled ``dense_objective`` (the result's ``objective``
    is the cost grid's, the one the optimiser minimised)."""
    metrics = {k: v for k, v in evaluation.metrics.items() if k not in ("criteria", "scaled", "objective")}
    return metrics | {"dense_objective": evaluation.objective, "criteria": evaluation.criteria,
                      "scaled": evaluation.scaled}


#: Relative gap between the cost grid's cost and the dense grid's above which a result warns.
GRID_GAP = 0.05


def _warnings(cost_grid: Evaluation, dense: Evaluation, samples: int) -> list[str]:
    """What a user should know that the verdict does not say: an optimum the cost grid sees
    differently from the dense grid (power peaks or obstacle contacts between samples)."""
    gap = abs(dense.objective - cost_grid.objective) / max(abs(dense.objective), 1e-12)
    if gap <= GRID_GAP:
        return []
    return [f"the cost grid ({samples} samples) puts this plan's cost {gap:.0%} away from the dense grid's "
            f"({cost_grid.objective:.4g} against {dense.objective:.4g}): the optimiser may have used features "
            "between the samples; solve again with more samples"]


def _time_optimal(problem: Problem, x: np.ndarray) -> dict:
    """T_toppra, the fastest traversal of the plan's path under its actuator limits, and
    T / T_toppra (both None without limits, or where no timing of the path meets them)."""
    from viapoint.env.motion.retime import retime_plan

    try:
        retiming = retime_plan(problem, x)
    except ValueError:
        retiming = None
    if retiming is None:
        return {"time_optimal_duration_s": None, "duration_over_time_optimal": None}
    duration = problem.layout.split(x)[2]
    return {"time_optimal_duration_s": retiming.duration_s,
            "duration_over_time_optimal": duration / retiming.duration_s}


def result_document(
    request: SolveRequest,
    problem: Problem,
    x: np.ndarray,
    *,
    evaluations: int,
    wall_time_s: float,
    history: list[list[float]],
    history_seconds: list[float] | None = None,
    first_feasible: tuple[int, float] | None = None,
    status: str = "succeeded",
    message: str = "",
) -> dict:
    """The result JSON (docs/results.md) of design ``x``.

    ``objective``, ``criteria`` and ``scaled`` are on the cost grid (what the
    optimiser minimised); ``metrics`` and the verdict are on the dense grid.
    """
    final, initial = problem.report(x), problem.report(problem.initial_x)
    knot_times, knot_positions = problem.layout.knots(x, problem.start)
    cost_grid, initial_cost_grid = problem.evaluate(x), problem.evaluate(problem.initial_x)
    verdict = problem.judge(final, cost_grid)
    motion = cost_grid.motion
    metrics = _metrics_document(final) | _time_optimal(problem, x)
    return {
        "scenario": problem.scenario.name,
        "variant": request.label or request.variant,
        "optimizer": {"name": request.optimizer.name, "options": dict(request.optimizer.options)},
        "seed": request.seed,
        "status": status,
        "message": message,
        "feasible": verdict.feasible,
        "violations": verdict.violations,
        "verdict": {"summary": verdict.summary(), "reasons": verdict.reasons},
        "warnings": _warnings(cost_grid, final, problem.samples),
        "objective": cost_grid.objective,
        "initial_objective": initial_cost_grid.objective,
        "samples_n": problem.samples,
        "dense_samples_n": problem.dense_samples,
        "criteria": cost_grid.criteria,
        "scaled": cost_grid.scaled,
        "weights": problem.weights,
        "via_points": problem.layout.via_points,
        "final": problem.final,
        "metrics": metrics,
        "initial_metrics": _metrics_document(initial),
        "trajectory": {
            "knot_times": knot_times.tolist(),
            "knot_positions": knot_positions.tolist(),
            "boundary": "clamped",
        },
        "design_vector": np.asarray(x).tolist(),
        "samples": {
            "t": motion.t.tolist(),
            "q": motion.q.tolist(),
            "qd": motion.qd.tolist(),
            "qdd": motion.qdd.tolist(),
            "torque": cost_grid.torque.tolist(),
        },
        "evaluations": evaluations,
        "wall_time_s": wall_time_s,
        "history": history,
        "history_seconds": history_seconds or [],
        "first_feasible": None if first_feasible is None else {
            "evaluations": first_feasible[0], "seconds": first_feasible[1]},
        "versions": software_versions(),
        "request": request.model_dump(),
    }


def solve(
    request: SolveRequest,
    callback: Callable[[Progress], bool | None] | None = None,
    problem: Problem | None = None,
) -> dict:
    """Run one job and return its result JSON.

    Args:
        request: The job.
        callback: Progress callback (return True to cancel).
        problem: A problem already built for this request (saves the set-up).
    """
    own = problem is None
    problem = problem or request.problem()
    try:
        spec = optimizer_spec(request.optimizer.name)
        outcome = minimize(
            problem,
            request.optimizer.name,
            budget=request.budget or spec.default_budget,
            seed=request.seed,
            options=request.optimizer.options,
            callback=callback,
        )
        status = "cancelled" if outcome.status == "cancelled" else "succeeded"
        return result_document(
            request,
            problem,
            outcome.x,
            evaluations=outcome.evaluations,
            wall_time_s=outcome.wall_time_s,  # the optimisation's: set-up and report excluded
            history=outcome.history,
            history_seconds=outcome.history_seconds,
            first_feasible=outcome.first_feasible,
            status=status,
            message=outcome.message,
        )
    finally:
        if own:
            problem.close()
