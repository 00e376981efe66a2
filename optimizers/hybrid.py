"""``cmaes-bfgs``: a global search, then an exact-gradient polish of the distinct basins it found.

What the benchmark suite shows: CMA-ES finds the good routes on the 7-DoF scenes but
converges slowly in their narrow valleys; BFGS on the exact gradient converges in a few
hundred evaluations, but only to the basin it starts in, often the collision basin of
the obstacle-free route.  So: the obstacle-free warm start (as the other methods), CMA-ES
with IPOP restarts for a share of the budget (each restart's best point a candidate
basin), BFGS from the best distinct basins, and rounds of both, each restart's population
doubled, while a round still improves the best.  Where the best plan is not feasible, a
restoration stage moves a plan that misses the goal onto another inverse-kinematics
solution of it, and minimises the cost with the obstacle term weighted up from a plan in
collision and polishes the result.  Every random choice comes from the seed.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from pydantic import BaseModel, Field

from viapoint.optimizers.goals import clear_goal_configurations
from viapoint.optimizers.methods import (
    RESTART_GAIN,
    BFGSStepOptions,
    QuasiNewtonOptions,
    cma_generations,
    default_popsize,
    quasi_newton,
)
from viapoint.optimizers.objective import Objective, Stop
from viapoint.optimizers.pycma import cma

Method = Callable[[Objective, np.ndarray, BaseModel, int], str]

__all__ = ["MOVE_MINIMUM", "RATE_LIMITS", "CMAESBFGSOptions", "Method", "run_cmaes_bfgs", "with_global_move"]


class CMAESBFGSOptions(BFGSStepOptions):
    """The global phase's options (CMA-ES) beside the polish's (BFGS, inherited)."""

    popsize: int | None = Field(None, ge=2, le=512, description="first population, default 2 (4 + 3 ln D)")
    sigma0: float = Field(0.2, gt=0, le=2, description="CMA-ES initial step size in box units")
    warm_sigma: float = Field(0.25, gt=0, le=1, description="sigma0 factor after the warm start")
    tolfun: float = Field(1e-6, gt=0, description="CMA-ES stops a restart when its values differ by less")
    search_share: float = Field(0.5, gt=0, lt=1, description="share of the budget left that a round's global "
                                "phase may use")
    searches: int = Field(3, ge=1, le=20, description="CMA-ES restarts a round's global phase is shared among")
    polish_starts: int = Field(3, ge=1, le=20, description="distinct basins polished per round")
    basin_distance: float = Field(0.05, gt=0, le=2, description="box distance (max norm) between distinct basins")
    rounds: int = Field(4, ge=1, le=50, description="most rounds of search and polish")
    restoration: bool = Field(True, description="restore feasibility from an infeasible best plan")
    restoration_share: float = Field(0.15, gt=0, lt=1, description="share of the budget kept for restoring")
    restoration_weight: float = Field(100.0, gt=1, le=1e6, description="obstacle weight factor while restoring")
    workers: int | None = Field(None, ge=1, le=64, description="processes evaluating each population "
                                "(default: chosen from the measured cost of a population)")


def _distinct(basins: list[tuple[float, np.ndarray]], count: int, distance: float) -> list[np.ndarray]:
    """The ``count`` best points of ``basins`` at least ``distance`` apart (max norm)."""
    chosen: list[np.ndarray] = []
    for _, z in sorted(basins, key=lambda basin: basin[0]):
        if all(np.max(np.abs(z - other)) >= distance for other in chosen):
            chosen.append(z)
        if len(chosen) == count:
            break
    return chosen


def _search(objective: Objective, start: np.ndarray, options: CMAESBFGSOptions, seed: int, round_: int,
            until: int) -> list[tuple[float, np.ndarray]]:
    """CMA-ES with IPOP restarts around ``start`` until ``until`` evaluations, each restart given
    at most a ``1 / searches`` share of them: each restart's best point.

    Every restart starts from ``start`` again, its population doubled and (after the first)
    at the full ``sigma0``: a restart from the best point so far would only search its basin
    again, which the polish does better.  The first starts at ``sigma0 * warm_sigma`` after a
    warm start (near the obstacle-free route); a round after the first doubles the populations."""
    base = (options.popsize or default_popsize(len(start))) * 2**round_
    warmed = round_ == 0 and objective.evaluations > 1
    basins, restart, share = [], 0, (until - objective.evaluations) // options.searches
    while objective.evaluations + base * 2**restart <= until:
        sigma = options.sigma0 * (options.warm_sigma if warmed and restart == 0 else 1.0)
        strategy = cma.CMAEvolutionStrategy(
            np.arcsin(np.clip(start, -1.0, 1.0)), sigma,
            {"popsize": base * 2**restart, "seed": seed + 1 + 1000 * (restart + 50 * round_),
             "tolfun": options.tolfun, "verbose": -9})
        cma_generations(objective, strategy, min(until, objective.evaluations + share))
        if strategy.result.xbest is not None:
            basins.append((float(strategy.result.fbest), np.sin(strategy.result.xbest)))
        restart += 1
    return basins


def run_cmaes_bfgs(objective: Objective, z0: np.ndarray, options: CMAESBFGSOptions, seed: int) -> str:
    """Rounds of CMA-ES search and BFGS polish while a round improves the best, with a share of
    the budget kept back to restore feasibility (see the module)."""
    total = objective.budget
    # a stage on other weights (the obstacle-free warm start) is only a start: it restores nothing
    restoring = options.restoration and objective.weights is None
    reserve = int(options.restoration_share * (total - objective.evaluations)) if restoring else 0
    objective.budget = total - reserve  # the rounds end where the reserve begins
    message, rounds = "budget", 0
    try:
        for round_ in range(options.rounds):
            rounds, before = round_ + 1, objective.best_objective
            remaining = objective.budget - objective.evaluations
            until = objective.evaluations + int(options.search_share * remaining)
            basins = _search(objective, z0 if round_ == 0 else objective.best_z, options, seed, round_, until)
            basins.append((objective.best_objective, objective.best_z))
            for start in _distinct(basins, options.polish_starts, options.basin_distance):
                message = quasi_newton(objective, start, options, bounded=False)
            if objective.best_objective >= before - RESTART_GAIN * max(1.0, abs(before)):
                break
    except Stop as stop:
        if stop.reason != "budget":
            raise
    finally:
        objective.budget = total
    if restoring and objective.best_violations():
        message = _restore(objective, options) or message
    return f"{message} (after {rounds} round(s) of search and polish)"


def _restore(objective: Objective, options: CMAESBFGSOptions) -> str:
    """From an infeasible best plan: past rate limits only, run it slower (``_slow_down``); in
    collision, minimise with the obstacle term weighted up,
    then polish there with the problem's weights; past a limit still, minimise with every
    criterion weighted down (the limit penalty, in effect, up) and settle on that plan."""
    weights = objective.problem.weights
    message = _slow_down(objective)
    if "goal" in objective.best_violations():
        message = _restore_goal(objective, options)
    if "collision" in objective.best_violations() and weights["obstacle"] > 0:
        stage = _stage(objective, {**weights, "obstacle": weights["obstacle"] * options.restoration_weight}, options,
                       "restoration (clearance)")
        if stage is not None:
            message = "restored clearance: " + quasi_newton(objective, stage, options, bounded=False)
    if objective.best_violations():
        stage = _stage(objective, {k: w / options.restoration_weight for k, w in weights.items()}, options,
                       "restoration (limits)")
        if stage is not None and objective.settle_on(stage):
            message = "settled on a plan within the limits"
    return message


#: Verdicts a uniform slow-down can clear: rates, accelerations, jerks fall as 1/s, 1/s², 1/s³, and
#: torques and their rates towards the static ones.
RATE_LIMITS = frozenset({"velocity_limit", "acceleration_limit", "jerk_limit", "torque_limit", "torque_rate_limit"})
#: The slow-downs tried, least first: a plan pressed on a limit overshoots it by what the
#: quadratic penalty lets through (2e-4 of a velocity limit measured), not by per cents.
SLOW_DOWNS = 1.0 + np.geomspace(1e-4, 0.05, 12)


def _slow_down(objective: Objective) -> str:
    """A best plan that breaks only rate limits, run uniformly slower (its path kept) by the least
    of ``SLOW_DOWNS`` that passes the verdict, settled on; nothing where T is held or none does."""
    problem = objective.problem
    violations = set(objective.best_violations())
    if problem.held_duration is not None or not violations or not violations <= RATE_LIMITS:
        return ""
    x = problem.layout.decode(objective.best_z)
    duration, longest = problem.layout.split(x)[2], problem.layout.duration_range[1]
    try:
        for stretch in SLOW_DOWNS:
            slowed = problem.layout.retimed(x, min(duration * stretch, longest))
            if objective.settle_on(problem.layout.encode(slowed)):
                return f"settled on the plan run {100 * (stretch - 1):.2g} % slower, within the limits"
    except Stop as stop:
        if stop.reason != "budget":
            raise
    return ""


def _restore_goal(objective: Objective, options: CMAESBFGSOptions) -> str:
    """A plan that misses the goal ends where the on-goal projection stops on a joint limit:
    its end moved onto the nearest collision-free inverse-kinematics solution of the goal,
    polished with the position term weighted up (which keeps it there), and settled on where
    that passes the verdict, or the moved plan itself where it does."""
    problem = objective.problem
    x = problem.layout.decode(objective.best_z)
    solutions = clear_goal_configurations(problem, x[-problem.dof:])
    weights = {**problem.weights, "position": problem.weights["position"] * options.restoration_weight}
    for final in solutions[:GOAL_CANDIDATES]:
        x[-problem.dof:] = final
        moved = problem.layout.encode(x)
        polished = _stage(objective, weights, options, "restoration (goal)", moved)
        if any(z is not None and objective.settle_on(z) for z in (polished, moved)):
            return "restored the goal: a plan ending on another inverse-kinematics solution"
    return ""


#: The goal's solutions, nearest the plan's end first, that a goal restoration tries.
GOAL_CANDIDATES = 2


def _stage(objective: Objective, weights: dict, options: CMAESBFGSOptions, name: str,
           start: np.ndarray | None = None) -> np.ndarray | None:
    """BFGS on ``weights`` from ``start`` (default: the best point) for at most half the budget
    left: its end."""
    start = objective.best_z if start is None else start
    stage = objective.stage((objective.budget - objective.evaluations) // 2, weights, name)
    try:
        stage(start)
        quasi_newton(stage, start, options, bounded=False)
    except Stop as stop:  # the stage's own budget ends the stage, not the run
        if stop.reason != "budget":
            raise
    finally:
        objective.absorb(stage)
    return stage.best_z


#: Fewest evaluations left for which a local method's global move is worth making (a few
#: CMA-ES generations and a polish).
MOVE_MINIMUM = 1000


def with_global_move(run: Method) -> Method:
    """``run`` (a local method), and where it ends with a plan the verdict rejects and at least
    ``MOVE_MINIMUM`` evaluations left, a global move: ``cmaes-bfgs`` from its end on the budget
    left, with the local method's gradient settings.  Its option ``global_move`` turns it off;
    a preparatory stage (on other weights) never makes one."""

    def run_with_move(objective: Objective, z0: np.ndarray, options: QuasiNewtonOptions, seed: int) -> str:
        message = run(objective, z0, options, seed)
        if not options.global_move or objective.weights is not None or not objective.best_violations():
            return message
        left = objective.budget - objective.evaluations
        if left < MOVE_MINIMUM:
            return f"{message}; the plan is infeasible and {left} evaluations are too few for a global move"
        shared = {k: v for k, v in options.model_dump().items() if k in CMAESBFGSOptions.model_fields}
        moved = run_cmaes_bfgs(objective, objective.best_z, CMAESBFGSOptions(**{**shared, "warm_start": False}), seed)
        return f"{message}; the plan was infeasible, so a global move (cmaes-bfgs from there): {moved}"

    return run_with_move
