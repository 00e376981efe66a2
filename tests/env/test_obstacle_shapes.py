"""Posed boxes and cylinders: the compiled distances against an independent oracle and PyBullet.

The oracle is the obstacle's signed distance function written here in numpy (a point's
distance to a box or a cylinder in its own frame), minimised along each capsule's axis by
scipy's bounded Brent search: nothing of the kernel's searches is shared.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize_scalar
from scipy.spatial.transform import Rotation

from viapoint.env import CATALOGUE, Obstacle, Problem, Scene
from viapoint.env.core.evaluator import TrajectoryEvaluator
from viapoint.env.problem.scenario import ScenarioError, load_scenario, parse_scenario
from viapoint.env.robot.kinematics import dh_frames

ROBOT = CATALOGUE["elbow-3r"]


def _sdf(points: np.ndarray, obstacle: Obstacle) -> np.ndarray:
    local = (points - np.asarray(obstacle.position)) @ Rotation.from_quat(obstacle.orientation).as_matrix()
    if obstacle.kind == "box":
        q = np.abs(local) - np.asarray(obstacle.half_extents)
        return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)
    radial = np.hypot(local[..., 0], local[..., 1]) - obstacle.radius
    axial = np.abs(local[..., 2]) - obstacle.length / 2
    return np.hypot(np.maximum(radial, 0.0), np.maximum(axial, 0.0)) + np.minimum(np.maximum(radial, axial), 0.0)


def _oracle(a: np.ndarray, b: np.ndarray, radius: float, obstacle: Obstacle) -> float:
    """The capsule's signed distance: the SDF's least value along its axis (convex in s)."""
    grid = np.linspace(0.0, 1.0, 201)
    values = _sdf(a + grid[:, None] * (b - a), obstacle)
    i = int(np.argmin(values))
    found = minimize_scalar(lambda s: float(_sdf(a + s * (b - a), obstacle)), method="bounded",
                            bounds=(grid[max(i - 1, 0)], grid[min(i + 1, 200)]), options={"xatol": 1e-12})
    return min(float(values[i]), float(found.fun)) - radius


def _random_obstacles(rng: np.random.Generator) -> list[Obstacle]:
    out = []
    for _ in range(3):
        orientation = tuple(Rotation.random(random_state=int(rng.integers(2**31))).as_quat())
        out.append(Obstacle("box", tuple(rng.uniform(-1.2, 1.2, 3)), half_extents=tuple(rng.uniform(0.03, 0.4, 3)),
                            orientation=orientation))
        orientation = tuple(Rotation.random(random_state=int(rng.integers(2**31))).as_quat())
        out.append(Obstacle("cylinder", tuple(rng.uniform(-1.2, 1.2, 3)), radius=float(rng.uniform(0.02, 0.3)),
                            length=float(rng.uniform(0.05, 0.8)), orientation=orientation))
    return out


def test_posed_box_and_cylinder_distances_are_exact_and_agree_with_pybullet():
    """1,200 configuration-obstacle pairs (3,600 link-obstacle pairs, half of them cylinders)
    on the DH elbow, whose links are exact capsules: the kernel equals the oracle to 1e-6 m,
    and PyBullet's GJK where apart to its accuracy (about 1e-3 m for these shapes)."""
    rng = np.random.default_rng(21)
    differences, bullet_differences, inside = [], [], 0
    for _ in range(2):
        obstacles = _random_obstacles(rng)
        scene = Scene(ROBOT, obstacles)
        try:
            evaluator = TrajectoryEvaluator(scene.robot, scene.joint_names, scene.ee_link_name, scene.ee_offset,
                                            scene.obstacles, (0.0, 0.0, -9.81), scene.actuator_inertia)
            lo, hi = scene.joint_limits.T
            qs = rng.uniform(lo, hi, (100, scene.dof))
            centres = np.broadcast_to([o.position for o in obstacles], (100, len(obstacles), 3))
            ours = evaluator.distances(qs, centres)
            bullet = scene.distances(qs)
            for row, q in enumerate(qs):
                origins = dh_frames(ROBOT.dh, q)[:, :3, 3]
                for k, obstacle in enumerate(obstacles):
                    exact = min(_oracle(origins[i], origins[i + 1], ROBOT.collision_radius, obstacle)
                                for i in range(3))
                    differences.append(ours[row, k] - exact)
                    if exact > 0:
                        bullet_differences.append(ours[row, k] - bullet[row, k])
                    else:
                        inside += 1
        finally:
            scene.close()
    assert len(differences) == 1200 and inside > 15  # penetrations are sampled too
    assert np.max(np.abs(differences)) < 1e-6
    assert np.max(np.abs(bullet_differences)) < 1e-3


POSED = Path(__file__).parent / "scenarios" / "panda-posed.yaml"


def _posed_scenario(**changes) -> dict:
    return load_scenario(POSED).model_dump(exclude_none=True) | changes


def test_posed_obstacles_reach_pybullet_through_the_scenario_file():
    """The scenario's rpy and quaternion arrive in PyBullet as they are meant: the kernel's
    capsules never report more clearance than PyBullet's meshes."""
    with Problem(parse_scenario(_posed_scenario())) as problem:
        bodies = problem.scene._obstacle_bodies
        pose = problem.scene.client.getBasePositionAndOrientation(bodies[0])[1]
        assert np.allclose(pose, Rotation.from_euler("xyz", [0.0, 0.2, 0.5]).as_quat(), atol=1e-9)
        rng = np.random.default_rng(4)
        lo, hi = problem.limits.T
        qs = rng.uniform(lo, hi, (200, problem.dof))
        ours = problem.evaluator.distances(qs, problem.obstacle_centres())
        mesh = problem.scene.distances(qs)
        apart = mesh > 0
        assert apart.sum() > 100 and np.all(ours[apart] <= mesh[apart])
        assert np.all(ours[~apart] < 0)


@pytest.mark.parametrize(("change", "message"), [
    ({"type": "sphere", "position": [0, 0, 0], "radius": 0.1, "rpy": [0, 0, 1]}, "only apply to boxes and cylinders"),
    ({"type": "cylinder", "position": [0, 0, 0], "radius": 0.1}, "a cylinder needs"),
    ({"type": "box", "position": [0, 0, 0], "half_extents": [1, 1, 1], "orientation": [0, 0, 0, 2]},
     "not a unit quaternion"),
    ({"type": "box", "position": [0, 0, 0], "half_extents": [1, 1, 1], "orientation": [0, 0, 0, 1],
      "rpy": [0, 0, 0]}, "not both"),
    ({"type": "box", "position": [0, 0, 0], "half_extents": [1, 1, 1], "length": 1}, "length only applies"),
])
def test_bad_posed_obstacles_are_refused_with_the_field(change, message):
    with pytest.raises(ScenarioError, match=message) as error:
        parse_scenario(_posed_scenario(obstacles=[change]))
    assert "obstacles.0" in str(error.value)


def test_the_observation_carries_each_obstacle_s_kind_size_and_orientation():
    from viapoint.env.envs.path_env import PathPlanningEnv
    from viapoint.env.envs.tasks import OBSTACLE_FEATURES

    env = PathPlanningEnv(str(POSED), obstacle_spread=0.02)
    try:
        observation, _ = env.reset(seed=3)
        slots = observation[7 + 3:].reshape(-1, OBSTACLE_FEATURES)
        box, cylinder = load_scenario(POSED).obstacle_list()
        np.testing.assert_allclose(slots[0, [0, 4, 5, 6]], [2.0, *box.half_extents], rtol=1e-6)
        np.testing.assert_allclose(slots[0, 7:], box.orientation, rtol=1e-6)
        np.testing.assert_allclose(slots[1, [0, 4, 5, 6]], [3.0, 0.04, 0.04, 0.15], rtol=1e-6)
        np.testing.assert_allclose(slots[1, 7:], cylinder.orientation, rtol=1e-6)
        assert 0 < np.linalg.norm(slots[1, 1:4] - cylinder.position) <= 0.02 * np.sqrt(3) + 1e-6  # spread moves it
        assert not slots[2:].any()
    finally:
        env.close()
