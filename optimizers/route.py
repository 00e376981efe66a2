"""A collision-free joint-space route from the start to a goal configuration, for a run whose
search ended in collision.

An optimiser that ends in collision has usually committed to a route through an obstacle,
which no local step leaves.  A sampling planner's route does not start there: the straight
line where it is clear, else RRT-Connect (Kuffner and LaValle, 2000), shortened by random
shortcuts.  Every state is checked on the hot path's shapes (``goals.collision_free``), a
segment's states in one call; every random choice comes from the seed, and the search is
bounded by a count of extensions, not by the clock, so a route is reproducible.
"""

from __future__ import annotations

import numpy as np

from viapoint.env import Problem
from viapoint.optimizers.goals import collision_free, segment_clear

__all__ = ["EXTENSIONS", "RESOLUTION", "STEP", "clear_segment", "plan_route", "shortcut"]

#: Largest joint-space distance (rad, Euclidean) between two checked states of a segment.
RESOLUTION = 0.02
#: Longest step a tree takes towards a sample, as a share of the joint box's diagonal (OMPL's
#: RRT-Connect takes 0.2; on MotionBenchMaker's shelves a quarter of that reached the goal
#: more often in as many extensions).
STEP = 0.05
#: Most extensions of either tree before the search gives up.
EXTENSIONS = 4000
#: Random shortcut attempts on a found route.
SHORTCUTS = 100

_REACHED, _ADVANCED, _TRAPPED = 0, 1, 2


def clear_segment(problem: Problem, a: np.ndarray, b: np.ndarray, poses: tuple) -> bool:
    """Whether the straight joint-space segment a → b keeps off every obstacle, its states
    ``RESOLUTION`` apart (``goals.segment_clear``)."""
    return segment_clear(problem, a, b, max(int(np.ceil(np.linalg.norm(b - a) / RESOLUTION)), 1), poses)


class _Tree:
    """Configurations and each one's parent, grown in place from one or more roots."""

    def __init__(self, roots: np.ndarray, capacity: int) -> None:
        roots = np.atleast_2d(roots)
        self.nodes = np.empty((capacity + len(roots), roots.shape[1]))
        self.parents = np.empty(capacity + len(roots), dtype=int)
        self.size = len(roots)
        self.nodes[: self.size], self.parents[: self.size] = roots, -1

    def nearest(self, q: np.ndarray) -> int:
        return int(np.argmin(np.sum((self.nodes[: self.size] - q) ** 2, axis=1)))

    def add(self, q: np.ndarray, parent: int) -> int:
        self.nodes[self.size], self.parents[self.size] = q, parent
        self.size += 1
        return self.size - 1

    def branch(self, index: int) -> np.ndarray:
        """The configurations from the root to node ``index``."""
        chain = []
        while index >= 0:
            chain.append(self.nodes[index])
            index = self.parents[index]
        return np.array(chain[::-1])


def _extend(problem: Problem, tree: _Tree, target: np.ndarray, poses: tuple, step: float) -> tuple[int, int]:
    near = tree.nearest(target)
    start = tree.nodes[near]
    gap = np.linalg.norm(target - start)
    reached = gap <= step
    q = target if reached else start + (step / gap) * (target - start)
    if not clear_segment(problem, start, q, poses):
        return _TRAPPED, near
    return (_REACHED if reached else _ADVANCED), tree.add(q, near)


def _connect(problem: Problem, tree: _Tree, target: np.ndarray, poses: tuple, step: float,
             budget: list[int]) -> tuple[int, int]:
    status, index = _ADVANCED, -1
    while status == _ADVANCED and budget[0] > 0:
        budget[0] -= 1
        status, index = _extend(problem, tree, target, poses, step)
    return status, index


def plan_route(problem: Problem, goals: np.ndarray, rng: np.random.Generator,
               extensions: int = EXTENSIONS) -> tuple[np.ndarray | None, int]:
    """A collision-free route (P, n) from the problem's start to one of ``goals`` (G, n; the
    goal's tree grows from all of them, so the easiest to reach is found), shortcut, or None;
    with the extensions it took (0 where a straight line is clear)."""
    poses = problem.obstacle_centres(), problem.obstacle_rotations()
    start = np.asarray(problem.start, dtype=float)
    goals = np.atleast_2d(np.asarray(goals, dtype=float))
    goals = goals[collision_free(problem, goals, poses)] if len(goals) else goals
    if not len(goals) or not collision_free(problem, start[None], poses)[0]:
        return None, 0
    for goal in goals:
        if clear_segment(problem, start, goal, poses):
            return np.vstack([start, goal]), 0
    low, high = problem.limits.T
    step = STEP * float(np.linalg.norm(high - low))
    trees = [_Tree(start, extensions), _Tree(goals, extensions)]
    rooted_at_start, budget = trees[0], [extensions]
    while budget[0] > 0:
        budget[0] -= 1
        grown, other = trees
        status, new = _extend(problem, grown, rng.uniform(low, high), poses, step)
        if status != _TRAPPED:
            status, met = _connect(problem, other, grown.nodes[new], poses, step, budget)
            if status == _REACHED:  # the two branches meet at grown.nodes[new]
                first, second = (grown.branch(new), other.branch(met)) if grown is rooted_at_start else (
                    other.branch(met), grown.branch(new))
                path = np.vstack([first, second[::-1][1:]])
                return shortcut(problem, path, rng, poses), extensions - budget[0]
        trees.reverse()
    return None, extensions


def shortcut(problem: Problem, path: np.ndarray, rng: np.random.Generator, poses: tuple,
             tries: int = SHORTCUTS) -> np.ndarray:
    """``path`` with random spans replaced by the straight segment where that is clear, then
    every waypoint dropped whose neighbours see each other."""
    path = list(path)
    for _ in range(tries):
        if len(path) < 3:
            break
        i, j = sorted(rng.choice(len(path), 2, replace=False))
        if j - i > 1 and clear_segment(problem, path[i], path[j], poses):
            path = path[: i + 1] + path[j:]
    k = 1
    while k < len(path) - 1:
        if clear_segment(problem, path[k - 1], path[k + 1], poses):
            del path[k]
        else:
            k += 1
    return np.array(path)
