"""A peer's geometric path made a viapoint plan: toppra's timing, followed by the problem's spline.

A sampling planner returns waypoints. Their path is the clamped cubic through them,
parameterised by chord length (where it leaves the planner's straight segments and
touches an obstacle, the segments are halved, which pulls it back onto them); toppra
gives that path its fastest timing under the problem's velocity, acceleration and torque
limits (``retime.retime``). The plan is the
problem's own clamped cubic spline through that timing's states at ``via_points + 2``
equally spaced instants, slowed uniformly until the verdict finds every limit kept (the
jerk and torque-rate limits too, which toppra's timing ignores): a cubic spline cannot
follow toppra's steps in acceleration, so it overshoots them near each step, and the
slow-down is what that costs (``spline_stretch``).
The result is then judged, costed and exported as any optimiser's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from viapoint.env import Problem
from viapoint.env.motion.retime import retime
from viapoint.env.problem.verdict import ACTUATOR_VIOLATIONS

__all__ = ["PeerMotion", "TimedDesign", "path_clearance", "peer_design", "timed_design"]

#: Samples of a path's clearance check, per waypoint interval.
CHECK_SAMPLES = 400
#: Times the waypoint intervals may be halved to keep the spline path off the obstacles.
SUBDIVISIONS = 4
#: Most uniform slow-downs tried before the plan is returned as it is (the verdict then says why).
STRETCHES = 40
#: Each limit's order in time: a slow-down s divides velocities by s, accelerations by s², ...
_ORDER = {"velocity": 1, "acceleration": 2, "jerk": 3, "torque": 2, "torque_rate": 3}


@dataclass(frozen=True)
class PeerMotion:
    """A peer's plan and what making it one cost.

    Attributes:
        x: The design (the problem's layout).
        waypoints: The path's waypoints after any halving, (P, n).
        toppra_duration_s: toppra's duration of the path (T_toppra).
        spline_stretch: The uniform slow-down the spline needed to keep the limits (>= 1).
        path_clear: Whether the spline path keeps off the obstacles (the hot path's shapes).
    """

    x: np.ndarray
    waypoints: np.ndarray
    toppra_duration_s: float
    spline_stretch: float
    path_clear: bool

    def summary(self) -> str:
        return (f"{len(self.waypoints)} waypoints timed by toppra in {self.toppra_duration_s:.3f} s, "
                f"{100 * (self.spline_stretch - 1):.1f} % slower as the spline")


def _chord(waypoints: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1))])


def _path_states(waypoints: np.ndarray) -> np.ndarray:
    """``CHECK_SAMPLES`` configurations per interval of the chord-length clamped cubic through ``waypoints``."""
    from scipy.interpolate import CubicSpline

    chord = _chord(waypoints)
    return CubicSpline(chord, waypoints, bc_type="clamped")(
        np.linspace(0.0, chord[-1], CHECK_SAMPLES * (len(waypoints) - 1) + 1))


def path_clearance(problem: Problem, waypoints: np.ndarray) -> float:
    """The clearance of the chord-length clamped cubic through ``waypoints`` (nan without obstacles)."""
    if not problem.scene.obstacles:
        return float("nan")
    return float(problem.evaluator.distances(_path_states(waypoints), problem.obstacle_centres(),
                                             problem.obstacle_rotations()).min())


def _path_clear(problem: Problem, waypoints: np.ndarray) -> bool:
    """Whether that path keeps off every obstacle: ``path_clearance > 0`` without the exact distances
    the capsules' bounds make needless (most of a 7-DoF route's fitting time)."""
    if not problem.scene.obstacles:
        return True
    return bool(problem.evaluator.clear(_path_states(waypoints), problem.obstacle_centres(),
                                        problem.obstacle_rotations()).all())


def _halved(waypoints: np.ndarray) -> np.ndarray:
    middles = 0.5 * (waypoints[1:] + waypoints[:-1])
    out = np.empty((2 * len(waypoints) - 1, waypoints.shape[1]))
    out[0::2], out[1::2] = waypoints, middles
    return out


def _distinct(waypoints: np.ndarray) -> np.ndarray:
    """Waypoints without repeats (a zero-length interval has no chord parameter)."""
    keep = np.concatenate([[True], np.linalg.norm(np.diff(waypoints, axis=0), axis=1) > 1e-9])
    return waypoints[keep]


def peer_design(problem: Problem, waypoints: np.ndarray) -> PeerMotion:
    """The plan of a path through ``waypoints`` (P, n), from the problem's start to its final
    configuration: toppra's timing of the path, as the problem's spline (module docstring).

    Raises:
        ValueError: If toppra finds no timing of the path within the limits, or the problem
            has no limits to time it under.
    """
    waypoints = _distinct(np.asarray(waypoints, dtype=float))
    clear = _path_clear(problem, waypoints)
    for _ in range(SUBDIVISIONS):
        if clear:
            break
        waypoints = _halved(waypoints)
        clear = _path_clear(problem, waypoints)
    limits = problem.actuator_limits
    timing = retime(_chord(waypoints), waypoints, velocity=limits["velocity"], acceleration=limits["acceleration"],
                    torque=limits["torque"], inverse_dynamics=problem.evaluator.torques)
    if timing is None:
        raise ValueError("the problem has no velocity, acceleration or torque limits to time a path under")
    timed = timed_design(problem, timing.duration_s, lambda t: timing.state(t)[0], waypoints[-1])
    return PeerMotion(timed.x, waypoints, timing.duration_s, timed.spline_stretch, clear)


@dataclass(frozen=True)
class TimedDesign:
    """A timed motion as the problem's spline: the design and the slow-down it needed (>= 1)."""

    x: np.ndarray
    spline_stretch: float


def timed_design(problem: Problem, duration: float, state: Callable[[np.ndarray], np.ndarray],
                 final: np.ndarray) -> TimedDesign:
    """The problem's spline through a motion's states ``state(t)`` ((len(t), n)) at ``via_points + 2``
    equally spaced instants of its ``duration``, ending at ``final`` exactly (the motion's end,
    which its timing reaches to rounding), slowed uniformly until the verdict finds every limit
    kept."""
    instants = np.linspace(0.0, duration, problem.layout.via_points + 2)
    states = np.array(state(instants), dtype=float)
    x = problem.layout.join(instants[1:-1], states[1:-1], duration, np.asarray(final, dtype=float))
    stretch = _least_stretch(problem, x)
    return TimedDesign(problem.layout.retimed(x, duration * stretch), stretch)


def _least_stretch(problem: Problem, x: np.ndarray) -> float:
    """The uniform slow-down after which the verdict finds no limit broken (or the last tried)."""
    duration = problem.layout.split(x)[2]
    stretch = 1.0
    for _ in range(STRETCHES):
        batch = problem.evaluate_batch(problem.layout.retimed(x, duration * stretch)[None])
        broken = [name for name, mask in problem.violations(batch).items() if mask[0] and name in ACTUATOR_VIOLATIONS]
        if not broken:
            return stretch
        factor = 1.005
        for name in broken:
            excess = batch.metrics.get(f"{name}_violation")
            quantity = name.removesuffix("_limit")
            if excess is not None and quantity in _ORDER and np.isfinite(excess[0]):
                factor = max(factor, (1.0 + float(excess[0])) ** (1.0 / _ORDER[quantity]) * 1.001)
        stretch *= factor
    return stretch
