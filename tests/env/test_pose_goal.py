"""Pose goals: the tool frame (ee_offset), its orientation against PyBullet, the adjoint of the
orientation term, inverse kinematics to a pose, and MotionBenchMaker's per-axis tolerances."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tests.env.test_gradient import _assert_gradient, _points
from viapoint.env import Problem
from viapoint.env.problem.scenario import ScenarioError, load_scenario, parse_scenario
from viapoint.env.problem.verdict import GoalTolerance, xyz_angles

TOOL = Rotation.from_rotvec([0.3, -0.2, 0.5])
TOOL_POINT = [0.01, -0.02, 0.1]


def _pose_scenario(**goal) -> dict:
    """panda-shelf with a tool frame, and the goal pose the tool has at a reachable configuration."""
    base = load_scenario("panda-shelf").model_dump(exclude_none=True)
    tool = {"position": TOOL_POINT, "orientation": TOOL.as_quat().tolist()}
    with Problem(parse_scenario(base | {"ee_offset": tool})) as probe:
        q = np.array([0.4, 0.3, -0.2, -1.8, 0.1, 2.0, 0.6])
        position = probe.end_effector(q)
        orientation = Rotation.from_matrix(probe.evaluator.tool_rotations(q[None])[0]).as_quat()
    return base | {"ee_offset": tool,
                   "goal": {"position": position.tolist(), "orientation": orientation.tolist()} | goal}


@pytest.fixture(scope="module")
def pose_problem():
    with Problem(parse_scenario(_pose_scenario(position_tolerance=[0.002, 0.002, 0.004],
                                               orientation_tolerance=[0.01, 0.01, 0.05]))) as problem:
        yield problem


def test_the_tool_frame_is_pybullets_link_frame_turned_by_the_offset(pose_problem):
    scene, rng = pose_problem.scene, np.random.default_rng(3)
    lo, hi = pose_problem.limits.T
    for q in rng.uniform(lo, hi, (20, pose_problem.dof)):
        scene.set_configuration(q)
        state = scene.client.getLinkState(scene.body, scene.ee_link, computeForwardKinematics=True)
        link = Rotation.from_quat(state[5]).as_matrix()
        np.testing.assert_allclose(pose_problem.evaluator.tool_rotations(q[None])[0], link @ TOOL.as_matrix(),
                                   atol=5e-7)  # PyBullet's link state is single precision (and
        # goes through the inertial frame, turned to the identified tensors' principal axes)
        np.testing.assert_allclose(pose_problem.end_effector(q), np.asarray(state[4]) + link @ TOOL_POINT, atol=2e-7)


def test_the_on_goal_projection_reaches_the_pose_and_the_verdict_passes_it(pose_problem):
    dense = pose_problem.report(pose_problem.initial_x)
    assert dense.metrics["ee_error_m"] < 1e-9
    assert dense.metrics["ee_orientation_error_rad"] < 1e-8
    assert dense.metrics["goal_error_ratio"] < 1e-6
    assert "goal" not in pose_problem.judge(dense).violations


@pytest.mark.parametrize("final", ["free", "on-goal"])
def test_the_adjoint_of_a_pose_goal_is_the_derivative_of_the_cost(pose_problem, final):
    """The orientation term's adjoint (and, on-goal, the pose projection's Jacobian) against
    extrapolated differences of the cost."""
    with Problem(pose_problem.scenario, final=final, via_points=2) as problem:
        for x in _points(problem, 2, 0.05, seed=12)[1:]:  # off the goal: the orientation term is not 0
            _assert_gradient(problem, x)


def test_per_axis_tolerances_mean_what_motionbenchmaker_means():
    """A box of full side lengths (|offset_i| <= side_i / 2) and a bound per goal-frame axis on the
    X-Y-Z Euler angles of R_goal^T R_tool (the angles of Rx(a) Ry(b) Rz(c), built here by hand)."""
    tolerance = GoalTolerance(1e-3, box=(0.002, 0.004, 0.006), angles=(0.01, 0.02, 0.05))

    def rx(a):
        return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])

    def ry(b):
        return np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])

    def rz(c):
        return np.array([[np.cos(c), -np.sin(c), 0], [np.sin(c), np.cos(c), 0], [0, 0, 1]])

    angles = np.array([0.004, -0.015, 0.045])
    np.testing.assert_allclose(xyz_angles((rx(angles[0]) @ ry(angles[1]) @ rz(angles[2]))[None])[0], angles,
                               atol=1e-12)
    wide = np.random.default_rng(2).uniform(-1.4, 1.4, (5, 3))  # past small angles, short of gimbal lock
    built = np.array([rx(a) @ ry(b) @ rz(c) for a, b, c in wide])
    np.testing.assert_allclose(xyz_angles(built), wide, atol=1e-12)
    inside = tolerance.error_ratio(np.array([[0.0009, -0.0019, 0.0029]]), angles[None])
    assert inside[0] < 1
    for axis, side in enumerate((0.002, 0.004, 0.006)):
        offset = np.zeros((1, 3))
        offset[0, axis] = 0.51 * side
        assert tolerance.error_ratio(offset, None)[0] > 1  # past the box's face, whatever the others
    for axis, limit in enumerate((0.01, 0.02, 0.05)):
        turned = np.zeros((1, 3))
        turned[0, axis] = 1.05 * limit
        assert tolerance.error_ratio(np.zeros((1, 3)), turned)[0] > 1
    # 0.045 rad about z is within z's 0.05 although it is beyond x's 0.01: per axis, not a norm
    assert tolerance.error_ratio(np.zeros((1, 3)), np.array([[0.0, 0.0, 0.045]]))[0] < 1


def test_the_verdict_names_a_pose_miss(pose_problem):
    x = pose_problem.initial_x.copy()
    with Problem(pose_problem.scenario, final="free") as free:
        x[-free.dof:] += 0.02  # the final configuration off the pose
        dense = free.report(x)
        verdict = free.judge(dense)
    assert "goal" in verdict.violations
    reason = verdict.reasons[verdict.violations.index("goal")]
    assert "box of half sides (1, 1, 2) mm" in reason and "orientation error about the goal's x, y, z" in reason


@pytest.mark.parametrize(("goal", "message"), [
    ({"position": [0.3, 0.2, 0.5], "orientation_tolerance": [0.01, 0.01, 0.01]}, "needs an orientation"),
    ({"position": [0.3, 0.2, 0.5], "orientation": [0, 0, 0, 2]}, "not a unit quaternion"),
    ({"position": [0.3, 0.2, 0.5], "orientation": [0, 0, 0, 1], "orientation_tolerance": [2, 0.1, 0.1]},
     "below pi/2"),
    ({"position": [0.3, 0.2, 0.5], "position_tolerance": [0.001, -1, 0.001]}, "position_tolerance"),
])
def test_bad_goals_are_refused_with_the_field(goal, message):
    base = load_scenario("panda-shelf").model_dump(exclude_none=True)
    with pytest.raises(ScenarioError, match=message) as caught:
        parse_scenario(base | {"goal": goal})
    assert "goal" in str(caught.value)


def test_a_bare_position_is_still_a_position_goal():
    base = load_scenario("panda-shelf").model_dump(exclude_none=True)
    scenario = parse_scenario(base | {"goal": [0.1, 0.55, 0.35]})
    assert scenario.goal.position == (0.1, 0.55, 0.35) and scenario.goal.orientation is None
    with Problem(scenario) as problem:
        assert problem.goal_rotation is None and "ee_orientation_error_rad" not in problem.report(
            problem.initial_x).metrics


def test_the_env_observes_the_goal_orientation(tmp_path):
    """A pose-goal scenario's observation carries the goal's quaternion after its position; its
    initial action ends on the pose."""
    import gymnasium as gym
    import yaml

    scenario = _pose_scenario(orientation_tolerance=[0.01, 0.01, 0.05])
    path = tmp_path / "panda-pose.yaml"
    path.write_text(yaml.safe_dump(scenario | {"name": "panda-pose"}))
    environment = gym.make("viapoint/PathPlanning-v0", scenario=str(path))
    try:
        observation, info = environment.reset(seed=0)
        n = 7
        assert environment.observation_space.shape == observation.shape
        np.testing.assert_allclose(observation[n:n + 3], scenario["goal"]["position"], atol=1e-6)
        quaternion = observation[n + 3:n + 7]
        expected = np.asarray(scenario["goal"]["orientation"])
        assert min(np.abs(quaternion - expected).max(), np.abs(quaternion + expected).max()) < 1e-6
        _, _, *_, step_info = environment.step(info["initial_action"])
        assert step_info["metrics"]["ee_orientation_error_rad"] < 1e-6
        assert "goal" not in step_info["violations"]
    finally:
        environment.close()


def test_an_ik_seed_of_the_wrong_size_is_refused_and_a_right_one_is_a_start_of_the_search():
    base = load_scenario("panda-shelf").model_dump(exclude_none=True)
    with pytest.raises(ScenarioError, match=r"goal\.ik_seed: needs 7 values, got 3"):
        Problem(parse_scenario(base | {"goal": base["goal"] | {"ik_seed": [0.0, 0.1, 0.2]}}))
    with Problem(load_scenario("panda-shelf")) as plain:
        reached = plain.initial_x[-plain.dof:]
    with Problem(parse_scenario(base | {"goal": base["goal"] | {"ik_seed": list(reached)}})) as seeded:
        np.testing.assert_allclose(seeded.end_effector(seeded.initial_x[-seeded.dof:]), seeded.goal, atol=1e-6)
