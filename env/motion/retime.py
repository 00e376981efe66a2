"""The time-optimal reference: the fastest traversal of a plan's geometric path (toppra), and a
timing of the same path a controller with jerk and torque-rate limits can follow.

A plan fixes a path in joint space (its clamped cubic spline, read as a curve) and a
timing along it.  Under velocity, acceleration and torque limits, TOPP-RA finds the
fastest timing of the same path; no trajectory along that path can be quicker, so
``T / T_toppra`` says how much of a plan's duration is a choice and how much is forced.
The torque constraint uses the problem's inverse dynamics (the model the plan was costed
with), discretised by interpolation; the path is parameterised by its arc length
(``_by_arc_length``) and the grid doubled until the duration changes by less than 0.1 %.

toppra keeps the limits at its grid points (to its solver's tolerance); between them its
timing can exceed them (by up to 0.15 % measured without friction).  So the timing is checked on
``CHECK_INSTANTS`` instants, as a plan's peaks are, and on toppra's grid points and the
middle of each interval, and slowed uniformly by the least s that keeps every limit there
(``stretch.least_stretch``).  toppra's own torque constraint takes the torque as a(s) s̈ + b(s) ṡ²
+ c(s), which a friction term in ṡ is not: it is given the friction at ṡ = 1, and the check
is what holds the limits.

toppra's timing changes the path acceleration in steps, so its jerk and torque rate are
unbounded.  Where the problem limits them, ``jerk_bounded`` averages it over the window w
that makes the slowed, averaged timing shortest (``timing.PathTiming``), and checks all five
limits the same way: its duration, above T_toppra, is what a jerk-limited controller can run.
"""

from __future__ import annotations

import importlib
import logging
import sys
import types
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from viapoint.env.motion.stretch import InverseDynamics, least_stretch
from viapoint.env.motion.timing import PathTiming
from viapoint.env.problem.limits import QUANTITIES, ActuatorLimits, torque_rates
from viapoint.env.problem.problem import Problem
from viapoint.env.problem.verdict import CHECK_INSTANTS

__all__ = ["Retiming", "executable", "jerk_bounded", "limit_use", "retime", "retime_plan"]

#: Relative change of the duration between two grids at which the grid is fine enough.
CONVERGED = 1e-3
FIRST_GRID, LAST_GRID = 100, 6400
#: Windows tried, as shares of toppra's duration, before the best is refined; instants per try.
WINDOWS, SEARCH_INSTANTS = np.geomspace(1e-3, 1.0, 13), 2001


@dataclass(frozen=True)
class Retiming:
    """A timing of one path, checked between its grid points.

    Attributes:
        duration_s: ``stretch`` times the timing's own duration: T_toppra for toppra's timing.
        grid: Grid intervals of the final toppra computation.
        durations: toppra's duration on each grid tried (coarse to fine).
        timing: toppra's timing of the path (``timing.window`` > 0: its average, jerk-bounded).
        converged: Whether the last two grids agreed within 0.1 % (else the finest grid's
            duration, an upper bound, is reported).
        stretch: s >= 1, the uniform slow-down that keeps every limit on the check's instants.
        instants: Those instants, in the timing's own time (before the stretch).
    """

    duration_s: float
    grid: int
    durations: list[float]
    timing: PathTiming
    converged: bool
    stretch: float
    instants: np.ndarray

    @property
    def window_s(self) -> float:
        """The averaging window (s, before the stretch): 0 for toppra's own timing."""
        return self.timing.window

    def state(self, t: np.ndarray, jerk: bool = False) -> tuple[np.ndarray, ...]:
        """q, q̇, q̈ (and q⃛ with ``jerk``), each (S, n), at times t (S,) of the checked timing."""
        s = self.stretch
        values = self.timing.state(np.asarray(t, dtype=float) / s, jerk)
        return tuple(value / s**order for order, value in enumerate(values))

    def check_instants(self) -> np.ndarray:
        """Where the limits are checked: ``CHECK_INSTANTS`` equally spaced instants over the
        duration, and the timing's breakpoints (toppra's grid points: its timing peaks there,
        toppra holds its limits to its solver's tolerance, 1.5e-4 of a velocity limit measured)
        with the middle of each interval between them and the instant just before each (where a
        jump of the jerk ends), refined where the limits bind (``stretch.least_stretch``)."""
        return np.minimum(self.instants * self.stretch, self.duration_s)

    def sample(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """t, q, q̇, q̈ on the check's instants (``check_instants``)."""
        t = self.check_instants()
        return (t, *self.state(t))


def _check_instants(timing: PathTiming, count: int) -> np.ndarray:
    """``count`` equally spaced instants of ``timing``'s own time and its breakpoints (see above)."""
    duration, points = timing.duration, timing.breakpoints()
    before = np.maximum(points - 1e-9 * duration, 0.0)
    return np.unique(np.concatenate([np.linspace(0.0, duration, count), points, before,
                                     0.5 * (points[1:] + points[:-1])]).clip(0.0, duration))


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
    if velocity is None and acceleration is None and torque is None:
        return None  # before importing toppra (and the matplotlib it imports): 0.8 s of a study arm's run
    toppra = _import_toppra()
    algorithm, constraint = toppra.algorithm, toppra.constraint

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

        limits.append(_batched_torque(constraint, inverse_dynamics, torque))
    path = _by_arc_length(toppra, np.asarray(knot_times, dtype=float), np.asarray(knot_positions, dtype=float))
    times = path.ss_waypoints
    durations, grids, timing = [], [], None
    for grid in FIRST_GRID * 2 ** np.arange(int(np.log2(LAST_GRID // FIRST_GRID)) + 1):
        instance = algorithm.TOPPRA(limits, path, gridpoints=np.linspace(times[0], times[-1], grid + 1))
        instance.compute_parameterization(0.0, 0.0)
        data = instance.problem_data
        if data.return_code != algorithm.ParameterizationReturnCode.Ok:
            raise ValueError("no timing of this path respects the limits (toppra found none)")
        timing = PathTiming(path.cspl, data.gridpoints, np.maximum(data.sd_vec, 0.0))
        durations.append(timing.toppra_duration)
        grids.append(int(grid))
        if len(durations) > 1 and abs(durations[-1] - durations[-2]) <= CONVERGED * durations[-1]:
            break
    converged = len(durations) > 1 and abs(durations[-1] - durations[-2]) <= CONVERGED * durations[-1]
    stretch, instants = least_stretch(timing, _check_instants(timing, CHECK_INSTANTS), {
        "velocity": velocity, "acceleration": acceleration, "torque": torque}, inverse_dynamics)
    return Retiming(durations[-1] * stretch, grids[-1], durations, timing, converged, stretch, instants)


def jerk_bounded(retiming: Retiming, limits: Mapping[str, np.ndarray | None],
                 inverse_dynamics: InverseDynamics | None) -> Retiming:
    """toppra's ``retiming`` averaged over the window that makes it shortest once slowed to keep
    ``limits`` (velocity, acceleration, jerk, torque, torque_rate) on the check's instants.

    The windows ``WINDOWS`` x T_toppra are tried on ``SEARCH_INSTANTS`` instants, the best
    refined between its neighbours (bounded Brent), and the chosen one checked in full.
    """
    from scipy.optimize import minimize_scalar

    base = replace(retiming.timing, window=0.0) if retiming.window_s else retiming.timing
    span = base.toppra_duration

    def duration(window: float, count: int = SEARCH_INSTANTS) -> float:
        timing = base.averaged(window)
        return least_stretch(timing, np.linspace(0.0, timing.duration, count), limits,
                             inverse_dynamics, refine=False)[0] * timing.duration

    windows = WINDOWS * span
    tried = [duration(w) for w in windows]
    best = int(np.argmin(tried))
    low, high = windows[max(best - 1, 0)], windows[min(best + 1, len(windows) - 1)]
    window = float(minimize_scalar(duration, bounds=(low, high), method="bounded",
                                   options={"xatol": 1e-3 * low}).x) if high > low else float(windows[best])
    timing = base.averaged(window)
    stretch, instants = least_stretch(timing, _check_instants(timing, CHECK_INSTANTS), limits, inverse_dynamics)
    return Retiming(timing.duration * stretch, retiming.grid, retiming.durations, timing, retiming.converged,
                    stretch, instants)


def limit_use(problem: Problem, retiming: Retiming, limits: ActuatorLimits | None = None) -> dict:
    """How much of each limit (``QUANTITIES``; default the problem's) a retimed trajectory uses on
    the check's instants: the largest |value| / limit per joint (1 where a limit binds).  None
    without that limit, and for the jerk and torque rate of toppra's own timing (unbounded)."""
    limits = limits or problem.actuator_limits
    t = retiming.check_instants()
    q, qd, qdd, qddd = retiming.state(t, jerk=True)
    peaks = {"velocity": qd, "acceleration": qdd, "torque": problem.evaluator.torques(q, qd, qdd)}
    if retiming.window_s > 0.0:
        peaks["jerk"] = qddd
        if limits["torque_rate"] is not None:
            def torque_at(instants: np.ndarray) -> np.ndarray:
                return problem.evaluator.torques(*retiming.state(instants))

            peaks["torque_rate"] = torque_rates(torque_at, t, retiming.duration_s)
    return {name: None if limits[name] is None or name not in peaks else
            (np.abs(peaks[name]).max(axis=0) / limits[name]).tolist() for name in QUANTITIES}


#: Points of the plan's spline the arc-length path interpolates.
ARC_POINTS = 4001


def _by_arc_length(toppra, knot_times: np.ndarray, knot_positions: np.ndarray):
    """The clamped cubic's path parameterised by its joint-space arc length: an interpolating cubic
    through ``ARC_POINTS`` of its points equally spaced in arc length, within 1e-9 rad of it.  In
    its own parameter the clamped cubic's tangent vanishes at both ends, where toppra then steps
    the path acceleration up by orders of magnitude; harmless for toppra's timing, but averaging
    it would carry those steps into the middle of the motion.  The arc length is measured on
    points closer at the ends (where it grows as the parameter squared); the interpolating points
    are not: 1e-14 rad apart there, their rounding would make the path's slope noisy in the
    sixth digit, and a torque rate differenced over microseconds with it."""
    from scipy.interpolate import CubicSpline

    own = CubicSpline(knot_times, knot_positions, bc_type="clamped")
    u = knot_times[0] + (knot_times[-1] - knot_times[0]) * 0.5 * (1 - np.cos(np.linspace(0.0, np.pi, 4 * ARC_POINTS)))
    fine = own(u)
    measured = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(fine, axis=0), axis=1))])
    even = np.interp(np.linspace(0.0, measured[-1], ARC_POINTS), measured, u)
    points = own(even)
    length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    return toppra.SplineInterpolator(length, points, bc_type="not-a-knot")


class _Deferred(types.ModuleType):
    """A module that imports itself on first use: toppra imports pyplot at load (0.7 s) for
    plots viapoint never asks for."""

    def __getattr__(self, name: str):
        return getattr(importlib.import_module(self.__name__), name)


def _import_toppra():
    if "toppra" in sys.modules:
        return sys.modules["toppra"]
    deferred = "matplotlib.pyplot" not in sys.modules
    if deferred:
        sys.modules["matplotlib.pyplot"] = _Deferred("matplotlib.pyplot")
    try:
        import toppra
        import toppra.algorithm
        import toppra.constraint
    finally:
        if deferred:
            del sys.modules["matplotlib.pyplot"]  # the next import of it is the real one
    return toppra


def _batched_torque(constraint, inverse_dynamics: InverseDynamics, torque: np.ndarray):
    """toppra's joint-torque constraint with its inverse dynamics asked once per grid, not once per
    grid point and coefficient (the same a(s) s̈ + b(s) ṡ² + c(s), friction taken at ṡ = 1)."""

    class BatchedTorque(constraint.JointTorqueConstraint):
        def compute_constraint_params(self, path, gridpoints):
            if path.dof != self.get_dof():
                raise ValueError(f"Wrong dimension: constraint dof ({self.get_dof()}) not equal to path dof "
                                 f"({path.dof})")
            p, ps, pss = path.eval(gridpoints), path.evald(gridpoints), path.evaldd(gridpoints)
            rest = np.zeros_like(p)
            c = inverse_dynamics(p, rest, rest)
            a = inverse_dynamics(p, rest, ps) - c
            b = inverse_dynamics(p, ps, pss) - c
            dof = path.dof
            F = np.vstack([np.eye(dof), -np.eye(dof)])
            g = np.concatenate([self.tau_lim[:, 1], -self.tau_lim[:, 0]])
            return constraint.linear_constraint.canlinear_colloc_to_interpolate(
                a, b, c, F, g, None, None, gridpoints, identical=True)

    return BatchedTorque(None, _symmetric(torque), np.zeros(len(torque)),
                         discretization_scheme=constraint.DiscretizationType.Interpolation)


def _symmetric(limit: np.ndarray) -> np.ndarray:
    limit = np.asarray(limit, dtype=float)
    return np.column_stack([-limit, limit])


def retime_plan(problem: Problem, x: np.ndarray, limits: ActuatorLimits | None = None) -> Retiming | None:
    """``retime`` of design ``x`` of ``problem`` under its velocity, acceleration and torque limits
    (``limits``: in place of the problem's)."""
    limits = limits or problem.actuator_limits
    times, positions = problem.layout.knots(np.asarray(x, dtype=float), problem.start)
    return retime(times, positions, velocity=limits["velocity"], acceleration=limits["acceleration"],
                  torque=limits["torque"], inverse_dynamics=problem.evaluator.torques)


def executable(problem: Problem, retiming: Retiming, limits: ActuatorLimits | None = None) -> Retiming:
    """The timing a controller runs: ``retiming`` itself, or, where ``limits`` (default the
    problem's) bound the jerk or the torque rate, its ``jerk_bounded`` average."""
    limits = limits or problem.actuator_limits
    if limits["jerk"] is None and limits["torque_rate"] is None:
        return retiming
    return jerk_bounded(retiming, limits.values, problem.evaluator.torques)
