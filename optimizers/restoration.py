"""Restoring feasibility from an infeasible best plan, the last stage of ``cmaes-bfgs``.

What makes a plan infeasible decides the remedy: past rate limits only, the same path run
slower; missing the goal (the on-goal projection stopped on a joint limit), its end moved onto
another inverse-kinematics solution; grazing obstacles, the nearest plan that holds them off
(``clearance``); deeper in collision, a planned collision-free route to start again from
(``route``), then the obstacle term weighted up from the plan itself; past a
limit still, every criterion weighted down.  Each stage is a sub-objective on its own
weights whose evaluations count against the run's budget, and a restored plan becomes the
run's answer only where it passes the verdict (``Objective.settle_on``).
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, Field

from viapoint.env.problem.verdict import JOINT_TOLERANCE
from viapoint.optimizers.clearance import clearance_projection
from viapoint.optimizers.goals import clear_goal_configurations
from viapoint.optimizers.methods import quasi_newton
from viapoint.optimizers.objective import Objective, Stop
from viapoint.optimizers.peers.motion import peer_design
from viapoint.optimizers.route import plan_route

__all__ = ["RATE_LIMITS", "ROUTE_SEED", "SLOW_DOWNS", "RestorationOptions", "restore", "route_design"]


class RestorationOptions(BaseModel):
    """The restoration's options.  ``cmaes-bfgs``'s options inherit them beside the polish's
    (``BFGSStepOptions``), and the stages here polish with those."""

    restoration: bool = Field(True, description="restore feasibility from an infeasible best plan")
    hold_clearance: bool = Field(True, description="where the plan collides, first the nearest plan that keeps "
                                 "each obstacle within 2 cm of it 1 mm off (SLSQP, see clearance.py)")
    route: bool = Field(True, description="plan a collision-free route where the plan collides: where the "
                        "first search ends in collision, the first polish starts from it; a restoration from another")
    restoration_share: float = Field(0.15, gt=0, lt=1, description="share of the budget kept for restoring "
                                     "(twice it where the first search's best collides and no route gets out of it)")
    restoration_weight: float = Field(100.0, gt=1, le=1e6, description="obstacle weight factor while restoring")


def route_design(objective: Objective, z: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray | None, str]:
    """A collision-free route from the start to the goal's clear inverse-kinematics solutions
    nearest the end of box point z (``route.plan_route``), timed and fitted as a peer's path
    (``peer_design``), as a box point; and how it was found (None, "" where no route is)."""
    problem = objective.problem
    final = problem.layout.decode(z)[-problem.dof:]
    path, extensions = plan_route(problem, clear_goal_configurations(problem, final, [final])[:ROUTE_GOALS], rng)
    if path is None:
        return None, ""
    try:
        design = problem.layout.encode(peer_design(problem, path).x)
    except ValueError:  # no timing within the limits
        return None, ""
    how = "the straight line" if extensions == 0 else f"RRT-Connect in {extensions} extensions"
    return design, f"a planned route ({how}, {len(path)} waypoints)"


def restore(objective: Objective, options: RestorationOptions, seed: int) -> str:
    """From an infeasible best plan: past rate limits only, run it slower (``_slow_down``); past
    a joint limit only, its via points moved off it (``_pull_inside``); grazing obstacles, the
    nearest plan that holds them off (``_restore_grazing``); in collision still, start again
    along a planned route (``_restore_route``), and where it still collides, minimise with the
    obstacle term weighted up and polish there with the problem's weights; past a limit still,
    minimise with every criterion weighted down (the limit penalty, in effect, up) and settle
    on that plan."""
    weights = objective.problem.weights
    message = _slow_down(objective) or _pull_inside(objective)
    if "goal" in objective.best_violations():
        message = _restore_goal(objective, options)
    if "collision" in objective.best_violations() and weights["obstacle"] > 0 and options.hold_clearance:
        message = _restore_grazing(objective) or message
    if "collision" in objective.best_violations() and weights["obstacle"] > 0 and options.route:
        message = _restore_route(objective, options, seed) or message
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

    def slowed(stretch: float) -> np.ndarray:
        return problem.layout.encode(problem.layout.retimed(x, min(duration * stretch, longest)))

    return _first_settled(objective, (
        (slowed(stretch), f"settled on the plan run {100 * (stretch - 1):.2g} % slower, within the limits")
        for stretch in SLOW_DOWNS))


def _first_settled(objective: Objective, candidates) -> str:
    """The message of the first of ``candidates`` (box point, message; tried in order, formed as
    they are tried) that the run settles on (``Objective.settle_on``); "" where none is, or the
    budget ends first."""
    try:
        for z, message in candidates:
            if objective.settle_on(z):
                return message
    except Stop as stop:
        if stop.reason != "budget":
            raise
    return ""


#: How far the via points are moved towards the middle of each joint's range, in units of the
#: plan's largest excess over a joint limit, least first.
PULLS = (1.0, 1.5, 2.0, 3.0, 5.0, 10.0, 30.0)
#: Largest excess (rad) taken for the limit penalty's slack; beyond it, the limits stage restores.
PULL_MAXIMUM = 1e-3


def _pull_inside(objective: Objective) -> str:
    """A best plan past a joint limit only, and by no more than the limit penalty lets through
    (``PULL_MAXIMUM``: a plan pressed on a limit pokes out between its knots): its via points
    moved towards the middle of each joint's range by the least of ``PULLS`` times that excess
    that passes the verdict, and settled on (its path, clearance and cost are as they were to
    within that, a fraction of a milliradian)."""
    problem = objective.problem
    if objective.best_violations() != ["joint_limit"]:
        return ""
    x = problem.layout.decode(objective.best_z)
    excess = max(float(problem.report(x).metrics["joint_limit_violation_rad"]), JOINT_TOLERANCE)  # the verdict's
    if excess > PULL_MAXIMUM:
        return ""
    times, vias, duration, final = problem.layout.split(x)
    middle = problem.limits.mean(axis=1)

    def pulled(pull: float) -> np.ndarray:
        moved = vias - np.sign(vias - middle) * np.minimum(pull * excess, np.abs(vias - middle))
        return problem.layout.encode(problem.layout.join(times, moved, duration, final))

    return _first_settled(objective, (
        (pulled(pull), f"settled on the plan with its via points {pull * excess:.2g} rad off the joint limits")
        for pull in PULLS))


def _restore_goal(objective: Objective, options: RestorationOptions) -> str:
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


def _restore_grazing(objective: Objective) -> str:
    """A plan that grazes obstacles moved off them (``clearance.clearance_projection``) and settled
    on the first of its candidates that passes the verdict."""
    candidates = clearance_projection(objective, objective.best_z)
    if objective.best_violations():  # else a point of the polish is the cheapest and passes already
        _first_settled(objective, ((z, "") for z in candidates))
    return "" if objective.best_violations() else "restored clearance: the nearest obstacles held off (SLSQP)"


#: The goal's solutions, nearest the plan's end first, that a goal restoration tries.
GOAL_CANDIDATES = 2


def _restore_route(objective: Objective, options: RestorationOptions, seed: int) -> str:
    """A plan still in collision has committed to a route through an obstacle: from a route
    planned to the goal solutions nearest its end (``route_design``), minimise with the obstacle
    term weighted up, polish on the problem's weights, and settle on the first of those (or the
    route's own plan) that passes the verdict."""
    start, how = route_design(objective, objective.best_z, np.random.default_rng(seed + ROUTE_SEED + 1))
    if start is None:
        return ""
    weights = objective.problem.weights
    restoring = {**weights, "obstacle": weights["obstacle"] * options.restoration_weight}
    restored = _stage(objective, restoring, options, "restoration (route)", start)
    polished = _stage(objective, weights, options, "restoration (route, polish)", restored)
    if any(z is not None and objective.settle_on(z) for z in (polished, restored, start)):
        return f"restored clearance along {how}"
    return ""


#: Offsets the route planner's seed from the run's, so that its draws are its own.
ROUTE_SEED = 7919
#: The goal's clear inverse-kinematics solutions, nearest the plan's end first, a route may end at.
ROUTE_GOALS = 8


def _stage(objective: Objective, weights: dict, options: RestorationOptions, name: str,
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
