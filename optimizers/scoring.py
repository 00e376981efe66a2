"""Scores of box points that never fail: one broken candidate costs no other its score."""

from __future__ import annotations

import logging

import numpy as np

from viapoint.env import INFEASIBLE_COST, Problem

__all__ = ["measures_obstacles", "safe_costs"]

log = logging.getLogger("viapoint.optimizers")


def measures_obstacles(weights: dict | None) -> bool:
    """Whether a cost on ``weights`` (None: the problem's) needs the obstacles' distances: a stage
    that prices them at 0 (the obstacle-free warm start) skips them, most of a 7-DoF evaluation.
    Its best points are the stage's alone (``Objective`` tracks no verdict on other weights)."""
    return weights is None or weights.get("obstacle", 1.0) != 0.0


def safe_costs(problem: Problem, Z: np.ndarray, weights: dict | None = None) -> tuple[np.ndarray, list]:
    """Objectives of box points Z (B, D) in one batch, with ``(batch, row)`` per candidate
    (``batch.item(row).metrics`` are its metrics; ``None`` where its evaluation failed).

    A candidate that is not finite, or whose evaluation fails, scores
    ``INFEASIBLE_COST`` and is logged; a failing batch is retried one by one, so
    one broken candidate never costs the others their scores.
    """
    Z = np.atleast_2d(Z)
    try:
        batch = problem.evaluate_batch_normalized(Z, clip=False, weights=weights,
                                                  measure_obstacles=measures_obstacles(weights))
    except Exception as error:  # a broken candidate must never end the run
        if len(Z) > 1:
            parts = [safe_costs(problem, z[None], weights) for z in Z]
            return np.concatenate([p[0] for p in parts]), [p[1][0] for p in parts]
        log.warning("evaluation failed at z=%s (%s); scored infeasible", np.array2string(Z[0]), error)
        return np.array([INFEASIBLE_COST]), [(None, 0)]
    bad = ~batch.valid | ~np.isfinite(batch.objective)
    for row in np.flatnonzero(bad):
        log.warning("candidate z=%s is not a trajectory or its cost is not finite; scored infeasible",
                    np.array2string(Z[row]))
    return np.where(bad, INFEASIBLE_COST, batch.objective), [(batch, row) for row in range(len(Z))]
