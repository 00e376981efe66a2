"""One optimisation job, from request to the result JSON (docs/results.md).

The CLI, the sweep runner and the job service all run jobs through ``solve``.
"""

from __future__ import annotations

import collections
import contextlib
import os
import platform
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version

import numpy as np

from viapoint.env import Evaluation, Problem
from viapoint.env.problem.provenance import provenance
from viapoint.optimizers.objective import Progress
from viapoint.optimizers.registry import minimize, optimizer_spec
from viapoint.optimizers.request import SolveRequest

__all__ = ["ProblemCache", "grid_warnings", "machine_info", "result_document", "software_versions", "solve"]


def machine_info() -> dict:
    """The CPU model, core count and platform, with the software versions."""
    cpu = "unknown"
    with contextlib.suppress(OSError, StopIteration), open("/proc/cpuinfo") as info:
        cpu = next(line.split(":", 1)[1].strip() for line in info if line.startswith("model name"))
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(), **software_versions()}


def software_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in ("viapoint", "pybullet", "numpy", "scipy", "numba", "cma", "toppra", "gymnasium", "nevergrad", "ompl",
                 "drake"):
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


def _gap(cost_grid: Evaluation, dense: Evaluation) -> float:
    return abs(dense.objective - cost_grid.objective) / max(abs(dense.objective), 1e-12)


def grid_warnings(problem: Problem, x: np.ndarray, cost_grid: Evaluation, dense: Evaluation) -> list[str]:
    """What a user should know that the verdict does not say, each with advice that works.

    A cost grid that sees the plan differently from the dense grid (power peaks or contacts
    between samples) is checked at four times the samples: if that closes the gap, the advice
    is that many samples; if not, the gap is not sampling and the message says so.  A plan
    the cost's shapes call a collision while PyBullet's meshes clear it is geometry (the hulls
    are conservative by a few mm), which no number of samples changes.
    """
    out = []
    gap = _gap(cost_grid, dense)
    if gap > GRID_GAP:
        samples = problem.samples
        finer = 4 * samples
        closer = _gap(problem.evaluate(x, samples=finer), dense)
        head = (f"the cost grid ({samples} samples) puts this plan's cost {gap:.0%} away from the dense grid's "
                f"({cost_grid.objective:.4g} against {dense.objective:.4g})")
        if closer <= max(GRID_GAP, gap / 2):
            out.append(f"{head}: the optimiser may have used features between the samples; at {finer} samples "
                       f"the gap is {closer:.0%}: solve again with {finer} samples (--samples {finer})")
        else:
            out.append(f"{head}, and {finer} samples leave it at {closer:.0%}: it is not sampling; compare the "
                       "cost grid's criteria with metrics.criteria (the dense grid's) to see which term differs")
    clearance, mesh = dense.metrics.get("clearance_m"), dense.metrics.get("mesh_clearance_m")
    if clearance is not None and mesh is not None and clearance < 0 <= mesh:
        out.append(f"the cost's link shapes touch an obstacle ({1e3 * clearance:.1f} mm) where PyBullet's meshes "
                   f"clear it by {1e3 * mesh:.1f} mm: the fitted hulls are never farther than the meshes and nearer "
                   "by up to 5 mm, so the verdict says collision; this is geometry, not sampling (more samples do "
                   "not change it): keep the plan farther from the obstacle")
    return out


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
        "warnings": grid_warnings(problem, x, cost_grid, final),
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
        "provenance": provenance(problem),
        "versions": software_versions(),
        "request": request.model_dump(),
    }


class ProblemCache:
    """The last few problems built, by ``SolveRequest.problem_key``: a long-lived process (a job
    service's worker) starts a job on a problem it built before without building it again
    (its inverse kinematics, scale references and kernels: most of a study arm's job).

    Reuse is safe because a run leaves its problem as it found it (the obstacles the mesh
    check moves are put back; nothing else is written), and tested: equal requests give
    equal results either way.
    """

    def __init__(self, size: int = 2) -> None:
        self.size = size
        self._problems: collections.OrderedDict[str, Problem] = collections.OrderedDict()

    def get(self, request: SolveRequest) -> Problem:
        scenario = request.load_scenario()
        key = request.problem_key(scenario)
        if key in self._problems:
            self._problems.move_to_end(key)
            return self._problems[key]
        problem = request.problem(scenario)
        self._problems[key] = problem
        while len(self._problems) > self.size:
            self._problems.popitem(last=False)[1].close()
        return problem

    def close(self) -> None:
        while self._problems:
            self._problems.popitem()[1].close()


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
