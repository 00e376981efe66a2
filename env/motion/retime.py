"""The time-optimal reference: the fastest traversal of a plan's geometric path (toppra).

A plan fixes a path in joint space (its clamped cubic spline, read as a curve) and a
timing along it.  Under velocity, acceleration and torque limits, TOPP-RA finds the
fastest timing of the same path; no trajectory along that path can be quicker, so
``T / T_toppra`` says how much of a plan's duration is a choice and how much is forced.
The torque constraint uses the problem's inverse dynamics (the model the plan was costed
with), discretised by interpolation; the grid is doubled until the duration changes by
less than 0.1 %.

toppra keeps the limits at its grid points (to its solver's tolerance); between them its
timing can exceed them (by up to 0.15 % measured without friction).  So the timing is checked on
``CHECK_INSTANTS`` instants, as a plan's peaks are, and on toppra's grid points and the
middle of each interval, and slowed uniformly, t -> s t, by the least s that keeps every
limit there: velocities scale by 1/s, accelerations by 1/s², and each torque is a
quadratic in 1/s (gravity, plus terms in q̇ and in q̈, q̇²), fitted exactly from three
evaluations, then confirmed on the torques themselves (a smoothed Coulomb friction is not
such a quadratic).  toppra's own torque constraint takes the torque as a(s) s̈ + b(s) ṡ²
+ c(s), which a friction term in ṡ is not: it is given the friction at ṡ = 1, and the check
is what holds the limits.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from viapoint.env.problem.problem import Problem
from viapoint.env.problem.verdict import CHECK_INSTANTS

__all__ = ["Retiming", "limit_use", "retime", "retime_plan"]

#: Relative change of the duration between two grids at which the grid is fine enough.
CONVERGED = 1e-3
FIRST_GRID, LAST_GRID = 100, 6400
#: Inverse dynamics of states (S, n) each -> torques (S, n).
InverseDynamics = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Retiming:
    """The time-optimal parameterisation of one path, checked between toppra's grid points.

    Attributes:
        duration_s: T_toppra: toppra's duration times ``stretch``.
        grid: Grid intervals of the final computation.
        durations: toppra's duration on each grid tried (coarse to fine).
        path_timing: toppra's trajectory: ``path_timing(t, order)`` gives q, q', q'' at times t.
        converged: Whether the last two grids agreed within 0.1 % (else the finest grid's
            duration, an upper bound, is reported).
        stretch: s >= 1, the uniform slow-down that keeps every limit on ``CHECK_INSTANTS`` instants.
    """

    duration_s: float
    grid: int
    durations: list[float]
    path_timing: object
    converged: bool
    stretch: float = 1.0

    def state(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, q̇, q̈ (S, n) at times t (S,) of the checked timing."""
        s = self.stretch
        t = np.asarray(t, dtype=float) / s
        return self.path_timing(t, 0), self.path_timing(t, 1) / s, self.path_timing(t, 2) / s**2

    def check_instants(self) -> np.ndarray:
        """Where the limits are checked: ``CHECK_INSTANTS`` equally spaced instants over
        [0, T_toppra], and toppra's grid points with the middle of each interval between them
        (its timing peaks there: toppra holds its limits to its solver's tolerance, 1.5e-4
        of a velocity limit measured)."""
        uniform = np.linspace(0.0, self.duration_s, CHECK_INSTANTS)
        grid = getattr(self.path_timing, "_ts", None)  # ParametrizeConstAccel's grid-point times
        if grid is None:
            return uniform
        grid = np.asarray(grid, dtype=float) * self.stretch
        return np.unique(np.concatenate([uniform, grid, 0.5 * (grid[1:] + grid[:-1])]).clip(0.0, self.duration_s))

    def sample(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """t, q, q̇, q̈ on the check's instants (``check_instants``)."""
        t = self.check_instants()
        return (t, *self.state(t))


def retime(knot_times: np.ndarray, knot_positions: np.ndarray, *, velocity: np.ndarray | None = None,
           acceleration: np.ndarray | None = None, torque: np.ndarray | None = None,
           inverse_dynamics: InverseDynamics | None = None) -> Retiming | None:
    """The fastest rest-to-rest traversal of the clamped cubic through the knots.

    Args:
        knot_times, knot_positions: The spline (K,), (K, n); its times only parameterise the path.
        velocity, acceleration, torque: Symmetric limits per joint (None: no such limit).
        inverse_dynamics: ``(q, qd, qdd) -> torque`` for states (S, n); needed with ``torque``.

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

        def one_state(q, qd, qdd):
            return inverse_dynamics(q[None], qd[None], qdd[None])[0]

        limits.append(constraint.JointTorqueConstraint(one_state, _symmetric(torque),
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
    raw = Retiming(durations[-1], grids[-1], durations, trajectory, converged)
    stretch = _least_stretch(raw, {"velocity": velocity, "acceleration": acceleration, "torque": torque},
                             inverse_dynamics)
    return Retiming(durations[-1] * stretch, grids[-1], durations, trajectory, converged, stretch)


def _least_stretch(raw: Retiming, limits: dict, inverse_dynamics: InverseDynamics | None) -> float:
    """The least s >= 1 for which ``raw`` slowed to t -> s t keeps every limit on the check's instants."""
    _, q, qd, qdd = raw.sample()
    needed = [1.0]
    if limits["velocity"] is not None:
        needed.append(np.max(np.abs(qd) / limits["velocity"]))
    if limits["acceleration"] is not None:
        needed.append(np.sqrt(np.max(np.abs(qdd) / limits["acceleration"])))
    low = max(needed)
    if limits["torque"] is None:
        return float(low)
    # torque(u = 1/s) = a + b u + c u^2 exactly: three evaluations fit it
    at = [inverse_dynamics(q, qd * u, qdd * u * u) for u in (0.0, 0.5, 1.0)]
    a, b, c = at[0], 4.0 * at[1] - 3.0 * at[0] - at[2], 2.0 * (at[2] + at[0] - 2.0 * at[1])
    limit = limits["torque"]

    def keeps(s: float) -> bool:
        return bool(np.all(np.abs(a + b / s + c / s**2) <= limit))

    if not keeps(low):
        high = 2.0 * low
        while not keeps(high):
            high *= 2.0
        while high - low > 1e-9 * high:
            middle = 0.5 * (low + high)
            low, high = (low, middle) if keeps(middle) else (middle, high)
        low = high
    # the fit is exact for rigid bodies and viscous friction; a smoothed Coulomb term is not a
    # polynomial in 1/s, so the torques themselves have the last word
    for _ in range(60):
        worst = np.max(np.abs(inverse_dynamics(q, qd / low, qdd / low**2)) / limit)
        if worst <= 1.0 + 1e-9:
            break
        low *= min(np.sqrt(worst), 1.01)
    return float(low)


def limit_use(problem: Problem, retiming: Retiming, acceleration: np.ndarray | None = None) -> dict:
    """How much of each limit the time-optimal trajectory uses on the check's ``CHECK_INSTANTS``
    instants: the largest |value| / limit per joint (1 where a limit binds; None without that
    limit; ``acceleration`` replaces the problem's acceleration limits, as in ``retime_plan``)."""
    _, q, qd, qdd = retiming.sample()
    torque = problem.evaluator.torques(q, qd, qdd)
    peaks = {"velocity": np.abs(qd).max(axis=0), "acceleration": np.abs(qdd).max(axis=0),
             "torque": np.abs(torque).max(axis=0)}
    limits = _limits(problem, acceleration)
    return {name: None if limits[name] is None else (peaks[name] / limits[name]).tolist() for name in peaks}


def _limits(problem: Problem, acceleration: np.ndarray | None) -> dict:
    limits = problem.actuator_limits
    return {"velocity": limits["velocity"], "torque": limits["torque"],
            "acceleration": limits["acceleration"] if acceleration is None else acceleration}


def _symmetric(limit: np.ndarray) -> np.ndarray:
    limit = np.asarray(limit, dtype=float)
    return np.column_stack([-limit, limit])


def retime_plan(problem: Problem, x: np.ndarray, acceleration: np.ndarray | None = None) -> Retiming | None:
    """``retime`` of design ``x`` of ``problem`` under its velocity, acceleration and torque limits
    (``acceleration`` replaces its acceleration limits)."""
    times, positions = problem.layout.knots(np.asarray(x, dtype=float), problem.start)
    limits = _limits(problem, acceleration)
    return retime(times, positions, velocity=limits["velocity"], acceleration=limits["acceleration"],
                  torque=limits["torque"], inverse_dynamics=problem.evaluator.torques)
