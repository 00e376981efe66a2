"""The study scenarios as problems: start, initial trajectory, evaluation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from viapoint.env import INFEASIBLE_COST, Problem, ScenarioError
from viapoint.env.robot.kinematics import dh_end_effector


def test_two_link_start_is_the_published_branch(two_link):
    np.testing.assert_allclose(two_link.start, [-0.10004, 0.20008], atol=5e-5)
    np.testing.assert_allclose(dh_end_effector(two_link.robot.dh, two_link.start), [1.99, 0, 0], atol=1e-9)


def test_elbow_start_is_the_published_branch(elbow):
    q = elbow.start
    assert q[0] == pytest.approx(np.arctan2(-1.5, 0.5), abs=2e-3)  # alpha = 1.57 shifts it slightly
    assert q[2] > 0
    np.testing.assert_allclose(q, [-1.249, -0.659, 1.318], atol=2e-3)
    np.testing.assert_allclose(dh_end_effector(elbow.robot.dh, q), [0.5, -1.5, 1.0], atol=1e-9)


def test_two_link_initial_trajectory_collides_and_reaches_the_goal(two_link):
    report = two_link.report(two_link.initial_x)
    first = report.distances.min(axis=0)[0]  # obstacle (1.75, 1.0, 0)
    assert first < 0
    assert report.metrics["collision"] is True
    assert report.metrics["ee_error_m"] < 1e-6
    assert report.metrics["duration_s"] == pytest.approx(10.0)


def test_initial_trajectory_is_the_clamped_cubic_with_via_points_on_it(elbow):
    x = elbow.initial_x
    times, vias, duration, final = elbow.layout.split(x)
    assert duration == pytest.approx(7.0)
    np.testing.assert_allclose(times, [3.5])
    s = 0.5
    np.testing.assert_allclose(vias[0], elbow.start + (final - elbow.start) * (3 * s**2 - 2 * s**3))
    np.testing.assert_allclose(dh_end_effector(elbow.robot.dh, final), elbow.goal, atol=1e-9)


def test_the_initial_designs_reach_each_ik_solution_by_obstacle_free_power(iiwa, elbow):
    """One initial design per distinct IK solution of the goal, each the clamped cubic from the
    start over T_ref, in the order of their obstacle-free f3 (the dynamics
    on the cost grid, not the code's order): the first is the initial design, which sets f3's
    scale; a view on other via points has the same trajectories."""
    for problem in (iiwa, elbow):
        designs = problem.initial_designs
        np.testing.assert_array_equal(designs[0], problem.initial_x)
        finals = designs[:, -problem.dof:]
        assert len(designs) >= 2 and len(np.unique(np.round(finals, 6), axis=0)) == len(designs)
        for final in finals:
            np.testing.assert_allclose(problem.end_effector(final), problem.goal, atol=1e-9)
        powers = problem.evaluate_batch(designs, weights={"obstacle": 0.0}).criteria["power"]
        assert np.all(np.diff(powers) >= 0) and powers[0] == pytest.approx(problem.scaling.references["power"])
    view = iiwa.with_via_points(3)
    for design, viewed in zip(iiwa.initial_designs, view.initial_designs, strict=True):
        t = np.linspace(0.0, iiwa.scenario.reference_duration, 7)
        np.testing.assert_allclose(view.spline(viewed).sample(t).q, iiwa.spline(design).sample(t).q, atol=1e-12)


def test_initial_scaled_time_and_power_terms_are_one(two_link, elbow):
    for problem in (two_link, elbow):
        evaluation = problem.evaluate(problem.initial_x)
        assert evaluation.scaled["time"] == pytest.approx(1.0)
        assert evaluation.scaled["power"] == pytest.approx(1.0)
        assert evaluation.objective == pytest.approx(sum(evaluation.scaled.values()) + evaluation.penalty)


def test_dense_metrics_are_consistent(two_link):
    metrics = two_link.report(two_link.initial_x).metrics
    assert metrics["mean_power_W"] == pytest.approx(metrics["energy_J"] / metrics["duration_s"])
    assert metrics["power_sq_integral"] == pytest.approx(metrics["criteria"]["power"])
    assert metrics["joint_limit_violation_rad"] == 0.0
    assert len(metrics["peak_torque_Nm"]) == 2
    # f3 on the cost grid (N = 50) and on the dense grid agree to quadrature error
    coarse = two_link.evaluate(two_link.initial_x).criteria["power"]
    assert coarse == pytest.approx(metrics["power_sq_integral"], rel=1e-2)


def test_iiwa_initial_motion_hits_both_obstacles(iiwa):
    report = iiwa.report(iiwa.initial_x)
    assert np.all(report.distances.min(axis=0) < 0)
    assert report.metrics["ee_error_m"] < 1e-5


@settings(max_examples=40, deadline=None)
@given(arrays(float, 8, elements=st.floats(-1.0, 1.0)))
def test_random_designs_give_finite_costs(elbow, z):
    evaluation = elbow.evaluate_normalized(z)
    assert np.isfinite(evaluation.objective)
    assert evaluation.objective < INFEASIBLE_COST  # an infeasible score stays worse than any real one


def test_joint_limit_overshoot_is_penalised():
    with Problem("paper-two-link", variant="test1", via_points=1) as problem:
        _times, _vias, duration, final = problem.layout.split(problem.initial_x)
        hi = problem.limits[:, 1]
        # a via point at the limit with a fast swing overshoots between knots
        x = problem.layout.join([duration * 0.3], np.array([[hi[0], 0.0]]), duration, final * 0 - 1.6)
        evaluation = problem.evaluate(x)
        assert evaluation.metrics["joint_limit_violation_rad"] > 0
        assert evaluation.penalty > 0


def test_bad_problem_arguments_name_the_argument():
    with pytest.raises(ScenarioError, match="variant"):
        Problem("paper-two-link", variant="test9")
    with pytest.raises(ValueError, match="via_points"):
        Problem("paper-two-link", via_points=-1)
    with pytest.raises(ValueError, match="weights"):
        Problem("paper-two-link", weights={"comfort": 1})
    with pytest.raises(ScenarioError, match="unknown scenario"):
        Problem("no-such-scenario")


def test_nan_design_vector_is_a_clear_error(two_link):
    x = two_link.initial_x.copy()
    x[2] = np.nan
    with pytest.raises(ValueError, match="must be finite"):
        two_link.evaluate(x)
