"""The time-optimal reference (toppra): the trapezoid in closed form, limits kept when replayed."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from tests.test_cli import run_cli
from viapoint.env import Problem
from viapoint.env.motion.retime import limit_use, retime, retime_plan
from viapoint.optimizers import SolveRequest, solve
from viapoint.optimizers.registry import minimize


@pytest.mark.parametrize(("distance", "expected"), [
    (3.0, 3.0 / 1.0 + 1.0 / 2.0),  # cruise at v: T = D / v + v / a
    (0.2, 2.0 * np.sqrt(0.2 / 2.0)),  # never reaches v: T = 2 sqrt(D / a)
])
def test_a_single_joint_is_the_trapezoid(distance, expected):
    """One joint from 0 to D, |q'| <= 1 rad/s, |q''| <= 2 rad/s^2: whatever the spline's own
    timing, the fastest traversal of the segment is the bang-coast-bang trapezoid."""
    retiming = retime(np.array([0.0, 5.0]), np.array([[0.0], [distance]]), velocity=np.array([1.0]),
                      acceleration=np.array([2.0]))
    assert retiming.duration_s == pytest.approx(expected, rel=2e-3)
    assert retiming.duration_s >= expected * (1 - 1e-6)  # the discretised problem is the stricter one
    _, q, qd, qdd = retiming.sample()
    assert q[0, 0] == pytest.approx(0.0, abs=1e-9) and q[-1, 0] == pytest.approx(distance, rel=1e-9)
    assert np.abs(qd).max() <= 1.0 * (1 + 1e-6)
    assert np.abs(qdd).max() <= 2.0 * (1 + 1e-6)


def test_without_limits_there_is_no_reference():
    assert retime(np.array([0.0, 1.0]), np.array([[0.0], [1.0]])) is None


@pytest.fixture(scope="module")
def limited_plan():
    problem = Problem("paper-two-link", variant="test1-limits")
    x = minimize(problem, "cmaes", seed=0).x
    yield problem, x
    problem.close()


def test_the_plan_is_no_faster_than_the_time_optimal_timing(limited_plan):
    """The plan keeps its limits, so the fastest timing of its path can only be as quick or
    quicker; replayed, the time-optimal trajectory keeps them too, and at least one binds."""
    problem, x = limited_plan
    retiming = retime_plan(problem, x)
    assert retiming.converged
    assert retiming.duration_s <= problem.layout.split(x)[2] * (1 + 1e-3)
    use = limit_use(problem, retiming)
    assert use["acceleration"] is None
    # toppra keeps them at its grid points; slowed by the check's stretch, on all 20,001 instants too
    assert 1.0 <= retiming.stretch < 1.01
    assert max(use["velocity"]) <= 1 + 1e-6 and max(use["torque"]) <= 1 + 1e-6
    assert max(max(use["velocity"]), max(use["torque"])) >= 1 - 1e-4
    # and between the check's instants: 400,001 of this test's own, 20 times finer
    _, qd, _ = retiming.state(np.linspace(0.0, retiming.duration_s, 400001))
    assert np.max(np.abs(qd) / problem.actuator_limits["velocity"]) <= 1 + 1e-4


def test_the_stretch_keeps_torque_limits_where_toppra_overshoots():
    """Two links under torque limits alone: toppra's timing can overshoot between its grid points,
    the checked timing (t -> s t) does not, against PyBullet's inverse dynamics on a grid of its own."""
    with Problem("paper-two-link", variant="test1") as problem:
        x = problem.initial_x
        times, positions = problem.layout.knots(x, problem.start)
        retiming = retime(times, positions, torque=np.array([250.0, 80.0]), inverse_dynamics=problem.evaluator.torques)
        t = np.linspace(0.0, retiming.duration_s, 30011)
        q, qd, qdd = retiming.state(t)
        torque = np.abs(problem.scene.inverse_dynamics(q, qd, qdd)).max(axis=0)
        assert np.max(torque / [250.0, 80.0]) <= 1 + 1e-5
        assert np.max(torque / [250.0, 80.0]) >= 1 - 1e-3
        assert retiming.duration_s == pytest.approx(retiming.stretch * retiming.durations[-1])


def test_results_report_t_over_t_toppra():
    limited = solve(SolveRequest(scenario="paper-two-link", variant="test1-limits", budget=800))
    assert limited["metrics"]["duration_over_time_optimal"] >= 1 - 1e-3
    assert limited["metrics"]["time_optimal_duration_s"] == pytest.approx(
        limited["metrics"]["duration_s"] / limited["metrics"]["duration_over_time_optimal"])
    free = solve(SolveRequest(scenario="paper-two-link", variant="test2", budget=200))
    assert free["metrics"]["time_optimal_duration_s"] is None


@pytest.mark.slow  # ~10 s; the retiming itself is tested above
def test_retime_from_the_command_line(tmp_path, limited_plan):
    result = tmp_path / "result.json"
    assert run_cli("solve", "--scenario", "paper-two-link", "--variant", "test1-limits", "--budget", "800",
                   "--out", str(result)).returncode == 0
    summary = tmp_path / "retime.json"
    done = run_cli("retime", str(result), "--out", str(summary))
    assert done.returncode == 0, done.stderr
    assert "T / T_toppra" in done.stdout
    document = json.loads(summary.read_text())
    assert document["duration_over_time_optimal"] >= 1 - 1e-3 and document["converged"]
    bad = run_cli("retime", str(result), "--acceleration", "1,x")
    assert bad.returncode == 2 and "--acceleration" in bad.stderr


def test_an_averaged_timing_is_consistent_and_at_rest_at_both_ends():
    """The window average of toppra's trapezoid: each of σ, σ̇, σ̈ differenced on a fine grid gives
    the next between the timing's breakpoints (the closed forms are exact), it runs from rest to rest in T + w and ends
    where the path ends, and its jerk is bounded by 2 max|s̈| / w."""
    retiming = retime(np.array([0.0, 5.0]), np.array([[0.0], [3.0]]), velocity=np.array([1.0]),
                      acceleration=np.array([2.0]))
    window = 0.3
    timing = retiming.timing.averaged(window)
    assert timing.duration == pytest.approx(retiming.timing.toppra_duration + window)
    t = np.linspace(0.0, timing.duration, 200001)
    values = timing.path_state(t)
    smooth = np.searchsorted(timing.breakpoints(), t[:-1], side="right") == np.searchsorted(
        timing.breakpoints(), t[1:], side="right")  # intervals without a breakpoint inside
    for lower, higher in itertools.pairwise(values):
        slope, middle = np.diff(lower) / np.diff(t), 0.5 * (higher[1:] + higher[:-1])
        assert np.max(np.abs(slope - middle)[smooth]) <= 1e-6 * np.abs(higher).max()
    sigma, speed, acceleration, jerk = values
    assert sigma[0] == pytest.approx(0.0, abs=1e-12)
    assert sigma[-1] == pytest.approx(3.0, rel=1e-9)  # the path is parameterised by its length, 3 rad
    assert max(abs(speed[0]), abs(speed[-1]), abs(acceleration[0]), abs(acceleration[-1])) <= 1e-9
    assert np.abs(jerk).max() <= 2 * np.abs(retiming.timing.path_state(t)[2]).max() / window * (1 + 1e-9)


@pytest.mark.parametrize("scenario", ["panda-shelf", "iiwa-reach"])
def test_the_jerk_bounded_retiming_keeps_every_limit(scenario):
    """On the Panda (jerk and torque-rate limits from the datasheet) the retiming a controller runs
    keeps all five limits on an independent grid 20 times finer than the check, PyBullet's torques
    differenced for the torque rate and q̈ for the jerk, and starts and ends at rest; it is slower than
    toppra's, whose jerk is unbounded.  The iiwa, with no jerk or torque-rate limits, runs toppra's."""
    from viapoint.env.motion.retime import executable

    with Problem(scenario, variant="avoid") as problem:
        x = problem.initial_x
        reference = retime_plan(problem, x)
        runnable = executable(problem, reference)
        limits = problem.actuator_limits
        if limits["jerk"] is None:
            assert runnable is reference
            return
        assert runnable.window_s > 0 and runnable.duration_s > reference.duration_s
        t = np.linspace(0.0, runnable.duration_s, 400001)
        q, qd, qdd = runnable.state(t)
        torque = problem.scene.inverse_dynamics(q, qd, qdd)
        jerk = np.diff(qdd, axis=0) / np.diff(t)[:, None]
        rate = np.diff(torque, axis=0) / np.diff(t)[:, None]
        uses = {"velocity": qd, "acceleration": qdd, "jerk": jerk, "torque": torque, "torque_rate": rate}
        for name, value in uses.items():
            assert np.max(np.abs(value) / limits[name]) <= 1 + 1e-4, name
        assert max(max(v) for v in limit_use(problem, runnable).values()) >= 1 - 1e-4  # one binds
        np.testing.assert_allclose(q[[0, -1]], problem.layout.knots(x, problem.start)[1][[0, -1]], atol=1e-9)
        assert np.abs(np.concatenate([qd[[0, -1]], qdd[[0, -1]]])).max() <= 1e-9


def test_the_batched_torque_constraint_is_toppras_own():
    """toppra's JointTorqueConstraint asks the inverse dynamics point by point; ours asks once per
    grid: on a Panda path the constraint's coefficients must be the same numbers."""
    import toppra
    import toppra.constraint as constraint

    from viapoint.env.motion.retime import _batched_torque, _symmetric

    problem = Problem("panda-shelf", variant="balanced")
    times, positions = problem.layout.knots(problem.initial_x, problem.start)
    path = toppra.SplineInterpolator(times / times[-1], positions)
    limit = problem.actuator_limits["torque"]
    torques = problem.evaluator.torques

    def one_state(q, qd, qdd):
        return torques(q[None], qd[None], qdd[None])[0]

    stock = constraint.JointTorqueConstraint(one_state, _symmetric(limit), np.zeros(len(limit)),
                                             discretization_scheme=constraint.DiscretizationType.Interpolation)
    grid = np.linspace(0.0, 1.0, 41)
    ours = _batched_torque(constraint, torques, limit).compute_constraint_params(path, grid)
    for mine, theirs in zip(ours, stock.compute_constraint_params(path, grid), strict=True):
        if theirs is None:
            assert mine is None
        else:
            np.testing.assert_allclose(mine, theirs, rtol=1e-12, atol=1e-9)
