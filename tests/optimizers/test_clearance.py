"""The restoration of a plan that grazes an obstacle: the nearest plan that keeps it off."""

from __future__ import annotations

import numpy as np
import pytest

from viapoint.optimizers import Objective, minimize
from viapoint.optimizers.clearance import MARGIN, NEAR, clearance_projection
from viapoint.optimizers.hybrid import CMAESBFGSOptions
from viapoint.optimizers.restoration import restore


def _clearance(problem, z: np.ndarray) -> float:
    return float(problem.evaluate_batch_normalized(z[None], clip=False).metrics["clearance_m"][0])


@pytest.fixture(scope="module")
def grazing(two_link):
    """A two-link plan 3 mm into an obstacle: on the segment from a feasible plan to the initial
    one (22 mm in), found by bisection."""
    feasible = minimize(two_link, "bfgs", budget=1500, seed=0).z
    initial = two_link.layout.encode(two_link.initial_x)
    assert _clearance(two_link, feasible) > 0 > _clearance(two_link, initial)
    inside, outside = 1.0, 0.0
    for _ in range(40):
        middle = 0.5 * (inside + outside)
        if _clearance(two_link, feasible + middle * (initial - feasible)) > -3e-3:
            outside = middle
        else:
            inside = middle
    z = feasible + inside * (initial - feasible)
    assert _clearance(two_link, z) == pytest.approx(-3e-3, abs=1e-6)
    return z


def test_a_grazing_plan_is_moved_off_the_obstacle_by_a_little(two_link, grazing):
    objective = Objective(two_link, budget=500)
    candidates = clearance_projection(objective, grazing)
    assert candidates and objective.evaluations <= 250  # half the budget at most
    first = candidates[0]
    batch = two_link.evaluate_batch_normalized(first[None], clip=False)
    assert not [name for name, mask in two_link.violations(batch).items() if mask[0]]
    assert two_link.obstacle_clearances(batch)[0].min() >= MARGIN - 1e-6
    assert np.max(np.abs(first - grazing)) < 0.02  # millimetres of clearance, not another route


def test_a_plan_deep_in_an_obstacle_is_left_to_the_route(two_link):
    initial = two_link.layout.encode(two_link.initial_x)
    assert _clearance(two_link, initial) < -NEAR
    objective = Objective(two_link, budget=500)
    assert clearance_projection(objective, initial) == []
    assert objective.evaluations == 1


@pytest.mark.parametrize("hold", [True, False])
def test_the_restoration_holds_a_grazing_plan_off_first(two_link, grazing, hold):
    objective = Objective(two_link, budget=400)
    objective(grazing)
    assert "collision" in objective.best_violations()
    message = restore(objective, CMAESBFGSOptions(route=False, hold_clearance=hold), seed=0)
    assert ("held off" in message) is hold
    if hold:
        assert not objective.best_violations()
