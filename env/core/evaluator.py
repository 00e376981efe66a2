"""The robot, its capsules and the obstacles packed once for the compiled kernels.

``TrajectoryEvaluator`` builds the ``Model`` and ``Obstacles`` of a scene and
calls the kernels with them; ``run`` evaluates a batch of knot sets in one
compiled call (``evaluate.evaluate_trajectories``).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from viapoint.env.core.adjoint import trajectory_vjp
from viapoint.env.core.evaluate import (
    Samples,
    configuration_distances,
    configurations_clear,
    evaluate_trajectories,
    first_collision,
    refine_clearance,
    state_torques,
)
from viapoint.env.core.goal import project_on_goal, project_on_pose
from viapoint.env.core.hull import fit_hull
from viapoint.env.core.kinematics import link_points, tool_rotations, tool_vjp
from viapoint.env.core.reductions import Summary, summarize
from viapoint.env.core.spline import spline_coefficients
from viapoint.env.core.structures import (
    BOX,
    CYLINDER,
    SPHERE,
    KnotAdjoint,
    Model,
    Obstacles,
    Seeds,
    Spline,
    Splines,
)
from viapoint.env.core.threads import split_rows
from viapoint.env.robot.capsules import HULL_PAD, Capsule, link_capsules
from viapoint.env.robot.friction import JointFriction
from viapoint.env.robot.model import RigidBodyModel, quaternion_matrix
from viapoint.env.robot.robots import RobotSpec, robot_urdf
from viapoint.env.robot.scene import Obstacle

__all__ = ["RawBatch", "TrajectoryEvaluator", "unit_grid"]


_KINDS = {"box": BOX, "cylinder": CYLINDER}

#: A mesh link's fitted hull leaves out no vertex of its full hull by more than this (m) ...
HULL_TOLERANCE = 3e-3
#: ... or keeps this many vertices, whichever comes first.
HULL_VERTICES = 128
#: A link whose hull comes within this of its full hull on at most ``TIGHT_HULL_VERTICES``
#: vertices is fitted so (the Panda's fingers: 16 vertices, 0.34 mm, where 3 mm took 10): a
#: grasp leaves the fingers a few millimetres of the object (MotionBenchMaker's cage: 3.9 mm
#: on the meshes, 0.01 mm on the 3 mm hulls), and a support over so few vertices costs little.
TIGHT_HULL_TOLERANCE = 5e-4
TIGHT_HULL_VERTICES = 32


@dataclass(frozen=True)
class LinkShape:
    """What the kernels see of one capsule: itself, or the hull it encloses (then a broad phase)."""

    capsule: Capsule
    radius: float  # the kernel's capsule radius: it encloses the rounded hull
    hull: np.ndarray  # (H, 3) link frame; H = 0 where the capsule is the shape
    hull_radius: float


@functools.lru_cache(maxsize=256)
def _fitted(points: bytes) -> tuple[np.ndarray, float]:
    """``fit_hull`` once per process for each link's vertices (a scene is built per problem): as
    tight as ``TIGHT_HULL_TOLERANCE`` where few vertices reach it, else to ``HULL_TOLERANCE``."""
    vertices = np.frombuffer(points).reshape(-1, 3)
    tight = fit_hull(vertices, TIGHT_HULL_TOLERANCE, TIGHT_HULL_VERTICES)
    return tight if tight[1] <= TIGHT_HULL_TOLERANCE else fit_hull(vertices, HULL_TOLERANCE, HULL_VERTICES)


def link_shape(capsule: Capsule) -> LinkShape:
    """The capsule, with the hull of its link's vertices fitted when it only encloses them.

    The hull keeps a few of the vertices and is rounded by the farthest distance of any left
    out (so it holds the full hull), plus ``HULL_PAD`` for PyBullet's collision margin; the
    capsule grows by the same rounding so that it still encloses it."""
    if capsule.points is None:
        return LinkShape(capsule, capsule.radius, np.zeros((0, 3)), 0.0)
    hull, spread = _fitted(capsule.points.tobytes())
    return LinkShape(capsule, capsule.radius + spread, hull, spread + HULL_PAD)


def _size(obstacle: Obstacle) -> tuple[float, float, float]:
    """An obstacle's ``Obstacles.size`` row: a box's half sizes, a cylinder's radius and half
    length, a sphere's radius (``Obstacle.half_sizes`` packed for the kernels)."""
    x, _, z = half = obstacle.half_sizes()
    if obstacle.kind == "box":
        return half
    return (x, z, 0.0) if obstacle.kind == "cylinder" else (x, 0.0, 0.0)


@functools.cache
def unit_grid(samples: int) -> np.ndarray:
    """The cost grid's instants as fractions of T, (samples,) from 0 to 1 (read-only: shared)."""
    grid = np.linspace(0.0, 1.0, samples)
    grid.flags.writeable = False
    return grid


def _floats(values, shape=None) -> np.ndarray:
    out = np.ascontiguousarray(values, dtype=float)
    return out if shape is None else out.reshape(shape)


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
    """A scene's robot and obstacles as the compiled kernels read them.

    Args:
        robot: The robot.
        joints: Names of the controlled joints, in configuration order.
        ee_link: Name of the end-effector link.
        ee_offset: End-effector point in that link's frame.
        ee_rotation: The tool frame's orientation in that link's frame (default: the link's own).
        obstacles: The scene's obstacles (their poses can be overridden per call).
        gravity: Gravity vector (m/s^2).
        actuator_inertia: Rotor inertia per controlled joint.
        friction: The joints' friction (default none).
    """

    def __init__(self, robot: RobotSpec, joints: Sequence[str], ee_link: str, ee_offset: np.ndarray,
                 obstacles: Sequence[Obstacle], gravity: Sequence[float], actuator_inertia: np.ndarray,
                 ee_rotation: np.ndarray | None = None, friction: JointFriction | None = None) -> None:
        text, base = robot_urdf(robot)
        self.model = RigidBodyModel(text, list(joints), actuator_inertia, friction)
        friction = self.model.friction
        self.capsules: list[Capsule] = link_capsules(text, base)
        self.exact = all(c.exact for c in self.capsules)
        self.shapes = [link_shape(c) for c in self.capsules]
        links = self.model.links
        capsule_link = np.array([self.model.index.get(c.link, -1) for c in self.capsules], dtype=np.int64)
        self.kernel_model = Model(
            parent=np.array([link.parent for link in links], dtype=np.int64),
            slot=np.array([link.slot for link in links], dtype=np.int64),
            rotation=_floats([link.rotation for link in links]),
            translation=_floats([link.translation for link in links]),
            axis=_floats([link.axis for link in links]),
            mass=_floats([link.mass for link in links]),
            com=_floats([link.com for link in links]),
            inertia=_floats([link.inertia for link in links]),
            gravity=_floats(gravity),
            rotor=_floats(self.model.actuator_inertia),
            viscous=_floats(friction.viscous),
            friction_amplitude=_floats(friction.amplitude),
            friction_slope=_floats(friction.slope),
            friction_offset=_floats(friction.offset),
            capsule_link=capsule_link,
            capsule_a=_floats([c.a for c in self.capsules], (-1, 3)),
            capsule_b=_floats([c.b for c in self.capsules], (-1, 3)),
            capsule_radius=_floats([shape.radius for shape in self.shapes]),
            hull_start=np.cumsum([0] + [len(shape.hull) for shape in self.shapes], dtype=np.int64),
            hull_points=_floats(np.vstack([shape.hull for shape in self.shapes]), (-1, 3)),
            hull_radius=_floats([shape.hull_radius for shape in self.shapes]),
            reach=self._reach(capsule_link),
            ee_link=int(self.model.index[ee_link]),
            ee_offset=_floats(ee_offset),
            ee_rotation=_floats(np.eye(3) if ee_rotation is None else ee_rotation),
        )
        self.obstacles = Obstacles(
            kind=np.array([_KINDS.get(o.kind, SPHERE) for o in obstacles], dtype=np.int64),
            size=_floats([_size(o) for o in obstacles], (-1, 3)),
        )
        #: The obstacles' rotations as built (world from each one's frame), (K, 3, 3).
        orientations = np.array([o.orientation for o in obstacles], dtype=float).reshape(-1, 4)
        self.rotations = _floats(quaternion_matrix(orientations))
        # what the kernels are given: plain tuples, which numba's dispatcher types in C (structures)
        self._model, self._obstacles = tuple(self.kernel_model), tuple(self.obstacles)
        self._no_obstacles = (np.zeros(0, dtype=np.int64), np.zeros((0, 3)))

    def drop_hulls(self) -> None:
        """Keep only the enclosing capsules (the broad phase): the geometry before fitted hulls,
        for measurements that compare the two."""
        shapes = [LinkShape(s.capsule, s.capsule.radius, np.zeros((0, 3)), 0.0) for s in self.shapes]
        self.shapes = shapes
        self.kernel_model = self.kernel_model._replace(
            capsule_radius=_floats([s.radius for s in shapes]),
            hull_start=np.zeros_like(self.kernel_model.hull_start))
        self._model = tuple(self.kernel_model)

    @property
    def dof(self) -> int:
        return self.model.dof

    @property
    def reach(self) -> np.ndarray:
        return self.kernel_model.reach

    def poses(self, centres: np.ndarray, rotations: np.ndarray | None = None) -> np.ndarray:
        """The kernels' obstacle poses (B, K, 4, 3) from centres (B, K, 3) and rotations
        (B, K, 3, 3), or (K, 4, 3) from (K, 3) and (K, 3, 3); rotations default to those built."""
        centres = np.asarray(centres, dtype=float)
        rotations = np.broadcast_to(self.rotations if rotations is None else rotations, (*centres.shape, 3))
        return np.ascontiguousarray(np.concatenate([centres[..., None, :], rotations], axis=-2))

    def run(self, knot_times: np.ndarray, knot_positions: np.ndarray, samples: int, stride: int,
            centres: np.ndarray, rotations: np.ndarray | None = None, measure_obstacles: bool = True) -> RawBatch:
        """Evaluate B candidates' splines: knot_times (B, K), knot_positions (B, K, n), obstacle
        centres (B, obstacles, 3) and rotations (B, obstacles, 3, 3; default: as built).  Without
        ``measure_obstacles`` no distance is computed (``distances`` has no column): for a cost
        that prices the obstacles at nothing, where they are most of a 7-DoF evaluation's time."""
        splines = self.splines(knot_times, knot_positions)
        poses, grid = self.poses(centres, rotations), (int(samples), int(stride))
        shapes = self._obstacles
        if not measure_obstacles:
            shapes, poses = self._no_obstacles, poses[:, :0]
        parts = split_rows(evaluate_trajectories, len(splines.times), lambda rows: (
            self._model, shapes, poses[rows], tuple(field[rows] for field in splines), grid))
        out = parts[0] if len(parts) == 1 else Samples(*(np.concatenate(field) for field in zip(*parts, strict=True)))
        t = splines.times[:, -1:] * unit_grid(int(samples))
        return RawBatch(t, out.q, out.qd, out.qdd, out.torque, out.distances, out.end_effector,
                        splines.coefficients)

    def distances(self, configurations: np.ndarray, centres: np.ndarray,
                  rotations: np.ndarray | None = None) -> np.ndarray:
        """The exact smallest signed distance (S, K) to each obstacle at each configuration (S, n),
        the obstacles at centres (S, K, 3) or (K, 3) and rotations (likewise; default: as built)."""
        qs = _floats(np.atleast_2d(configurations))
        centres = np.broadcast_to(centres, (len(qs), len(self.rotations), 3))
        return configuration_distances(self._model, self._obstacles, self.poses(centres, rotations), qs)

    def clear(self, configurations: np.ndarray, centres: np.ndarray, rotations: np.ndarray | None = None) -> np.ndarray:
        """Whether each configuration (S, n) keeps off every obstacle (S,), the obstacles at
        centres (K, 3) and rotations (K, 3, 3; default: as built): ``distances(...).min(axis=1) > 0``
        without the exact distances the capsules' bounds make needless."""
        qs = _floats(np.atleast_2d(configurations))
        return configurations_clear(self._model, self._obstacles, self.poses(centres, rotations), qs)

    def first_collision(self, configurations: np.ndarray, centres: np.ndarray,
                        rotations: np.ndarray | None = None) -> int:
        """The first configuration (S, n) in order that touches an obstacle, or -1 (``clear``'s test)."""
        qs = _floats(np.atleast_2d(configurations))
        return int(first_collision(self._model, self._obstacles, self.poses(centres, rotations), qs))

    def torques(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """The joint torques (S, n) of the states q, qd, qdd (S, n) (``evaluate.state_torques``)."""
        return state_torques(self._model, *(_floats(np.atleast_2d(v)) for v in (q, qd, qdd)))

    @staticmethod
    def splines(knot_times: np.ndarray, knot_positions: np.ndarray, coefficients: np.ndarray | None = None) -> Splines:
        """B candidates' knots and clamped-spline coefficients (computed unless given)."""
        times, positions = _floats(knot_times), _floats(knot_positions)
        if coefficients is None:
            coefficients = spline_coefficients(times, positions)
        return Splines(times, positions, _floats(coefficients))

    def summarize(self, raw: RawBatch, knot_times: np.ndarray, knot_positions: np.ndarray) -> Summary:
        """The per-candidate reductions of ``raw`` (``reductions.summarize``)."""
        splines = self.splines(knot_times, knot_positions, raw.coefficients)
        return summarize(tuple(splines), raw.t, raw.torque, raw.qd, _floats(raw.distances))

    def refine_clearance(self, raw: RawBatch, knot_times: np.ndarray, knot_positions: np.ndarray, factor: int,
                         centres: np.ndarray, below: float = np.inf,
                         rotations: np.ndarray | None = None) -> np.ndarray:
        """Smallest distance per obstacle (B, obstacles) on a grid ``factor`` times finer than the
        fine grid of ``raw`` (a ``run`` of the same knot times and obstacle poses), exact where it
        is under ``below``; see ``evaluate.refine_clearance``."""
        splines = self.splines(knot_times, knot_positions, raw.coefficients)
        return refine_clearance(self._model, self._obstacles, self.poses(centres, rotations), tuple(splines),
                                (_floats(raw.distances), int(factor), float(below)))

    def trajectory_vjp(self, spline: Spline, seeds: Seeds, knot: KnotAdjoint, centres: np.ndarray,
                       rotations: np.ndarray | None = None) -> None:
        """Accumulate one candidate's knot adjoints into ``knot`` (see ``adjoint.trajectory_vjp``),
        its obstacles at centres (K, 3) and rotations (K, 3, 3; default: as built)."""
        poses = self.poses(np.reshape(centres, (-1, 3)), rotations)
        trajectory_vjp(self._model, self._obstacles, poses, tuple(spline), tuple(seeds), tuple(knot))

    def _reach(self, capsule_link: np.ndarray) -> np.ndarray:
        """Per controlled joint, a bound on how far any capsule point can be from its axis:
        the distance from the joint's origin along the chain, plus the capsule's extent."""
        links = self.model.links
        reach = np.zeros(self.dof)
        for shape, link in zip(self.shapes, capsule_link, strict=True):
            length = max(np.linalg.norm(shape.capsule.a), np.linalg.norm(shape.capsule.b)) + shape.radius
            while link >= 0:
                if links[link].slot >= 0:
                    reach[links[link].slot] = max(reach[links[link].slot], length)
                length += float(np.linalg.norm(links[link].translation))
                link = links[link].parent
        return reach

    def points(self, qs: np.ndarray, links: Sequence[int], offsets: np.ndarray) -> np.ndarray:
        """World positions (S, P, 3) of points fixed in the given links."""
        return link_points(self._model, _floats(np.atleast_2d(qs)), np.asarray(links, dtype=np.int64),
                           _floats(offsets, (-1, 3)))

    def potential_energy(self, qs: np.ndarray) -> np.ndarray:
        """Gravitational potential energy (S,) of configurations ``qs`` (S, n), zero with every
        centre of mass at the world origin: -sum over links of m g . c (J)."""
        model = self.kernel_model
        centres = self.points(qs, np.arange(len(model.mass)), model.com)
        # row by row, not a matrix product: a candidate's value must not depend on its batch
        return -np.sum(np.sum(centres * model.gravity, axis=-1) * model.mass, axis=-1)

    def project_on_goal(self, qs: np.ndarray, goals: np.ndarray, limits: np.ndarray,
                        iterations: int = 30) -> np.ndarray:
        """Configurations (B, n) moved onto the goal's IK set (see ``goal.project_on_goal``)."""
        qs = _floats(np.atleast_2d(qs))
        goals = _floats(np.broadcast_to(goals, (qs.shape[0], 3)))
        return project_on_goal(self._model, qs, goals, _floats(limits), int(iterations))

    def project_on_pose(self, qs: np.ndarray, goals: np.ndarray, rotation: np.ndarray, limits: np.ndarray,
                        iterations: int = 100) -> np.ndarray:
        """Configurations (B, n) moved onto the goal pose's IK set (``goal.project_on_pose``):
        the tool point at goals (B, 3), the tool frame at ``rotation`` (3, 3)."""
        qs = _floats(np.atleast_2d(qs))
        goals = _floats(np.broadcast_to(goals, (qs.shape[0], 3)))
        rotations = _floats(np.broadcast_to(rotation, (qs.shape[0], 3, 3)))
        return project_on_pose(self._model, qs, goals, rotations, _floats(limits), int(iterations))

    def tool_rotations(self, qs: np.ndarray) -> np.ndarray:
        """The tool frame's world orientation (S, 3, 3) at configurations qs (S, n)."""
        return tool_rotations(self._model, _floats(np.atleast_2d(qs)))

    def tool_vjp(self, q: np.ndarray, point_bar: np.ndarray, moment_bar: np.ndarray) -> np.ndarray:
        """q_bar (n,) of the tool point's adjoint and the tool frame's (as a moment)."""
        return tool_vjp(self._model, _floats(q), _floats(point_bar), _floats(moment_bar))

    def end_effector(self, qs: np.ndarray) -> np.ndarray:
        """End-effector positions (S, 3) (a single configuration gives (1, 3))."""
        model = self.kernel_model
        return self.points(qs, [model.ee_link], model.ee_offset)[:, 0]
