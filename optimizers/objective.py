"""The objective every optimiser sees: safe, counted, budgeted and cancellable.

It works on the normalised box ``[-1, 1]^D``.  A candidate whose evaluation raises
or is not finite scores ``INFEASIBLE_COST`` and is logged; it never stops the run.
The best candidate, the evaluation count and the history live here, in one place.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field

import numpy as np
from viapoint.env import INFEASIBLE_COST, Problem

__all__ = ["Objective", "Progress", "Stop", "safe_cost"]

log = logging.getLogger("viapoint.optimizers")

#: Cost per squared unit that an unconstrained method steps outside the box.
BOX_PENALTY = 1e3


@dataclass(frozen=True)
class Progress:
    """What a progress callback is told after each optimiser iteration."""

    iteration: int
    evaluations: int
    best_objective: float
    best_metrics: dict = field(default_factory=dict)


class Stop(Exception):
    """Raised inside an optimiser to end it: budget spent or cancelled."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def safe_cost(problem: Problem, z: np.ndarray, weights: dict | None = None) -> tuple[float, dict]:
    """Objective and cost-grid metrics of box point ``z``; infeasible on any failure."""
    try:
        evaluation = problem.evaluate_normalized(z, weights=weights)
        value = float(evaluation.objective)
        if np.isfinite(value):
            return value, evaluation.metrics
        log.warning("non-finite objective %r at z=%s; scored infeasible", value, np.array2string(z))
    except Exception as error:  # a broken candidate must never end the run
        log.warning("evaluation failed at z=%s (%s); scored infeasible", np.array2string(z), error)
    return INFEASIBLE_COST, {}


class Objective:
    """Counted objective over the normalised box.

    Args:
        problem: The problem to evaluate.
        budget: Most evaluations; the one past it raises ``Stop("budget")``.
        callback: Called with a ``Progress`` after each iteration; returning True
            cancels the run (``Stop("cancelled")``).
        executor: Optional pool whose workers evaluate batches (see ``pool``).
        box_penalty: Score points outside the box as their clipped point plus a
            quadratic penalty, for methods that do not know bounds.
        weights: Replace the problem's weights (a method's preparatory stage).
    """

    def __init__(
        self,
        problem: Problem,
        budget: int,
        callback: Callable[[Progress], bool | None] | None = None,
        executor: Executor | None = None,
        box_penalty: bool = False,
        weights: dict | None = None,
    ) -> None:
        self.problem = problem
        self.budget = int(budget)
        self.callback = callback
        self.executor = executor
        self.box_penalty = box_penalty
        self.evaluations = 0
        self.iterations = 0
        self.best_z: np.ndarray | None = None
        self.best_objective = np.inf
        self.best_metrics: dict = {}
        self.history: list[list[float]] = []
        self.failures = 0
        self.weights = weights
        self.started = time.perf_counter()

    def _record(self, z: np.ndarray, value: float, metrics: dict) -> None:
        self.evaluations += 1
        if value >= INFEASIBLE_COST:
            self.failures += 1
        if value < self.best_objective:
            self.best_objective, self.best_z, self.best_metrics = value, np.array(z), metrics
            self.history.append([self.evaluations, value])

    def _outside(self, z: np.ndarray) -> tuple[np.ndarray, float]:
        clipped = np.clip(z, -1.0, 1.0)
        excess = float(np.sum((z - clipped) ** 2)) if self.box_penalty else 0.0
        return clipped, BOX_PENALTY * excess

    def __call__(self, z: Sequence[float]) -> float:
        return self.batch([z])[0]

    def batch(self, candidates: Sequence[Sequence[float]]) -> list[float]:
        """Scores of several candidates (in parallel when an executor is set)."""
        remaining = self.budget - self.evaluations
        if remaining <= 0:
            raise Stop("budget")
        points = [np.asarray(c, dtype=float) for c in candidates]
        spent = len(points) > remaining
        points = points[:remaining]
        inside = [self._outside(z) for z in points]
        if self.executor is None or len(points) == 1:
            results = [safe_cost(self.problem, z, self.weights) for z, _ in inside]
        else:
            from viapoint.optimizers.pool import evaluate_in_worker

            clipped = [z for z, _ in inside]
            # One chunk per worker: a round trip costs about as much as an evaluation.
            workers = getattr(self.executor, "_max_workers", 1)
            chunk = -(-len(clipped) // workers)
            results = list(self.executor.map(evaluate_in_worker, clipped, [self.weights] * len(clipped),
                                             chunksize=chunk))
        scores = []
        for z, (value, metrics), (_, extra) in zip(points, results, inside, strict=True):
            self._record(np.clip(z, -1, 1), value, metrics)
            scores.append(value + extra)
        if spent:
            raise Stop("budget")
        return scores

    def iteration_done(self, stage_evaluations: int = 0) -> None:
        """Tell the callback; raises ``Stop("cancelled")`` if it asks to stop.

        ``stage_evaluations`` are those a running stage has spent so far (see ``stage``).
        """
        self.iterations += 1
        if self.callback is None:
            return
        evaluations = self.evaluations + stage_evaluations
        progress = Progress(self.iterations, evaluations, self.best_objective, self.best_metrics)
        if self.callback(progress):
            raise Stop("cancelled")

    def stage(self, budget: int, weights: dict) -> Objective:
        """A sub-objective on modified weights whose evaluations count against this one.

        Its iterations report this objective's progress (and can cancel it).
        """
        budget = min(budget, self.budget - self.evaluations)
        return Objective(
            self.problem, budget, lambda p: self.iteration_done(p.evaluations), self.executor, self.box_penalty,
            weights,
        )

    def absorb(self, stage: Objective) -> None:
        """Count a finished stage's evaluations as this objective's own."""
        self.evaluations += stage.evaluations
        self.failures += stage.failures

    @property
    def wall_time(self) -> float:
        return time.perf_counter() - self.started
