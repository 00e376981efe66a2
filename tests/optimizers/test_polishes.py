"""SLSQP one request at a time, and polishes side by side: the same iterates as scipy's own
loop, each polish the same path as alone, one batch per step, the race's losers dropped."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize as scipy_minimize

from viapoint.env import Problem
from viapoint.optimizers.constrained import polish_constraints
from viapoint.optimizers.objective import BUDGET_SPENT, Objective, Stop
from viapoint.optimizers.polishes import LEFT_BEHIND, polish_side_by_side
from viapoint.optimizers.stepped import SteppedSLSQP

FTOL = 1e-10


def _rosenbrock(x: np.ndarray) -> tuple[float, np.ndarray]:
    value = float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))
    gradient = np.zeros_like(x)
    gradient[:-1] = -400.0 * x[:-1] * (x[1:] - x[:-1] ** 2) - 2.0 * (1.0 - x[:-1])
    gradient[1:] += 200.0 * (x[1:] - x[:-1] ** 2)
    return value, gradient


def _disc(x: np.ndarray) -> np.ndarray:
    return np.array([0.8 - x @ x, x[0] - 0.1])


def _disc_jacobian(x: np.ndarray) -> np.ndarray:
    return np.vstack([-2.0 * x, np.eye(len(x))[0]])


def test_the_stepped_routine_walks_scipys_iterates_to_the_bit():
    """Rosenbrock's function in [-1, 1]^4 inside a disc and a half-space: driven one request at a
    time, SLSQP ends where ``scipy.optimize.minimize`` ends, with its message, its iteration count
    and as many values and gradients asked."""
    x0 = np.array([-0.5, 0.3, 0.2, -0.4])
    reference = scipy_minimize(lambda x: _rosenbrock(x)[0], x0, jac=lambda x: _rosenbrock(x)[1], method="SLSQP",
                               bounds=[(-1.0, 1.0)] * 4, options={"maxiter": 10**6, "ftol": FTOL},
                               constraints=[{"type": "ineq", "fun": _disc, "jac": _disc_jacobian}])
    routine, values, gradients = SteppedSLSQP(x0, 2, FTOL), 0, 0
    while routine.wants is not None:
        x = routine.point
        if routine.wants == "value":
            values += 1
            routine.tell_value(_rosenbrock(x)[0], _disc(x))
        else:
            gradients += 1
            routine.tell_gradient(_rosenbrock(x)[1], _disc_jacobian(x))
    np.testing.assert_array_equal(routine.x, reference.x)
    assert (routine.message, routine.iterations) == (reference.message, reference.nit)
    assert (values, gradients) == (reference.nfev, reference.njev)
    assert reference.success and _disc(reference.x).min() > -1e-9 and _disc(reference.x)[0] < 1e-6  # on the disc


def _starts(problem: Problem, count: int) -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    z0 = problem.layout.encode(problem.initial_x)
    return [np.clip(z0 + rng.normal(0.0, 0.1, z0.size), -1.0, 1.0) for _ in range(count)]


def test_polishes_side_by_side_each_walk_their_path_alone_in_one_batch_a_step(monkeypatch):
    """Three polishes of the two-link arm under its velocity limits side by side: each ends on the
    plan, with the message, it ends on alone, the evaluations are the three runs' together, and
    the values were asked in batches of up to three rows."""
    with Problem("paper-two-link", variant="test1-limits") as problem:
        constraints, starts = polish_constraints(problem), _starts(problem, 3)
        alone = []
        for start in starts:
            objective = Objective(problem, budget=10**6)
            polish = polish_side_by_side(objective, [start], constraints, FTOL)[0]
            alone.append((polish.best, polish.message, objective.evaluations))
        rows = []
        scored_rows = Objective.scored_rows

        def recorded(self, Z):
            rows.append(len(Z))
            return scored_rows(self, Z)

        monkeypatch.setattr(Objective, "scored_rows", recorded)
        reports = []
        objective = Objective(problem, budget=10**6, callback=reports.append)
        together = polish_side_by_side(objective, starts, constraints, FTOL)
    assert [(polish.best, polish.message) for polish in together] == [(best, message) for best, message, _ in alone]
    assert len(reports) == sum(polish.routine.iterations for polish in together)  # each iteration heard once
    assert objective.evaluations == sum(evaluations for *_, evaluations in alone)
    assert max(rows) == 3 and objective.best_objective == min(best for best, *_ in alone)
    assert all(message == "Optimization terminated successfully" for _, message, _ in alone)


def test_the_race_keeps_the_cheapest_polish_and_drops_the_others():
    """With a race of 30 values, the polish that leads then runs on alone, on the same path as
    alone; the others end there, left behind, and the run spends less than without the race."""
    with Problem("paper-two-link", variant="test1-limits") as problem:
        constraints, starts = polish_constraints(problem), _starts(problem, 3)
        full = Objective(problem, budget=10**6)
        polish_side_by_side(full, starts, constraints, FTOL)
        raced = Objective(problem, budget=10**6)
        polishes = polish_side_by_side(raced, starts, constraints, FTOL, race=30)
        leaders = [polish for polish in polishes if polish.message != LEFT_BEHIND]
        assert len(leaders) == 1 and all(polish.values == 30 for polish in polishes if polish.message == LEFT_BEHIND)
        leader = leaders[0]
        assert leader.values > 30 and leader.best == min(polish.best for polish in polishes)
        alone = Objective(problem, budget=10**6)
        assert polish_side_by_side(alone, [starts[polishes.index(leader)]], constraints, FTOL)[0].best == leader.best
        assert raced.evaluations < full.evaluations


def test_side_by_side_polishes_end_together_where_the_budget_ends_and_a_cancellation_ends_them():
    with Problem("paper-two-link", variant="test1-limits") as problem:
        constraints, starts = polish_constraints(problem), _starts(problem, 3)
        objective = Objective(problem, budget=40)
        polishes = polish_side_by_side(objective, starts, constraints, FTOL)
        assert all(polish.message == BUDGET_SPENT for polish in polishes) and objective.evaluations <= 40
        iterations = []
        cancelling = Objective(problem, budget=10**6, callback=lambda progress: iterations.append(1) or
                               len(iterations) == 5)
        with pytest.raises(Stop, match="cancelled"):
            polish_side_by_side(cancelling, starts, constraints, FTOL)
        assert len(iterations) == 5
