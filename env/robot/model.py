"""The robot as a rigid-body tree read from its URDF, with batched kinematics and dynamics.

This is the hot path's physics: forward kinematics and recursive Newton–Euler
inverse dynamics in numpy, vectorised over any number of configurations (rows),
with a Python loop only over the links.  It reads the same URDF text PyBullet
loads (for DH robots, the text ``dh_to_urdf`` writes), with URDF's own
conventions, so the tests can hold it against PyBullet's
``calculateInverseDynamics`` and link states as an independent check.

Joints that are not controlled (the Panda's fingers, fixed joints) are held at 0.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from viapoint.env.robot.friction import JointFriction

__all__ = ["Frames", "Link", "RigidBodyModel", "quaternion_matrix", "rpy_matrix", "scipy_rotation"]


def scipy_rotation():
    """scipy's ``Rotation`` class, imported on first use: ``scipy.spatial`` brings its k-d tree
    and Qhull with it, a quarter of a second of ``import viapoint`` (an optimiser's run imports
    it anyway, with ``scipy.optimize``)."""
    from scipy.spatial.transform import Rotation

    return Rotation


def quaternion_matrix(quaternion) -> np.ndarray:
    """The rotation (..., 3, 3) of quaternions ``(x, y, z, w)`` (..., 4) (PyBullet's order),
    normalised first.  In closed form: the cost asks it of every obstacle at each evaluation,
    where scipy's ``Rotation`` spent 90 us a call on argument handling."""
    q = np.asarray(quaternion, dtype=float)
    x, y, z, w = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=-2)


def rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@dataclass(frozen=True)
class Link:
    """One body of the tree and the joint that carries it.

    Attributes:
        name: The URDF link name.
        parent: Index of the parent link in the model, -1 for the fixed root.
        joint: The URDF joint name.
        slot: Column of this joint in the controlled configuration, or -1 (held at 0).
        rotation, translation: Joint frame in the parent's link frame (URDF origin).
        axis: Joint axis in the joint frame (unit; zero for fixed joints).
        mass: kg.
        com: Centre of mass in the link frame (m).
        inertia: Inertia tensor about the centre of mass, in the link frame (kg m^2).
    """

    name: str
    parent: int
    joint: str
    slot: int
    rotation: np.ndarray
    translation: np.ndarray
    axis: np.ndarray
    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class Frames:
    """World poses of every link for ``S`` configurations: ``R (L, 3, 3, S)``, ``p (L, 3, S)``."""

    R: np.ndarray
    p: np.ndarray


def _floats(text: str | None, default: str) -> np.ndarray:
    return np.array([float(v) for v in (text or default).split()])


def _inertial(element: ET.Element | None) -> tuple[float, np.ndarray, np.ndarray]:
    if element is None:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    origin = element.find("origin")
    xyz = _floats(origin.get("xyz") if origin is not None else None, "0 0 0")
    rpy = _floats(origin.get("rpy") if origin is not None else None, "0 0 0")
    mass = float(element.find("mass").get("value"))
    i = element.find("inertia")
    get = lambda key: float(i.get(key, 0.0))  # noqa: E731
    local = np.array(
        [
            [get("ixx"), get("ixy"), get("ixz")],
            [get("ixy"), get("iyy"), get("iyz")],
            [get("ixz"), get("iyz"), get("izz")],
        ]
    )
    rotation = rpy_matrix(rpy)
    return mass, xyz, rotation @ local @ rotation.T


class RigidBodyModel:
    """A fixed-base tree of rigid bodies from URDF text.

    Args:
        urdf: The URDF document.
        controlled: Names of the controlled joints, in configuration order.
        actuator_inertia: Rotor inertia per controlled joint (adds ``I_a qdd``).
        friction: The joints' friction (adds ``tau_f(qd)``; default none).
    """

    def __init__(self, urdf: str, controlled: list[str], actuator_inertia: np.ndarray | None = None,
                 friction: JointFriction | None = None) -> None:
        root = ET.fromstring(urdf)
        elements = {link.get("name"): link for link in root.findall("link")}
        joints = root.findall("joint")
        children = {j.find("child").get("link") for j in joints}
        roots = [name for name in elements if name not in children]
        assert len(roots) == 1, f"a URDF tree has one root link, found {roots}"
        self.root = roots[0]
        by_parent: dict[str, list[ET.Element]] = {}
        for joint in joints:
            by_parent.setdefault(joint.find("parent").get("link"), []).append(joint)
        self.links: list[Link] = []
        index = {self.root: -1}
        pending = [self.root]
        while pending:  # breadth first: every parent comes before its children
            parent = pending.pop(0)
            for joint in by_parent.get(parent, []):
                child = joint.find("child").get("link")
                index[child] = len(self.links)
                self.links.append(self._link(joint, elements[child], index[parent], controlled))
                pending.append(child)
        missing = sorted(set(controlled) - {link.joint for link in self.links if link.slot >= 0})
        assert not missing, f"no movable joints named {missing}"
        self.index = {link.name: k for k, link in enumerate(self.links)}
        self.dof = len(controlled)
        self.actuator_inertia = np.zeros(self.dof) if actuator_inertia is None else np.asarray(actuator_inertia)
        self.friction = JointFriction.none(self.dof) if friction is None else friction
        self._factors = []
        for link in self.links:
            K = _skew(link.axis)
            parts = (link.rotation, link.rotation @ K, link.rotation @ K @ K) if link.slot >= 0 else (link.rotation,)
            self._factors.append(np.hstack(parts))

    @staticmethod
    def _link(joint: ET.Element, element: ET.Element, parent: int, controlled: list[str]) -> Link:
        kind, name = joint.get("type"), joint.get("name")
        origin = joint.find("origin")
        xyz = _floats(origin.get("xyz") if origin is not None else None, "0 0 0")
        rpy = _floats(origin.get("rpy") if origin is not None else None, "0 0 0")
        axis_element = joint.find("axis")
        axis = _floats(axis_element.get("xyz") if axis_element is not None else None, "1 0 0")
        moving = kind in ("revolute", "continuous") and name in controlled
        assert kind in ("revolute", "continuous", "fixed") or name not in controlled, (
            f"joint {name!r}: only revolute joints can be controlled, not {kind}"
        )
        mass, com, inertia = _inertial(element.find("inertial"))
        return Link(
            name=element.get("name"),
            parent=parent,
            joint=name,
            slot=controlled.index(name) if moving else -1,
            rotation=rpy_matrix(rpy),
            translation=xyz,
            axis=axis / np.linalg.norm(axis) if moving else np.zeros(3),
            mass=mass,
            com=com,
            inertia=inertia,
        )

    # -- kinematics -------------------------------------------------------------------
    # Arrays are "structure of arrays": a vector field is (3, S) and a rotation field
    # (3, 3, S), so that every operation is a few long elementwise passes over rows
    # rather than many tiny 3x3 products.
    def frames(self, q: np.ndarray) -> Frames:
        """World poses of every link's frame for each row of ``q`` (shape ``(S, dof)``).

        ``Frames.R`` is ``(L, 3, 3, S)`` and ``Frames.p`` is ``(L, 3, S)``.
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        rows = q.shape[0]
        R = np.empty((len(self.links), 3, 3, rows))
        p = np.empty((len(self.links), 3, rows))
        for k, link in enumerate(self.links):
            # The joint frame composed with Rodrigues' Rot(axis, theta) = I + sin K + (1 - cos) K^2,
            # all three constant factors applied to the parent's rotation in one pass.
            factors = self._factors[k]
            if link.parent < 0:
                turned = np.broadcast_to(factors[:, :, None], (3, factors.shape[1], rows))
                p[k] = link.translation[:, None]
            else:
                turned = _rotate_fixed(R[link.parent], factors)
                p[k] = p[link.parent] + _apply_fixed(R[link.parent], link.translation)
            if link.slot >= 0:
                theta = q[:, link.slot]
                R[k] = turned[:, 0:3] + np.sin(theta) * turned[:, 3:6] + (1.0 - np.cos(theta)) * turned[:, 6:9]
            else:
                R[k] = turned
        return Frames(R, p)

    def point(self, frames: Frames, link: int, offset: np.ndarray) -> np.ndarray:
        """World position of a point fixed in ``link`` at ``offset``, shape ``(S, 3)``."""
        return (frames.p[link] + _apply_fixed(frames.R[link], np.asarray(offset, dtype=float))).T

    # -- dynamics ---------------------------------------------------------------------
    def inverse_dynamics(
        self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, gravity: np.ndarray, frames: Frames | None = None
    ) -> np.ndarray:
        """Joint torques for each row, shape ``(S, dof)`` (recursive Newton–Euler, world coordinates).

        The fixed base accelerates by ``-gravity`` so that gravity needs no
        separate term; the actuator inertia adds ``I_a qdd``, the friction ``tau_f(qd)``.
        """
        q, qd, qdd = (np.atleast_2d(np.asarray(v, dtype=float)) for v in (q, qd, qdd))
        frames = frames or self.frames(q)
        rows, count = q.shape[0], len(self.links)
        zero = np.zeros((3, rows))
        omega, alpha, accel = [zero] * count, [zero] * count, [zero] * count
        force, moment, axes = [zero] * count, [zero] * count, [zero] * count
        base_accel = np.broadcast_to(-np.asarray(gravity, dtype=float)[:, None], (3, rows))
        qd_t, qdd_t = qd.T, qdd.T
        for k, link in enumerate(self.links):
            R, origin = frames.R[k], frames.p[k]
            if link.parent < 0:
                w, dw, a = zero, zero, base_accel
            else:
                j = link.parent
                w, dw = omega[j], alpha[j]
                lever = origin - frames.p[j]
                a = accel[j] + _cross(dw, lever) + _cross(w, _cross(w, lever))
            if link.slot >= 0:
                z = _apply_fixed(R, link.axis)
                spin = z * qd_t[link.slot]
                dw = dw + z * qdd_t[link.slot] + _cross(w, spin)
                w = w + spin
                axes[k] = z
            omega[k], alpha[k], accel[k] = w, dw, a
            if link.mass == 0.0 and not link.inertia.any():
                continue
            arm = _apply_fixed(R, link.com)
            com_accel = a + _cross(dw, arm) + _cross(w, _cross(w, arm))
            # I_world v = R I R^T v: turn into the link frame, apply I, turn back.
            local_w, local_dw = _apply_transposed(R, w), _apply_transposed(R, dw)
            momentum = _apply(R, link.inertia @ local_w)
            force[k] = link.mass * com_accel
            moment[k] = _apply(R, link.inertia @ local_dw) + _cross(w, momentum) + _cross(arm, force[k])
        torque = np.zeros((self.dof, rows))
        for k in range(count - 1, -1, -1):
            link = self.links[k]
            if link.slot >= 0:
                torque[link.slot] = np.sum(axes[k] * moment[k], axis=0)
            if link.parent >= 0:
                j = link.parent
                lever = frames.p[k] - frames.p[j]
                force[j] = force[j] + force[k]
                moment[j] = moment[j] + moment[k] + _cross(lever, force[k])
        return torque.T + self.actuator_inertia * qdd + self.friction.torque(qd)


_NEXT, _AFTER = [1, 2, 0], [2, 0, 1]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (3, S) fields."""
    return a[_NEXT] * b[_AFTER] - a[_AFTER] * b[_NEXT]


def _apply(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R v for a rotation field (3, 3, S) and a vector field (3, S)."""
    return R[:, 0] * v[0] + R[:, 1] * v[1] + R[:, 2] * v[2]


def _apply_transposed(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R^T v for a rotation field and a vector field."""
    return R[0] * v[0] + R[1] * v[1] + R[2] * v[2]


def _apply_fixed(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R v for a rotation field and one constant vector (3,)."""
    return R[:, 0] * v[0] + R[:, 1] * v[1] + R[:, 2] * v[2]


def _rotate_fixed(R: np.ndarray, M: np.ndarray) -> np.ndarray:
    """R M for a rotation field (3, 3, S) and one constant 3 x k matrix: (3, k, S)."""
    return R[:, 0, None] * M[0, :, None] + R[:, 1, None] * M[1, :, None] + R[:, 2, None] * M[2, :, None]
