"""A polish that holds the spline's exact limits as constraints: SLSQP on the exact gradient.

A plan that minimises time ends pressed on its velocity, acceleration or jerk limits, in
several pieces and joints at once.  The cost holds those limits by a stiff quadratic
penalty (``criteria.limit_penalty``): near such a plan its curvature along a knot time is
about 7e9 in box units where the time term's is about 1 (iiwa-reach avoid), and BFGS's
line searches cross that valley in a dozen evaluations each ("precision loss").  SLSQP
takes each piece's peak (``limits.piece_peaks``) as an inequality constraint instead and
walks along the limits.  The constraints read only the spline (no dynamics, no distances):
their Jacobian is a forward difference of one batched call, and their evaluations are not
counted in the budget.  SLSQP is driven one request at a time (``stepped``, ``polishes``): its
line search's steps are scored at one evaluation each, the adjoint runs where an iteration asks
the gradient, the constraints at a point just scored are read off that evaluation's designs and
splines, and the polishes of several starts run side by side, their requests in one batch.
The torque and torque-rate limits, which need the dynamics, stay in the penalty.  After
SLSQP, a plan that presses on no spline limit is run uniformly faster until it does, where
that lowers the cost (``pressed_on_limits``; pressed before SLSQP too, the plans of the four
avoid variants, 3 seeds each, were as often costlier as cheaper).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from viapoint.env import Problem
from viapoint.env.core.spline import spline_coefficients
from viapoint.env.problem.evaluation import BatchEvaluation
from viapoint.env.problem.limits import piece_peaks
from viapoint.optimizers.methods import QuasiNewtonOptions, quasi_newton
from viapoint.optimizers.objective import BUDGET_SPENT, Objective
from viapoint.optimizers.polishes import Constraints, polish_side_by_side

__all__ = ["CONSTRAINED_QUANTITIES", "JACOBIAN_STEP", "ORDERS", "constrained_polish", "limit_constraint",
           "limit_constraints", "polish_constraints", "pressed_on_limits", "slsqp"]

#: The limits the polish holds as constraints, those exact on the spline's pieces, with their
#: order in T: run uniformly 1 / s times faster, a plan's velocities grow by s, its
#: accelerations by s^2, its jerks by s^3.
ORDERS = {"velocity": 1, "acceleration": 2, "jerk": 3}
CONSTRAINED_QUANTITIES = tuple(ORDERS)
#: The forward-difference step of the constraints' Jacobian, in box units.
JACOBIAN_STEP = 1e-7


def limit_constraints(problem: Problem) -> Callable[[np.ndarray], np.ndarray] | None:
    """``g(Z) -> (B, C)``: ``1 - peak / limit`` of every piece, joint and limited quantity of
    ``CONSTRAINED_QUANTITIES`` at box points Z (B, D), as evaluated (on-goal projection
    included); >= 0 within the limits.  None where the problem limits none of them."""
    limits = _limits(problem)
    if not limits:
        return None

    def margins(Z: np.ndarray) -> np.ndarray:
        _, _, peaks = _design_peaks(problem, np.atleast_2d(Z))
        return _margins(peaks, limits)

    return margins


def _limits(problem: Problem) -> dict[str, np.ndarray]:
    return {name: problem.actuator_limits[name] for name in CONSTRAINED_QUANTITIES
            if problem.actuator_limits[name] is not None}


def _margins(peaks: dict[str, np.ndarray], limits: dict[str, np.ndarray]) -> np.ndarray:
    """(B, C) ``1 - peak / limit`` of each piece's peaks (``limits.piece_peaks``) under ``limits``."""
    return np.concatenate([(1.0 - peaks[name] / limit).reshape(len(peaks[name]), -1)
                           for name, limit in limits.items()], axis=1)


def _design_peaks(problem: Problem, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Box points Z (B, D) as evaluated (on-goal projection included): their designs X, knot
    times (B, m + 2) and each piece's peaks (``limits.piece_peaks``, (B, P, n) each)."""
    X = problem.design(problem.layout.decode(Z, clip=False))
    times, positions = problem.layout.knots_batch(X, problem.start)
    return X, times, piece_peaks(spline_coefficients(times, positions), times)


def limit_constraint(problem: Problem) -> dict | None:
    """``limit_constraints`` as one of scipy SLSQP's inequality constraints at a box point, with its
    Jacobian by forward differences (one batched call); None where the problem limits none."""
    margins = limit_constraints(problem)
    if margins is None:
        return None
    steps = JACOBIAN_STEP * np.eye(problem.layout.size)

    def jacobian(z: np.ndarray) -> np.ndarray:
        values = margins(np.vstack([z, z + steps]))
        return ((values[1:] - values[0]) / JACOBIAN_STEP).T

    return {"type": "ineq", "fun": lambda z: margins(z[None])[0], "jac": jacobian}


def polish_constraints(problem: Problem) -> Constraints | None:
    """``limit_constraints`` for ``polishes``: also read off an evaluation's rows (the design and
    spline it formed: SLSQP asks the constraints where it has just scored the cost); None where
    the problem limits none of them."""
    margins = limit_constraints(problem)
    if margins is None:
        return None
    limits = _limits(problem)

    def from_batch(batch: BatchEvaluation) -> np.ndarray:
        times, _ = problem.layout.knots_batch(batch.x, problem.start)
        return _margins(piece_peaks(batch.raw.coefficients, times), limits)

    count = margins(np.zeros((1, problem.layout.size))).shape[1]
    return Constraints(count, margins, from_batch, JACOBIAN_STEP)


def slsqp(objective: Objective, starts: Sequence[np.ndarray], constraints: Constraints | None,
          options: QuasiNewtonOptions, race: int | None = None) -> str:
    """SLSQP in the box on the objective's exact gradient with ``constraints``, from each of
    ``starts`` side by side (``polishes``), until each converges, is left behind (``race``) or
    the objective's budget ends; scipy's message of the polish that ended cheapest."""
    polishes = polish_side_by_side(objective, starts, constraints, options.gtol**2, race)
    return min(polishes, key=lambda polish: polish.best).message or BUDGET_SPENT


def constrained_polish(objective: Objective, starts: Sequence[np.ndarray], options: QuasiNewtonOptions,
                       race: int | None = None) -> str:
    """SLSQP in the box on the objective's exact gradient from each of ``starts`` side by side,
    the problem's ``limit_constraints`` held; the message of the cheapest.  Where the problem has
    no such limits, or the objective is a stage on other weights, BFGS (``methods.quasi_newton``)
    from each in turn instead."""
    constraints = polish_constraints(objective.problem)
    if constraints is None or objective.weights is not None:
        return [quasi_newton(objective, z0, options, bounded=False) for z0 in starts][-1]
    end = objective.budget
    objective.budget = end - 2  # for the press after SLSQP
    try:
        message = slsqp(objective, starts, constraints, options, race)
    finally:
        objective.budget = end
    if objective.best_z is not None:
        pressed_on_limits(objective, objective.best_z)
    return message


def pressed_on_limits(objective: Objective, z: np.ndarray) -> np.ndarray:
    """``z`` run uniformly faster until its first spline limit binds, where that lowers the cost
    (two evaluations: both points), else ``z``.  The path and the samples' configurations stay, so the obstacle
    and position terms do too; where the time is weighted and no limit binds, as a polish cut
    short on a cost its obstacle term dominates leaves a plan (panda-can avoid: 5 % from its
    nearest limit), the time term falls.  The torque limits are the cost's to weigh."""
    problem = objective.problem
    X, times, peaks = _design_peaks(problem, z[None])
    speedup = min(float(np.max(peaks[name] / problem.actuator_limits[name])) ** (-1.0 / order)
                  for name, order in ORDERS.items() if problem.actuator_limits[name] is not None)
    duration = max(times[0, -1] / speedup, problem.layout.duration_range[0])
    if speedup <= 1.0 or duration >= times[0, -1]:
        return z
    faster = problem.layout.encode(problem.layout.retimed(X[0], duration))
    return faster if objective(faster) < objective(z) else z
