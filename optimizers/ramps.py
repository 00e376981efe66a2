"""Ramp knots: plan the path on fewer via points, then give its timing the two knots it needs.

On an arm with velocity or acceleration limits, the fastest rest-to-rest motion along a path
accelerates at its limits from the start and brakes at them into the end, with the speed
held on a limit between (toppra's timing).  A clamped cubic spline follows that only with a
short knot interval at each end; a search on m via points rarely puts two of them there
(iiwa-reach avoid: T / T_toppra 1.22 on 1 via point, 1.29 on 2 and 1.33 on 4), and a
search on more via points is a larger search.  So where a problem has such limits, weighs
time and has ``m >= 3`` via points, ``cmaes-bfgs`` plans on ``m - 2`` of them (``Problem.
with_via_points``: the same scene, scaling and verdict), places knots at ``RAMP`` of the
duration from each end on that plan's own spline (the clamped cubic through its knots and
these two points is the same spline: the same plan, the same cost) and polishes the whole
design from there on the exact gradient, which then shortens the ends' intervals and the
duration together.  The polish is SLSQP with each piece's velocity, acceleration and jerk
limits as constraints (``constrained``): such a plan ends pressed on its limits, in the
penalty's stiff valley, where BFGS crept (iiwa-reach avoid, seeds 0/1/2 on the default
budget: cost 3.40 / 4.30 / 2.93 with BFGS, 2.22 / 3.29 / 2.23 with SLSQP).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping

import numpy as np

from viapoint.env import Problem
from viapoint.env.problem.spline import JointSpline
from viapoint.optimizers.result import OptimizeResult

__all__ = ["RAMP", "RAMP_POLISH", "ramped", "ramps_apply", "with_ramps"]

#: Where the ramp knots go first, as a share of the duration from each end (the polish moves them).
RAMP = 0.05
#: The share of the budget left for the polish after the plan on fewer via points.
RAMP_POLISH = 0.35


def ramps_apply(problem: Problem) -> bool:
    """Whether a plan on ``m - 2`` via points with ramp knots suits ``problem``: velocity or
    acceleration limits, a time weight, at least 3 via points and a free duration.  (Where the
    torque rate is limited, as on the Panda, the cost's penalty of its secants holds the
    shortened end intervals near it: ``limits.grid_torque_rates``.)"""
    limits = problem.actuator_limits
    return (problem.layout.via_points >= 3 and problem.weights["time"] > 0 and problem.held_duration is None
            and (limits["velocity"] is not None or limits["acceleration"] is not None))


def with_ramps(coarse: Problem, x: np.ndarray, problem: Problem) -> np.ndarray:
    """Design ``x`` of ``coarse`` (``m - 2`` via points) as a design of ``problem`` (m): the same
    knots and one more near each end, on x's spline (the same trajectory).  Each goes ``RAMP``
    T from its end, or as near it as the layout's least gap allows in the end's interval; an
    end interval too short for one puts it in the middle of the widest interval.  (The states
    are held inside the joint limits, which a plan pressed on one passes between its knots by
    the limit penalty's slack, a few µrad.)"""
    times, _, duration, final = coarse.layout.split(x)
    gap = problem.layout.min_gap
    fractions = np.concatenate([[0.0], times / duration, [1.0]])
    for target, end in ((RAMP, 0), (1.0 - RAMP, -2)):
        low, high = fractions[end], fractions[end + 1]
        if high - low >= 2 * gap:
            added = float(np.clip(target, low + gap, high - gap))
        else:
            widest = int(np.argmax(np.diff(fractions)))
            added = 0.5 * (fractions[widest] + fractions[widest + 1])
        fractions = np.sort(np.append(fractions, added))
    knots = fractions[1:-1] * duration
    states = JointSpline(*coarse.layout.knots(x, coarse.start)).sample(knots).q
    # a plan pressed on a joint limit pokes past it between its knots by the penalty's slack
    states = np.clip(states, problem.limits[:, 0], problem.limits[:, 1])
    return problem.layout.join(knots, states, duration, final)


def ramped(minimize: Callable[..., OptimizeResult], problem: Problem, name: str, *, x0: np.ndarray | None,
           budget: int, seed: int, options: Mapping, callback: Callable | None) -> OptimizeResult:
    """``minimize(problem, name, ...)`` as the module says: the run on ``m - 2`` via points
    (option ``ramps`` off) on ``1 - RAMP_POLISH`` of the budget, its plan with ramp knots,
    then the same method's polish and restoration alone (``search`` and ``warm_start`` off;
    ``constrained``, on by default, as given) on the rest; the history, counts and time are
    the two runs' together.  A run cancelled on fewer via points ends with its plan."""
    m = problem.layout.via_points
    coarse = problem.with_via_points(m - 2)
    start = None if x0 is None else _without_ends(problem, np.asarray(x0, dtype=float), coarse)
    first = minimize(coarse, name, x0=start, budget=max(1, int((1.0 - RAMP_POLISH) * budget)), seed=seed,
                     options={**options, "ramps": False}, callback=callback)
    x = with_ramps(coarse, first.x, problem)
    left = budget - first.evaluations
    if first.status == "cancelled" or left < 1:
        return _joined(problem, first, None, x)
    second = minimize(problem, name, x0=x, budget=left, seed=seed,
                      options={**options, "ramps": False, "search": False, "warm_start": False},
                      callback=callback)
    return _joined(problem, first, second, x)


def _without_ends(problem: Problem, x: np.ndarray, coarse: Problem) -> np.ndarray:
    """A design of ``problem`` as one of ``coarse``: its first and last via points dropped."""
    times, vias, duration, final = problem.layout.split(x)
    return coarse.layout.join(times[1:-1], vias[1:-1], duration, final)


def _joined(problem: Problem, first: OptimizeResult, second: OptimizeResult | None,
            embedded: np.ndarray) -> OptimizeResult:
    """One result of the run on fewer via points and the polish after it (None: not run)."""
    if second is None:
        return dataclasses.replace(first, x=embedded, z=problem.layout.encode(embedded),
                                   message=f"{first.message}; planned on {problem.layout.via_points - 2} "
                                           "via points, the polish with ramp knots not run")
    offset, seconds = first.evaluations, first.wall_time_s
    better = [(entry, at) for entry, at in zip(second.history, second.history_seconds, strict=True)
              if entry[1] < first.objective]
    history = first.history + [[evaluations + offset, value] for (evaluations, value), _ in better]
    history_seconds = first.history_seconds + [at + seconds for _, at in better]
    feasible_at = first.first_feasible or (None if second.first_feasible is None else
                                           (second.first_feasible[0] + offset, second.first_feasible[1] + seconds))
    return dataclasses.replace(
        second, evaluations=first.evaluations + second.evaluations, iterations=first.iterations + second.iterations,
        wall_time_s=seconds + second.wall_time_s, history=history, history_seconds=history_seconds,
        first_feasible=feasible_at, failures=first.failures + second.failures,
        message=f"{first.message}; planned on {problem.layout.via_points - 2} via points, then polished with "
                f"ramp knots: {second.message}")
