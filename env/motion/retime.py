"""The time-optimal reference: the fastest traversal of a plan's geometric path (toppra).

A plan fixes a path in joint space (its clamped cubic spline, read as a curve) and a
timing along it.  Under velocity, acceleration and torque limits, TOPP-RA finds the
fastest timing of the same path; no trajectory along that path can be quicker, so
``T / T_toppra`` says how much of a plan's duration is a choice and how much is forced.
The torque constraint uses PyBullet's inverse dynamics (the model the plan was costed
with), discretised by interpolation; the grid is doubled until the duration changes by
less than 0.1 %.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from viapoint.env.problem.problem import Problem

__all__ = ["Retiming", "limit_use", "retime", "retime_plan"]

#: Relative change of the duration between two grids at which the grid is fine enough.
CONVERGED = 1e-3
FIRST_GRID, LAST_GRID = 100, 6400


@dataclass(frozen=True)
class Retiming:
    """The time-optimal parameterisation of one path.

    Attributes:
        duration_s: T_toppra.
        grid: Grid intervals of the final computation.
        durations: The duration on each grid tried (coarse to fine).
        trajectory: toppra's trajectory: ``trajectory(t, order)`` gives q, q', q'' at times t.
        converged: Whether the last two grids agreed within 0.1 % (else the finest grid's
            duration, an upper bound, is reported).
    """

    duration_s: float
    grid: int
    durations: list[float]
    trajectory: object
    converged: bool

    def sample(self, count: int = 2001) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        t = np.linspace(0.0, self.duration_s, count)
        return t, self.trajectory(t, 0), self.trajectory(t, 1), self.trajectory(t, 2)


def retime(knot_times: np.ndarray, knot_positions: np.ndarray, *, velocity: np.ndarray | None = None,
           acceleration: np.ndarray | None = None, torque: np.ndarray | None = None,
           inverse_dynamics: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None = None,
           ) -> Retiming | None:
    """The fastest rest-to-rest traversal of the clamped cubic through the knots.

    Args:
        knot_times, knot_positions: The spline (K,), (K, n); its times only parameterise the path.
        velocity, acceleration, torque: Symmetric limits per joint (None: no such limit).
        inverse_dynamics: ``(q, qd, qdd) -> torque`` for one state; needed with ``torque``.

    Returns:
        None when no limit is given (the path could be run arbitrarily fast).

    Raises:
        ValueError: If toppra finds no feasible parameterisation (a limit the path itself breaks,
            e.g. a torque limit below what holding a pose against gravity takes).
    """
    import toppra
    import toppra.algorithm as algorithm
    import toppra.constraint as constraint

    logging.getLogger("toppra").setLevel(logging.WARNING)
    interpolation = constraint.DiscretizationType.Interpolation
    limits = []
    if velocity is not None:
        limits.append(constraint.JointVelocityConstraint(_symmetric(velocity)))
    if acceleration is not None:
        limits.append(constraint.JointAccelerationConstraint(_symmetric(acceleration),
                                                             discretization_scheme=interpolation))
    if torque is not None:
        assert inverse_dynamics is not None, "a torque limit needs the inverse dynamics"
        limits.append(constraint.JointTorqueConstraint(inverse_dynamics, _symmetric(torque),
                                                       np.zeros(len(torque)), discretization_scheme=interpolation))
    if not limits:
        return None
    times = np.asarray(knot_times, dtype=float)
    path = toppra.SplineInterpolator(times, np.asarray(knot_positions, dtype=float), bc_type="clamped")
    durations, grids, trajectory = [], [], None
    for grid in FIRST_GRID * 2 ** np.arange(int(np.log2(LAST_GRID // FIRST_GRID)) + 1):
        instance = algorithm.TOPPRA(limits, path, gridpoints=np.linspace(times[0], times[-1], grid + 1),
                                    parametrizer="ParametrizeConstAccel")
        trajectory = instance.compute_trajectory(0.0, 0.0)
        if trajectory is None:
            raise ValueError("no timing of this path respects the limits (toppra found none)")
        durations.append(float(trajectory.duration))
        grids.append(int(grid))
        if len(durations) > 1 and abs(durations[-1] - durations[-2]) <= CONVERGED * durations[-1]:
            break
    converged = len(durations) > 1 and abs(durations[-1] - durations[-2]) <= CONVERGED * durations[-1]
    return Retiming(durations[-1], grids[-1], durations, trajectory, converged)


def limit_use(problem: Problem, retiming: Retiming, acceleration: np.ndarray | None = None, count: int = 2001) -> dict:
    """How much of each limit the time-optimal trajectory uses, replayed on ``count`` samples:
    the largest |value| / limit per joint (1 where a limit binds; None without that limit)."""
    _, q, qd, qdd = retiming.sample(count)
    torque = problem.scene.inverse_dynamics(q, qd, qdd)
    peaks = {"velocity": np.abs(qd).max(axis=0), "acceleration": np.abs(qdd).max(axis=0),
             "torque": np.abs(torque).max(axis=0)}
    limits = dict(problem.actuator_limits, acceleration=acceleration)
    return {name: None if limits[name] is None else (peaks[name] / limits[name]).tolist() for name in peaks}


def _symmetric(limit: np.ndarray) -> np.ndarray:
    limit = np.asarray(limit, dtype=float)
    return np.column_stack([-limit, limit])


def retime_plan(problem: Problem, x: np.ndarray, acceleration: np.ndarray | None = None) -> Retiming | None:
    """``retime`` of design ``x`` of ``problem`` under its actuator limits (and ``acceleration``)."""
    times, positions = problem.layout.knots(np.asarray(x, dtype=float), problem.start)
    limits = problem.actuator_limits
    scene = problem.scene

    def inverse_dynamics(q, qd, qdd):
        return scene.inverse_dynamics(q, qd, qdd)[0]

    return retime(times, positions, velocity=limits["velocity"], acceleration=acceleration,
                  torque=limits["torque"], inverse_dynamics=inverse_dynamics)
