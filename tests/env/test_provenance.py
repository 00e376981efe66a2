"""Every result says what it was computed with: the model file and its hash, the limits and their
sources, the joints, the gravity; a DH robot's generated URDF is kept beside the result."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pybullet

from tests.test_cli import run_cli
from viapoint.env import Problem
from viapoint.env.problem.provenance import provenance


def test_the_panda_names_its_file_its_data_and_its_fingers():
    with Problem("panda-shelf", variant="avoid") as problem:
        document = provenance(problem)
        with problem.robot.urdf_file() as path:
            digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
            # the file the hash names is the one PyBullet loads: its joints in the order given
            client = pybullet.connect(pybullet.DIRECT)
            try:
                body = pybullet.loadURDF(path, useFixedBase=True, physicsClientId=client)
                names = [pybullet.getJointInfo(body, j, physicsClientId=client)[1].decode()
                         for j in range(pybullet.getNumJoints(body, physicsClientId=client))]
            finally:
                pybullet.disconnect(client)
    robot = document["robot"]
    assert robot["urdf_sha256"] == digest and robot["urdf_file"] == Path(path).name
    assert robot["model_data"] == "franka-panda.yaml" and "Gaz" in robot["model_data_sources"]["inertials"]
    assert not robot["generated_from_dh"]
    assert robot["friction"]["coulomb_amplitude_Nm"][3] == 1.2794 and robot["friction"]["viscous_Nms_rad"] == [0.0] * 7
    assert document["joint_names"] == [f"panda_joint{i}" for i in range(1, 8)]
    assert [n for n in names if n in document["joint_names"]] == document["joint_names"]
    assert document["unplanned_joints"] == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    assert document["gravity_m_s2"] == [0.0, 0.0, -9.81]
    assert document["actuator_limits"]["acceleration"]["values"][1] == 7.5
    assert document["limit_check"]["instants"] >= 20000


def test_a_dh_result_keeps_its_generated_urdf_beside_it(tmp_path):
    out = tmp_path / "two-link.json"
    done = run_cli("solve", "--scenario", "paper-two-link", "--variant", "test1-limits", "--budget", "60",
                   "--out", str(out))
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    beside = tmp_path / "two-link.urdf"
    assert f"robot model: {beside}" in done.stdout
    assert hashlib.sha256(beside.read_bytes()).hexdigest() == result["provenance"]["robot"]["urdf_sha256"]
    assert result["provenance"]["robot"]["generated_from_dh"]
    assert result["provenance"]["actuator_limits"]["torque"]["source"] == \
        "scenario: variants.test1-limits.torque_limits"
    assert result["provenance"]["actuator_limits"]["jerk"] is None
    assert result["versions"]["toppra"] not in ("", "unknown")
