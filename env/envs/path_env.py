"""The gymnasium environment: spline control points in, negated scaled cost out.

One episode is one step: the action is a whole trajectory (a point of the
normalised design box), the reward is ``-f`` and the episode terminates.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode

from viapoint.env.envs.tasks import (
    MAX_OBSTACLES,
    OBSERVATION_BOUND,
    OBSTACLE_FEATURES,
    RENDER_MODES,
    Task,
    TaskSampler,
    as_actions,
    check_arguments,
    out_of_space,
    score,
)
from viapoint.env.problem.evaluation import column_row
from viapoint.env.problem.problem import Problem
from viapoint.env.problem.scenario import ScenarioError, load_scenario
from viapoint.env.robot.model import scipy_rotation

__all__ = [
    "INFEASIBLE_ACTION",
    "MAX_OBSTACLES",
    "OBSTACLE_FEATURES",
    "PathPlanningEnv",
    "build_problem",
    "info_row",
    "make_env",
]

INFEASIBLE_ACTION = "action is not finite"


def build_problem(kwargs: dict) -> tuple[Problem, TaskSampler]:
    """The problem and task sampler of validated env arguments (shared by the vector env)."""
    try:
        loaded = load_scenario(kwargs["scenario"])
    except ScenarioError as error:
        raise ValueError(f"scenario: {error}") from None
    if len(loaded.obstacles) > MAX_OBSTACLES:
        raise ValueError(f"scenario: {len(loaded.obstacles)} obstacles, the observation holds {MAX_OBSTACLES}")
    problem = Problem(loaded, variant=kwargs["variant"], weights=kwargs["weights"],
                      via_points=kwargs["via_points"], samples=kwargs["samples"])
    return problem, TaskSampler(problem, kwargs["obstacle_spread"], kwargs["goal_spread"],
                                kwargs["obstacle_rotation_spread"], kwargs["goal_orientation_spread"])


def info_row(columns: dict, i: int) -> dict:
    """Row i of ``score``'s info columns: the single env's ``info``."""
    return column_row(columns, i)


class PathPlanningEnv(gym.Env[np.ndarray, np.ndarray]):
    """Plan one joint-space trajectory per episode.

    Args:
        scenario: Name or path of a scenario file.
        variant: One of the scenario's variants (weights and via points).
        via_points: Number of via points (overrides the variant's).
        weights: Criterion weights (override the variant's, key by key).
        samples: Cost samples N (>= 3).
        obstacle_spread: If > 0, ``reset`` moves each obstacle by a uniform offset
            in ``[-s, s]`` per axis (z kept for planar arms) around its nominal
            position, drawn from the episode's seed.
        goal_spread: Likewise for the goal (re-plans the initial trajectory on
            each reset; a goal without an IK solution is drawn again, up to 20
            times, then the nominal goal is used: ``info["goal_fallback"]``).
        obstacle_rotation_spread: If > 0 (rad, at most pi), ``reset`` turns each box
            and cylinder about its centre by a rotation vector uniform in ``[-s, s]``
            per world axis (about z alone for planar arms).
        goal_orientation_spread: Likewise a pose goal's tool frame, about its own axes
            (drawn with the goal; a warning and no effect for a position goal).
        render_mode: ``None``, ``"rgb_array"`` (images, headless) or ``"human"`` (PyBullet's GUI
            window, one per process; ``step`` plays each motion in it in real time; a clear
            ``ValueError`` where there is no display).
        reward: ``"cost"`` (-f, the default) or ``"log"`` (-log(1 + f), bounded: ``tasks.REWARDS``).

    ``reset(options={"goal": [x, y, z], "goal_orientation": [qx, qy, qz, qw], "obstacles":
    [[x, y, z], ...], "obstacle_orientations": [[qx, qy, qz, qw], ...]})`` fixes the episode's
    goal, its orientation (pose goals), the obstacle centres and their orientations (one per
    obstacle of the scenario); any subset may be given.

    Observation: ``[q0 (n), goal (3), goal quaternion (4, pose goals only), obstacles
    (MAX_OBSTACLES x 11: kind, centre, half sizes, quaternion)]`` as float32.
    Action: ``Box(-1, 1, (D,), float32)``, the normalised design vector
    ``[t1..tm, q1..qm, T, qf]``; every action is a valid trajectory.  An action outside the box
    is scored clipped to it, with a warning (gymnasium's logger).

    An episode is one step (``terminated`` is always True); a second ``step`` without ``reset``
    raises ``gymnasium.error.ResetNeeded``.  ``reward(action)`` scores an action on the
    episode's task without ending it, for optimisers that try many (``examples/``).
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": list(RENDER_MODES),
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
        obstacle_rotation_spread: float = 0.0,
        goal_orientation_spread: float = 0.0,
        reward: str = "cost",
    ) -> None:
        self._kwargs = check_arguments(dict(
            scenario=scenario, variant=variant, via_points=via_points, weights=dict(weights or {}) or None,
            samples=samples, obstacle_spread=obstacle_spread, goal_spread=goal_spread, render_mode=render_mode,
            obstacle_rotation_spread=obstacle_rotation_spread, goal_orientation_spread=goal_orientation_spread,
            reward=reward,
        ))
        self.problem, self.tasks = build_problem(self._kwargs)
        self.render_mode = render_mode
        size = self.tasks.observation_size
        self.observation_space = spaces.Box(-OBSERVATION_BOUND, OBSERVATION_BOUND, (size,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (self.problem.layout.size,), np.float32)
        self.task: Task = self.tasks.nominal
        self._last_action: np.ndarray | None = None
        self._ended = False  # an episode is one step: after it, only reset() goes on
        self._renderer = None
        spread = self.tasks.obstacle_spread + self.tasks.goal_spread
        assert np.all(np.abs(self._observation()) <= OBSERVATION_BOUND - spread), "scenario: coordinates too large"

    # -- gymnasium API ----------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.task = self.tasks.draw(self.np_random, options)
        self._last_action, self._ended = None, False
        return self._observation(), self.tasks.reset_info(self.task)

    def step(self, action: np.ndarray):
        if self._ended:
            raise ResetNeeded("step: the episode ended (every step terminates it); call reset() first, "
                              "or score more actions on this task with reward(action)")
        action, reward, info = self._score(action)
        self._ended = True
        if "infeasible" not in info:
            self._last_action = action
        if self.render_mode == "human":
            self.render()
        return self._observation(), reward, True, False, info

    def reward(self, action: np.ndarray) -> float:
        """The reward ``step(action)`` would give on this episode's task, without ending the
        episode: for optimisers that score many actions on one task (``reward_gradient`` is
        its derivative).  Same checks and warnings as ``step``."""
        return self._score(action)[1]

    def _score(self, action: np.ndarray) -> tuple[np.ndarray, float, dict]:
        """(the action as float64, its reward, its info) on this episode's task."""
        action = as_actions(action, self.action_space.shape)
        out_of_space(action)
        rewards, columns, finite = score(self.problem, action[None], [self.task], self._kwargs["reward"])
        if not finite[0]:
            # a broken action scores as infeasible rather than ending a learner's run
            return action, float(rewards[0]), {"infeasible": INFEASIBLE_ACTION}
        return action, float(rewards[0]), info_row(columns, 0)

    def render(self) -> np.ndarray | None:
        """``rgb_array``: an image of the last action's motion (the initial one before a step);
        ``human``: that motion played in real time in PyBullet's GUI (also done by ``step``)."""
        if self.render_mode is None:
            return None
        quaternions = scipy_rotation().from_matrix(self.task.rotations.reshape(-1, 3, 3)).as_quat()
        for k, (centre, quaternion) in enumerate(zip(self.task.centres, quaternions, strict=False)):
            self.problem.scene.move_obstacle(k, centre, quaternion)
        z = self._last_action if self._last_action is not None else self.initial_action()
        rotations = None if self.task.goal_rotation is None else self.task.goal_rotation[None]
        x = self.problem.design(self.problem.layout.decode(z)[None], self.task.goal[None], rotations)[0]
        spline = self.problem.spline(x)
        motion = spline.sample_uniform(60)
        path = self.problem.scene.chain_points(motion.q)[:, -1]
        if self.render_mode == "human":
            from viapoint.env.motion.gui import GuiViewer

            self._renderer = self._renderer or GuiViewer(self.problem)
            self._renderer.play(self.problem.scene.obstacles, motion.q, path, float(spline.knot_times[-1]))
            return None
        if self._renderer is None:
            from viapoint.env.motion.render import SceneRenderer

            self._renderer = SceneRenderer(self.problem.scene, top_view=self.problem.planar,
                                           view=self.problem.scenario.view())
        return self._renderer.render(motion.q, path)

    def close(self) -> None:
        problem = self.__dict__.get("problem")
        if problem is not None:
            problem.close()
        if hasattr(self.__dict__.get("_renderer"), "close"):
            self._renderer.close()
        self._renderer = None
        super().close()

    # -- helpers ----------------------------------------------------------------------
    def initial_action(self) -> np.ndarray:
        """The action of the episode's initial trajectory (the study's starting point)."""
        return self.task.initial_action.copy()

    def reward_gradient(self, action: np.ndarray) -> np.ndarray:
        """d reward / d action at ``action`` on the current episode's task: minus the exact
        gradient of its cost (reverse mode, ``Problem.gradient_at_normalized``), zero along
        components clipped to the action box.  It does not step the env.

        Raises:
            ValueError: If the action has the wrong shape or is not finite.
        """
        action = as_actions(action, self.action_space.shape)
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action: {INFEASIBLE_ACTION}")
        z = np.clip(action, -1.0, 1.0)
        batch = self.problem.evaluate_batch_normalized(z[None], clip=False, **self.task.rows())
        gradient = -self.problem.gradient_at_normalized(batch, z, **self.task.single())
        if self._kwargs["reward"] == "log":  # d(-log(1 + f)) = -df / (1 + f)
            gradient /= 1.0 + float(batch.objective[0])
        gradient[z != action] = 0.0
        return gradient

    def _observation(self) -> np.ndarray:
        return self.task.observation.copy()

    def __reduce__(self):
        # The PyBullet client cannot be pickled: a copy is built from the arguments.
        return functools.partial(make_env, **self._kwargs), ()


def make_env(**kwargs: Any) -> PathPlanningEnv:
    """The registered entry point: a plain function, so that ``gym.make`` hands every
    argument (``render_mode`` included) to the env's own validation."""
    return PathPlanningEnv(**kwargs)
