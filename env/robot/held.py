"""Joints held at a position: a URDF whose unplanned joints (a gripper's fingers) stand open.

A held joint becomes a fixed joint whose origin carries the motion (a prismatic joint's
travel along its axis, a revolute joint's turn about it), so PyBullet and the hot path's
model, which read the same text, put the link in the same place with nothing else to
know.  MotionBenchMaker's Panda problems hold the fingers open, for instance: closed,
they would cut through the object a grasp pose surrounds.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping

import numpy as np

from viapoint.env.robot.model import scipy_rotation

__all__ = ["held_urdf"]


def _floats(text: str | None) -> np.ndarray:
    return np.array([float(v) for v in (text or "0 0 0").split()])


def held_urdf(text: str, held: Mapping[str, float]) -> str:
    """``text`` with each joint of ``held`` fixed at its position (m or rad).

    Raises:
        ValueError: Naming a joint the URDF does not have, one that does not move, or a
            position outside the joint's limits.
    """
    if not held:
        return text
    root = ET.fromstring(text)
    joints = {joint.get("name"): joint for joint in root.findall("joint")}
    for name, position in held.items():
        joint = joints.get(name)
        if joint is None:
            raise ValueError(f"held joint {name!r}: the URDF has no such joint")
        kind = joint.get("type")
        if kind not in ("prismatic", "revolute", "continuous"):
            raise ValueError(f"held joint {name!r}: a {kind} joint does not move")
        limit = joint.find("limit")
        if kind != "continuous" and limit is not None:
            low, high = float(limit.get("lower", 0.0)), float(limit.get("upper", 0.0))
            if not low - 1e-12 <= position <= high + 1e-12:
                raise ValueError(f"held joint {name!r}: {position} outside its limits [{low}, {high}]")
        origin = joint.find("origin")
        if origin is None:
            origin = ET.SubElement(joint, "origin")
        xyz, rpy = _floats(origin.get("xyz")), _floats(origin.get("rpy"))
        axis = _floats(joint.find("axis").get("xyz") if joint.find("axis") is not None else "1 0 0")
        axis = axis / np.linalg.norm(axis)
        frame = scipy_rotation().from_euler("xyz", rpy)  # URDF's fixed-axis roll, pitch, yaw
        if kind == "prismatic":
            xyz = xyz + frame.apply(axis * position)
        else:
            rpy = (frame * scipy_rotation().from_rotvec(axis * position)).as_euler("xyz")
        origin.set("xyz", " ".join(repr(float(v)) for v in xyz))
        origin.set("rpy", " ".join(repr(float(v)) for v in rpy))
        joint.set("type", "fixed")
        for child in [c for c in joint if c.tag in ("axis", "limit", "dynamics", "mimic", "safety_controller")]:
            joint.remove(child)
    return ET.tostring(root, encoding="unicode")
