"""A native vector environment: n one-step episodes scored in one batched evaluation.

``gymnasium.make_vec("viapoint/…", n)`` returns it (the ids register it as their
``vector_entry_point``).  It holds one problem (one PyBullet scene) and n tasks,
and returns exactly what ``SyncVectorEnv`` of n ``PathPlanningEnv`` with
``autoreset_mode=SAME_STEP`` returns: every step ends every episode, so the
step's observation is the next episode's, its metrics are under
``info["final_info"]`` (with ``info["final_obs"]``), and the next episode's
``initial_action`` is under ``info["initial_action"]``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from viapoint.env.envs.path_env import INFEASIBLE_ACTION, build_problem, info_row
from viapoint.env.envs.tasks import (
    OBSERVATION_BOUND,
    RENDER_MODES,
    as_actions,
    check_arguments,
    out_of_space,
    score,
)

__all__ = ["PathPlanningVectorEnv", "make_vector_env"]


class PathPlanningVectorEnv(VectorEnv):
    """``num_envs`` path-planning episodes at once (arguments as ``PathPlanningEnv``).

    Sub-environment i is seeded with ``seed + i`` by ``reset(seed=seed)``, as in
    ``SyncVectorEnv``; ``options`` (goal, obstacles and their orientations) apply to every sub-environment.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": list(RENDER_MODES), "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 1, **kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs: must be an integer >= 1, got {num_envs!r}")
        arguments = dict(scenario="paper-two-link", variant=None, via_points=None, weights=None, samples=None,
                         obstacle_spread=0.0, goal_spread=0.0, render_mode=None, obstacle_rotation_spread=0.0,
                         goal_orientation_spread=0.0, reward="cost")
        unknown = sorted(set(kwargs) - set(arguments))
        if unknown:
            raise ValueError(f"{unknown[0]}: not an argument of the path-planning env")
        arguments.update(kwargs)
        if isinstance(arguments["weights"], Mapping):
            arguments["weights"] = dict(arguments["weights"]) or None
        self._kwargs = check_arguments(arguments)
        self.num_envs = int(num_envs)
        self.problem, self.tasks = build_problem(self._kwargs)
        self.render_mode = None
        size = self.tasks.nominal.observation.size
        self.single_observation_space = gym.spaces.Box(-OBSERVATION_BOUND, OBSERVATION_BOUND, (size,), np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (self.problem.layout.size,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._generators = [np.random.default_rng() for _ in range(self.num_envs)]
        self._tasks = [self.tasks.nominal] * self.num_envs
        self._options: dict | None = None

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: a list of seeds needs {self.num_envs} entries, got {len(seeds)}")
        # gymnasium.Env.reset's own seeding, so that sub-env i draws what a single env would
        self._generators = [gym.utils.seeding.np_random(s)[0] for s in seeds]
        self._options = options
        self._tasks = [self.tasks.draw(rng, options) for rng in self._generators]
        return self._observations(), self._reset_infos()

    def step(self, actions: np.ndarray):
        actions = as_actions(actions, self.action_space.shape)
        out_of_space(actions)
        rewards, columns, finite = score(self.problem, actions, self._tasks, self._kwargs["reward"])
        final_obs = np.empty(self.num_envs, dtype=object)
        final_obs[:] = list(self._observations())
        final_info = self._final_info(columns, finite)
        # every episode ended: the next ones start now (same-step autoreset)
        self._tasks = [self.tasks.draw(rng) for rng in self._generators]
        mask = np.ones(self.num_envs, dtype=bool)
        infos = {"final_obs": final_obs, "_final_obs": mask, "final_info": final_info, "_final_info": mask.copy()}
        infos.update(self._reset_infos())
        terminated = np.ones(self.num_envs, dtype=bool)
        return (self._observations(), rewards.astype(np.float64), terminated, np.zeros(self.num_envs, dtype=bool),
                infos)

    def _observations(self) -> np.ndarray:
        return np.stack([task.observation for task in self._tasks])

    def _reset_infos(self) -> dict[str, Any]:
        """What ``_add_info`` makes of every sub-env's reset info, built column-wise."""
        rows = [self.tasks.reset_info(task) for task in self._tasks]
        mask = np.ones(self.num_envs, dtype=bool)
        infos: dict[str, Any] = {}
        for key in rows[0]:
            infos[key] = np.array([row[key] for row in rows])
            infos[f"_{key}"] = mask.copy()
        return infos

    def _final_info(self, columns: dict, finite: np.ndarray) -> dict:
        """Metric columns in ``_add_info``'s layout (each key with its ``_key`` mask); rows with a
        non-finite action carry only the "infeasible" note, as a single env's info does."""
        if finite.all():
            return _masked(columns, np.ones(len(finite), dtype=bool))
        infos: dict = {}
        for i, ok in enumerate(finite):
            infos = self._add_info(infos, info_row(columns, i) if ok else {"infeasible": INFEASIBLE_ACTION}, i)
        return infos

    def close_extras(self, **kwargs: Any) -> None:
        self.problem.close()


def _masked(columns: dict, mask: np.ndarray) -> dict:
    out: dict = {}
    for name, column in columns.items():
        out[name] = _masked(column, mask) if isinstance(column, dict) else column
        out[f"_{name}"] = mask.copy()
    return out


def make_vector_env(num_envs: int = 1, **kwargs: Any) -> PathPlanningVectorEnv:
    """The registered ``vector_entry_point``."""
    return PathPlanningVectorEnv(num_envs, **kwargs)

