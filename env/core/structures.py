"""The compiled core's data, in Pinocchio's shape: a ``Model`` built once, a ``Data`` per call.

``Model`` holds what does not change while a scene lives: the kinematic tree,
the inertias, gravity, the rotors, the collision capsules and the end effector.
``Data`` holds every per-link intermediate one configuration produces: the
forward pass (``kinematics.frames``, ``dynamics.rnea``) writes it and the reverse
pass (``dynamics.rnea_vjp``, ``kinematics.kinematics_vjp``) reads it, so no sweep
is computed twice.  ``Adjoint`` is the reverse pass's own per-link state.

All are ``NamedTuple``s of C-contiguous float64 / int64 arrays: numba passes them
as plain tuples (field access is free, machine code caches as before) and Python
reads them by name.  A kernel (a function Python calls) takes each as a NamedTuple or
as the plain tuple of its fields (``tuple(model)``) and names the fields again on
entry: numba's dispatcher types a plain tuple in C, a NamedTuple in Python (2.6 against
5.5 µs a call for a ``Model``), and ``TrajectoryEvaluator`` passes plain ones.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = [
    "BOX",
    "CYLINDER",
    "LEAF",
    "SPHERE",
    "Adjoint",
    "Data",
    "Grid",
    "HullScratch",
    "KnotAdjoint",
    "Model",
    "Obstacles",
    "Refinement",
    "Seeds",
    "Spline",
    "Splines",
    "new_adjoint",
    "new_data",
    "new_hull_scratch",
    "reset_guesses",
]

SPHERE, BOX, CYLINDER = 0, 1, 2

#: The options of a compiled function that allocates nothing (it reads and writes the arrays it is
#: given): without reference counting, a read of a Model or Data field is a load.  With it, numba
#: counts a reference at every such read and around every call it does not inline, which made
#: the per-link sweeps ten times slower than their arithmetic.
LEAF = {"cache": True, "nogil": True, "_nrt": False}


class Model(NamedTuple):
    """The robot as the kernels read it; ``L`` links, ``n`` controlled joints, ``C`` capsules.

    Link ``l``'s joint frame sits at ``translation[l]``, ``rotation[l]`` in its parent's
    frame (``parent[l]`` = -1: the fixed root) and turns by ``q[slot[l]]`` about
    ``axis[l]`` (``slot`` -1: a fixed joint).  Capsules of the root (``capsule_link`` -1)
    are in world coordinates.
    """

    parent: np.ndarray  # (L,) int64
    slot: np.ndarray  # (L,) int64
    rotation: np.ndarray  # (L, 3, 3)
    translation: np.ndarray  # (L, 3)
    axis: np.ndarray  # (L, 3)
    mass: np.ndarray  # (L,)
    com: np.ndarray  # (L, 3) in the link frame
    inertia: np.ndarray  # (L, 3, 3) about the centre of mass, link frame
    gravity: np.ndarray  # (3,)
    rotor: np.ndarray  # (n,) actuator inertia
    viscous: np.ndarray  # (n,) joint friction (``robot.friction``): b qd
    friction_amplitude: np.ndarray  # (n,) and A [sigma(alpha (qd + o)) - sigma(alpha o)]
    friction_slope: np.ndarray  # (n,) alpha
    friction_offset: np.ndarray  # (n,) o
    capsule_link: np.ndarray  # (C,) int64
    capsule_a: np.ndarray  # (C, 3)
    capsule_b: np.ndarray  # (C, 3)
    capsule_radius: np.ndarray  # (C,)
    hull_start: np.ndarray  # (C + 1,) int64: capsule c's fitted hull is hull_points[start[c]:start[c + 1]]
    hull_points: np.ndarray  # (H, 3) in the link's frame (none: the capsule is the shape itself)
    hull_radius: np.ndarray  # (C,) by which each hull is rounded
    reach: np.ndarray  # (n,) bound on any capsule point's distance from each joint's axis
    ee_link: int
    ee_offset: np.ndarray  # (3,) the tool point in the end-effector link's frame
    ee_rotation: np.ndarray  # (3, 3) the tool frame's orientation in that link's frame


class Obstacles(NamedTuple):
    """The obstacles' shapes.  Their poses vary per candidate and are passed apart, as
    ``poses`` (K, 4, 3): ``poses[k, 0]`` obstacle k's centre, ``poses[k, 1:]`` the rotation,
    world from its frame (a cylinder's axis is its z)."""

    kind: np.ndarray  # (K,) int64: SPHERE, BOX or CYLINDER
    size: np.ndarray  # (K, 3): radius (sphere, then zeros), half extents (box), or radius, half length, 0 (cylinder)


class Spline(NamedTuple):
    """One candidate's clamped cubic: knots and coefficients ``c0 s^3 + c1 s^2 + c2 s + c3``."""

    times: np.ndarray  # (K,)
    positions: np.ndarray  # (K, n)
    coefficients: np.ndarray  # (K - 1, 4, n)


class Splines(NamedTuple):
    """A batch of B candidates' splines (row b is ``Spline(times[b], ...)``)."""

    times: np.ndarray  # (B, K)
    positions: np.ndarray  # (B, K, n)
    coefficients: np.ndarray  # (B, K - 1, 4, n)


class Grid(NamedTuple):
    """The cost grid's N samples (both ends) and the distance grid, ``stride`` times finer."""

    samples: int
    stride: int


class Refinement(NamedTuple):
    """A computed fine grid of distances to refine ``factor`` times, exact under ``below``."""

    known: np.ndarray  # (B, F, K), inf where not computed
    factor: int
    below: float


class Seeds(NamedTuple):
    """What the cost reads from one candidate's samples, as adjoints (reverse-mode seeds)."""

    torque: np.ndarray  # (N, n) on the cost grid
    velocity: np.ndarray  # (N, n) on the cost grid, read directly (power)
    row_fraction: np.ndarray  # (R,) fine-grid rows whose distance the cost reads, as fractions of T
    row_obstacle: np.ndarray  # (R,) int64 the obstacle of each
    row_weight: np.ndarray  # (R,) its adjoint


class KnotAdjoint(NamedTuple):
    """Adjoints accumulated onto one candidate's spline and knots."""

    coefficients: np.ndarray  # (K - 1, 4, n)
    times: np.ndarray  # (K,)
    positions: np.ndarray  # (K, n)


class HullScratch(NamedTuple):
    """GJK's simplex and EPA's polytope (``core.hull``), rows of the Minkowski difference's points
    and the link's and obstacle's points behind them."""

    simplex: np.ndarray  # (3, 4, 3) difference, link, obstacle points
    weights: np.ndarray  # (3, 4) scratch, the nearest point's barycentric weights, the last step's
    vertices: np.ndarray  # (3, 64, 3) EPA's polytope, as simplex
    faces: np.ndarray  # (256, 3) int64 vertex rows; -1 first: removed
    planes: np.ndarray  # (256, 4) outward unit normal and distance from the origin
    edges: np.ndarray  # (768, 2) int64 the horizon
    point: np.ndarray  # (3, 3) the link's witness, EPA's face normal, the distance's direction
    best: np.ndarray  # (2, 3) the witness and direction of the nearest hull so far
    root: np.ndarray  # (2, 3, 3) the fixed root's pose: the identity and (row 0) the origin
    count: np.ndarray  # (1,) int64 the last separated result's simplex size (0: cut off or inside)


class Data(NamedTuple):
    """Per-link intermediates of one configuration, world frame; scratch last."""

    R: np.ndarray  # (L, 3, 3) link orientations
    p: np.ndarray  # (L, 3) link origins
    zaxis: np.ndarray  # (L, 3) joint axes (zero for fixed joints)
    lever: np.ndarray  # (L, 3) p[l] - p[parent]
    omega: np.ndarray  # (L, 3) angular velocity
    alpha: np.ndarray  # (L, 3) angular acceleration
    accel: np.ndarray  # (L, 3) acceleration of the origin, gravity included
    arm: np.ndarray  # (L, 3) origin to centre of mass
    force: np.ndarray  # (L, 3) the link's own inertial force
    moment: np.ndarray  # (L, 3) its own moment about the origin
    i_alpha: np.ndarray  # (L, 3) R I R^T alpha
    i_omega: np.ndarray  # (L, 3) R I R^T omega
    total_force: np.ndarray  # (L, 3) force carried by the joint (the subtree's)
    total_moment: np.ndarray  # (L, 3)
    ends: np.ndarray  # (C, 2, 3) capsule segment ends
    joint_frame: np.ndarray  # (3, 3) scratch: parent rotation times joint frame
    turn: np.ndarray  # (3, 3) scratch: the joint's rotation
    vectors: np.ndarray  # (8, 3) scratch 3-vectors
    breaks: np.ndarray  # (8,) scratch: a segment's face crossings
    gaps: np.ndarray  # (C,) scratch: each capsule's distance to one obstacle
    tight: np.ndarray  # (C,) bool scratch: whether gaps holds the hull's separating-axis bound
    guesses: np.ndarray  # (C, K, 3) each hull-obstacle pair's last direction (GJK's warm start); zero: none
    hull: HullScratch


class Adjoint(NamedTuple):
    """Reverse-mode state of one configuration: the outputs first, then per-link adjoints."""

    q: np.ndarray  # (n,) accumulated joint-angle adjoint
    qd: np.ndarray  # (n,)
    qdd: np.ndarray  # (n,)
    point: np.ndarray  # (L, 3) adjoint of each link origin
    rotation: np.ndarray  # (L, 3) adjoint of each orientation, as a moment sum_k R_k x Rbar_k
    force: np.ndarray  # (L, 3) of total_force
    moment: np.ndarray  # (L, 3) of total_moment
    lever: np.ndarray  # (L, 3)
    zaxis: np.ndarray  # (L, 3)
    omega: np.ndarray  # (L, 3)
    alpha: np.ndarray  # (L, 3)
    accel: np.ndarray  # (L, 3)
    kin_force: np.ndarray  # (L, 3) scratch of the kinematic sweep
    kin_moment: np.ndarray  # (L, 3)
    vectors: np.ndarray  # (8, 3) scratch 3-vectors


@njit(cache=True, nogil=True)
def new_hull_scratch():
    """A ``HullScratch`` (contents undefined)."""
    return HullScratch(
        np.empty((3, 4, 3)), np.empty((3, 4)), np.empty((3, 64, 3)), np.empty((256, 3), dtype=np.int64),
        np.empty((256, 4)), np.empty((768, 2), dtype=np.int64), np.empty((3, 3)), np.empty((2, 3)),
        np.stack((np.eye(3), np.zeros((3, 3)))), np.zeros(1, dtype=np.int64),
    )


@njit(cache=True, nogil=True)
def new_data(model, obstacles=0):
    """A ``Data`` for ``model`` (contents undefined until a forward pass writes them), with warm
    starts for ``obstacles`` obstacles (``reset_guesses`` clears them)."""
    links, capsules = model.parent.shape[0], model.capsule_link.shape[0]
    return Data(
        np.empty((links, 3, 3)), np.empty((links, 3)), np.zeros((links, 3)), np.zeros((links, 3)),
        np.empty((links, 3)), np.empty((links, 3)), np.empty((links, 3)), np.empty((links, 3)),
        np.empty((links, 3)), np.empty((links, 3)), np.empty((links, 3)), np.empty((links, 3)),
        np.empty((links, 3)), np.empty((links, 3)), np.empty((capsules, 2, 3)),
        np.empty((3, 3)), np.empty((3, 3)), np.empty((8, 3)), np.empty(8), np.empty(capsules),
        np.zeros(capsules, dtype=np.bool_), np.zeros((capsules, obstacles, 3)), new_hull_scratch(),
    )


@njit(**LEAF)
def reset_guesses(data):
    """Forget the warm starts: a candidate's distances must not depend on the one before it."""
    data.guesses[:] = 0.0


@njit(cache=True, nogil=True)
def new_adjoint(model):
    """A zeroed ``Adjoint`` for ``model``."""
    links, n = model.parent.shape[0], model.rotor.shape[0]
    return Adjoint(
        np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((links, 3)), np.zeros((links, 3)),
        np.zeros((links, 3)), np.zeros((links, 3)), np.zeros((links, 3)), np.zeros((links, 3)),
        np.zeros((links, 3)), np.zeros((links, 3)), np.zeros((links, 3)), np.zeros((links, 3)),
        np.zeros((links, 3)), np.zeros((8, 3)),
    )
