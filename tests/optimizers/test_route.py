"""The route a run in collision starts again from: off every obstacle, reproducible, and honest
where there is none; and the clear test under it, held against the exact distances."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from viapoint.env import Problem
from viapoint.optimizers.goals import clear_goal_configurations
from viapoint.optimizers.route import RESOLUTION, clear_segment, plan_route


@pytest.fixture(scope="module")
def shelf():
    with Problem("panda-shelf", variant="avoid") as problem:
        yield problem


def _poses(problem: Problem):
    return problem.obstacle_centres(), problem.obstacle_rotations()


@pytest.mark.parametrize("fixture", ["shelf", "iiwa"])
def test_the_clear_test_is_the_sign_of_the_exact_distances(fixture, request):
    """``clear`` skips the exact distance wherever the enclosing capsules clear an obstacle;
    its answer is still ``distances(...).min() > 0`` state by state, and ``first_collision``
    the first state where that fails."""
    problem = request.getfixturevalue(fixture)
    low, high = problem.limits.T
    states = np.random.default_rng(4).uniform(low, high, (600, problem.dof))
    exact = problem.evaluator.distances(states, *_poses(problem)).min(axis=1) > 0
    assert 0 < exact.sum() < len(states)  # both kinds are there to tell apart
    np.testing.assert_array_equal(problem.evaluator.clear(states, *_poses(problem)), exact)
    assert problem.evaluator.first_collision(states, *_poses(problem)) == int(np.argmin(exact))
    assert problem.evaluator.first_collision(states[exact], *_poses(problem)) == -1


def test_a_route_keeps_off_every_obstacle_and_ends_on_a_goal(shelf):
    """Goals none of which the straight line reaches: RRT-Connect's route, shortcut, from the
    start to one of them, every segment clear on the exact distances at the checked spacing,
    and the same route again for the same seed."""
    final = shelf.initial_x[-shelf.dof:]
    goals = clear_goal_configurations(shelf, final, [final])
    goals = goals[[not clear_segment(shelf, shelf.start, g, _poses(shelf)) for g in goals]][:4]
    assert len(goals) == 4
    path, extensions = plan_route(shelf, goals, np.random.default_rng(0))
    assert path is not None and extensions > 0
    np.testing.assert_array_equal(path[0], shelf.start)
    assert np.min(np.linalg.norm(goals - path[-1], axis=1)) == 0.0
    for a, b in itertools.pairwise(path):
        count = int(np.ceil(np.linalg.norm(b - a) / RESOLUTION))
        states = a + np.linspace(0.0, 1.0, count + 1)[:, None] * (b - a)
        assert shelf.evaluator.distances(states, *_poses(shelf)).min() > 0.0
    again, _ = plan_route(shelf, goals, np.random.default_rng(0))
    np.testing.assert_array_equal(again, path)


def test_a_straight_line_that_is_clear_is_the_route(shelf):
    final = shelf.initial_x[-shelf.dof:]
    goals = clear_goal_configurations(shelf, final, [final])
    reachable = [g for g in goals if clear_segment(shelf, shelf.start, g, _poses(shelf))]
    path, extensions = plan_route(shelf, np.array(reachable[:1]), np.random.default_rng(0))
    assert extensions == 0
    np.testing.assert_array_equal(path, [shelf.start, reachable[0]])


def test_there_is_no_route_to_a_goal_inside_an_obstacle(shelf):
    low, high = shelf.limits.T
    states = np.random.default_rng(5).uniform(low, high, (400, shelf.dof))
    inside = states[~shelf.evaluator.clear(states, *_poses(shelf))][:3]
    assert plan_route(shelf, inside, np.random.default_rng(0)) == (None, 0)
