"""The gymnasium environment: spline control points in, negated scaled cost out.

One episode is one step: the action is a whole trajectory (a point of the
normalised design box), the reward is ``-f`` and the episode terminates.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from viapoint.env.criteria import INFEASIBLE_COST
from viapoint.env.problem import Problem
from viapoint.env.scenario import ScenarioError, load_scenario

__all__ = ["MAX_OBSTACLES", "OBSTACLE_FEATURES", "PathPlanningEnv"]

#: Observation slots for obstacles (scenarios may not have more).
MAX_OBSTACLES = 8
#: Bound of every observation entry (m or rad); scenarios must lie inside it.
OBSERVATION_BOUND = 100.0
#: Per obstacle: kind (0 none, 1 point or sphere, 2 box), centre x y z, size x y z
#: (the radius three times for spheres, half extents for boxes).
OBSTACLE_FEATURES = 7


class PathPlanningEnv(gym.Env[np.ndarray, np.ndarray]):
    """Plan one joint-space trajectory per episode.

    Args:
        scenario: Name or path of a scenario file.
        variant: One of the scenario's variants (weights and via points).
        via_points: Number of via points (overrides the variant's).
        weights: Criterion weights (override the variant's, key by key).
        samples: Cost samples N.
        obstacle_spread: If > 0, ``reset`` moves each obstacle by a uniform offset
            in ``[-s, s]`` per axis (z kept for planar arms) around its nominal
            position, drawn from the episode's seed.
        goal_spread: Likewise for the goal (re-plans the initial trajectory on
            each reset; goals without an IK solution are redrawn).
        render_mode: ``None`` or ``"rgb_array"``.

    Observation: ``[q0 (n), goal (3), obstacles (MAX_OBSTACLES x 7)]`` as float32.
    Action: ``Box(-1, 1, (D,), float32)``, the normalised design vector
    ``[t1..tm, q1..qm, T, qf]``; every action is a valid trajectory.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array"],
        "render_fps": 4,
        "autoreset_mode": AutoresetMode.SAME_STEP,
    }

    def __init__(
        self,
        scenario: str = "paper-two-link",
        variant: str | None = None,
        via_points: int | None = None,
        weights: Mapping[str, float] | None = None,
        samples: int | None = None,
        obstacle_spread: float = 0.0,
        goal_spread: float = 0.0,
        render_mode: str | None = None,
    ) -> None:
        self._kwargs = dict(
            scenario=scenario, variant=variant, via_points=via_points, weights=dict(weights or {}) or None,
            samples=samples, obstacle_spread=obstacle_spread, goal_spread=goal_spread, render_mode=render_mode,
        )
        _check_arguments(self._kwargs)
        try:
            loaded = load_scenario(scenario)
        except ScenarioError as error:
            raise ValueError(f"scenario: {error}") from None
        if len(loaded.obstacles) > MAX_OBSTACLES:
            raise ValueError(f"scenario: {len(loaded.obstacles)} obstacles, the observation holds {MAX_OBSTACLES}")
        self.problem = Problem(loaded, variant=variant, weights=weights, via_points=via_points, samples=samples)
        self.render_mode = render_mode
        self.obstacle_spread, self.goal_spread = float(obstacle_spread), float(goal_spread)
        self._nominal_obstacles = [o.position for o in self.problem.scene.obstacles]
        self._nominal_goal = self.problem.goal.copy()
        size = self.problem.dof + 3 + MAX_OBSTACLES * OBSTACLE_FEATURES
        self.observation_space = spaces.Box(-OBSERVATION_BOUND, OBSERVATION_BOUND, (size,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (self.problem.layout.size,), np.float32)
        self._last_action: np.ndarray | None = None
        self._renderer = None
        reach = OBSERVATION_BOUND - self.obstacle_spread - self.goal_spread
        assert np.all(np.abs(self._observation()) <= reach), f"scenario: coordinates beyond {reach} m"

    # -- gymnasium API ----------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if self.obstacle_spread > 0:
            for k, nominal in enumerate(self._nominal_obstacles):
                self.problem.scene.move_obstacle(k, np.asarray(nominal) + self._offset(self.obstacle_spread))
        if self.goal_spread > 0:
            self._draw_goal()
        self._last_action = None
        return self._observation(), {"initial_action": self.initial_action()}

    def step(self, action: np.ndarray):
        action = np.asarray(action, dtype=np.float64)
        info: dict[str, Any]
        if action.shape != self.action_space.shape or not np.all(np.isfinite(action)):
            # a broken action scores as infeasible rather than ending a learner's run
            reward, info = -INFEASIBLE_COST, {"infeasible": "action is not a finite vector of the action space"}
        else:
            evaluation = self.problem.evaluate_normalized(np.clip(action, -1.0, 1.0))
            self._last_action = action
            reward = -float(evaluation.objective)
            info = {
                "criteria": evaluation.criteria,
                "scaled": evaluation.scaled,
                "penalty": evaluation.penalty,
                "metrics": evaluation.metrics,
            }
        return self._observation(), reward, True, False, info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            from viapoint.env.render import SceneRenderer

            self._renderer = SceneRenderer(self.problem.scene, top_view=self.problem.planar)
        z = self._last_action if self._last_action is not None else self.initial_action()
        motion = self.problem.spline(self.problem.layout.decode(z)).sample_uniform(60)
        path = self.problem.scene.chain_points(motion.q)[:, -1]
        return self._renderer.render(motion.q, path)

    def close(self) -> None:
        problem = self.__dict__.get("problem")
        if problem is not None:
            problem.close()
        self._renderer = None
        super().close()

    # -- helpers ----------------------------------------------------------------------
    def initial_action(self) -> np.ndarray:
        """The action of the initial trajectory (the study's starting point)."""
        return self.problem.layout.encode(self.problem.initial_x).astype(np.float32)

    def _offset(self, spread: float) -> np.ndarray:
        offset = self.np_random.uniform(-spread, spread, 3)
        if self.problem.planar:
            offset[2] = 0.0
        return offset

    def _draw_goal(self) -> None:
        for _ in range(20):
            try:
                self.problem.retarget(self._nominal_goal + self._offset(self.goal_spread))
                return
            except ScenarioError:
                continue
        self.problem.retarget(self._nominal_goal)

    def _observation(self) -> np.ndarray:
        features = np.zeros((MAX_OBSTACLES, OBSTACLE_FEATURES))
        for row, obstacle in zip(features, self.problem.scene.obstacles, strict=False):
            box = obstacle.kind == "box"
            size = obstacle.half_extents if box else (obstacle.radius,) * 3
            row[:] = [2.0 if box else 1.0, *obstacle.position, *size]
        parts = [self.problem.start, self.problem.goal, features.ravel()]
        return np.concatenate(parts).astype(np.float32)

    def __reduce__(self):
        # The PyBullet client cannot be pickled: a copy is built from the arguments.
        return _make_env, (self._kwargs,)


def _make_env(kwargs: dict) -> PathPlanningEnv:
    return PathPlanningEnv(**kwargs)


def _check_arguments(kwargs: dict) -> None:
    via_points = kwargs["via_points"]
    if via_points is not None and (not isinstance(via_points, int) or via_points < 0):
        raise ValueError(f"via_points: must be an integer >= 0, got {via_points!r}")
    for name in ("obstacle_spread", "goal_spread"):
        if not np.isfinite(kwargs[name]) or kwargs[name] < 0:
            raise ValueError(f"{name}: must be a finite number >= 0, got {kwargs[name]!r}")
    mode = kwargs["render_mode"]
    if mode is not None and mode not in PathPlanningEnv.metadata["render_modes"]:
        raise ValueError(f"render_mode: must be None or 'rgb_array', got {mode!r}")
