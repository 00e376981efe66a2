"""The physical lower bound of the power criterion: f3 >= dPE^2 / (n T) for rest-to-rest motions.

The potential energy is checked against independent formulas (closed-form two-link,
DH frames, PyBullet's link states); the inequality and the energy balance it rests on
are checked on random trajectories of every study robot.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from viapoint.env import Problem
from viapoint.env.robot.kinematics import dh_frames

G = 9.81


@pytest.fixture(scope="module")
def problems():
    built = {name: Problem(name) for name in ("paper-two-link", "paper-elbow", "iiwa-reach")}
    yield built
    for problem in built.values():
        problem.close()


def _differences(values: np.ndarray) -> np.ndarray:
    return values[1:] - values[0]


def test_two_link_potential_energy_is_the_closed_form(problems):
    """Uniform links of 10 kg and 1 m, centres of mass at mid-length, gravity along -y."""
    problem = problems["paper-two-link"]
    q = np.random.default_rng(1).uniform(-3, 3, size=(40, 2))
    y1 = 0.5 * np.sin(q[:, 0])
    y2 = np.sin(q[:, 0]) + 0.5 * np.sin(q[:, 0] + q[:, 1])
    expected = 10.0 * G * (y1 + y2)
    np.testing.assert_allclose(_differences(problem.evaluator.potential_energy(q)), _differences(expected),
                               rtol=1e-12, atol=1e-9)


def test_elbow_potential_energy_from_dh_frames(problems):
    problem = problems["paper-elbow"]
    robot = problem.robot
    q = np.random.default_rng(2).uniform(-2, 2, size=(30, 3))

    def potential(configuration):
        origins = dh_frames(robot.dh, configuration)[:, :3, 3]
        return float(np.sum(np.asarray(robot.masses) * G * (origins[:-1, 2] + origins[1:, 2]) / 2))

    expected = np.array([potential(c) for c in q])
    np.testing.assert_allclose(_differences(problem.evaluator.potential_energy(q)), _differences(expected),
                               rtol=1e-10, atol=1e-9)


def test_iiwa_potential_energy_from_pybullet(problems):
    problem = problems["iiwa-reach"]
    scene = problem.scene
    client, body = scene.client, scene.body
    links = list(range(client.getNumJoints(body)))
    masses = np.array([client.getDynamicsInfo(body, j)[0] for j in links])
    q = np.random.default_rng(3).uniform(problem.limits[:, 0], problem.limits[:, 1], size=(12, problem.dof))

    def potential(configuration):
        scene.set_configuration(configuration)
        heights = [s[0][2] for s in client.getLinkStates(body, links, computeForwardKinematics=True)]
        return float(np.sum(masses * G * np.asarray(heights)))

    expected = np.array([potential(c) for c in q])
    # PyBullet's link states are single precision (~1e-7 m x ~20 kg g)
    np.testing.assert_allclose(_differences(problem.evaluator.potential_energy(q)), _differences(expected),
                               atol=1e-4)


@settings(max_examples=25, deadline=None)
@given(name=st.sampled_from(["paper-two-link", "paper-elbow", "iiwa-reach"]),
       seed=st.integers(0, 2**32 - 1))
def test_no_trajectory_beats_the_bound(problems, name, seed):
    """Random designs (any via points, any duration in the box): the work done is the
    potential-energy change plus what friction dissipated (energy balance on the dense grid;
    the iiwa's joints are damped), and f3 is at least energy^2 / (n T) (Cauchy-Schwarz, exact
    for the trapezoid rule's positive weights), which is at least dPE^2 / (n T), or with
    friction max(dPE, 0)^2 / (n T): lowering, friction can do the braking."""
    problem = problems[name]
    z = np.random.default_rng(seed).uniform(-1, 1, problem.layout.size)
    report = problem.report(problem.layout.decode(z))
    metrics, motion = report.metrics, report.motion
    joint_power = report.torque * motion.qd
    work = np.trapezoid(joint_power.sum(axis=-1), motion.t)
    gross = np.trapezoid(np.abs(joint_power).sum(axis=-1), motion.t)
    lift = metrics["potential_energy_change_J"]
    scene = problem.scene  # the damping PyBullet loads, 0 for the DH arms
    damping = np.array([scene.client.getJointInfo(scene.body, j)[6] for j in scene.joint_indices])
    dissipated = np.trapezoid(np.sum(damping * motion.qd**2, axis=-1), motion.t)
    # the dense grid's trapezoid error: < 1e-4 on 30 random designs, 8e-4 on the worst hypothesis
    # found; a wrong mass, gravity or Coriolis term is off by more than 1e-2
    assert abs(work - dissipated - lift) <= 2e-3 * gross + 1e-9
    n, duration, f3 = problem.dof, metrics["duration_s"], metrics["power_sq_integral"]
    assert metrics["energy_J"] == pytest.approx(gross, rel=1e-9)
    assert f3 >= gross**2 / (n * duration) * (1 - 1e-12)
    assert f3 >= metrics["f3_lower_bound"] * (1 - 1e-3)
    lifted = max(lift, 0.0) if damping.any() else lift
    assert metrics["f3_lower_bound"] == pytest.approx(lifted**2 / (n * duration), rel=1e-12)
    if metrics["f3_lower_bound"] > 0:
        assert metrics["f3_over_bound"] == pytest.approx(f3 / metrics["f3_lower_bound"], rel=1e-12)
    else:
        assert metrics["f3_over_bound"] is None or np.isnan(metrics["f3_over_bound"])
