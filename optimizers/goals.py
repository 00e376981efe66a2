"""Final configurations that reach the goal and keep off the obstacles, for methods that need one.

A peer plans to a configuration, and a restoration may move a plan's end onto another
inverse-kinematics solution of the goal; both take it from here, judged on the hot path's
shapes (``TrajectoryEvaluator.distances`` > 0).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from viapoint.env import Problem

__all__ = ["COARSE", "clear_goal_configurations", "collision_free", "segment_clear"]


def collision_free(problem: Problem, configurations: np.ndarray,
                   poses: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Which configurations (S, n) keep off every obstacle on the hot path's shapes (S,);
    ``poses``: the obstacles' centres and rotations, where the caller holds them already."""
    if not problem.scene.obstacles:
        return np.ones(len(configurations), dtype=bool)
    centres, rotations = poses or (problem.obstacle_centres(), problem.obstacle_rotations())
    return problem.evaluator.clear(configurations, centres, rotations)


#: A segment's every so many states (and its end) are checked first: most that collide do so early.
COARSE = 8


def segment_clear(problem: Problem, a: np.ndarray, b: np.ndarray, count: int,
                  poses: tuple[np.ndarray, np.ndarray]) -> bool:
    """Whether the straight joint-space segment a → b keeps off every obstacle at its ``count``
    equally spaced states after a (b included): every ``COARSE``-th and b first, in one call of
    the hot path's kernels, up to the first state that collides."""
    index = np.arange(1, count + 1)
    coarse = (index % COARSE == 0) | (index == count)
    states = a + (np.concatenate([index[coarse], index[~coarse]]) / count)[:, None] * (b - a)
    return not problem.scene.obstacles or problem.evaluator.first_collision(states, *poses) < 0


def clear_goal_configurations(problem: Problem, near: np.ndarray, seeds: Sequence[np.ndarray] = ()) -> np.ndarray:
    """The collision-free inverse-kinematics solutions of the problem's goal (C, n), from
    ``seeds``, ``near``, the scenario's own hint (``goal.ik_seed``) and the problem's seeds,
    nearest ``near`` first (C may be 0)."""
    hint = problem.scenario.goal.ik_seed  # a scenario's own word on where the goal is reached (MBM's)
    seeds = [*seeds, near] if hint is None else [np.asarray(hint, dtype=float), *seeds, near]
    solutions = problem.goal_configurations(problem.goal, problem.goal_rotation, seeds, wanted=None)
    free = solutions[collision_free(problem, solutions)] if len(solutions) else solutions
    return free[np.argsort(np.linalg.norm(free - near, axis=1))]
