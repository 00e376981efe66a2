"""The reverse-mode gradient held against extrapolated central differences of the cost itself.

Each piece is checked where it is used (the whole cost of every scenario's robot,
each criterion alone, the limit penalties, the box distance inside and out) and
the pieces the tests would otherwise only see together (the spline's adjoint, the
design map's Jacobian) on their own.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from viapoint.env import Problem
from viapoint.env.core.distance import segment_box, segment_box_gradient, segment_cylinder, segment_cylinder_gradient
from viapoint.env.problem.scenario import load_scenario

SCENARIOS = {"paper-two-link": "test3", "paper-elbow": "test3", "iiwa-reach": None, "panda-shelf": None,
             "panda-table": None}


def _richardson(f, z: np.ndarray, h: float) -> np.ndarray:
    """Central differences at h and h/2, extrapolated (error O(h^4))."""
    out = np.empty_like(z)
    for i in range(z.size):
        e = np.zeros_like(z)
        e[i] = 1.0

        def central(step, e=e):
            return (f(z + step * e) - f(z - step * e)) / (2.0 * step)

        out[i] = (4.0 * central(h / 2) - central(h)) / 3.0
    return out


def _assert_gradient(problem: Problem, x: np.ndarray, weights=None, h: float = 1e-6, atol: float = 1e-6):
    # h = 1e-6 (box units): a distance bends as 1 / r where the hull's rounding r is small (the
    # Panda's fingers, 2.3 mm); at h = 1e-5 the differences' own truncation error there reached
    # 1.4e-6 of the largest entry, while the adjoint agreed with h = 1e-6 to 3e-10
    value, gradient = problem.gradient(x, weights=weights)
    assert value == problem.evaluate_batch(x[None], weights=weights).objective[0]
    scales = problem.layout.scales()
    reference = _richardson(lambda u: problem.evaluate_batch((x + u * scales)[None], weights=weights).objective[0],
                            np.zeros_like(x), h) / scales
    np.testing.assert_allclose(gradient, reference, rtol=0, atol=atol * np.abs(reference).max())


@pytest.mark.parametrize("scenario", ["paper-two-link", "paper-elbow"])
def test_the_normalised_gradient_is_the_derivative_in_the_box(scenario):
    """At the study's initial trajectory (in collision) and at collision-free points, in box units."""
    with Problem(scenario, variant="test3") as problem:
        z0 = problem.layout.encode(problem.initial_x)
        rng = np.random.default_rng(1)
        for z in [z0] + [np.clip(z0 + 0.05 * rng.normal(size=z0.size), -0.95, 0.95) for _ in range(3)]:
            value, gradient = problem.gradient_normalized(z)
            assert value == pytest.approx(problem.evaluate_normalized(z).objective, rel=1e-13)
            reference = _richardson(lambda v: problem.evaluate_batch_normalized(v[None]).objective[0], z, 1e-4)
            np.testing.assert_allclose(gradient, reference, rtol=0, atol=1e-5 * np.abs(reference).max())
            _, central = problem.gradient_normalized(z, method="central")
            np.testing.assert_allclose(central, reference, rtol=0, atol=1e-5 * np.abs(reference).max())


def _points(problem: Problem, count: int, spread: float, seed: int) -> list[np.ndarray]:
    z0 = problem.layout.encode(problem.initial_x)
    rng = np.random.default_rng(seed)
    return [problem.initial_x] + [problem.layout.decode(np.clip(z0 + spread * rng.normal(size=z0.size), -0.95, 0.95))
                                  for _ in range(count)]


@pytest.mark.parametrize("final", ["free", "on-goal"])
@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_the_adjoint_is_the_derivative_of_the_cost(scenario, final):
    """Every robot of the scenarios (DH arms, iiwa, Panda), at the initial design (in
    collision) and near it, free or projected onto the goal."""
    with Problem(scenario, variant=SCENARIOS[scenario], final=final, via_points=2) as problem:
        for x in _points(problem, 2, 0.1 if final == "free" else 0.03, seed=len(scenario)):
            _assert_gradient(problem, x)


def test_the_adjoint_among_a_rotated_box_and_a_cylinder():
    """The Panda among posed obstacles (tests/env/scenarios/panda-posed.yaml)."""
    with Problem(load_scenario(Path(__file__).parent / "scenarios" / "panda-posed.yaml"), final="free",
                 via_points=2) as problem:
        assert problem.weights["obstacle"] > 0
        for x in _points(problem, 2, 0.1, seed=9):
            _assert_gradient(problem, x)


@pytest.mark.parametrize("criterion", ["obstacle", "time", "power", "position"])
def test_each_criterion_alone(iiwa, criterion):
    weights = {name: float(name == criterion) for name in ("obstacle", "time", "power", "position")}
    with Problem("iiwa-reach", variant="balanced", final="free") as problem:
        points = _points(problem, 2, 0.2, seed=4)
        for x in points[1:] if criterion == "position" else points:  # the initial design is on the goal
            _assert_gradient(problem, x, weights)


def _tight_panda(**limits) -> Problem:
    scenario = load_scenario("panda-shelf")
    tight = scenario.variants["avoid"].model_copy(update=limits)
    return Problem(scenario.model_copy(update={"variants": {**scenario.variants, "tight": tight}}), variant="tight",
                   final="free")


def test_limit_penalties():
    """Joint limits (a via point beyond them), velocity, acceleration, jerk, torque and torque-rate
    limits (a short duration; the torque limits a tenth of the datasheet's, which the identified
    arm's light links stay within even then, the jerk limits a thousandth, the torque-rate limits
    a twentieth)."""
    with _tight_panda(torque_limits=[8.7] * 4 + [1.2] * 3, jerk_limits=[7.5] * 7,
                      torque_rate_limits=[50.0] * 7) as problem:
        assert problem.actuator_limits.applied() == ["velocity", "acceleration", "jerk", "torque", "torque_rate"]
        layout = problem.layout
        z = layout.encode(problem.initial_x)
        # a swing with no symmetry (symmetric segments tie for the fastest point: a kink)
        z = np.clip(z + 0.5 * np.random.default_rng(0).normal(size=z.size), -1, 1)
        z[layout.via_points] = 1.004  # q1[0] just past its upper limit (the map extends linearly)
        z[layout.size - layout.dof - 1] = -1.0  # in the shortest duration
        x = layout.decode(z, clip=False)
        metrics = problem.evaluate_batch(x[None]).metrics
        for name in ("joint_limit_violation_rad", "velocity_limit_violation", "acceleration_limit_violation",
                     "jerk_limit_violation", "torque_limit_violation"):
            assert metrics[name][0] > 0, name
        assert "torque_rate_limit_violation" not in metrics  # the verdict's, on its own instants
        _assert_gradient(problem, x, h=1e-6)


def test_the_torque_rate_penalty_is_the_steepest_secant_of_the_cost_grid():
    """The penalty's torque-rate term, from PyBullet's own inverse dynamics on the cost grid's
    states: zero under the datasheet's limit (1000 N m/s) on the initial plan, 1e6 times the
    squared relative excesses of the steepest secants under a limit it breaks (2 N m/s)."""
    with _tight_panda() as loose, _tight_panda(torque_rate_limits=[2.0] * 7) as tight:
        x = loose.initial_x
        assert loose.evaluate_batch(x[None]).penalty[0] == 0.0
        batch = tight.evaluate_batch(x[None])
        t, q, qd, qdd = batch.raw.t[0], batch.raw.q[0], batch.raw.qd[0], batch.raw.qdd[0]
        torques = tight.scene.inverse_dynamics(q, qd, qdd)
        secants = np.abs(np.diff(torques, axis=0) / np.diff(t)[:, None]).max(axis=0)
        excess = np.maximum(secants - 2.0, 0.0) / 2.0
        assert excess.max() > 0.1
        assert batch.penalty[0] == pytest.approx(1e6 * np.sum(excess**2), rel=1e-6)
        _assert_gradient(tight, x + 0.01)


def test_decode_jacobian_is_the_derivative_of_the_encoding(elbow):
    with Problem("paper-elbow", via_points=3) as problem:
        z = np.random.default_rng(2).uniform(-0.9, 0.9, problem.layout.size)
        jac = problem.layout.decode_jacobian(z)
        for i in range(z.size):
            e = np.zeros_like(z)
            e[i] = 1e-6
            column = (problem.layout.decode(z + e, clip=False) - problem.layout.decode(z - e, clip=False)) / 2e-6
            np.testing.assert_allclose(jac[:, i], column, rtol=1e-7, atol=1e-9)


def _brute_box(o, d, h, count=200001):
    """Signed distance by brute force: the segment sampled densely (inside: minus the depth)."""
    s = np.linspace(0.0, 1.0, count)[:, None]
    points = o + s * d
    excess = np.abs(points) - h
    outside = np.sqrt(np.sum(np.maximum(excess, 0.0) ** 2, axis=1))
    return float(np.min(np.where(outside > 0, outside, excess.max(axis=1))))


def test_a_segment_through_two_faces_of_a_box_is_a_penetration():
    """Entering through one face and leaving through another, its ends on the faces: the
    depth, not the 1e-17 'gap' rounding left at the faces (a bug this caught)."""
    h = np.array([0.05, 0.05, 0.1])
    o = np.array([0.05, 0.02, 0.0])  # on the +x face
    d = np.array([-0.08, 0.03, 0.0])  # to the +y face
    depth = segment_box(o, d, h, np.empty(8))
    assert depth < 0
    assert depth == pytest.approx(_brute_box(o, d, h), abs=1e-6)


def _assert_segment_gradient(distance, o, d, value, grad_o, grad_d, step, kink, atol):
    """``grad_o``, ``grad_d`` against central differences of ``distance(o, d)``, component by
    component, where the two sides show no kink (a second difference above ``kink``)."""
    for grad, which in ((grad_o, 0), (grad_d, 1)):
        for i in range(3):
            e = np.zeros(3)
            e[i] = step
            ahead = distance(o + e, d) if which == 0 else distance(o, d + e)
            behind = distance(o - e, d) if which == 0 else distance(o, d - e)
            if abs(ahead - 2 * value + behind) > kink:
                continue  # a kink between the two sides: no derivative to compare
            assert grad[i] == pytest.approx((ahead - behind) / (2 * step), abs=atol)


def test_box_distance_gradient_inside_and_out():
    """Random segments, half extents equal (a cube's symmetric crossings) or not."""
    rng = np.random.default_rng(11)
    checked = {"inside": 0, "outside": 0}
    for trial in range(3000):
        h = np.full(3, 0.1) if trial % 2 else rng.uniform(0.05, 0.4, 3)
        o, d = rng.uniform(-0.5, 0.5, 3), rng.uniform(-0.6, 0.6, 3)
        grad_o, grad_d = np.empty(3), np.empty(3)
        value = segment_box_gradient(o, d, h, grad_o, grad_d, np.empty(8))
        assert value == segment_box(o, d, h, np.empty(8))
        _assert_segment_gradient(lambda oo, dd, h=h: segment_box(oo, dd, h, np.empty(8)), o, d, value,
                                 grad_o, grad_d, step=1e-7, kink=1e-9, atol=1e-6)
        checked["inside" if value < 0 else "outside"] += 1
    assert min(checked.values()) > 300


def test_cylinder_distance_gradient_inside_and_out():
    """Random segments against a cylinder about z: the golden-section minimum's gradient
    (the closest parameter held) is the derivative of the distance."""
    rng = np.random.default_rng(12)
    checked = {"inside": 0, "outside": 0}
    for _ in range(3000):
        radius, half = rng.uniform(0.03, 0.3), rng.uniform(0.03, 0.4)
        o, d = rng.uniform(-0.5, 0.5, 3), rng.uniform(-0.6, 0.6, 3)
        grad_o, grad_d = np.empty(3), np.empty(3)
        value = segment_cylinder_gradient(o, d, radius, half, grad_o, grad_d)
        assert value == segment_cylinder(o, d, radius, half)
        _assert_segment_gradient(lambda oo, dd, r=radius, h=half: segment_cylinder(oo, dd, r, h), o, d, value,
                                 grad_o, grad_d, step=1e-6, kink=1e-8, atol=1e-5)
        checked["inside" if value < 0 else "outside"] += 1
    assert min(checked.values()) > 300
