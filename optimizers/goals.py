"""Final configurations that reach the goal and keep off the obstacles, for methods that need one.

A peer plans to a configuration, and a restoration may move a plan's end onto another
inverse-kinematics solution of the goal; both take it from here, judged on the hot path's
shapes (``TrajectoryEvaluator.distances`` > 0).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from viapoint.env import Problem

__all__ = ["clear_goal_configurations", "collision_free"]


def collision_free(problem: Problem, configurations: np.ndarray,
                   poses: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Which configurations (S, n) keep off every obstacle on the hot path's shapes (S,);
    ``poses``: the obstacles' centres and rotations, where the caller holds them already."""
    if not problem.scene.obstacles:
        return np.ones(len(configurations), dtype=bool)
    centres, rotations = poses or (problem.obstacle_centres(), problem.obstacle_rotations())
    return problem.evaluator.clear(configurations, centres, rotations)


def clear_goal_configurations(problem: Problem, near: np.ndarray, seeds: Sequence[np.ndarray] = ()) -> np.ndarray:
    """The collision-free inverse-kinematics solutions of the problem's goal (C, n), from
    ``seeds``, ``near``, the scenario's own hint (``goal.ik_seed``) and the problem's seeds,
    nearest ``near`` first (C may be 0)."""
    hint = problem.scenario.goal.ik_seed  # a scenario's own word on where the goal is reached (MBM's)
    seeds = [*seeds, near] if hint is None else [np.asarray(hint, dtype=float), *seeds, near]
    solutions = problem.goal_configurations(problem.goal, problem.goal_rotation, seeds, wanted=None)
    free = solutions[collision_free(problem, solutions)] if len(solutions) else solutions
    return free[np.argsort(np.linalg.norm(free - near, axis=1))]
