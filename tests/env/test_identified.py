"""The Panda with Gaz et al.'s identified inertials and Franka's datasheet limits, as PyBullet
loads it: every link's mass, its principal inertias and its centre of mass read back from
PyBullet itself, the limits from its joint info, and the model file named by its hash."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from viapoint.env import Scene, get_robot
from viapoint.env.robot.identified import load_model_data


@pytest.fixture(scope="module")
def panda():
    scene = Scene(get_robot("franka-panda"))
    yield scene
    scene.close()


def _links(scene: Scene) -> dict[str, int]:
    client, body = scene.client, scene.body
    names = {client.getBodyInfo(body)[0].decode(): -1}
    names.update({client.getJointInfo(body, j)[12].decode(): j for j in range(client.getNumJoints(body))})
    return names


def test_pybullet_loads_the_identified_inertials(panda):
    """PyBullet's own reading of each link: the mass, the centre of mass in the link frame and
    the inertia tensor's principal moments (PyBullet diagonalises it) equal the paper's (the
    fixed base, which PyBullet gives no mass, aside)."""
    data, index = load_model_data("franka-panda"), _links(panda)
    client, body = panda.client, panda.body
    for name, values in data.links.items():
        if index[name] < 0:
            continue
        info = client.getDynamicsInfo(body, index[name])
        xx, yy, zz, xy, xz, yz = values["inertia"]
        tensor = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        assert info[0] == pytest.approx(values["mass"], rel=1e-9), name
        assert np.sort(info[2]) == pytest.approx(np.sort(np.linalg.eigvalsh(tensor)), rel=1e-6, abs=1e-12), name
        assert np.asarray(info[3]) == pytest.approx(values["origin"], abs=1e-9), name
    arm = sum(data.links[f"panda_link{i}"]["mass"] for i in range(1, 8))
    assert arm == pytest.approx(16.06, abs=0.01)  # Gaz et al.: the seven moving links, about 16 kg


def test_the_datasheet_limits_are_the_urdf_limits(panda):
    limits = load_model_data("franka-panda").limits
    np.testing.assert_array_equal(panda.joint_limits, np.column_stack([limits["lower"], limits["upper"]]))
    np.testing.assert_array_equal(panda.urdf_limits["velocity"], limits["velocity"])
    np.testing.assert_array_equal(panda.urdf_limits["torque"], limits["torque"])
    assert set(get_robot("franka-panda").published_limits()) >= {"acceleration", "jerk", "torque_rate"}


def test_the_model_file_is_named_by_its_hash_and_finds_its_meshes():
    robot = get_robot("franka-panda")
    with robot.urdf_file() as path:
        text = Path(path).read_text()
    assert Path(path).stem.endswith(hashlib.sha256(text.encode()).hexdigest()[:16])
    meshes = [line.split('filename="', 1)[1].split('"', 1)[0] for line in text.splitlines() if "filename=" in line]
    assert meshes and all(Path(mesh).is_absolute() and Path(mesh).is_file() for mesh in meshes)
