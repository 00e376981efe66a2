"""Inverse dynamics against closed-form two-link dynamics and against energy balance."""

from __future__ import annotations

import numpy as np
import pytest

from tests.env.test_friction import GAZ_A, GAZ_ALPHA, GAZ_OFFSET
from viapoint.env import JointSpline, Scene, get_robot
from viapoint.env.robot.kinematics import dh_frames

G = 9.81


def _two_link_torque(q, qd, qdd, m=10.0, length=1.0, radius=0.27):
    """Lagrangian dynamics of a planar 2R arm of uniform cylinders, gravity along -y."""
    lc = length / 2
    inertia = m * (3 * radius**2 + length**2) / 12  # about the axis normal to the plane
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    m11 = 2 * inertia + m * lc**2 + m * (length**2 + lc**2 + 2 * length * lc * c2)
    m12 = inertia + m * (lc**2 + length * lc * c2)
    m22 = inertia + m * lc**2
    h = -m * length * lc * s2
    g1 = (m * lc + m * length) * G * np.cos(q[0]) + m * lc * G * np.cos(q[0] + q[1])
    g2 = m * lc * G * np.cos(q[0] + q[1])
    return np.array([
        m11 * qdd[0] + m12 * qdd[1] + h * qd[1] ** 2 + 2 * h * qd[0] * qd[1] + g1,
        m12 * qdd[0] + m22 * qdd[1] - h * qd[0] ** 2 + g2,
    ])


def test_two_link_inverse_dynamics_is_the_closed_form():
    scene = Scene(get_robot("two-link-planar"), gravity=(0.0, -G, 0.0))
    rng = np.random.default_rng(5)
    q, qd, qdd = (rng.uniform(-2.5, 2.5, size=(60, 2)) for _ in range(3))
    try:
        expected = np.array([_two_link_torque(*s) for s in zip(q, qd, qdd, strict=True)])
        np.testing.assert_allclose(scene.inverse_dynamics(q, qd, qdd), expected, rtol=1e-6, atol=1e-9)
    finally:
        scene.close()


def test_actuator_inertia_adds_ia_times_acceleration():
    base = get_robot("two-link-planar")
    from dataclasses import replace

    geared = replace(base, actuator_inertia=(0.5, 0.25))
    rng = np.random.default_rng(2)
    q, qd, qdd = (rng.uniform(-1, 1, size=(10, 2)) for _ in range(3))
    plain, heavy = Scene(base), Scene(geared)
    try:
        diff = heavy.inverse_dynamics(q, qd, qdd) - plain.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(diff, qdd * np.array([0.5, 0.25]), atol=1e-12)
    finally:
        plain.close()
        heavy.close()


def _rest_to_rest(scene: Scene, q0, q1, via, duration=3.0, samples=4001):
    spline = JointSpline(np.array([0.0, duration / 2, duration]), np.vstack([q0, via, q1]))
    motion = spline.sample_uniform(samples)
    torque = scene.inverse_dynamics(motion.q, motion.qd, motion.qdd)
    power = np.sum(torque * motion.qd, axis=1)
    work = float(np.trapezoid(power, motion.t))
    gross = float(np.trapezoid(np.abs(power), motion.t))
    return work, gross


def _check_energy_balance(work, gross, potential_change):
    # Trapezoid error on 4001 samples of a smooth power curve is ~T^2/(12 N^2) * max|P''|,
    # below 1e-6 of the gross energy here; 1e-5 of it leaves room and still catches a
    # wrong mass, a missing gravity term or a dropped Coriolis term (each >1e-2).
    assert abs(work - potential_change) <= 1e-5 * gross
    assert gross > 1.0  # the motion really does work


def test_energy_balance_elbow():
    robot = get_robot("elbow-3r")
    scene = Scene(robot, gravity=(0.0, 0.0, -G))
    q0, q1, via = np.array([-1.2, -0.6, 1.3]), np.array([1.2, 0.2, 0.7]), np.array([0.3, 0.9, -0.4])

    def potential(q):
        origins = dh_frames(robot.dh, q)[:, :3, 3]
        centres = (origins[:-1] + origins[1:]) / 2
        return float(np.sum(np.asarray(robot.masses) * G * centres[:, 2]))

    try:
        work, gross = _rest_to_rest(scene, q0, q1, via)
        _check_energy_balance(work, gross, potential(q1) - potential(q0))
    finally:
        scene.close()


@pytest.mark.parametrize("name", ["kuka-iiwa", "franka-panda"])
def test_energy_balance_urdf_robot(name):
    """The torques' work is the potential energy gained plus what friction dissipated."""
    scene = Scene(get_robot(name), gravity=(0.0, 0.0, -G))
    client, body = scene.client, scene.body
    links = range(client.getNumJoints(body))
    masses = np.array([client.getDynamicsInfo(body, j)[0] for j in links])

    def potential(q):
        scene.set_configuration(q)
        heights = [s[0][2] for s in client.getLinkStates(body, list(links), computeForwardKinematics=True)]
        return float(np.sum(masses * G * np.asarray(heights)))

    q0 = np.array([-1.0, 0.6, 0.2, -1.4, 0.1, 1.0, 0.0])
    q1 = np.array([0.8, -0.3, -0.4, -0.9, 0.5, 0.4, 0.6])
    via = np.array([0.1, 0.9, 0.0, -1.8, -0.3, 1.2, 0.2])
    try:
        work, gross = _rest_to_rest(scene, q0, q1, via)
        # what friction took, by hand: PyBullet's joint damping, and the Panda's Gaz et al. sigmoid
        motion = JointSpline(np.array([0.0, 1.5, 3.0]), np.vstack([q0, via, q1])).sample_uniform(4001)
        damping = np.array([client.getJointInfo(body, j)[6] for j in scene.joint_indices])
        friction = damping * motion.qd
        if name == "franka-panda":
            A, o, alpha = (np.array(v) for v in (GAZ_A, GAZ_OFFSET, GAZ_ALPHA))
            friction = friction - A / (1 + np.exp(-alpha * o)) + A / (1 + np.exp(-alpha * (motion.qd + o)))
        dissipated = float(np.trapezoid(np.sum(friction * motion.qd, axis=1), motion.t))
        assert dissipated > 0.01 * gross  # friction takes a share of the work
        # Heights come from single-precision link states: ~1e-7 m x ~20 kg g adds ~1e-5 J.
        assert abs(work - dissipated - (potential(q1) - potential(q0))) <= 1e-5 * gross + 1e-4
        assert gross > 1.0
    finally:
        scene.close()
