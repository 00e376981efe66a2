"""Seeds fix results; the parallel population path equals the serial one."""

from __future__ import annotations

import numpy as np

from viapoint.optimizers import minimize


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
