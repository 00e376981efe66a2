"""Restoring a plan that grazes obstacles: the nearest plan that keeps them off.

A plan that ends in collision by millimetres (MBM's cage: a grasp between bars) is most often
not a route through an obstacle but a good route pressed a little too close.  The cost prices
closeness smoothly, and a polish that trades it against time and power stops where the trade
balances, which can be inside an obstacle's hull.  Weighting the obstacle term up moves the
whole plan; what it needs is a few millimetres.  So SLSQP finds the nearest box point (least
squares) at which each obstacle nearer than ``NEAR`` at the start is ``MARGIN`` off, on the
exact adjoint gradient of its clearance (``Problem.clearance_gradients_normalized``), with the
spline's velocity, acceleration and jerk limits held as in ``constrained``.  Its distance is
quadratic with unit curvature, which SLSQP's first quasi-Newton model is exactly; the cost,
whose stiff limit penalties it is not (curvatures to 1e10), would send its first steps far off.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from viapoint.env import INFEASIBLE_COST
from viapoint.env.problem.evaluation import BatchEvaluation
from viapoint.optimizers.constrained import limit_constraint
from viapoint.optimizers.objective import Objective, Stop

__all__ = ["CANDIDATES", "MARGIN", "NEAR", "clearance_projection"]

#: Obstacles nearer than this (m) at the start are held off; the others are far enough that the
#: few millimetres the plan moves do not bring them into play.
NEAR = 0.02
#: How far (m) each held obstacle is kept: the verdict's dense grid sees minima between the
#: cost grid's samples, which this covers.
MARGIN = 1e-3
#: The points of a projection offered to the verdict: the cheapest that keep the obstacles off.
CANDIDATES = 3
#: SLSQP's tolerance on the squared distance (box units): far below a millimetre's move.
TOLERANCE = 1e-12
#: Most SLSQP iterations: a projection that has not converged in these cycles between the
#: faces and samples where a clearance is not smooth, and its candidates are all it will give.
ITERATIONS = 30


def clearance_projection(objective: Objective, z0: np.ndarray) -> list[np.ndarray]:
    """The box points nearest ``z0`` that keep each obstacle nearer than ``NEAR`` there ``MARGIN``
    off and the spline's limits, by SLSQP within half the budget left: the ``CANDIDATES``
    cheapest points it scored that keep them (then those off them by less), its end last
    (none where no obstacle is near, or one is deeper than ``NEAR`` in the plan: a route through
    it, which ``restoration``'s planned route restores)."""
    problem = objective.problem
    end = objective.budget
    objective.budget = objective.evaluations + (end - objective.evaluations) // 2
    z0 = np.clip(np.asarray(z0, dtype=float), -1.0, 1.0)
    scored: dict[bytes, BatchEvaluation | None] = {}
    kept: list[tuple[float, float, np.ndarray]] = []  # (within the margin, cost, point)

    def batch_at(z: np.ndarray) -> BatchEvaluation | None:
        key = z.tobytes()
        if key not in scored:
            scored.clear()  # SLSQP asks for a point's constraints and their Jacobian together
            value, (source, row) = objective.scored(z)
            scored[key] = source.take([row]) if isinstance(source, BatchEvaluation) and value < INFEASIBLE_COST \
                else None
        return scored[key]

    ending = z0
    try:
        start = batch_at(z0)
        clearances = np.full(1, -np.inf) if start is None else problem.obstacle_clearances(start)[0]
        near = np.flatnonzero(clearances < NEAR).tolist()
        if not near or np.min(clearances) <= -NEAR:  # deep in an obstacle: a route's to restore
            return []

        def margins(z: np.ndarray) -> np.ndarray:
            batch = batch_at(z)
            if batch is None:
                return np.full(len(near), -1.0)
            clearances = problem.obstacle_clearances(batch)[0, near]
            if np.all(clearances > 0.0):  # off them on the cost grid: the verdict may take it
                kept.append((float(np.min(clearances) < MARGIN), float(batch.objective[0]), z.copy()))
            return clearances - MARGIN

        def jacobian(z: np.ndarray) -> np.ndarray:
            batch = batch_at(z)
            return np.zeros((len(near), len(z))) if batch is None else \
                problem.clearance_gradients_normalized(batch, z, near)

        constraints = [{"type": "ineq", "fun": margins, "jac": jacobian}]
        limits = limit_constraint(problem)
        if limits is not None:
            constraints.append(limits)
        ending = minimize(lambda z: (0.5 * np.sum((z - z0) ** 2), z - z0), z0, jac=True, method="SLSQP",
                          bounds=[(-1.0, 1.0)] * len(z0), constraints=constraints,
                          options={"maxiter": ITERATIONS, "ftol": TOLERANCE},
                          callback=lambda *_: objective.iteration_done()).x  # progress, and a cancel
    except Stop as stop:
        if stop.reason != "budget":
            raise
    finally:
        objective.budget = end
    return [z for *_, z in sorted(kept, key=lambda entry: entry[:2])[:CANDIDATES]] + [ending]
