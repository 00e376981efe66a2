"""Tasks that turn: per-row obstacle rotations through the kernels, the env's rotation spread
and goal-orientation spread, their gradients, and the suite's turned instances.

Distances are checked against the oracle of ``test_obstacle_shapes`` (a numpy SDF minimised
by scipy) and against PyBullet's meshes with the obstacles turned there; gradients against
extrapolated differences of the cost.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from tests.env.test_gradient import _richardson
from tests.env.test_obstacle_shapes import ROBOT, _oracle, _random_obstacles
from tests.env.test_pose_goal import _pose_scenario
from viapoint.env import Obstacle, Scene
from viapoint.env.core.evaluator import TrajectoryEvaluator
from viapoint.env.problem.verdict import rotation_angle
from viapoint.env.robot.kinematics import dh_frames

POSED = Path(__file__).parent / "scenarios" / "panda-posed.yaml"


@pytest.mark.slow  # ~14 s: 300 turned rows against the oracle; make test stays under ten minutes
def test_each_row_turns_its_own_obstacles_exactly():
    """300 rows, each with its own random rotation of every box and cylinder (the evaluator
    built them unturned): the kernel equals the oracle of the turned shapes to 1e-6 m."""
    rng = np.random.default_rng(5)
    built = [Obstacle(o.kind, o.position, half_extents=o.half_extents, radius=o.radius, length=o.length)
             for o in _random_obstacles(rng)]
    scene = Scene(ROBOT, built)
    try:
        evaluator = TrajectoryEvaluator(scene.robot, scene.joint_names, scene.ee_link_name, scene.ee_offset,
                                        scene.obstacles, (0.0, 0.0, -9.81), scene.actuator_inertia)
        lo, hi = scene.joint_limits.T
        rows = 300
        qs = rng.uniform(lo, hi, (rows, scene.dof))
        rotations = Rotation.random(rows * len(built), random_state=7).as_matrix().reshape(rows, len(built), 3, 3)
        centres = np.broadcast_to([o.position for o in built], (rows, len(built), 3))
        ours = evaluator.distances(qs, centres, rotations)
        unturned = evaluator.distances(qs, centres)
    finally:
        scene.close()
    differences = []
    for row, q in enumerate(qs):
        origins = dh_frames(ROBOT.dh, q)[:, :3, 3]
        for k, obstacle in enumerate(built):
            turned = Obstacle(obstacle.kind, obstacle.position, half_extents=obstacle.half_extents,
                              radius=obstacle.radius, length=obstacle.length,
                              orientation=tuple(Rotation.from_matrix(rotations[row, k]).as_quat()))
            exact = min(_oracle(origins[i], origins[i + 1], ROBOT.collision_radius, turned) for i in range(3))
            differences.append(ours[row, k] - exact)
    assert np.max(np.abs(differences)) < 1e-6
    assert np.max(np.abs(ours - unturned)) > 0.05  # the rotations matter to these distances


@pytest.fixture(scope="module")
def turning_env():
    environment = gym.make("viapoint/PathPlanning-v0", scenario=str(POSED), variant="avoid",
                           obstacle_spread=0.03, obstacle_rotation_spread=0.6)
    yield environment.unwrapped
    environment.close()


def _slots(observation: np.ndarray, dof: int, count: int) -> np.ndarray:
    return observation[dof + 3:].reshape(-1, 11)[:count]


def test_the_rotation_spread_turns_boxes_and_cylinders_reproducibly(turning_env):
    env, n = turning_env, turning_env.problem.dof
    nominal = _slots(env.tasks.nominal.observation, n, 2)
    first, _ = env.reset(seed=4)
    again, _ = env.reset(seed=4)
    np.testing.assert_array_equal(first, again)
    for slot, home, rotation, obstacle in zip(_slots(first, n, 2), nominal, env.task.rotations,
                                              env.problem.scene.obstacles, strict=True):
        turned = Rotation.from_quat(slot[7:]) * Rotation.from_quat(home[7:]).inv()
        assert 0.0 < turned.magnitude() <= np.sqrt(3) * 0.6 + 1e-6
        np.testing.assert_allclose(Rotation.from_quat(slot[7:]).as_matrix(), rotation, atol=1e-6)
        np.testing.assert_allclose(slot[4:7], obstacle.half_sizes(), atol=1e-7)  # the shape does not change
    other, _ = env.reset(seed=5)
    assert not np.allclose(other, first)


def test_a_turned_task_is_judged_on_the_turned_obstacles(turning_env):
    """The env's clearance is the kernel's on the turned shapes: never above PyBullet's mesh
    distance to the same turned obstacles, and within the fitted hulls' slack of it; the
    scene is back where it was afterwards."""
    env, problem = turning_env, turning_env.problem
    home = problem.scene.obstacles
    for seed in range(4):
        env.reset(seed=seed)
        task = env.task
        action = task.initial_action
        _, _, _, _, info = env.step(action)
        checked = problem.evaluate_batch_normalized(action[None], mesh_check=True, **task.rows())
        clearance, mesh = checked.metrics["clearance_m"][0], checked.metrics["mesh_clearance_m"][0]
        assert info["metrics"]["clearance_m"] == pytest.approx(clearance, abs=1e-12)
        assert clearance <= mesh + 1e-9 and mesh - clearance < 0.006
        unturned = problem.evaluate_batch_normalized(action[None], goals=task.goal[None],
                                                     centres=task.centres[None]).metrics["clearance_m"][0]
        assert unturned != clearance
    assert problem.scene.obstacles == home


def test_the_reward_gradient_holds_with_turned_obstacles(turning_env):
    env, problem = turning_env, turning_env.problem
    env.reset(seed=2)
    rng = np.random.default_rng(9)
    for _ in range(2):
        z = np.clip(env.task.initial_action + 0.05 * rng.normal(size=env.task.initial_action.size), -0.95, 0.95)
        gradient = env.reward_gradient(z)
        reference = -_richardson(
            lambda v: problem.evaluate_batch_normalized(v[None], clip=False, **env.task.rows()).objective[0],
            z.astype(float), 1e-5)
        np.testing.assert_allclose(gradient, reference, rtol=0, atol=1e-6 * np.abs(reference).max())


@pytest.fixture(scope="module")
def pose_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("pose") / "panda-pose.yaml"
    scenario = _pose_scenario(orientation_tolerance=[0.01, 0.01, 0.05])
    path.write_text(yaml.safe_dump(scenario | {"name": "panda-pose"}))
    return path


def test_the_goal_orientation_spread_turns_the_goal_and_plans_for_it(pose_path):
    """Each reset's goal frame is the nominal one turned about its own axes; the initial action
    ends on the turned pose (not on the nominal one), the observation shows it, and the
    gradient on that task is the cost's derivative."""
    environment = gym.make("viapoint/PathPlanning-v0", scenario=str(pose_path), goal_orientation_spread=0.3)
    env = environment.unwrapped
    try:
        n, nominal = env.problem.dof, env.tasks.nominal.goal_rotation
        observation, info = env.reset(seed=1)
        again, _ = env.reset(seed=1)
        np.testing.assert_array_equal(observation, again)
        goal_rotation = env.task.goal_rotation
        turn = rotation_angle(nominal.T @ goal_rotation)
        assert 0.01 < turn <= np.sqrt(3) * 0.3 + 1e-9
        np.testing.assert_allclose(Rotation.from_quat(observation[n + 3:n + 7]).as_matrix(), goal_rotation, atol=1e-6)
        _, _, _, _, step_info = env.step(info["initial_action"])
        assert step_info["metrics"]["ee_orientation_error_rad"] < 1e-6
        assert "goal" not in step_info["violations"]
        x = env.problem.design(env.problem.layout.decode(info["initial_action"])[None], env.task.goal[None],
                               goal_rotation[None])[0]
        tool = env.problem.evaluator.tool_rotations(x[-n:][None])[0]
        assert rotation_angle(nominal.T @ tool) == pytest.approx(turn, abs=1e-6)
        z = np.clip(info["initial_action"] + 0.05 * np.random.default_rng(2).normal(size=x.size), -0.95, 0.95)
        reference = -_richardson(
            lambda v: env.problem.evaluate_batch_normalized(v[None], clip=False, **env.task.rows()).objective[0],
            z.astype(float), 1e-5)
        np.testing.assert_allclose(env.reward_gradient(z), reference, rtol=0, atol=1e-6 * np.abs(reference).max())
    finally:
        environment.close()


def test_reset_options_fix_the_orientations(pose_path):
    environment = gym.make("viapoint/PathPlanning-v0", scenario=str(pose_path))
    env = environment.unwrapped
    try:
        turned = Rotation.from_matrix(env.tasks.nominal.goal_rotation) * Rotation.from_rotvec([0.0, 0.0, 0.2])
        env.reset(seed=0, options={"goal_orientation": turned.as_quat().tolist(),
                                   "obstacle_orientations": [[0, 0, 0, 1], [0, 0, 0.6, 0.8], [0, 0, 0, 1]]})
        np.testing.assert_allclose(env.task.goal_rotation, turned.as_matrix(), atol=1e-12)
        np.testing.assert_allclose(env.task.rotations[1], Rotation.from_quat([0, 0, 0.6, 0.8]).as_matrix())
        _, _, _, _, info = env.step(env.task.initial_action)
        assert info["metrics"]["ee_orientation_error_rad"] < 1e-6
        with pytest.raises(ValueError, match="goal_orientation: not a unit quaternion"):
            env.reset(options={"goal_orientation": [0, 0, 0, 2]})
        with pytest.raises(ValueError, match=r"obstacle_orientations: expected 3 quaternion\(s\)"):
            env.reset(options={"obstacle_orientations": [[0, 0, 0, 1]]})
        with pytest.raises(ValueError, match="goal_orientation: not a unit quaternion"):
            env.reset(options={"goal_orientation": [float("nan"), 0, 0, 1]})
    finally:
        environment.close()


def test_orientation_spreads_are_validated_and_odd_ones_warned():
    with pytest.raises(ValueError, match="obstacle_rotation_spread: must be an angle between 0 and pi"):
        gym.make("viapoint/PathPlanning-v0", scenario="paper-elbow", obstacle_rotation_spread=4.0)
    with pytest.raises(ValueError, match="goal_orientation_spread: must be a number"):
        gym.make("viapoint/PathPlanning-v0", scenario="paper-elbow", goal_orientation_spread="wide")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        environment = gym.make("viapoint/PathPlanning-v0", scenario="paper-elbow", goal_orientation_spread=0.2)
    try:
        assert any("goal is a position" in str(w.message) for w in caught)
        with pytest.raises(ValueError, match="goal_orientation: the scenario's goal is a position"):
            environment.reset(options={"goal_orientation": [0, 0, 0, 1]})
    finally:
        environment.close()
