"""Epsilon-constraint fronts: held durations, the knot-insertion start, dominance, hypervolume."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from viapoint.env import Problem
from viapoint.experiments.fronts import hypervolume
from viapoint.optimizers.front import FrontRequest, _chebyshev_knots, embedded, non_dominated, resampled, solve_front
from viapoint.optimizers.registry import minimize

WEIGHTS = {"obstacle": 0.001, "time": 0.0, "power": 1.0, "position": 1.0}
BUDGET = 400


@pytest.fixture(scope="module")
def small_front():
    request = FrontRequest(scenario="paper-two-link", weights=WEIGHTS, via_points=1, durations=[12.0, 6.0, 8.5],
                           restarts=0, budget=BUDGET, optimizer={"name": "bfgs"})  # as the cold starts below
    return request, solve_front(request)


def test_each_point_holds_its_duration_and_the_front_falls_with_it(small_front):
    request, result = small_front
    points = result["points"]
    assert [p["duration_s"] for p in points] == sorted(request.durations)
    assert [p["design_vector"][3] for p in points] == sorted(request.durations)  # [t1, q1 (2), T, qf (2)]
    assert all(p["feasible"] for p in points)
    f3 = [p["metrics"]["power_sq_integral"] for p in points]
    assert f3[0] > f3[1] > f3[2]
    assert all(p["metrics"]["power_sq_integral"] >= p["metrics"]["f3_lower_bound"] for p in points)
    assert result["front"] == [0, 1, 2]


def test_no_point_is_worse_than_a_cold_start(small_front):
    _, result = small_front
    problem = Problem("paper-two-link", weights=WEIGHTS, via_points=1)
    try:
        for point in result["points"]:
            problem.hold_duration(point["duration_s"])
            cold = minimize(problem, "bfgs", x0=problem.layout.retimed(problem.initial_x, point["duration_s"]),
                            budget=BUDGET)
            assert point["metrics"]["dense_objective"] <= problem.report(cold.x).objective + 1e-12
    finally:
        problem.close()


def test_a_held_duration_survives_pickling():
    problem = Problem("paper-elbow", via_points=1)
    problem.hold_duration(4.5)
    copy = pickle.loads(pickle.dumps(problem))
    try:
        assert copy.layout.duration_range == (4.5, 4.5)
        z = np.random.default_rng(0).uniform(-1, 1, problem.layout.size)
        assert copy.layout.decode(z)[problem.layout.via_points * (1 + problem.dof)] == 4.5
        np.testing.assert_array_equal(copy.layout.decode(z), problem.layout.decode(z))
    finally:
        problem.close()
        copy.close()


def test_an_inserted_knot_leaves_the_spline_unchanged():
    """The m - 1 front's design as a start of the m via-point problem: the same motion."""
    lower, upper = Problem("paper-elbow", via_points=1), Problem("paper-elbow", via_points=2)
    try:
        rng, inside = np.random.default_rng(4), 0
        for _ in range(30):
            lower.hold_duration(None)
            x = lower.layout.decode(0.5 * rng.uniform(-1, 1, lower.layout.size))
            duration = lower.layout.split(x)[2]
            y = embedded(lower, x, upper, duration)
            upper.hold_duration(duration)
            upper.layout.validate(y)  # always a design of the upper problem
            t = np.linspace(0.0, duration, 301)
            a = lower.spline(x).sample(t)
            if np.any(a.q < lower.limits[:, 0]) or np.any(a.q > lower.limits[:, 1]):
                continue  # the new knot was clipped back inside the limits
            inside += 1
            b = upper.spline(y).sample(t)
            np.testing.assert_allclose(b.q, a.q, atol=1e-10)
            np.testing.assert_allclose(b.qdd, a.qdd, atol=1e-8)
        assert inside >= 10
    finally:
        lower.close()
        upper.close()


def test_non_dominated_is_the_brute_force_set():
    rng = np.random.default_rng(7)
    for _ in range(20):
        points = rng.integers(0, 8, size=(15, 2)).astype(float) + 1.0
        expected = {i for i, p in enumerate(points)
                    if not any(np.all(q <= p) and np.any(q < p) for q in points)}
        found = non_dominated(points, tolerance=0.0)
        assert {tuple(points[i]) for i in found} == {tuple(points[i]) for i in expected}
        assert len(found) == len({tuple(points[i]) for i in expected})  # each distinct point once
        assert list(points[found, 0]) == sorted(points[found, 0])


def test_hypervolume_of_a_staircase():
    staircase = np.array([[1.0, 3.0], [2.0, 2.0], [3.0, 1.0]])
    assert hypervolume(staircase, (4.0, 4.0)) == pytest.approx(1 * 1 + 1 * 2 + 1 * 3)
    assert hypervolume(staircase, (2.5, 2.5)) == pytest.approx(0.5 * 0.5)  # only (2, 2) is inside
    assert hypervolume(staircase, (0.5, 4.0)) == 0.0


@pytest.mark.parametrize("durations", [[5.0], [5.0, float("nan")], [5.0, -1.0], [5.0, 0.0]])
def test_bad_durations_are_refused(durations):
    with pytest.raises(ValueError, match="durations"):
        FrontRequest(scenario="paper-two-link", durations=durations)


@pytest.mark.parametrize(("m", "gap"), [(2, 0.01), (8, 0.01), (20, 0.01), (12, 0.06)])
def test_chebyshev_knots_crowd_the_ends_and_keep_the_least_gap(m, gap):
    knots = _chebyshev_knots(m, gap)
    gaps = np.diff(knots, prepend=0.0, append=1.0)
    assert gaps.min() >= gap and np.all(gaps > 0)
    assert gaps[0] == pytest.approx(gaps[-1]) and gaps[0] < gaps[m // 2]  # symmetric, closest at the ends
    if (1 - np.cos(np.pi / (m + 1))) / 2 >= 1.05 * gap:  # room enough: the Chebyshev points themselves
        np.testing.assert_allclose(knots, (1 - np.cos(np.pi * np.arange(1, m + 1) / (m + 1))) / 2)


def test_a_resampled_start_passes_through_the_lower_spline():
    lower, upper = Problem("paper-elbow", via_points=2), Problem("paper-elbow", via_points=8)
    try:
        lower.hold_duration(None)
        x = lower.initial_x
        duration = lower.layout.split(x)[2]
        y = resampled(lower, x, upper, duration)
        upper.hold_duration(duration)
        upper.layout.validate(y)
        times = upper.layout.split(y)[0]
        np.testing.assert_allclose(upper.spline(y).sample(times).q, lower.spline(x).sample(times).q, atol=1e-12)
        assert np.max(np.abs(upper.spline(y).sample(np.linspace(0, duration, 201)).q
                             - lower.spline(x).sample(np.linspace(0, duration, 201)).q)) < 0.05
    finally:
        lower.close()
        upper.close()


def test_a_front_seeded_from_a_count_at_or_above_its_own_is_refused():
    with pytest.raises(ValueError, match="seeded_from"):
        FrontRequest(scenario="paper-two-link", via_points=2, seeded_from=2, durations=[5.0, 10.0])
    request = FrontRequest(scenario="paper-two-link", variant="test2", seeded_from=1, durations=[5.0, 10.0],
                           budget=20)  # test2 has one via point: only the problem knows
    with pytest.raises(ValueError, match="seeded_from"):
        solve_front(request)
