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
from viapoint.env.problem.evaluation import BatchEvaluation
from viapoint.optimizers.pool import evaluate_in_worker
from viapoint.optimizers.scoring import safe_costs

__all__ = ["BOX_EXTENSION", "BUDGET_SPENT", "GRADIENT_EVALUATIONS", "MAIN_STAGE", "Objective", "Progress", "Stop"]

log = logging.getLogger("viapoint.optimizers")

#: Cost per squared unit that an unconstrained method steps outside the box.
BOX_PENALTY = 1e3
#: Central-difference step in box units (the cost is exact double precision:
#: no solver noise, so truncation, not rounding, limits it).
GRADIENT_STEP = 1e-6
#: Evaluations an exact (reverse-mode) gradient is counted as, beyond its point's own.
GRADIENT_EVALUATIONS = 2


#: The stage a run is in when it is not in a preparatory one.
MAIN_STAGE = "main"


@dataclass(frozen=True)
class Progress:
    """What a progress callback is told after each optimiser iteration.

    Attributes:
        iteration: Iterations so far (generations for CMA-ES).
        evaluations: Evaluations so far, the stage's included.
        best_objective: The run's best cost so far (on the problem's own weights).
        best_metrics: Cost-grid metrics of that plan.
        stage: What the method is doing: ``"main"``, or a preparatory stage on other
            weights (``"warm start (obstacle-free)"``, ``"restoration"``).
        stage_share: The share of the whole budget the stage may use.
        stage_best: The stage's best score on its own weights (None in the main stage:
            it is ``best_objective``).
    """

    iteration: int
    evaluations: int
    best_objective: float
    best_metrics: dict = field(default_factory=dict)
    stage: str = MAIN_STAGE
    stage_share: float = 1.0
    stage_best: float | None = None


#: A method's message where it ended because the budget ran out.
BUDGET_SPENT = "the budget spent"


class Stop(Exception):
    """Raised inside an optimiser to end it: budget spent or cancelled."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


#: How far beyond the box the design map is extended (linearly) for methods that step
#: outside it: far enough for any finite-difference step, close enough that every
#: extended point is still a trajectory (knot gaps stay above half the minimum).
BOX_EXTENSION = 0.01


def _metrics(source, index: int) -> dict:
    """Cost-grid metrics of a candidate: from its batch, as a worker sent them, or none if it failed."""
    if source is None or isinstance(source, dict):
        return source or {}
    return source.item(index).metrics


class Objective:
    """Counted objective over the normalised box.

    Args:
        problem: The problem to evaluate.
        budget: Most evaluations; the one past it raises ``Stop("budget")``.
        callback: Called with a ``Progress`` after each iteration; returning True
            cancels the run (``Stop("cancelled")``).
        executor: Optional pool whose workers evaluate chunks of a batch (see ``pool``).
        box_penalty: Add a quadratic penalty for points outside the box, for
            methods that do not know bounds (the design map is extended linearly
            by ``BOX_EXTENSION`` beyond it, then held).
        weights: Replace the problem's weights (a method's preparatory stage, whose
            best points are not the run's: it does not track ``first_feasible``).

    ``history`` holds ``[evaluations, objective]`` at every improvement (and where a method
    settles on a feasible point over a cheaper infeasible one, ``settle_on``), with its
    seconds since the start in ``history_seconds``; ``first_feasible`` is
    ``(evaluations, seconds)`` where the best point so far first passed the
    dense-grid verdict (``Problem.violations``, checked on each new best until then).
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
        self.gradients = 0
        self.iterations = 0
        self.best_z: np.ndarray | None = None
        self.best_objective = np.inf
        self._best_source: tuple = (None, 0)  # (batch or metrics, row) of the best point
        self._verdict: tuple[np.ndarray, list[str]] | None = None  # (the best point, its violations)
        self.history: list[list[float]] = []
        self.history_seconds: list[float] = []
        self.first_feasible: tuple[int, float] | None = None
        self.track_feasible = weights is None
        self.failures = 0
        self.weights = weights
        self.started = time.perf_counter()
        self.main_from = 0  # evaluations spent before the main stage (in preparatory ones)

    def _evaluate(self, Z: np.ndarray) -> tuple[np.ndarray, list]:
        """Scores of Z (inside the extended box), recording every in-box point, with each
        candidate's ``(batch, row)`` (see ``safe_costs``; a worker's batch is its metrics)."""
        limit = 1.0 + BOX_EXTENSION
        held = np.clip(Z, -limit, limit)
        if self.executor is None or len(Z) == 1:
            values, batches = safe_costs(self.problem, held, self.weights)
        else:
            workers = getattr(self.executor, "_max_workers", 1)
            chunks = np.array_split(held, min(workers, len(held)))
            parts = list(self.executor.map(evaluate_in_worker, chunks, [self.weights] * len(chunks)))
            values = np.concatenate([p[0] for p in parts])
            batches = [(metrics, 0) for p in parts for metrics in p[1]]
        inside = np.all(np.abs(Z) <= 1.0, axis=1)
        improved_at, best_row = 0, 0
        for row in range(len(Z)):
            self.evaluations += 1
            value = float(values[row])
            if value >= INFEASIBLE_COST:
                self.failures += 1
            if inside[row] and value < self.best_objective:
                self.best_objective, self.best_z, self._best_source = value, np.array(Z[row]), batches[row]
                self.history.append([self.evaluations, value])
                self.history_seconds.append(self.wall_time)
                improved_at, best_row = self.evaluations, row
        if improved_at and self.track_feasible and self.first_feasible is None \
                and self._feasible(self.best_z, *batches[best_row]):
            self.first_feasible = (improved_at, self.wall_time)
        if self.box_penalty:
            values = values + BOX_PENALTY * np.sum((Z - np.clip(Z, -1.0, 1.0)) ** 2, axis=1)
        return values, batches

    def _violations(self, z: np.ndarray, source, row: int) -> list[str]:
        """The env's dense-grid verdict (``Problem.violations``) on box point z, from its row of
        the batch just evaluated, or evaluated again (not counted) where a worker sent only metrics."""
        try:
            if isinstance(source, BatchEvaluation):
                batch = source.take([row])
            else:
                batch = self.problem.evaluate_batch_normalized(z[None], clip=False)
            if not batch.valid[0]:
                return ["invalid"]
            return [name for name, mask in self.problem.violations(batch).items() if mask[0]]
        except Exception:  # a candidate that cannot be judged is not feasible
            return ["unjudged"]

    def _feasible(self, z: np.ndarray, source, row: int) -> bool:
        return not self._violations(z, source, row)

    def best_violations(self) -> list[str]:
        """What the dense-grid verdict finds wrong with the best point so far (not counted).  It is
        judged once per best point (a new best is a new array): the restoration asks it at every
        step, and on a 7-DoF scene each verdict is about 20 ms."""
        if self.best_z is None:
            return ["none evaluated"]
        if self._verdict is None or self._verdict[0] is not self.best_z:
            self._verdict = (self.best_z, self._violations(self.best_z, *self._best_source))
        return list(self._verdict[1])

    def _score_once(self, z: np.ndarray) -> tuple[float, tuple]:
        """One counted evaluation of z outside the search (not taken as a best by itself)."""
        if self.evaluations >= self.budget:
            raise Stop("budget")
        values, batches = safe_costs(self.problem, z[None], self.weights)
        self.evaluations += 1
        return float(values[0]), batches[0]

    def _answer(self, z: np.ndarray, value: float, source: tuple) -> None:
        """Make z the run's answer; the history records it."""
        self.best_objective, self.best_z, self._best_source = value, z.copy(), source
        self.history.append([self.evaluations, self.best_objective])
        self.history_seconds.append(self.wall_time)

    def settle_on(self, z: Sequence[float]) -> bool:
        """Make box point z the run's answer where it passes the verdict and the best point so far
        does not (a plan a little costlier, but feasible, over a cheaper one that is not): one
        evaluation; the history records it.  Returns whether it did."""
        z = np.asarray(z, dtype=float)
        value, source = self._score_once(z)
        if not self.best_violations() or value >= INFEASIBLE_COST or self._violations(z, *source):
            return False
        self._answer(z, value, source)
        if self.track_feasible and self.first_feasible is None:
            self.first_feasible = (self.evaluations, self.wall_time)
        return True

    def adopt(self, z: Sequence[float], message: str) -> str:
        """Make box point z the run's answer whatever it costs (a planner's answer is its plan, not
        the cheapest point it scored): one evaluation; returns ``message``."""
        z = np.asarray(z, dtype=float)
        value, source = self._score_once(z)
        self._answer(z, value, source)
        if self.track_feasible:  # the answer's, not the start's
            self.first_feasible = (self.evaluations, self.wall_time) if self._feasible(z, *source) else None
        return message

    def scored_rows(self, Z: np.ndarray) -> tuple[np.ndarray, list]:
        """The scores of box points Z (B, D) in one batch, as many of the first as the budget has
        room for, with each one's ``(batch, row)``, counted (a cheaper point becomes the best):
        for methods that read more of an evaluation, or batch several searches' requests."""
        room = max(self.budget - self.evaluations, 0)
        return self._evaluate(Z[:room]) if room else (np.zeros(0), [])

    def scored(self, z: Sequence[float]) -> tuple[float, tuple]:
        """The score of box point z and its ``(batch, row)``, counted as one evaluation (a cheaper
        point becomes the best, as any evaluation's), for methods that read more of it."""
        if self.evaluations >= self.budget:
            raise Stop("budget")
        values, batches = self._evaluate(np.asarray(z, dtype=float)[None])
        return float(values[0]), batches[0]

    def problem_cost(self, z: Sequence[float]) -> float:
        """The score of a point already evaluated, without counting it again (the start's)."""
        values, _ = safe_costs(self.problem, np.asarray(z, dtype=float)[None], self.weights)
        return float(values[0])

    def __call__(self, z: Sequence[float]) -> float:
        return self.batch([z])[0]

    def batch(self, candidates: Sequence[Sequence[float]]) -> list[float]:
        """Scores of several candidates, in one batched evaluation (or spread over the pool)."""
        remaining = self.budget - self.evaluations
        if remaining <= 0:
            raise Stop("budget")
        Z = np.atleast_2d(np.asarray(candidates, dtype=float))
        spent = len(Z) > remaining
        scores = self._evaluate(Z[:remaining])[0].tolist()
        if spent:
            raise Stop("budget")
        return scores

    def value_and_gradient(self, z: Sequence[float]) -> tuple[float, np.ndarray]:
        """Score and its exact gradient at ``z`` (``Problem.gradient_at_normalized``, reverse mode).

        It counts as ``1 + GRADIENT_EVALUATIONS`` evaluations: the point, and the
        adjoint sweep at about the time of two more (``make bench`` measures it).  Where
        the point's evaluation failed there is no adjoint: central differences stand in.
        """
        z = np.asarray(z, dtype=float)
        if self.budget - self.evaluations < 1 + GRADIENT_EVALUATIONS:
            raise Stop("budget")
        values, batches = self._evaluate(z[None])
        return float(values[0]), self.adjoint(z, float(values[0]), batches[0])

    def adjoint(self, z: np.ndarray, value: float, scored: tuple) -> np.ndarray:
        """The exact gradient at z from its evaluation ``scored`` (``(batch, row)``, score ``value``),
        counted as ``GRADIENT_EVALUATIONS`` (where the evaluation failed: central differences)."""
        limit = 1.0 + BOX_EXTENSION
        held = np.clip(z, -limit, limit)
        source, row = scored
        gradient = None
        if isinstance(source, BatchEvaluation) and value < INFEASIBLE_COST:
            try:
                gradient = self.problem.gradient_at_normalized(source.take([row]), held, weights=self.weights)
            except Exception as error:  # a broken gradient must never end the run
                log.warning("gradient failed at z=%s (%s)", np.array2string(z), error)
        if gradient is None:  # a point that failed has no adjoint; its neighbours may still tell the way out
            gradient = self._neighbour_gradient(z, GRADIENT_STEP)
        else:
            self.evaluations += GRADIENT_EVALUATIONS
            self.gradients += 1
        gradient[held != z] = 0.0  # the map is held beyond the extension
        if self.box_penalty:
            gradient += 2.0 * BOX_PENALTY * (z - np.clip(z, -1.0, 1.0))
        return gradient

    def _neighbour_gradient(self, z: np.ndarray, step: float) -> np.ndarray:
        """Central differences from the 2 D neighbours of z alone (z itself is evaluated)."""
        size = z.size
        if self.budget - self.evaluations < 2 * size:
            raise Stop("budget")
        shifts = step * np.eye(size)
        values = self._evaluate(np.vstack([z + shifts, z - shifts]))[0]
        self.gradients += 1
        return (values[:size] - values[size:]) / (2.0 * step)

    def central_value_and_gradient(self, z: Sequence[float], step: float = GRADIENT_STEP) -> tuple[float, np.ndarray]:
        """Score and its central-difference gradient at ``z``: 2 D + 1 evaluations in one batch."""
        value, gradient, _ = self.derivatives(z, step)
        return value, gradient

    def derivatives(self, z: Sequence[float], step: float = GRADIENT_STEP) -> tuple[float, np.ndarray, np.ndarray]:
        """Score, gradient and the diagonal of the Hessian at ``z`` (central differences, one batch)."""
        z = np.asarray(z, dtype=float)
        size = z.size
        if self.budget - self.evaluations < 2 * size + 1:
            raise Stop("budget")
        shifts = step * np.eye(size)
        values = self._evaluate(np.vstack([z, z + shifts, z - shifts]))[0]
        self.gradients += 1
        ahead, behind = values[1 : size + 1], values[size + 1 :]
        return float(values[0]), (ahead - behind) / (2.0 * step), (ahead - 2.0 * values[0] + behind) / step**2

    def iteration_done(self, stage: Progress | None = None, name: str = MAIN_STAGE, budget: int = 0) -> None:
        """Tell the callback; raises ``Stop("cancelled")`` if it asks to stop.

        ``stage`` is the progress of a running stage ``name`` allotted ``budget`` evaluations
        (see ``stage``), reported as this run's.
        """
        self.iterations += 1
        if self.callback is None:
            return
        if stage is None:
            evaluations, stage_best = self.evaluations, None
            share = (self.budget - self.main_from) / self.budget
        else:
            evaluations, stage_best, share = self.evaluations + stage.evaluations, stage.best_objective, \
                budget / self.budget
        progress = Progress(self.iterations, evaluations, self.best_objective, self.best_metrics, name, share,
                            stage_best)
        if self.callback(progress):
            raise Stop("cancelled")

    def stage(self, budget: int, weights: dict, name: str) -> Objective:
        """A sub-objective ``name`` on modified weights whose evaluations count against this one.

        Its iterations report this objective's progress, naming the stage (and can cancel it).
        """
        budget = min(budget, self.budget - self.evaluations)
        return Objective(
            self.problem, budget, lambda p: self.iteration_done(p, name, budget), self.executor, self.box_penalty,
            weights,
        )

    def absorb(self, stage: Objective) -> None:
        """Count a finished stage's evaluations as this objective's own."""
        self.evaluations += stage.evaluations
        self.gradients += stage.gradients
        self.failures += stage.failures

    @property
    def best_metrics(self) -> dict:
        """Cost-grid metrics of the best point so far (formed when asked: most improvements
        of a quasi-Newton run are never reported)."""
        return _metrics(*self._best_source)

    @property
    def wall_time(self) -> float:
        return time.perf_counter() - self.started
