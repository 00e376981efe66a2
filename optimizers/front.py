"""Epsilon-constraint fronts: the least power criterion at each duration of a grid.

The duration is held at each value in turn (``Problem.hold_duration``) and the usual
cost minimised: the same obstacle, position and limit terms, and the power
criterion f3, which is then the only thing left to trade.  A weighted sum of time
and power can only reach the convex hull of the time-power front and clusters its
points where the hull bends; holding T on a grid reaches every duration.

The grid is walked outwards from the duration nearest the reference one (where the
initial trajectory lives), then across in both directions; each point is started
from its neighbour's best design (retimed), the initial trajectory retimed, a few
perturbations, and with m >= 2 via points the m - 1 front's design at that duration
(a knot added on a clamped cubic spline leaves it unchanged, so that design is one of
this problem too), or, with ``seeded_from`` k < m - 1, the k front's spline sampled at m knots
placed as Chebyshev points (dense near the rest-to-rest ends, where the optimal-control
optimum spends its torque: docs/problem.md).  A point keeps the best of its starts, feasible first, then by the
dense grid's cost: a point where one pass got stuck is repaired from the other side,
and none is worse than a cold start.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from pydantic import Field

from viapoint.env import Problem, Scenario
from viapoint.env.problem.provenance import provenance
from viapoint.optimizers.objective import Progress
from viapoint.optimizers.registry import minimize, optimizer_spec
from viapoint.optimizers.request import SolveRequest
from viapoint.optimizers.solve import software_versions

__all__ = ["FrontRequest", "duration_grid", "embedded", "non_dominated", "resampled", "solve_front"]

#: Standard deviation (normalised box units) of the perturbed restarts.
RESTART_SPREAD = 0.15


class FrontRequest(SolveRequest):
    """One epsilon-constraint front: the request's problem with T held at each duration."""

    durations: list[float] = Field(min_length=2, max_length=64, description="the durations T (s), each > 0")
    restarts: int = Field(1, ge=0, le=16, strict=True,
                          description="extra starts per point, perturbations of the warm start")
    seeded_from: int | None = Field(None, ge=1, le=19, strict=True,
                                    description="the via-point count whose front seeds each point (default m - 1)")

    def model_post_init(self, _context) -> None:
        bad = [t for t in self.durations if not (np.isfinite(t) and t > 0)]
        if bad:
            raise ValueError(f"durations: each must be a positive number of seconds, got {bad[0]}")
        if self.seeded_from is not None and self.via_points is not None and not self.via_points > self.seeded_from:
            raise ValueError(f"seeded_from: {self.seeded_from} must be below the front's via points "
                             f"({self.via_points})")


def duration_grid(scenario: Scenario, points: int, longest: float = 2.0) -> list[float]:
    """``points`` durations, evenly spaced in log T, from the scenario's shortest duration to
    ``longest`` times its reference duration (at most its longest)."""
    lo, hi = scenario.duration_range()
    top = min(longest * scenario.reference_duration, hi)
    if not top > lo:
        raise ValueError(f"longest: {longest} x T_ref = {top:g} s is not above the shortest duration {lo:g} s")
    return [float(t) for t in np.geomspace(lo, top, points)]


def non_dominated(points: np.ndarray, tolerance: float = 1e-6) -> np.ndarray:
    """Indices of the points (rows of two minimised coordinates) no other point dominates,
    ordered by the first coordinate.  First coordinates within ``tolerance`` (relative) of
    each other count as equal: a plan 1e-9 s quicker than another does not make up for
    any amount of extra power."""
    kept = []
    for i, (first, second) in enumerate(points):
        rivals = (points[:, 0] <= first * (1 + tolerance)) & (points[:, 1] <= second)
        better = rivals & ((points[:, 1] < second) | (points[:, 0] < first * (1 - tolerance)))
        duplicate = rivals & (np.abs(points[:, 0] - first) <= tolerance * first) & (points[:, 1] == second)
        if not better.any() and not duplicate[:i].any():
            kept.append(i)
    return np.array(sorted(kept, key=lambda i: points[i, 0]), dtype=int)


def _rank(problem: Problem, x: np.ndarray) -> tuple[bool, float]:
    """(feasible, the dense grid's cost): an optimiser can find designs whose power peaks
    fall between the cost grid's samples (at short durations f3 on 50 samples was 40 %
    below the dense grid's), so starts are compared on the dense grid."""
    report = problem.report(x)
    return problem.judge(report, problem.evaluate(x)).feasible, report.objective


def _passes(durations: list[float], reference: float) -> list[list[int]]:
    """The orders the grid is walked in: outwards from the duration nearest the initial
    trajectory's (its design is a good start there), then across in both directions."""
    count = len(durations)
    middle = int(np.argmin([abs(np.log(t / reference)) for t in durations]))
    return [list(range(middle, -1, -1)), list(range(middle, count)), list(range(count)),
            list(range(count - 1, -1, -1))]


def _starts(problem: Problem, warm: np.ndarray | None, restarts: int, rng: np.random.Generator) -> list[np.ndarray]:
    duration = problem.held_duration
    seeds = [problem.layout.retimed(problem.initial_x, duration)] if warm is None else [
        problem.layout.retimed(warm, duration)]
    centre = problem.layout.encode(seeds[0])
    for _ in range(restarts):
        z = np.clip(centre + rng.normal(0.0, RESTART_SPREAD, centre.size), -1.0, 1.0)
        seeds.append(problem.design(problem.layout.decode(z)))
    return seeds


def solve_front(request: FrontRequest, callback: Callable[[Progress], bool | None] | None = None) -> dict:
    """Run one front and return its result document (``kind: "front"``, docs/results.md)."""
    started = time.perf_counter()
    problem = request.problem()
    durations = sorted(request.durations)
    walk = _Walk(request, callback)
    try:
        best = walk.designs(problem, durations, request.seeded_from)
        points = [_point(problem, durations[k], x) for k, x in enumerate(best) if x is not None]
    finally:
        problem.close()
    feasible = [i for i, p in enumerate(points) if p["feasible"]]
    front = non_dominated(np.array([[points[i]["duration_s"], points[i]["metrics"]["power_sq_integral"]]
                                    for i in feasible]).reshape(-1, 2))
    return {
        "kind": "front",
        "scenario": problem.scenario.name,
        "variant": request.label or request.variant,
        "optimizer": {"name": request.optimizer.name, "options": dict(request.optimizer.options)},
        "seed": request.seed,
        "status": "cancelled" if walk.cancelled else "succeeded",
        "weights": problem.weights,
        "via_points": problem.layout.via_points,
        "final": problem.final,
        "points": points,
        "front": [feasible[i] for i in front],
        "evaluations": walk.evaluations,
        "wall_time_s": time.perf_counter() - started,
        "provenance": provenance(problem),
        "versions": software_versions(),
        "request": request.model_dump(),
    }


class _Walk:
    """The passes over the duration grid, with one optimiser's runs counted and cancellable."""

    def __init__(self, request: FrontRequest, callback) -> None:
        self.request, self.callback = request, callback
        self.evaluations, self.cancelled = 0, False
        self.rng = np.random.default_rng(request.seed)

    def designs(self, problem: Problem, durations: list[float],
                seeded_from: int | None = None) -> list[np.ndarray | None]:
        """The best design found per duration (None where cancelled before it), each point also
        started from the ``seeded_from`` (default m - 1) via-point front's design there."""
        seeds: list[np.ndarray | None] = [None] * len(durations)
        m = problem.layout.via_points
        if seeded_from is not None and not 1 <= seeded_from < m:
            raise ValueError(f"seeded_from: {seeded_from} must be from 1 to the front's via points less one ({m - 1})")
        if m >= 2:
            # a knot added on a clamped cubic spline leaves it unchanged, so the front with
            # one via point fewer is a front of this problem too: each point starts from it
            lower = _with_via_points(problem, seeded_from or m - 1)
            seed = embedded if lower.layout.via_points == m - 1 else resampled
            try:
                seeds = [None if x is None else seed(lower, x, problem, t)
                         for t, x in zip(durations, self.designs(lower, durations), strict=True)]
            finally:
                lower.close()
        best: list[tuple[tuple[bool, float], np.ndarray] | None] = [None] * len(durations)
        for order in _passes(durations, problem.scenario.reference_duration):
            warm = None if best[order[0]] is None else best[order[0]][1]
            for k in order:
                if self.cancelled or (best[k] is not None and warm is best[k][1]):
                    continue  # a pass's first point: nothing new to start from
                problem.hold_duration(durations[k])
                first = best[k] is None
                starts = _starts(problem, warm, self.request.restarts if first else 0, self.rng)
                if first and warm is not None:  # so that no point is worse than a cold start
                    starts.append(problem.layout.retimed(problem.initial_x, durations[k]))
                if first and seeds[k] is not None:
                    starts.append(seeds[k])
                for x0 in starts:
                    best[k] = self._better(best[k], problem, self._run(problem, x0))
                warm = best[k][1]
        return [None if entry is None else entry[1] for entry in best]

    def _run(self, problem: Problem, x0: np.ndarray):
        request = self.request
        budget = request.budget or optimizer_spec(request.optimizer.name).default_budget
        outcome = minimize(problem, request.optimizer.name, x0=x0, budget=budget, seed=request.seed,
                           options=request.optimizer.options, callback=self.callback)
        self.evaluations += outcome.evaluations
        self.cancelled |= outcome.status == "cancelled"
        return outcome.x

    @staticmethod
    def _better(entry, problem: Problem, x: np.ndarray):
        rank = _rank(problem, x)
        if entry is None or (not rank[0], rank[1]) < (not entry[0][0], entry[0][1]):
            return rank, x
        return entry


def _with_via_points(problem: Problem, via_points: int) -> Problem:
    scenario, variant, weights, _, samples, final = problem._arguments
    return Problem(scenario, variant=variant, weights=problem.weights | weights, via_points=via_points,
                   samples=samples, final=final)


def embedded(lower: Problem, x: np.ndarray, upper: Problem, duration: float) -> np.ndarray:
    """``upper``'s design (one via point more) of the same spline as ``lower``'s design ``x``:
    the new knot halves the longest interval."""
    lower.hold_duration(duration)
    times, _, _, final = lower.layout.split(x)
    knots = np.concatenate([[0.0], times, [duration]])
    gap = int(np.argmax(np.diff(knots)))
    new_times = np.sort(np.append(times, (knots[gap] + knots[gap + 1]) / 2))
    vias = lower.spline(x).sample(new_times).q.reshape(new_times.size, -1)
    # a spline that overshoots a joint limit between knots gets its new knot clipped back
    # inside (the lower design already pays the limit penalty there)
    vias = np.clip(vias, upper.limits[:, 0], upper.limits[:, 1])
    return upper.layout.join(new_times, vias, duration, final)


def resampled(lower: Problem, x: np.ndarray, upper: Problem, duration: float) -> np.ndarray:
    """``upper``'s design through ``lower``'s spline ``x`` sampled at Chebyshev points: m knots
    ``T (1 - cos(pi j / (m + 1))) / 2``, closest together at the ends."""
    lower.hold_duration(duration)
    m = upper.layout.via_points
    times = _chebyshev_knots(m, upper.layout.min_gap) * duration
    vias = np.clip(lower.spline(x).sample(times).q.reshape(m, -1), upper.limits[:, 0], upper.limits[:, 1])
    return upper.layout.join(times, vias, duration, lower.layout.split(x)[3])


def _chebyshev_knots(m: int, min_gap: float) -> np.ndarray:
    """m interior Chebyshev points of [0, 1], blended towards even spacing just enough that
    every gap keeps the layout's minimum (many via points would crowd the ends closer)."""
    chebyshev = (1.0 - np.cos(np.pi * np.arange(1, m + 1) / (m + 1))) / 2.0
    even = np.arange(1, m + 1) / (m + 1)
    gaps_c, gaps_e = np.diff(chebyshev, prepend=0, append=1), np.diff(even, prepend=0, append=1)
    needed = 1.05 * min_gap
    short = gaps_c < needed
    share = float(np.max((needed - gaps_c[short]) / (gaps_e[short] - gaps_c[short]), initial=0.0))
    return (1.0 - share) * chebyshev + share * even


def _point(problem: Problem, duration: float, x: np.ndarray) -> dict:
    problem.hold_duration(duration)
    report, evaluation = problem.report(x), problem.evaluate(x)
    verdict = problem.judge(report, evaluation)
    metrics = {k: v for k, v in report.metrics.items() if k not in ("criteria", "scaled", "objective")}
    return {
        "duration_s": duration,
        "feasible": verdict.feasible,
        "violations": verdict.violations,
        "objective": evaluation.objective,
        "metrics": metrics | {"dense_objective": report.objective},
        "design_vector": np.asarray(x).tolist(),
    }
