"""The optimal-control bound of f3 (``viapoint bound``): its dynamics against PyBullet's and the
closed-form two-link arm's, a one-joint optimum against an independent variational solve, the
bound below every spline of the same duration, and (slow) the outside reference's figures."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize as scipy_minimize

from tests.env.test_dynamics import _two_link_torque
from viapoint.env import Problem
from viapoint.env.problem.scenario import parse_scenario
from viapoint.optimizers import minimize
from viapoint.optimizers.peers.collocation import (
    CollocationOptions,
    PowerBoundSolver,
    inverse_dynamics_function,
)

casadi = pytest.importorskip("casadi")


@pytest.mark.parametrize("scenario", ["paper-two-link", "paper-elbow", "panda-table", "iiwa-reach"])
def test_casadis_inverse_dynamics_is_pybullets(scenario):
    """Friction (the Panda's sigmoid, the iiwa's damping) and rotor inertia included, 40 states."""
    with Problem(scenario) as problem:
        f = inverse_dynamics_function(problem.evaluator.model, problem.scenario.gravity)
        rng = np.random.default_rng(3)
        lower, upper = problem.scene.joint_limits.T
        q = rng.uniform(lower, upper, (40, problem.dof))
        qd, qdd = rng.uniform(-2, 2, (2, 40, problem.dof))
        ours = np.asarray(f.map(40)(q.T, qd.T, qdd.T)).T
        np.testing.assert_allclose(ours, problem.scene.inverse_dynamics(q, qd, qdd), rtol=1e-6, atol=1e-6)
        if scenario == "paper-two-link":
            closed = np.array([_two_link_torque(*state) for state in zip(q, qd, qdd, strict=True)])
            np.testing.assert_allclose(ours, closed, rtol=1e-9, atol=1e-9)


#: One 1 m link of 2 kg (a uniform cylinder of radius 0.1) swinging a quarter turn in a
#: horizontal plane: tau = I qdd with I = m (3 r² + l²) / 12 + m (l / 2)².
ONE_JOINT = {"name": "one-joint", "robot": {"dh": [[1.0, 0.0, 0.0]], "masses": [2.0], "inertia_radius": 0.1,
                                            "joint_limits": [[-3.0, 3.0]]},
             "gravity": [0.0, 0.0, 0.0], "start": {"configuration": [0.0]}, "goal": [0.0, 1.0, 0.0],
             "reference_duration": 2.0, "obstacles": []}


def _unit_optimum(points: int = 800) -> float:
    """min ∫₀¹ w'² ds over w >= 0, w(0) = w(1) = 0, ∫ √w ds = 1, solved as the scale-free ratio
    ∫ w'² / (∫ √w)⁴ with w = v² on a grid (L-BFGS on its exact gradient)."""
    h = 1.0 / points

    def ratio(v: np.ndarray) -> tuple[float, np.ndarray]:
        w = np.concatenate([[0.0], v**2, [0.0]])
        slope = np.diff(w)
        numerator, area = np.sum(slope**2) / h, np.sum(np.abs(v)) * h
        d_w = 2.0 * (slope[:-1] - slope[1:]) / h
        gradient = (d_w * 2.0 * v) / area**4 - 4.0 * numerator / area**5 * np.sign(v) * h
        return numerator / area**4, gradient

    start = np.sqrt(np.sin(np.pi * np.linspace(0.0, 1.0, points + 1)[1:-1]))
    result = scipy_minimize(ratio, start, jac=True, method="L-BFGS-B",
                            options={"maxiter": 50000, "ftol": 1e-15, "gtol": 1e-12})
    return float(result.fun)


def test_one_joint_without_gravity_reaches_the_variational_optimum():
    """With tau = I qdd, f3 = I² ∫ (q̈ q̇)² dt = (I²/4) ∫ u̇² dt for u = q̇²; scaled to the unit interval,
    f3 = (I² / 4) D⁴ / T⁵ · C with C the least ∫ w'² under ∫ √w = 1 (``_unit_optimum``, solved
    independently): the collocation's optimum, extrapolated from its two grids, is that, at two
    durations (the T⁻⁵ law too)."""
    inertia = 2.0 * (3 * 0.1**2 + 1.0) / 12 + 2.0 * 0.25
    unit = _unit_optimum()
    with Problem(parse_scenario(ONE_JOINT)) as problem:
        distance = abs(problem.initial_x[-1] - problem.start[0])
        assert distance == pytest.approx(np.pi / 2, abs=1e-6)
        solver = PowerBoundSolver(problem, CollocationOptions(intervals=200, starts=1))
        for duration in (1.0, 2.0):
            expected = inertia**2 / 4 * distance**4 / duration**5 * unit
            bound = solver.solve(duration)
            assert bound.f3 == pytest.approx(expected, rel=1e-3)
            assert bound.f3 < bound.f3_fine < bound.f3_coarse  # the grids' optima fall as 1/N towards it
            assert bound.discretisation_error < 2e-2


@pytest.fixture(scope="module")
def two_link_bound():
    with Problem("paper-two-link", variant="test2") as problem:
        return PowerBoundSolver(problem, CollocationOptions(intervals=100, starts=2)).solve(6.0)


def test_no_spline_of_the_same_duration_is_below_the_bound(two_link_bound):
    """40 random two-via-point splines over the same T (joint values and via times moved at random
    from the initial plan's), those clear of the obstacles and on the goal each spend at least the
    bound's f3; so does BFGS's best spline there, within 10 % of it (the study's family)."""
    bound = two_link_bound
    rng = np.random.default_rng(11)
    with Problem("paper-two-link", variant="test3", weights={"obstacle": 0.001, "time": 0.0, "power": 1.0,
                                                              "position": 1.0}) as splines:
        splines.hold_duration(bound.duration_s)
        initial = splines.layout.retimed(splines.initial_x, bound.duration_s)
        start = splines.layout.encode(initial)
        compared = []
        for _ in range(40):
            z = start.copy()
            z[:6] = np.clip(z[:6] + rng.uniform(-0.5, 0.5, 6), -1.0, 1.0)
            report = splines.report(splines.layout.decode(z))
            if report.metrics["clearance_m"] > 0 and report.metrics["ee_error_m"] < 1e-6:
                compared.append(report.criteria["power"])
        best = splines.report(minimize(splines, "bfgs", seed=0, x0=initial).x).criteria["power"]
    assert len(compared) >= 10
    assert min(compared) >= bound.f3
    assert bound.f3 <= best <= 1.1 * bound.f3


@pytest.mark.slow
@pytest.mark.parametrize(("scenario", "duration", "reference", "intervals"),
                         [("paper-two-link", 5.0, 5561.0, 400), ("paper-two-link", 20.0, 1332.0, 400),
                          ("paper-elbow", 12.0, 13.03, 200)])
def test_the_bound_is_the_outside_references(scenario, duration, reference, intervals):
    """An independent CasADi + IPOPT collocation (up to 800 intervals) found these optima: within 0.5 %
    (the elbow on 200 intervals: its dynamics make a program four times the two-link arm's)."""
    with Problem(scenario, variant="test2") as problem:
        bound = PowerBoundSolver(problem, CollocationOptions(intervals=intervals, starts=2)).solve(duration)
    assert bound.f3 == pytest.approx(reference, rel=5e-3)
