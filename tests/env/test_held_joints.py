"""Held joints: the Panda's fingers open where the scenario says, for PyBullet and the hot path alike."""

from __future__ import annotations

import numpy as np
import pytest

from viapoint.env import Problem, ScenarioError, load_scenario, parse_scenario

OPEN = {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}


def _panda(held: dict, obstacles: list | None = None) -> Problem:
    data = load_scenario("panda-table").model_dump(mode="json", exclude_none=True)
    data |= {"name": "held", "held_joints": held}
    if obstacles is not None:
        data["obstacles"] = obstacles
    return Problem(parse_scenario(data, "held"), variant="balanced")


def _link_pose(problem: Problem, name: str, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """PyBullet's world position and rotation of link ``name`` at configuration q."""
    scene = problem.scene
    scene.set_configuration(q)
    client = scene.client
    links = [client.getJointInfo(scene.body, j)[12].decode() for j in range(client.getNumJoints(scene.body))]
    state = client.getLinkState(scene.body, links.index(name), computeForwardKinematics=True)
    return np.array(state[4]), np.array(client.getMatrixFromQuaternion(state[5])).reshape(3, 3)


def test_a_held_finger_stands_open_along_its_axis():
    """The URDF: panda_finger_joint1 slides along the hand's +y, joint2 along -y: held at 0.04 m,
    each finger's frame is 0.04 m out along its axis from where it is closed (PyBullet's float32
    link states; the hot path's shapes are checked by the next test)."""
    with _panda({}) as closed, _panda(OPEN) as opened:
        q = closed.start
        hand_y = _link_pose(closed, "panda_hand", q)[1][:, 1]
        for finger, sign in (("panda_leftfinger", 1.0), ("panda_rightfinger", -1.0)):
            moved = _link_pose(opened, finger, q)[0] - _link_pose(closed, finger, q)[0]
            np.testing.assert_allclose(moved, sign * 0.04 * hand_y, atol=1e-6)


def test_open_fingers_straddle_what_closed_fingers_cut_through():
    """A 2 cm cube between the fingertips: closed fingers are inside it, open ones (8 cm apart)
    clear it; the hot path's shapes and PyBullet's meshes agree."""
    with _panda({}) as probe:
        q = probe.start
        point = probe.end_effector(q)
    cube = [{"type": "box", "position": [float(v) for v in point], "half_extents": [0.01, 0.01, 0.01]}]
    for held, inside in (({}, True), (OPEN, False)):
        with _panda(held, cube) as problem:
            hot = problem.evaluator.distances(q[None], problem.obstacle_centres(), problem.obstacle_rotations())
            mesh = problem.scene.distances(q[None])
            assert (hot.min() < 0) == inside and (mesh.min() < 0) == inside, (held, hot, mesh)


@pytest.mark.parametrize(("held", "message"), [
    ({"panda_finger_joint9": 0.01}, "no such joint"),
    ({"panda_finger_joint1": 0.05}, "outside its limits"),
    ({"panda_joint2": 0.1}, "planned joint"),
])
def test_a_held_joint_that_cannot_be_is_refused_by_name(held, message):
    with pytest.raises(ScenarioError, match=f"held_joints: .*{message}"):
        _panda(held)
