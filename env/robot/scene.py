"""One PyBullet world (DIRECT client) holding a robot and its obstacles.

The scene is built once.  It is the source of truth the hot path (``viapoint.env.core``) is
tested against: forward kinematics, inverse dynamics and signed robot–obstacle
distances, and it gives the exact mesh distances of a mesh robot's final report.
"""

from __future__ import annotations

import contextlib
import hashlib
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import numpy as np

from viapoint.env.robot.friction import JointFriction
from viapoint.env.robot.quiet import quiet_native_output

with quiet_native_output():  # pybullet prints its build time on import
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

from viapoint.env.robot.robots import RobotSpec

__all__ = ["MAX_DISTANCE", "Obstacle", "Scene", "pybullet"]

#: Distances beyond this (m) are not resolved; they are reported as this value.
MAX_DISTANCE = 10.0
#: Point obstacles are spheres of this radius in Bullet; the radius is added back.
_POINT_RADIUS = 1e-3


@dataclass(frozen=True)
class Obstacle:
    """A static obstacle: a point, a sphere, a box or a cylinder.

    Attributes:
        kind: ``"point"``, ``"sphere"``, ``"box"`` or ``"cylinder"``.
        position: Centre in world coordinates (m).
        radius: Sphere or cylinder radius (m); 0 for points.
        half_extents: Box half sizes along its own x, y, z (m).
        length: Cylinder length along its own z (m).
        orientation: Unit quaternion ``(x, y, z, w)`` of a box's or cylinder's frame in the world.
    """

    kind: str
    position: tuple[float, float, float]
    radius: float = 0.0
    half_extents: tuple[float, float, float] = (0.0, 0.0, 0.0)
    length: float = 0.0
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def half_sizes(self) -> tuple[float, float, float]:
        """Half sizes along the obstacle's own axes: a box's half extents, a cylinder's radius
        twice then half its length, a sphere's (or point's) radius three times."""
        if self.kind == "box":
            return tuple(self.half_extents)
        if self.kind == "cylinder":
            return (self.radius, self.radius, self.length / 2.0)
        return (self.radius,) * 3


class Scene:
    """A robot and its obstacles in a private PyBullet client (DIRECT unless asked).

    Args:
        robot: The robot description.
        obstacles: Static obstacles.
        gravity: Gravity vector used by inverse dynamics (m/s^2).
        connection_mode: ``pybullet.DIRECT`` (headless, the default) or ``pybullet.GUI`` (a window).
    """

    def __init__(
        self,
        robot: RobotSpec,
        obstacles: Sequence[Obstacle] = (),
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        connection_mode: int = pybullet.DIRECT,
    ) -> None:
        self.robot = robot
        self.obstacles = tuple(obstacles)
        with quiet_native_output():  # and argv[0] on connecting
            self.client = BulletClient(connection_mode=connection_mode)
        # The hot calls, bound once: BulletClient wraps every attribute access.
        cid = self.client._client
        self._inverse_dynamics = partial(pybullet.calculateInverseDynamics, physicsClientId=cid)
        self._reset_joints = partial(pybullet.resetJointStatesMultiDof, physicsClientId=cid)
        self._closest_points = partial(pybullet.getClosestPoints, physicsClientId=cid)
        self.client.setGravity(*gravity)
        self.body = self._load_robot(robot)
        self._index_joints(robot)
        self._obstacle_bodies = [self._add_obstacle(o) for o in self.obstacles]
        self._distance_offset = np.array(
            [_POINT_RADIUS if o.kind == "point" else 0.0 for o in self.obstacles]
        )

    # -- construction -----------------------------------------------------------------
    def _load_robot(self, robot: RobotSpec) -> int:
        with robot.urdf_file() as path:
            #: The file PyBullet loaded (for a DH robot a temporary one, gone once loaded) and its SHA-256.
            self.urdf_name = Path(path).name
            self.urdf_sha256 = hashlib.sha256(Path(path).read_bytes()).hexdigest()
            return self.client.loadURDF(path, useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE)

    def _index_joints(self, robot: RobotSpec) -> None:
        count = self.client.getNumJoints(self.body)
        infos = [self.client.getJointInfo(self.body, j) for j in range(count)]
        movable = [info for info in infos if info[2] != pybullet.JOINT_FIXED]
        names = [info[1].decode() for info in movable]
        revolute = [info[1].decode() for info in movable if info[2] == pybullet.JOINT_REVOLUTE]
        wanted = robot.controlled_joints(names, revolute)
        self.ee_link, self.ee_offset = robot.end_effector([info[12].decode() for info in infos])
        self.joint_names = wanted
        #: The movable joints not planned (the Panda's fingers): PyBullet holds them at 0.
        self.unplanned_joints = [n for n in names if n not in wanted]
        self.ee_link_name = infos[self.ee_link][12].decode()
        self.joint_indices = [movable[names.index(n)][0] for n in wanted]
        #: Position of each controlled joint in PyBullet's DoF vector.
        self._dof_slot = np.array([names.index(n) for n in wanted])
        self.n_dof_total = len(movable)
        self.joint_limits = np.array([[infos[j][8], infos[j][9]] for j in self.joint_indices])
        #: The URDF's effort and velocity limits per controlled joint (None for a DH robot,
        #: whose generated URDF has none); PyBullet reports a missing limit as 0.
        self.urdf_limits: dict[str, np.ndarray | None] = {"torque": None, "velocity": None}
        if robot.limits_in_file:
            for name, column in (("torque", 10), ("velocity", 11)):
                values = np.array([infos[j][column] for j in self.joint_indices], dtype=float)
                self.urdf_limits[name] = values if np.all(values > 0) else None
        inertia = robot.actuator_inertia or (0.0,) * len(wanted)
        self.actuator_inertia = np.asarray(inertia, dtype=float)
        #: The joints' friction (the URDF's damping, the robot data's Coulomb model): in every torque.
        self.friction = JointFriction.of(robot.urdf()[0], wanted, robot.published_friction())
        self.chain_links = self._chain_to(self.ee_link, infos)

    @staticmethod
    def _chain_to(link: int, infos: list) -> list[int]:
        chain = [link]
        while infos[chain[-1]][16] != -1:
            chain.append(infos[chain[-1]][16])
        return chain[::-1]

    def _add_obstacle(self, obstacle: Obstacle) -> int:
        colour = [0.85, 0.1, 0.15, 1.0]
        if obstacle.kind == "box":
            extents = list(obstacle.half_extents)
            shape = self.client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=extents)
            visual = self.client.createVisualShape(pybullet.GEOM_BOX, halfExtents=extents, rgbaColor=colour)
        elif obstacle.kind == "cylinder":
            shape = self.client.createCollisionShape(pybullet.GEOM_CYLINDER, radius=obstacle.radius,
                                                     height=obstacle.length)
            visual = self.client.createVisualShape(pybullet.GEOM_CYLINDER, radius=obstacle.radius,
                                                   length=obstacle.length, rgbaColor=colour)
        else:
            radius = obstacle.radius if obstacle.kind == "sphere" else _POINT_RADIUS
            shape = self.client.createCollisionShape(pybullet.GEOM_SPHERE, radius=radius)
            # a point is drawn as a small ball so that it shows in a render
            shown = max(radius, 0.03)
            visual = self.client.createVisualShape(pybullet.GEOM_SPHERE, radius=shown, rgbaColor=colour)
        return self.client.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=shape,
            baseVisualShapeIndex=visual,
            basePosition=list(obstacle.position),
            baseOrientation=list(obstacle.orientation),
        )

    def move_obstacle(self, index: int, position: Sequence[float],
                      orientation: Sequence[float] | None = None) -> None:
        """Put obstacle ``index`` at ``position``, turned to ``orientation`` (a unit quaternion
        x, y, z, w; default: unchanged), its shape unchanged: no rebuild needed."""
        position = tuple(float(v) for v in position)
        turned = {} if orientation is None else {"orientation": tuple(float(v) for v in orientation)}
        self.obstacles = tuple(
            replace(o, position=position, **turned) if k == index else o for k, o in enumerate(self.obstacles)
        )
        self.client.resetBasePositionAndOrientation(self._obstacle_bodies[index], position,
                                                    self.obstacles[index].orientation)

    # -- queries ----------------------------------------------------------------------
    @property
    def dof(self) -> int:
        return len(self.joint_indices)

    def set_configuration(self, q: Sequence[float]) -> None:
        self._reset_joints(self.body, self.joint_indices, [[v] for v in np.asarray(q, dtype=float).tolist()])

    def _frames(self, links: Sequence[int]) -> list:
        return self.client.getLinkStates(self.body, list(links), computeForwardKinematics=True)

    def end_effector(self, q: Sequence[float]) -> np.ndarray:
        """End-effector position at configuration ``q``."""
        self.set_configuration(q)
        state = self._frames([self.ee_link])[0]
        rotation = np.reshape(self.client.getMatrixFromQuaternion(state[5]), (3, 3))
        return np.asarray(state[4]) + rotation @ self.ee_offset

    def chain_points(self, qs: np.ndarray) -> np.ndarray:
        """Joint origins from the base to the end effector, shape ``(N, L, 3)``."""
        out = []
        for q in np.atleast_2d(qs):
            self.set_configuration(q)
            states = self._frames(self.chain_links)
            # DH link 1 starts at the base origin; a URDF's first joint may not.
            points = [np.asarray(s[4]) for s in states]
            if not self.robot.base_at_origin:
                points.insert(0, np.zeros(3))
            rotation = np.reshape(self.client.getMatrixFromQuaternion(states[-1][5]), (3, 3))
            if np.any(self.ee_offset):
                points.append(points[-1] + rotation @ self.ee_offset)
            out.append(points)
        return np.asarray(out)

    def reach(self) -> tuple[np.ndarray, float]:
        """A ball ``(centre, radius)`` holding the tool point at every configuration: the
        chain's joint origins are a fixed distance apart whatever the revolute joints do, so
        the tool lies within their summed lengths of the first (infinite with a prismatic joint)."""
        points = self.chain_points(np.zeros(self.dof))[0]
        prismatic = any(self.client.getJointInfo(self.body, j)[2] == pybullet.JOINT_PRISMATIC
                        for j in self.joint_indices)
        radius = np.inf if prismatic else float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))
        return points[0], radius

    def _full_dof(self, values: np.ndarray) -> np.ndarray:
        full = np.zeros((values.shape[0], self.n_dof_total))
        full[:, self._dof_slot] = values
        return full

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint torques (N m) for each row of ``q, qd, qdd``, actuator inertia and friction included
        (PyBullet's inverse dynamics has neither)."""
        fq, fqd, fqdd = (self._full_dof(np.atleast_2d(v)) for v in (q, qd, qdd))
        body, solve = self.body, self._inverse_dynamics
        torques = np.array(
            [solve(body, a, b, c) for a, b, c in zip(fq.tolist(), fqd.tolist(), fqdd.tolist(), strict=True)]
        )
        return torques[:, self._dof_slot] + self.actuator_inertia * np.atleast_2d(qdd) + self.friction.torque(
            np.atleast_2d(qd))

    def mass_matrix(self, q: Sequence[float]) -> np.ndarray:
        """Joint-space mass matrix of the controlled joints (actuator inertia excluded)."""
        full = self._full_dof(np.atleast_2d(np.asarray(q, dtype=float)))[0]
        matrix = np.asarray(self.client.calculateMassMatrix(self.body, full.tolist()))
        return matrix[np.ix_(self._dof_slot, self._dof_slot)]

    def distances(self, qs: np.ndarray) -> np.ndarray:
        """Signed distance (m) from the robot to each obstacle by PyBullet's closest points, (N, K).

        Negative values are penetration depths.  This is the reference the hot
        path's capsules are held against, and what a mesh robot's report uses.
        """
        qs = np.atleast_2d(qs)
        return self._bullet_distances(qs, np.arange(len(self.obstacles)))

    def _bullet_distances(self, qs: np.ndarray, indices: np.ndarray) -> np.ndarray:
        out = np.full((qs.shape[0], indices.size), MAX_DISTANCE)
        bodies = [self._obstacle_bodies[k] for k in indices]
        for row, q in enumerate(qs):
            self.set_configuration(q)
            for column, body in enumerate(bodies):
                points = self._closest_points(self.body, body, MAX_DISTANCE)
                if points:
                    out[row, column] = min(p[8] for p in points)
        return out + self._distance_offset[indices]

    def close(self) -> None:
        """Disconnect the PyBullet client (safe to call twice)."""
        if getattr(self, "client", None) is not None:
            with contextlib.suppress(pybullet.error):
                self.client.disconnect()
            self.client = None

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        with contextlib.suppress(Exception):
            self.close()
