"""SLSQP polishes side by side: their requests scored in one batch, the losers dropped early.

Each polish is a ``SteppedSLSQP`` (scipy's routine, one request at a time).  At every step, the
points the polishes want valued are scored in one batched evaluation, their constraints read off
that evaluation's splines; then the gradients they want, the adjoint of each point's evaluation,
and the constraint Jacobians in one batch.  A batch of one row pays the evaluation's fixed costs
alone, so the side-by-side polishes are cheaper per evaluation than one after another, and each
walks the same path as it would alone (the routine sees the same answers).  The order of every
evaluation is fixed, so a run is the same on every run.

Polishes from several basins mostly end in the order they stand in early: ``race`` (evaluations
per polish) drops all but the cheapest once each polish has had that many, so that the budget
goes to the one that leads.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from viapoint.env.problem.evaluation import BatchEvaluation
from viapoint.optimizers.objective import BOX_EXTENSION, BUDGET_SPENT, GRADIENT_EVALUATIONS, Objective, Stop
from viapoint.optimizers.stepped import SteppedSLSQP

__all__ = ["LEFT_BEHIND", "Constraints", "Polish", "polish_side_by_side"]

#: The message of a polish dropped by the race.
LEFT_BEHIND = "left behind by a cheaper polish"


@dataclass(frozen=True)
class Constraints:
    """The inequality constraints a polish holds: ``margins(Z)`` (B, C) at box points Z (B, D),
    ``from_batch(batch)`` (B, C) read off an evaluation's rows (its designs and splines), and the
    forward-difference ``step`` of their Jacobian."""

    count: int
    margins: Callable[[np.ndarray], np.ndarray]
    from_batch: Callable[[BatchEvaluation], np.ndarray]
    step: float


@dataclass
class Polish:
    """One polish: its routine, its last scored point ``(z, score, (batch, row))``, the cheapest
    score it was told, how many values it asked and how it ended."""

    routine: SteppedSLSQP
    scored: tuple | None = None
    best: float = np.inf
    values: int = 0
    message: str | None = None

    @property
    def running(self) -> bool:
        return self.message is None


def _tell_values(objective: Objective, polishes: list[Polish], constraints: Constraints | None) -> None:
    """Score the points the polishes want valued, in one batch (those the budget has room for)."""
    if not polishes:
        return
    Z = np.vstack([polish.routine.point for polish in polishes])
    scores, sources = objective.scored_rows(Z)
    for polish in polishes[len(scores):]:
        polish.message = BUDGET_SPENT
    if not len(scores):
        return
    polishes, Z = polishes[:len(scores)], Z[:len(scores)]
    margins = _margins_at(Z, sources, constraints)
    for polish, z, score, source, margin in zip(polishes, Z, scores, sources, margins, strict=True):
        polish.scored, polish.best, polish.values = (z, float(score), source), min(polish.best, float(score)), \
            polish.values + 1
        polish.routine.tell_value(float(score), margin)


def _margins_at(Z: np.ndarray, sources: list, constraints: Constraints | None) -> list[np.ndarray]:
    """The constraints at Z (B, D), read off the batch that scored them where every row is a
    trajectory inside the box's extension, else formed afresh."""
    if constraints is None:
        return [np.zeros(0)] * len(Z)
    batch = sources[0][0]  # a worker sends metrics; a batch that failed was retried row by row
    if isinstance(batch, BatchEvaluation) and all(source[0] is batch for source in sources) \
            and batch.valid.all() and np.all(np.abs(Z) <= 1.0 + BOX_EXTENSION):
        return list(constraints.from_batch(batch))
    return list(constraints.margins(Z))


def _tell_gradients(objective: Objective, polishes: list[Polish], constraints: Constraints | None) -> None:
    """The adjoint gradient at each polish's point (scored first where it was not), then the
    constraint Jacobians of all of them in one batch."""
    told = []
    for polish in polishes:
        z = polish.routine.point
        try:
            if polish.scored is not None and np.array_equal(polish.scored[0], z):
                if objective.budget - objective.evaluations < GRADIENT_EVALUATIONS:
                    raise Stop("budget")
                gradient = objective.adjoint(z, polish.scored[1], polish.scored[2])
            else:  # SLSQP asks the gradient where it last asked the value: a safeguard
                value, gradient = objective.value_and_gradient(z)
                polish.best = min(polish.best, value)
        except Stop as stop:
            if stop.reason != "budget":
                raise
            polish.message = BUDGET_SPENT
            continue
        told.append((polish, gradient))
    if not told:
        return
    jacobians = _jacobians([polish.routine.point for polish, _ in told], constraints)
    for (polish, gradient), jacobian in zip(told, jacobians, strict=True):
        polish.routine.tell_gradient(gradient, jacobian)


def _jacobians(points: list[np.ndarray], constraints: Constraints | None) -> list[np.ndarray]:
    """Forward-difference Jacobians (C, D) of the constraints at ``points``, all in one batch."""
    if constraints is None:
        return [np.zeros((0, len(z))) for z in points]
    size = len(points[0])
    steps = constraints.step * np.eye(size)
    values = constraints.margins(np.vstack([np.vstack([z, z + steps]) for z in points]))
    values = values.reshape(len(points), size + 1, -1)
    return [((block[1:] - block[0]) / constraints.step).T for block in values]


def polish_side_by_side(objective: Objective, starts: Sequence[np.ndarray], constraints: Constraints | None,
                        ftol: float, race: int | None = None) -> list[Polish]:
    """SLSQP in the box from each of ``starts`` at once (see the module), until each has ended,
    been left behind (``race``) or the objective's budget is spent; the polishes, each with
    its ``message``.  The objective's callback hears each completed iteration (and may cancel:
    ``Stop`` is raised here)."""
    count = 0 if constraints is None else constraints.count
    polishes = [Polish(SteppedSLSQP(np.asarray(start, dtype=float), count, ftol)) for start in starts]
    raced = race is None or len(polishes) == 1
    while running := [polish for polish in polishes if polish.running]:
        _tell_values(objective, [p for p in running if p.routine.wants == "value"], constraints)
        _tell_gradients(objective, [p for p in running if p.running and p.routine.wants == "gradient"],
                        constraints)
        for polish in running:
            if polish.running and polish.routine.wants is None:
                polish.message = polish.routine.message
            if polish.routine.iterated:
                polish.routine.iterated = False
                objective.iteration_done()
        if not raced and all(not p.running or p.values >= race for p in polishes):
            raced = True
            leader = min(polishes, key=lambda polish: polish.best)
            for polish in polishes:
                if polish.running and polish is not leader:
                    polish.message = LEFT_BEHIND
    return polishes
