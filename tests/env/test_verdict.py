"""The verdict: one definition, its tolerances, and what it tells a user."""

from __future__ import annotations

import numpy as np
import pytest

from viapoint.env.problem.verdict import JOINT_TOLERANCE, judge

CLEAN = {"clearance_m": 0.2, "ee_error_m": 2e-4, "joint_limit_violation_rad": 0.0}


def test_a_clean_plan_is_feasible():
    verdict = judge(CLEAN, 1e-3)
    assert verdict.feasible and verdict.violations == [] and verdict.summary() == "feasible"


@pytest.mark.parametrize(
    ("change", "violation", "words"),
    [
        ({"clearance_m": -0.024}, "collision", "clearance -0.024 m"),
        ({"ee_error_m": 2.9e-3}, "goal", "end-effector error 2.9 mm >= 1 mm"),
        ({"joint_limit_violation_rad": 10 * JOINT_TOLERANCE}, "joint_limit", "beyond a joint limit"),
        ({"velocity_limit_violation": 0.05}, "velocity_limit", "5 % above the limit"),
        ({"torque_limit_violation": 0.2}, "torque_limit", "20 % above the limit"),
    ],
)
def test_each_violation_is_named_with_its_figure(change, violation, words):
    verdict = judge(CLEAN | change, 1e-3)
    assert not verdict.feasible and verdict.violations == [violation]
    assert verdict.summary() == f"infeasible: {violation} ({verdict.reasons[0]})" and words in verdict.reasons[0]


def test_the_goal_tolerance_is_the_scenarios():
    assert judge(CLEAN | {"ee_error_m": 2e-3}, 5e-3).feasible


def test_a_collision_between_cost_samples_suggests_more_samples():
    verdict = judge(CLEAN | {"clearance_m": -0.01}, 1e-3, cost_grid={"clearance_m": 0.02}, samples=5)
    assert "between cost samples" in verdict.reasons[0] and "N = 5" in verdict.reasons[0]
    assert "more samples" in verdict.reasons[0]


def test_scenarios_without_obstacles_have_no_collision():
    assert judge(CLEAN | {"clearance_m": None}, 1e-3).feasible


@pytest.mark.parametrize("optimizer", ["bfgs", "lbfgsb", "cmaes", "nelder-mead", "random"])
def test_no_optimizer_returns_worse_than_its_start(optimizer):
    """On the cost grid the optimiser minimised, whatever the grid (here a coarse N = 5)."""
    from viapoint.env import Problem
    from viapoint.optimizers import minimize

    with Problem("paper-two-link", variant="test2", samples=5) as problem:
        result = minimize(problem, optimizer, budget=40, seed=3)
        start = problem.evaluate(problem.initial_x).objective
        assert result.objective <= start
        assert problem.evaluate(result.x).objective == pytest.approx(result.objective, rel=1e-12)
        assert np.all(np.abs(result.z) <= 1)


@pytest.mark.parametrize(("column", "tolerated"), [("joint_limit_violation_rad", 1e-5),
                                                   ("velocity_limit_violation", 1e-4),
                                                   ("torque_limit_violation", 1e-4)])
def test_the_limit_tolerances_are_the_documented_ones(column, tolerated):
    """docs/problem.md: the verdict tolerates 1e-5 rad beyond a joint limit and 0.01 % beyond a
    velocity or torque limit, and no more (the figures are written here, not read from the code)."""
    assert judge(CLEAN | {column: 0.99 * tolerated}, 1e-3).feasible
    assert not judge(CLEAN | {column: 1.01 * tolerated}, 1e-3).feasible
