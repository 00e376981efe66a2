"""The robot, its capsules and the obstacles packed for the compiled kernels.

``TrajectoryEvaluator`` is built once per scene; ``run`` evaluates a batch of
knot sets in one compiled call (see ``kernels``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from viapoint.env import adjoint, kernels
from viapoint.env.capsules import Capsule, link_capsules
from viapoint.env.model import RigidBodyModel
from viapoint.env.robots import DHRobot, RobotSpec, dh_to_urdf

__all__ = ["RawBatch", "TrajectoryEvaluator", "robot_urdf"]


def robot_urdf(robot: RobotSpec) -> tuple[str, Path]:
    """The URDF text PyBullet loads for ``robot`` and the folder its meshes are relative to."""
    if isinstance(robot, DHRobot):
        return dh_to_urdf(robot), Path(".")
    path = Path(robot.resolved_path())
    return path.read_text(), path.parent


@dataclass(frozen=True)
class RawBatch:
    """What one kernel call returns: cost-grid motion and torques, fine-grid distances."""

    t: np.ndarray  # (B, N)
    q: np.ndarray  # (B, N, n)
    qd: np.ndarray
    qdd: np.ndarray
    torque: np.ndarray
    distances: np.ndarray  # (B, F, obstacles)
    end_effector: np.ndarray  # (B, 3) at t = T
    coefficients: np.ndarray  # (B, K - 1, 4, n)


class TrajectoryEvaluator:
    """Packed arrays of a robot model, its collision capsules and the obstacles.

    Args:
        robot: The robot.
        joints: Names of the controlled joints, in configuration order.
        ee_link: Name of the end-effector link.
        ee_offset: End-effector point in that link's frame.
        obstacles: The scene's obstacles (their centres can be overridden per call).
        gravity: Gravity vector (m/s^2).
        actuator_inertia: Rotor inertia per controlled joint.
    """

    def __init__(self, robot: RobotSpec, joints: Sequence[str], ee_link: str, ee_offset: np.ndarray,
                 obstacles: Sequence, gravity: Sequence[float], actuator_inertia: np.ndarray) -> None:
        text, base = robot_urdf(robot)
        self.model = RigidBodyModel(text, list(joints), actuator_inertia)
        self.capsules: list[Capsule] = link_capsules(text, base)
        links = self.model.links
        self._tree = (
            np.array([link.parent for link in links], dtype=np.int64),
            np.array([link.slot for link in links], dtype=np.int64),
            np.ascontiguousarray([link.rotation for link in links], dtype=float),
            np.ascontiguousarray([link.translation for link in links], dtype=float),
            np.ascontiguousarray([link.axis for link in links], dtype=float),
        )
        self._inertial = (
            np.array([link.mass for link in links], dtype=float),
            np.ascontiguousarray([link.com for link in links], dtype=float),
            np.ascontiguousarray([link.inertia for link in links], dtype=float),
            np.asarray(gravity, dtype=float),
            np.asarray(self.model.actuator_inertia, dtype=float),
        )
        # Capsules of the fixed root (link -1) sit in world coordinates.
        self._capsules = (
            np.array([self.model.index.get(c.link, -1) for c in self.capsules], dtype=np.int64),
            np.ascontiguousarray([c.a for c in self.capsules], dtype=float).reshape(-1, 3),
            np.ascontiguousarray([c.b for c in self.capsules], dtype=float).reshape(-1, 3),
            np.array([c.radius for c in self.capsules], dtype=float),
        )
        self.exact = all(c.exact for c in self.capsules)
        self.reach = self._reach()
        self.kinds = np.array([kernels.BOX if o.kind == "box" else kernels.SPHERE for o in obstacles], dtype=np.int64)
        self.sizes = np.ascontiguousarray(
            [o.half_extents if o.kind == "box" else (o.radius, 0.0, 0.0) for o in obstacles], dtype=float
        ).reshape(-1, 3)
        self.ee = self.model.index[ee_link]
        self.ee_offset = np.asarray(ee_offset, dtype=float)

    @property
    def dof(self) -> int:
        return self.model.dof

    def run(self, knot_times: np.ndarray, knot_positions: np.ndarray, samples: int, stride: int,
            centres: np.ndarray) -> RawBatch:
        """Evaluate B candidates' splines: knot_times (B, K), knot_positions (B, K, n), centres (B, obstacles, 3)."""
        knot_times = np.ascontiguousarray(knot_times, dtype=float)
        coefficients = kernels.spline_coefficients(knot_times, np.ascontiguousarray(knot_positions, dtype=float))
        q, qd, qdd, torque, distances, ee = kernels.evaluate_trajectories(
            knot_times, coefficients, int(samples), int(stride), *self._tree, *self._inertial, *self._capsules,
            self.reach, self.kinds, np.ascontiguousarray(centres, dtype=float), self.sizes, self.ee, self.ee_offset,
        )
        t = knot_times[:, -1:] * np.linspace(0.0, 1.0, samples)
        return RawBatch(t, q, qd, qdd, torque, distances, ee, coefficients)

    def refine_clearance(self, raw: RawBatch, knot_times: np.ndarray, factor: int, centres: np.ndarray,
                         below: float = np.inf) -> np.ndarray:
        """Smallest distance per obstacle (B, obstacles) on a grid ``factor`` times finer than the
        fine grid of ``raw`` (a ``run`` of the same knot times), exact where it is under ``below``;
        see ``kernels.refine_clearance``."""
        return kernels.refine_clearance(
            np.ascontiguousarray(knot_times, dtype=float), raw.coefficients, np.ascontiguousarray(raw.distances),
            int(factor), *self._tree, *self._capsules, self.reach, self.kinds,
            np.ascontiguousarray(centres, dtype=float), self.sizes, float(below),
        )

    def trajectory_vjp(self, knot_times: np.ndarray, knot_positions: np.ndarray, coefficients: np.ndarray,
                       samples: int, stride: int, tau_bar: np.ndarray, qd_bar: np.ndarray, rows, row_obstacle,
                       row_weight, coefficient_bar: np.ndarray, time_bar: np.ndarray, position_bar: np.ndarray,
                       centres: np.ndarray) -> None:
        """Accumulate one candidate's knot adjoints into time_bar and position_bar
        (see ``adjoint.trajectory_vjp``)."""
        adjoint.trajectory_vjp(
            np.ascontiguousarray(knot_times, dtype=float), np.ascontiguousarray(knot_positions, dtype=float),
            np.ascontiguousarray(coefficients), int(samples), int(stride), np.ascontiguousarray(tau_bar),
            np.ascontiguousarray(qd_bar), np.asarray(rows, dtype=np.int64), np.asarray(row_obstacle, dtype=np.int64),
            np.asarray(row_weight, dtype=float), coefficient_bar, time_bar, position_bar,
            *self._tree, *self._inertial, *self._capsules, self.kinds,
            np.ascontiguousarray(centres, dtype=float).reshape(-1, 3), self.sizes,
        )

    def end_effector_vjp(self, q: np.ndarray, point_bar: np.ndarray) -> np.ndarray:
        """J(q)^T point_bar for the end-effector point (n,)."""
        return adjoint.point_vjp(np.ascontiguousarray(q, dtype=float), np.asarray(point_bar, dtype=float),
                                 *self._tree, self.ee, self.ee_offset)

    def _reach(self) -> np.ndarray:
        """Per controlled joint, a bound on how far any capsule point can be from its axis:
        the distance from the joint's origin along the chain, plus the capsule's extent."""
        links = self.model.links
        reach = np.zeros(self.dof)
        for capsule in self.capsules:
            link = self.model.index.get(capsule.link, -1)
            length = max(np.linalg.norm(capsule.a), np.linalg.norm(capsule.b)) + capsule.radius
            while link >= 0:
                if links[link].slot >= 0:
                    reach[links[link].slot] = max(reach[links[link].slot], length)
                length += float(np.linalg.norm(links[link].translation))
                link = links[link].parent
        return reach

    def points(self, qs: np.ndarray, links: Sequence[int], offsets: np.ndarray) -> np.ndarray:
        """World positions (S, P, 3) of points fixed in the given links."""
        return kernels.link_points(
            np.ascontiguousarray(np.atleast_2d(qs), dtype=float), *self._tree,
            np.asarray(links, dtype=np.int64), np.ascontiguousarray(offsets, dtype=float).reshape(-1, 3),
        )

    def potential_energy(self, qs: np.ndarray) -> np.ndarray:
        """Gravitational potential energy (S,) of configurations ``qs`` (S, n), zero with every
        centre of mass at the world origin: -sum over links of m g . c (J)."""
        masses, coms, _, gravity, _ = self._inertial
        centres = self.points(qs, np.arange(len(masses)), coms)
        # row by row, not a matrix product: a candidate's value must not depend on its batch
        return -np.sum(np.sum(centres * gravity, axis=-1) * masses, axis=-1)

    def project_on_goal(self, qs: np.ndarray, goals: np.ndarray, limits: np.ndarray,
                        iterations: int = 30) -> np.ndarray:
        """Configurations (B, n) moved onto the goal's IK set (see ``kernels.project_on_goal``)."""
        qs = np.ascontiguousarray(np.atleast_2d(qs), dtype=float)
        goals = np.ascontiguousarray(np.broadcast_to(goals, (qs.shape[0], 3)), dtype=float)
        return kernels.project_on_goal(qs, goals, np.ascontiguousarray(limits, dtype=float), *self._tree, self.ee,
                                       self.ee_offset, iterations)

    def end_effector(self, qs: np.ndarray) -> np.ndarray:
        """End-effector positions (S, 3) (a single configuration gives (1, 3))."""
        return self.points(qs, [self.ee], self.ee_offset)[:, 0]
