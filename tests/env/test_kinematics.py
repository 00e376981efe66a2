"""The generated URDF in PyBullet against the DH product formula."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from viapoint.env import Obstacle, Scene, get_robot
from viapoint.env.robot.kinematics import dh_frames, dh_transform, ik_solutions, solve_ik
from viapoint.env.robot.robots import cylinder_inertia

DH_ROBOTS = ["two-link-planar", "elbow-3r"]


def _segment_distance(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    s = np.clip(np.dot(point - a, ab) / np.dot(ab, ab), 0.0, 1.0)
    return float(np.linalg.norm(a + s * ab - point))


def test_dh_transform_matches_elementary_product():
    theta, a, alpha, d = 0.3, 0.7, -1.1, 0.4
    rz = np.array([[np.cos(theta), -np.sin(theta), 0, 0], [np.sin(theta), np.cos(theta), 0, 0],
                   [0, 0, 1, 0], [0, 0, 0, 1]])
    tz = np.eye(4)
    tz[2, 3] = d
    tx = np.eye(4)
    tx[0, 3] = a
    rx = np.array([[1, 0, 0, 0], [0, np.cos(alpha), -np.sin(alpha), 0],
                   [0, np.sin(alpha), np.cos(alpha), 0], [0, 0, 0, 1]])
    np.testing.assert_allclose(dh_transform(theta, a, alpha, d), rz @ tz @ tx @ rx, atol=1e-15)


@pytest.mark.parametrize("name", DH_ROBOTS)
def test_link_geometry_in_pybullet_is_the_dh_chain(name):
    """Distances from probe points to the URDF capsules equal those to the DH segments.

    Bullet's collision world is double precision, so this checks the frame origins
    that PyBullet places to 1e-9 for random configurations and probe points.
    """
    robot = get_robot(name)
    rng = np.random.default_rng(7)
    probes = rng.uniform(-2.5, 2.5, size=(6, 3))
    scene = Scene(robot, [Obstacle("point", tuple(p)) for p in probes])
    try:
        for q in rng.uniform(robot.limits[:, 0], robot.limits[:, 1], size=(40, robot.dof)):
            origins = dh_frames(robot.dh, q)[:, :3, 3]
            expected = [
                min(_segment_distance(p, a, b) for a, b in itertools.pairwise(origins))
                - robot.collision_radius
                for p in probes
            ]
            np.testing.assert_allclose(scene.distances(q)[0], expected, atol=1e-9)
    finally:
        scene.close()


@pytest.mark.parametrize("name", DH_ROBOTS)
def test_link_frames_from_pybullet_state_match_dh(name):
    """PyBullet's link-state API reports single-precision poses: 1e-6 is its resolution."""
    robot = get_robot(name)
    scene = Scene(robot)
    rng = np.random.default_rng(3)
    try:
        for q in rng.uniform(robot.limits[:, 0], robot.limits[:, 1], size=(25, robot.dof)):
            origins = dh_frames(robot.dh, q)[:, :3, 3]
            np.testing.assert_allclose(scene.chain_points(q)[0], origins, atol=1e-6)
            np.testing.assert_allclose(scene.end_effector(q), origins[-1], atol=1e-6)
    finally:
        scene.close()


def _dh_mass_matrix(robot, q: np.ndarray) -> np.ndarray:
    """M = sum_i m_i Jv_i^T Jv_i + Jw_i^T I_i Jw_i, from the DH frames and cylinder inertia."""
    frames = dh_frames(robot.dh, q)
    origins, axes = frames[:, :3, 3], frames[:, :3, 2]
    n = robot.dof
    matrix = np.zeros((n, n))
    for i in range(n):
        segment = origins[i + 1] - origins[i]
        length = np.linalg.norm(segment)
        axial, transverse = cylinder_inertia(robot.masses[i], robot.inertia_radius, length)
        u = segment / length
        inertia = transverse * np.eye(3) + (axial - transverse) * np.outer(u, u)
        centre = origins[i] + segment / 2
        jv = np.zeros((3, n))
        jw = np.zeros((3, n))
        for j in range(i + 1):
            jv[:, j] = np.cross(axes[j], centre - origins[j])
            jw[:, j] = axes[j]
        matrix += robot.masses[i] * jv.T @ jv + jw.T @ inertia @ jw
    return matrix


@pytest.mark.parametrize("name", DH_ROBOTS)
def test_mass_matrix_matches_cylinder_links(name):
    """Checks the URDF's inertial frames (orientation of each cylinder) as well as masses."""
    robot = get_robot(name)
    scene = Scene(robot)
    rng = np.random.default_rng(11)
    try:
        for q in rng.uniform(robot.limits[:, 0], robot.limits[:, 1], size=(20, robot.dof)):
            np.testing.assert_allclose(scene.mass_matrix(q), _dh_mass_matrix(robot, q), rtol=1e-9, atol=1e-12)
    finally:
        scene.close()


def test_box_distance_and_penetration():
    """A straight two-link arm along x under a box: gap and depth by hand."""
    robot = get_robot("two-link-planar")
    above = Obstacle("box", (1.0, 0.5, 0.0), half_extents=(0.2, 0.3, 0.2))  # bottom face at y = 0.2
    through = Obstacle("box", (1.5, 0.0, 0.0), half_extents=(0.1, 0.08, 0.1))  # arm axis inside
    scene = Scene(robot, [above, through])
    try:
        gap, depth = scene.distances(np.zeros(2))[0]
        assert gap == pytest.approx(0.2 - robot.collision_radius, abs=1e-6)
        assert depth == pytest.approx(-(0.08 + robot.collision_radius), abs=1e-6)
    finally:
        scene.close()


@pytest.mark.parametrize("scenario", ["paper-two-link", "paper-elbow", "iiwa-reach", "panda-shelf"])
def test_the_reach_ball_holds_the_tool_at_every_configuration(scenario):
    """``Scene.reach`` bounds where the tool can be (IK skips goals beyond it): 2,000 random
    configurations inside the limits all put the tool point inside the ball, and the
    planar two-link arm's ball is its two 1 m links exactly."""
    from viapoint.env import Problem

    with Problem(scenario) as problem:
        scene = problem.scene
        centre, radius = scene.reach()
        low, high = scene.joint_limits.T
        qs = np.random.default_rng(4).uniform(low, high, (2000, scene.dof))
        tools = np.array([scene.end_effector(q) for q in qs])
        np.testing.assert_allclose([problem.end_effector(q) for q in qs[:50]], tools[:50], atol=1e-6)  # what IK solves
        assert np.max(np.linalg.norm(tools - centre, axis=1)) <= radius + 1e-6  # PyBullet works in float32
        assert np.max(np.linalg.norm(tools - centre, axis=1)) > 0.8 * radius  # and not a loose one
        if scenario == "paper-two-link":
            assert radius == pytest.approx(2.0, abs=1e-12)
        assert problem.goal_configurations(centre + np.array([0.0, 0.0, radius + 0.01])).shape == (0, scene.dof)


def _two_link_solutions(x: float, y: float) -> np.ndarray:
    """The planar two-link arm's (unit links) closed-form inverse kinematics: both elbows."""
    elbow = np.arccos((x * x + y * y - 2.0) / 2.0)
    return np.array([[np.arctan2(y, x) - np.arctan2(np.sin(e), 1.0 + np.cos(e)), e] for e in (elbow, -elbow)])


def test_batched_ik_finds_the_closed_form_solutions_a_limit_and_no_more():
    """From a seed grid, every closed-form solution inside the limits is found to 1e-12 rad, one
    whose shoulder lies exactly on a limit too (the step holds a joint on its bound out), and
    nothing for a target out of reach."""
    dh = get_robot("two-link-planar").dh

    def forward(qs: np.ndarray) -> np.ndarray:
        return np.array([dh_frames(dh, q)[-1, :3, 3] for q in qs])

    target = np.array([1.2, 0.9, 0.0])
    exact = _two_link_solutions(*target[:2])
    seeds = np.array(list(itertools.product(np.linspace(-1.5, 1.5, 5), np.linspace(-2.8, 2.8, 5))))
    wide = np.array([[-1.7, 1.7], [-2.967, 2.967]])
    found = ik_solutions(forward, target, wide, seeds)
    assert len(found) == 2
    for q in exact:
        assert min(np.max(np.abs(q - f)) for f in found) < 1e-12
    on_bound = wide.copy()
    on_bound[0, 1] = exact[:, 0].max()  # the larger shoulder angle is the limit itself
    found = ik_solutions(forward, target, on_bound, seeds)
    assert len(found) == 2 and min(np.max(np.abs(exact[np.argmax(exact[:, 0])] - f)) for f in found) < 1e-12
    assert ik_solutions(forward, np.array([2.1, 0.0, 0.0]), wide, seeds) == []
    reached, error = solve_ik(forward, np.array([2.1, 0.0, 0.0]), seeds, wide)
    assert np.all(error > 0.099) and np.all((reached >= wide[:, 0]) & (reached <= wide[:, 1]))


def test_quaternion_matrix_is_pybullets_for_one_and_for_a_batch():
    """The closed form against PyBullet's own conversion, for unit and unnormalised quaternions."""
    import pybullet

    from viapoint.env.robot.model import quaternion_matrix

    quaternions = np.random.default_rng(3).normal(size=(20, 4))
    batch = quaternion_matrix(quaternions * 3.0)  # scale is normalised away
    assert batch.shape == (20, 3, 3) and quaternion_matrix(np.empty((0, 4))).shape == (0, 3, 3)
    for quaternion, matrix in zip(quaternions, batch, strict=True):
        unit = quaternion / np.linalg.norm(quaternion)
        expected = np.reshape(pybullet.getMatrixFromQuaternion(unit.tolist()), (3, 3))
        np.testing.assert_allclose(quaternion_matrix(unit), expected, atol=1e-12)
        np.testing.assert_allclose(matrix, expected, atol=1e-12)
