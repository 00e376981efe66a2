"""Seeds fix results; the parallel population path equals the serial one."""

from __future__ import annotations

import numpy as np
import pytest

from viapoint.optimizers import ProblemCache, SolveRequest, minimize, solve


def test_same_seed_same_result(elbow):
    first = minimize(elbow, "cmaes", budget=400, seed=7)
    second = minimize(elbow, "cmaes", budget=400, seed=7)
    other = minimize(elbow, "cmaes", budget=400, seed=8)
    np.testing.assert_array_equal(first.x, second.x)
    assert first.history == second.history
    assert not np.array_equal(first.x, other.x)


def test_bfgs_is_deterministic(two_link):
    a, b = (minimize(two_link, "bfgs", budget=300) for _ in range(2))
    np.testing.assert_array_equal(a.x, b.x)


def test_parallel_population_evaluation_equals_serial(elbow):
    serial = minimize(elbow, "cmaes", budget=300, seed=2, options={"workers": 1})
    parallel = minimize(elbow, "cmaes", budget=300, seed=2, options={"workers": 2})
    np.testing.assert_array_equal(serial.x, parallel.x)
    assert serial.history == parallel.history


@pytest.mark.parametrize("body", [
    {"scenario": "paper-elbow", "variant": "test2", "optimizer": {"name": "bfgs"}},
    {"scenario": "panda-shelf", "variant": "avoid", "budget": 400},  # the mesh check moves no obstacle back wrong
])
def test_a_problem_reused_from_the_cache_gives_the_result_of_a_fresh_one(body):
    request = SolveRequest.model_validate(body)
    cache = ProblemCache(size=1)
    try:
        first = solve(request, problem=cache.get(request))
        problem = cache.get(request)
        second = solve(request, problem=problem)
        assert cache.get(request) is problem  # reused, not built again
    finally:
        cache.close()
    fresh = solve(request)
    for result in (second, fresh):
        assert result["design_vector"] == first["design_vector"]
        assert result["objective"] == first["objective"] and result["history"] == first["history"]
        assert result["metrics"] == first["metrics"]


def test_the_cache_keeps_the_last_problems_and_closes_the_others():
    cache = ProblemCache(size=1)
    elbow = SolveRequest(scenario="paper-elbow", variant="test2")
    try:
        first = cache.get(elbow)
        reseeded = SolveRequest(scenario="paper-elbow", variant="test2", seed=5)
        assert cache.get(reseeded) is first  # the seed is the run's, not the problem's
        other = cache.get(SolveRequest(scenario="paper-elbow", variant="test2", samples=50))
        assert other is not first and first.scene.client is None  # evicted and closed
        assert other.scene.client is not None
    finally:
        cache.close()
