"""The optimal-control optimum of f3 beside a sweep's epsilon-constraint fronts.

A front variant with ``front: {optimal_control: {...}}`` adds one job per scenario: the
collocation bound (``viapoint bound``) at every duration of its fronts, computed once and
shared by all of them.  When results are loaded, each front point at one of those
durations gains ``f3_optimal_control`` (the optimum, W² s) and ``f3_over_optimal`` (its own
dense-grid f3 over it): how much the spline family loses there.
"""

from __future__ import annotations

import time

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

__all__ = ["BoundRequest", "attach_optimal_control", "optimum_curve", "solve_bounds"]

#: Durations closer than this (relative) are the same grid point.
SAME_DURATION = 1e-9


class BoundRequest(BaseModel):
    """The optimum of f3 at each duration for one scenario (its variant sets the limits)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    scenario: str = Field(min_length=1)
    variant: str | None = None
    durations: list[float] = Field(min_length=1, max_length=64)
    intervals: int = Field(200, ge=8, le=4000)
    starts: int = Field(2, ge=1, le=16)


def solve_bounds(request: BoundRequest) -> dict:
    """The bound at each of the request's durations, as a result document (``kind: "bound"``)."""
    from viapoint.env import Problem
    from viapoint.optimizers.peers.collocation import CollocationOptions, PowerBoundSolver

    started = time.perf_counter()
    with Problem(request.scenario, variant=request.variant) as problem:
        solver = PowerBoundSolver(problem, CollocationOptions(intervals=request.intervals, starts=request.starts))
        points = [solver.solve(duration).as_dict() for duration in request.durations]
        scenario = problem.scenario.name
    return {"kind": "bound", "scenario": scenario, "variant": request.variant, "points": points,
            "status": "succeeded", "wall_time_s": time.perf_counter() - started, "request": request.model_dump()}


def _optimum_at(bounds: list[dict], scenario: str, variant: str | None, duration: float) -> float | None:
    for bound in bounds:
        if bound["scenario"] == scenario and bound["variant"] == variant:
            for point in bound["points"]:
                if abs(point["duration_s"] - duration) <= SAME_DURATION * duration:
                    return float(point["f3_optimal_control"])
    return None


def attach_optimal_control(results: list[dict]) -> list[dict]:
    """Give every front point at a bound's duration its ``f3_optimal_control`` and
    ``f3_over_optimal`` (in place; also returns ``results``)."""
    bounds = [r for r in results if r.get("kind") == "bound"]
    if not bounds:
        return results
    for result in results:
        if result.get("kind") != "front":
            continue
        variant = (result.get("request") or {}).get("variant")
        for point in result["points"]:
            optimum = _optimum_at(bounds, result["scenario"], variant, point["duration_s"])
            if optimum is not None and optimum > 0:
                f3 = point["metrics"]["power_sq_integral"]
                point["metrics"] |= {"f3_optimal_control": optimum, "f3_over_optimal": float(f3 / optimum)}
    return results


def optimum_curve(results: list[dict], scenario: str) -> np.ndarray:
    """(T, optimum) rows of a scenario's bound (sorted by T; empty without one)."""
    rows = [(p["duration_s"], p["f3_optimal_control"]) for r in results
            if r.get("kind") == "bound" and r["scenario"] == scenario for p in r["points"]]
    return np.array(sorted(rows)).reshape(-1, 2)
