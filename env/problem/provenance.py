"""What a result was computed with: the robot model file, its limits and their sources, gravity.

With these and the request, a result can be checked without viapoint's source: the file's
SHA-256 names the exact URDF PyBullet loaded (the published data written over pybullet_data's,
or the file generated from a DH table, which ``viapoint solve --out`` writes beside the result).
The software versions (toppra's among them) are the result's ``versions``.
"""

from __future__ import annotations

from viapoint.env.problem.problem import Problem
from viapoint.env.problem.verdict import CHECK_INSTANTS, JOINT_TOLERANCE, RELATIVE_TOLERANCE

__all__ = ["provenance"]


def provenance(problem: Problem) -> dict:
    """The model and the limits behind ``problem``'s numbers (docs/results.md, "provenance")."""
    scene, robot = problem.scene, problem.robot
    data = getattr(robot, "model_data", "")
    return {
        "robot": {
            "name": robot.name,
            "urdf_file": scene.urdf_name,
            "urdf_sha256": scene.urdf_sha256,
            "generated_from_dh": not robot.limits_in_file,
            "inertia_from_file": True,  # PyBullet's URDF_USE_INERTIA_FROM_FILE: the file's inertias, as given
            "model_data": f"{data}.yaml" if data else None,
            "model_data_sources": _model_sources(data),
            "friction": scene.friction.as_dict(),  # the URDF's damping; the robot data's Coulomb model
        },
        "joint_names": list(scene.joint_names),
        "unplanned_joints": {name: 0.0 for name in scene.unplanned_joints},
        "gravity_m_s2": list(problem.scenario.gravity),
        "joint_limits_rad": {"lower": problem.limits[:, 0].tolist(), "upper": problem.limits[:, 1].tolist(),
                             "source": f"URDF: {scene.urdf_name}"},
        "actuator_limits": problem.actuator_limits.as_dict(),
        "limit_check": {"instants": CHECK_INSTANTS, "relative_tolerance": RELATIVE_TOLERANCE,
                        "joint_tolerance_rad": JOINT_TOLERANCE},
    }


def _model_sources(data: str) -> dict | None:
    if not data:
        return None
    from viapoint.env.robot.identified import load_model_data

    return dict(load_model_data(data).source)
