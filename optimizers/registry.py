"""One interface for every optimiser: ``minimize(problem, name, ...) -> OptimizeResult``."""

from __future__ import annotations

import contextlib
import functools
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ValidationError

from viapoint.env import Problem
from viapoint.env.core.threads import one_blas_thread
from viapoint.optimizers.external import PREFIX, NevergradOptions, check_name, run_nevergrad
from viapoint.optimizers.hybrid import CMAESBFGSOptions, Method, run_cmaes_bfgs, with_global_move
from viapoint.optimizers.methods import (
    BFGSOptions,
    CMAESOptions,
    LBFGSBOptions,
    NelderMeadOptions,
    QuasiNewtonOptions,
    RandomSearchOptions,
    default_popsize,
    run_bfgs,
    run_cmaes,
    run_lbfgsb,
    run_nelder_mead,
    run_random_search,
)
from viapoint.optimizers.objective import BUDGET_SPENT, Objective, Progress, Stop
from viapoint.optimizers.peers.drake import PREFIX as DRAKE_PREFIX
from viapoint.optimizers.peers.drake import DrakeOptions, check_drake, run_drake
from viapoint.optimizers.peers.ompl import PREFIX as OMPL_PREFIX
from viapoint.optimizers.peers.ompl import OMPLOptions, check_planner, run_ompl
from viapoint.optimizers.pool import problem_pool
from viapoint.optimizers.ramps import ramped, ramps_apply
from viapoint.optimizers.result import OptimizeResult
from viapoint.optimizers.scoring import safe_costs

__all__ = ["DEFAULT_BUDGET", "DEFAULT_OPTIMIZER", "OPTIMIZERS", "PEER_VIA_POINTS", "OptimizeResult", "OptimizerSpec",
           "minimize", "optimizer_spec", "validate_options"]

DEFAULT_BUDGET = 3000
#: Gradient methods count each gradient as evaluations (3 an exact one, 2 D + 1 by
#: central differences), so they get a larger budget; they end by their own tests well before it.
GRADIENT_BUDGET = 10000


@dataclass(frozen=True)
class OptimizerSpec:
    """A named method, its option schema, whether it needs the box penalty (it does not
    honour bounds itself), its default budget and whether its result depends on the seed."""

    name: str
    description: str
    options: type[BaseModel]
    run: Method
    box_penalty: bool
    default_budget: int = DEFAULT_BUDGET
    stochastic: bool = False
    via_points: int | None = None  # where the method wants its own (a request's via_points overrides)


_SPECS = (
    ("cmaes-bfgs", "CMA-ES search with IPOP restarts, then exact-gradient BFGS polish of the distinct basins it "
     "found, in rounds while they improve; restores feasibility (the default)", CMAESBFGSOptions, run_cmaes_bfgs,
     False, 4000, True),
    ("bfgs", "scipy BFGS quasi-Newton (the study's method); ending infeasible with budget left, a global move",
     BFGSOptions, with_global_move(run_bfgs), False, GRADIENT_BUDGET),
    ("lbfgsb", "scipy L-BFGS-B with the box as bounds; ending infeasible with budget left, a global move",
     LBFGSBOptions, with_global_move(run_lbfgsb), False, GRADIENT_BUDGET),
    ("cmaes", "pycma CMA-ES, IPOP restarts, worker processes", CMAESOptions, run_cmaes, False, 6000, True),
    ("nelder-mead", "scipy Nelder-Mead simplex", NelderMeadOptions, run_nelder_mead, True),
    ("random", "uniform random search (baseline)", RandomSearchOptions, run_random_search, False, 3000, True),
)
OPTIMIZERS: dict[str, OptimizerSpec] = {s[0]: OptimizerSpec(*s) for s in _SPECS}
#: What runs where no optimiser is named (CLI, HTTP API, dashboard).
DEFAULT_OPTIMIZER = "cmaes-bfgs"


def optimizer_spec(name: str) -> OptimizerSpec:
    """The spec of a built-in method or of an external one (``ng:NAME``, see ``external``);
    ValueError names the choices."""
    if name in OPTIMIZERS:
        return OPTIMIZERS[name]
    if isinstance(name, str) and name.startswith(PREFIX):
        return _external_spec(name)
    if isinstance(name, str) and name.startswith(OMPL_PREFIX):
        return _ompl_spec(name)
    if isinstance(name, str) and name.startswith(DRAKE_PREFIX):
        return _drake_spec(name)
    raise ValueError(f"unknown optimizer {name!r}; choose from {sorted(OPTIMIZERS)}, ng:NAME (Nevergrad), "
                     "ompl:NAME (OMPL) or drake:kto (Drake)")


@functools.cache
def _external_spec(name: str) -> OptimizerSpec:
    """One spec per ``ng:`` name, checked against Nevergrad's registry once (a failed check is not cached)."""
    check_name(name)
    return OptimizerSpec(name, f"Nevergrad {name[len(PREFIX):]} on the env's action box", NevergradOptions,
                         functools.partial(run_nevergrad, name), False, DEFAULT_BUDGET, True)


def validate_options(name: str, options: Mapping | None) -> BaseModel:
    """The validated options of optimiser ``name``; ValueError names a bad option."""
    spec = optimizer_spec(name)
    try:
        return spec.options.model_validate(dict(options or {}))
    except ValidationError as error:
        first = error.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise ValueError(f"optimizer options: {name}.{where}: {first['msg']}") from None


#: The via points a peer's plan follows its timing with (``peers.motion``): the most a request may ask for.
PEER_VIA_POINTS = 20


@functools.cache
def _ompl_spec(name: str) -> OptimizerSpec:
    check_planner(name)
    return OptimizerSpec(name, f"OMPL's {name[len(OMPL_PREFIX):]}, path simplification, toppra's timing",
                         OMPLOptions, functools.partial(run_ompl, name), False, 2, True, PEER_VIA_POINTS)


@functools.cache
def _drake_spec(name: str) -> OptimizerSpec:
    check_drake(name)
    return OptimizerSpec(name, "Drake's KinematicTrajectoryOptimization: least duration, SNOPT", DrakeOptions,
                         functools.partial(run_drake, name), False, 2, False, PEER_VIA_POINTS)


#: The obstacle-free stage's name in progress reports.
WARM_STAGE = "warm start (obstacle-free)"


def _warm_start(spec: OptimizerSpec, objective: Objective, z0: np.ndarray, settings, seed: int) -> np.ndarray:
    """Run the obstacle-free stage where the method asks for it; returns the next start.

    A run cancelled in the stage keeps the stage's best plan where the full cost likes it
    better than the start (it is scored once more, on the full weights)."""
    weights = objective.problem.weights
    if not getattr(settings, "warm_start", False) or weights["obstacle"] == 0:
        return z0
    if not objective.problem.scene.obstacles:
        return z0
    stage = objective.stage(int(settings.warm_share * objective.budget), {**weights, "obstacle": 0.0}, WARM_STAGE)
    if isinstance(settings, QuasiNewtonOptions):  # the stage finds a route; polishing it is the main run's job
        settings = settings.model_copy(update={"restarts": 0})
    cancelled = None
    try:
        stage(z0)
        spec.run(stage, z0, settings, seed)
    except Stop as stop:
        if stop.reason != "budget":
            cancelled = stop
    finally:
        objective.absorb(stage)
    if cancelled is not None:
        with contextlib.suppress(Stop):  # no budget left to score it: the run keeps what it has
            objective(stage.best_z)
        raise cancelled
    objective.main_from = objective.evaluations
    # The obstacle-free plan is a start only if the full cost likes it better: a plan
    # driven through an obstacle can sit in a basin of collision that no local step leaves.
    warm_cost = objective(stage.best_z)
    return stage.best_z if warm_cost < objective.problem_cost(z0) else z0


#: A population method gets a process pool when its run is expected to take longer
#: than this on one core (a pool costs a few seconds to start: every worker builds
#: its own scene).
AUTO_POOL_SECONDS = 20.0


def _workers(problem: Problem, settings: BaseModel, z0: np.ndarray, budget: int) -> int:
    """The processes a population method should use: as asked, or chosen from the
    measured cost of one population-sized batch."""
    if "workers" not in type(settings).model_fields:
        return 1
    if settings.workers is not None:
        return settings.workers
    cores = os.cpu_count() or 1
    if cores < 2:
        return 1
    size = getattr(settings, "batch", None) or getattr(settings, "popsize", None) or default_popsize(z0.size)
    started = time.perf_counter()
    safe_costs(problem, np.tile(z0, (size, 1)))
    expected = (time.perf_counter() - started) * budget / size
    return min(cores, size) if expected > AUTO_POOL_SECONDS else 1


def minimize(
    problem: Problem,
    name: str,
    *,
    x0: np.ndarray | None = None,
    budget: int | None = None,
    seed: int = 0,
    options: Mapping | None = None,
    callback: Callable[[Progress], bool | None] | None = None,
) -> OptimizeResult:
    """Minimise ``problem``'s cost with optimiser ``name``.

    Args:
        problem: The problem.
        name: One of ``OPTIMIZERS``.
        x0: Start design (physical units); default the initial trajectory.
        budget: Most objective evaluations (default: the method's ``default_budget``).
        seed: Seed of every random choice the method makes.
        options: The method's options (see its options model).
        callback: Called with a ``Progress`` per iteration; return True to cancel.
    """
    settings = validate_options(name, options)
    spec = optimizer_spec(name)
    budget = spec.default_budget if budget is None else int(budget)
    if budget < 1:
        raise ValueError(f"budget: must be >= 1, got {budget}")
    if seed < 0:
        raise ValueError(f"seed: must be >= 0, got {seed}")
    if getattr(settings, "ramps", False) and ramps_apply(problem):
        return ramped(minimize, problem, name, x0=x0, budget=budget, seed=seed, options=dict(options or {}),
                      callback=callback)
    z0 = problem.layout.encode(problem.initial_x if x0 is None else x0)
    workers = _workers(problem, settings, z0, budget)
    with contextlib.ExitStack() as stack:
        stack.enter_context(one_blas_thread())
        executor = stack.enter_context(problem_pool(problem, workers)) if workers > 1 else None
        objective = Objective(problem, budget, callback, executor, spec.box_penalty)
        try:
            objective(z0)
            z0 = _warm_start(spec, objective, z0, settings, seed)
            message, status = spec.run(objective, z0, settings, seed), "converged"
        except Stop as stop:
            message, status = BUDGET_SPENT if stop.reason == "budget" else stop.reason, stop.reason
    return OptimizeResult(
        x=problem.design(problem.layout.decode(objective.best_z)),
        z=objective.best_z,
        objective=objective.best_objective,
        evaluations=objective.evaluations,
        iterations=objective.iterations,
        wall_time_s=objective.wall_time,
        history=objective.history,
        history_seconds=objective.history_seconds,
        first_feasible=objective.first_feasible,
        status=status,
        message=message,
        failures=objective.failures,
    )
