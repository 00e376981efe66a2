"""``cmaes-bfgs``: a global search, then an exact-gradient polish of the distinct basins it found.

What the benchmark suite shows: CMA-ES finds the good routes on the 7-DoF scenes but
converges slowly in their narrow valleys; BFGS on the exact gradient converges in a few
hundred evaluations, but only to the basin it starts in, often the collision basin of
the obstacle-free route.  So: the obstacle-free warm start (as the other methods), CMA-ES
with IPOP restarts for a share of the budget (each restart's best point a candidate
basin; in the first round the second restart starts from the study's plan to the goal's next
inverse-kinematics solution, ``branches``: the solution of least obstacle-free f3 is often
not in the cheapest basin once the obstacles count), the polish from the best distinct basins
side by side (on an arm with velocity, acceleration or jerk limits SLSQP with the spline's
peaks of them as constraints, ``constrained.py`` and ``polishes.py``; BFGS elsewhere), and
rounds of both, each restart's population
doubled, while a round still improves the best.  Where the first search's best point is in
collision, its basins are routes through an obstacle, and the first polish starts from a
planned collision-free route instead (``route``: the straight line to a clear solution of the
goal, else RRT-Connect), in another basin than any the search found; where the polish from
the route ends infeasible too, or no route is found, the restoration's reserve is doubled.
Where the best plan is not feasible, ``restoration`` restores it; where it is, the reserve
kept for that polishes it once more (``polish_reserve``).  Every random choice comes from the
seed.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from pydantic import BaseModel, Field

from viapoint.optimizers.constrained import constrained_polish
from viapoint.optimizers.methods import (
    RESTART_GAIN,
    BFGSStepOptions,
    QuasiNewtonOptions,
    cma_generations,
    default_popsize,
    quasi_newton,
)
from viapoint.optimizers.objective import BUDGET_SPENT, Objective, Stop
from viapoint.optimizers.pycma import cma
from viapoint.optimizers.restoration import ROUTE_SEED, RestorationOptions, restore, route_design

Method = Callable[[Objective, np.ndarray, BaseModel, int], str]

__all__ = ["HARD_RESERVE_FACTOR", "MOVE_MINIMUM", "RESERVE_MINIMUM", "CMAESBFGSOptions", "Method", "run_cmaes_bfgs",
           "with_global_move"]

#: Times the restoration's reserve is kept where the first search's best point collides and no
#: planned route, or its polish, gets out of it.
HARD_RESERVE_FACTOR = 2


class CMAESBFGSOptions(BFGSStepOptions, RestorationOptions):
    """The global phase's options (CMA-ES) beside the polish's (BFGS) and the restoration's (inherited)."""

    popsize: int | None = Field(None, ge=2, le=512, description="first population, default 2 (4 + 3 ln D)")
    sigma0: float = Field(0.2, gt=0, le=2, description="CMA-ES initial step size in box units")
    warm_sigma: float = Field(0.25, gt=0, le=1, description="sigma0 factor after the warm start")
    tolfun: float = Field(1e-6, gt=0, description="CMA-ES stops a restart when its values differ by less")
    # measured on the default suite's 54 7-DoF instances, 2 seeds, budget 5000: a warm start of 5 %
    # (not the other methods' 40 %) and a search of 25 % of the rest leave the polish the most
    # (README, "cmaes-bfgs's shares")
    warm_share: float = Field(0.05, gt=0, lt=1, description="budget share of the obstacle-free warm start")
    search_share: float = Field(0.25, gt=0, lt=1, description="share of the budget left that a round's global "
                                "phase may use")
    searches: int = Field(3, ge=1, le=20, description="CMA-ES restarts a round's global phase is shared among")
    # measured on the default suite (README, "cmaes-bfgs's branches"): the plan to the goal's IK
    # solution of least obstacle-free f3 is often not in the cheapest basin once obstacles count
    branches: int = Field(1, ge=0, le=7, description="the first round's restarts after the first start in turn "
                          "from the study's plans to the goal's next IK solutions (by obstacle-free f3), this many")
    polish_starts: int = Field(3, ge=1, le=20, description="distinct basins polished per round")
    race: int | None = Field(None, ge=1, le=100_000, description="values each of a round's polishes is given "
                             "before all but the cheapest are dropped (None: each runs to its end)")
    basin_distance: float = Field(0.05, gt=0, le=2, description="box distance (max norm) between distinct basins")
    rounds: int = Field(4, ge=1, le=50, description="most rounds of search and polish")
    polish_reserve: bool = Field(True, description="where the rounds end feasible, spend the restoration's "
                                 "reserve on one more polish from the best plan")
    search: bool = Field(True, description="the global search; off, the start alone is polished (and restored), "
                         "as the ramp knots' polish is")
    constrained: bool = Field(True, description="where the arm has velocity, acceleration or jerk limits, polish "
                              "with SLSQP, each spline piece's peaks of them held as constraints (see constrained.py); "
                              "off: BFGS, the limits in the penalty alone")
    ramps: bool = Field(True, description="on an arm with velocity or acceleration limits, with a time weight "
                        "and m >= 3 via points: plan on m - 2, then polish with a knot near each end (ramps)")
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
            until: int, others: list[np.ndarray] = ()) -> list[tuple[float, np.ndarray]]:
    """CMA-ES with IPOP restarts around ``start`` until ``until`` evaluations, each restart given
    at most a ``1 / searches`` share of them: each restart's best point.

    Every restart starts from ``start`` again, its population doubled and (after the first)
    at the full ``sigma0``: a restart from the best point so far would only search its basin
    again, which the polish does better.  The first starts at ``sigma0 * warm_sigma`` after a
    warm start (near the obstacle-free route); a round after the first doubles the populations.
    With ``others``, the restarts after the first start from them in turn (and from ``start``
    again after the last)."""
    base = (options.popsize or default_popsize(len(start))) * 2**round_
    warmed = round_ == 0 and objective.evaluations > 1
    basins, restart, share = [], 0, (until - objective.evaluations) // options.searches
    origins = [start, *others]
    while objective.evaluations + base * 2**restart <= until:
        sigma = options.sigma0 * (options.warm_sigma if warmed and restart == 0 else 1.0)
        strategy = cma.CMAEvolutionStrategy(
            np.arcsin(np.clip(origins[restart % len(origins)], -1.0, 1.0)), sigma,
            {"popsize": base * 2**restart, "seed": seed + 1 + 1000 * (restart + 50 * round_),
             "tolfun": options.tolfun, "verbose": -9})
        cma_generations(objective, strategy, min(until, objective.evaluations + share))
        if strategy.result.xbest is not None:
            basins.append((float(strategy.result.fbest), np.sin(strategy.result.xbest)))
        restart += 1
    return basins


def _other_branches(objective: Objective, options: CMAESBFGSOptions) -> list[np.ndarray]:
    """The box points of the study's plans to the goal's next ``branches`` IK solutions after the
    initial design's (``Problem.initial_designs``), run in the nearest duration the layout allows
    (a held duration: ``Problem.hold_duration``)."""
    layout = objective.problem.layout
    low, high = layout.duration_range
    return [layout.encode(layout.retimed(x, float(np.clip(layout.split(x)[2], low, high))))
            for x in objective.problem.initial_designs[1 : 1 + options.branches]]


def _polish_route(objective: Objective, route: np.ndarray, options: CMAESBFGSOptions, rounds_end: int,
                  hard_end: int) -> str:
    """The polish from a planned route, within ``hard_end`` evaluations; where the best plan is
    infeasible after it too, the rounds end there (the restoration is likely needed, and costly,
    in such a scene), else at ``rounds_end`` again."""
    objective.budget, message = hard_end, BUDGET_SPENT
    try:
        message = quasi_newton(objective, route, options, bounded=False)
    except Stop as stop:
        if stop.reason != "budget":
            raise
    if not objective.best_violations():
        objective.budget = rounds_end
    return message


def _polish(objective: Objective, starts: list[np.ndarray], options: CMAESBFGSOptions) -> str:
    """The polish from each of ``starts``: SLSQP with the spline's limits held (``constrained``),
    from all of them side by side, else BFGS from each in turn; the message of one."""
    if options.constrained:
        return constrained_polish(objective, starts, options, options.race)
    return [quasi_newton(objective, start, options, bounded=False) for start in starts][-1]


#: Fewest evaluations left for which the reserve's polish is worth starting.
RESERVE_MINIMUM = 100


def _polish_reserve(objective: Objective, options: CMAESBFGSOptions) -> str:
    """The restoration's reserve, unneeded where the rounds end feasible, spent on one more polish
    from the best plan (a fresh one: its quasi-Newton model starts anew there); where that ends
    on a cheaper plan the verdict rejects, the run settles on the feasible one again.  What it
    did, for the run's message ("" where too little is left)."""
    feasible, total = objective.best_z, objective.budget
    if feasible is None or total - objective.evaluations < RESERVE_MINIMUM:
        return ""
    objective.budget = total - 1  # for the settling
    try:
        polished = _polish(objective, [feasible], options)
        note = f"; the reserve polished: {polished}"
    except Stop as stop:
        if stop.reason != "budget":
            raise
        note = "; the reserve polished until it was spent"
    finally:
        objective.budget = total
    if objective.best_violations() and objective.settle_on(feasible):
        note += ", then settled on the feasible plan it started from"
    return note


def run_cmaes_bfgs(objective: Objective, z0: np.ndarray, options: CMAESBFGSOptions, seed: int) -> str:
    """Rounds of CMA-ES search and BFGS polish while a round improves the best, with a share of
    the budget kept back to restore feasibility (see the module)."""
    total = objective.budget
    # a stage on other weights (the obstacle-free warm start) is only a start: it restores nothing
    restoring = options.restoration and objective.weights is None
    reserve = int(options.restoration_share * (total - objective.evaluations)) if restoring else 0
    objective.budget = total - reserve  # the rounds end where the reserve begins
    message, rounds = BUDGET_SPENT, 0
    try:
        how = ""
        for round_ in range(options.rounds):
            rounds, before = round_ + 1, objective.best_objective
            remaining = objective.budget - objective.evaluations
            until = objective.evaluations + int(options.search_share * remaining)
            start = z0 if round_ == 0 else objective.best_z
            others = _other_branches(objective, options) if round_ == 0 and restoring else []
            basins = _search(objective, start, options, seed, round_, until, others) if options.search else []
            basins.append((objective.best_objective, objective.best_z))
            starts = _distinct(basins, options.polish_starts, options.basin_distance)
            # where the search found nothing off the obstacles, its basins are routes through them:
            # the first polish starts from a planned route instead
            if round_ == 0 and restoring and options.route and options.search \
                    and "collision" in objective.best_violations():
                route, how = route_design(objective, z0, np.random.default_rng(seed + ROUTE_SEED))
                hard_end = total - HARD_RESERVE_FACTOR * reserve
                if route is None:  # no route either: restoring is likely needed, and costly, here
                    objective.budget = hard_end
                else:
                    message = _polish_route(objective, route, options, total - reserve, hard_end)
            message = _polish(objective, starts, options)
            if not options.search or objective.best_objective >= before - RESTART_GAIN * max(1.0, abs(before)):
                break
    except Stop as stop:
        if stop.reason != "budget":
            raise
    finally:
        objective.budget = total
    reserve = ""
    if restoring and objective.best_violations():
        message = restore(objective, options, seed) or message
    elif restoring and options.polish_reserve:
        reserve = _polish_reserve(objective, options)
    polished_route = f"; the first polish started from {how}" if how else ""
    return f"{message} (after {rounds} round(s) of search and polish{polished_route}){reserve}"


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
