"""What the single and the vector environment share: arguments, tasks, observations, scores.

A *task* is one episode's world: the goal, where the obstacles are, and the
initial trajectory and scale references planned for that goal.  Tasks are drawn
from a generator (the episode's seed), so an env and a vector env of any size
see the same tasks for the same seeds.
"""

from __future__ import annotations

import numbers
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import logger

from viapoint.env.motion.gui import display_error
from viapoint.env.problem.criteria import CRITERIA, INFEASIBLE_COST
from viapoint.env.problem.problem import Problem
from viapoint.env.problem.scenario import ScenarioError
from viapoint.env.robot.model import quaternion_matrix, scipy_rotation

__all__ = [
    "MAX_OBSTACLES",
    "OBSERVATION_BOUND",
    "OBSTACLE_FEATURES",
    "RENDER_MODES",
    "REWARDS",
    "Task",
    "TaskSampler",
    "as_actions",
    "check_arguments",
    "out_of_space",
    "reward_of",
    "score",
]

#: Observation slots for obstacles (scenarios may not have more).
MAX_OBSTACLES = 8
#: Bound of every observation entry (m or rad); scenarios must lie inside it.
OBSERVATION_BOUND = 100.0
#: Per obstacle: kind (0 none, 1 point or sphere, 2 box), centre x y z, size x y z
#: (a sphere's radius in each of the three, a box's half extents).
OBSTACLE_FEATURES = 11
RENDER_MODES = ("rgb_array", "human")
#: ``reward="cost"``: -f, the cost itself; ``"log"``: -log(1 + f), f capped at INFEASIBLE_COST, in
#: [-34.5, 0] for any action (random actions' costs span 3e2 to 5e11 on the 7-DoF scenes):
#: the same order of actions, on a scale a learner's value function can hold.
REWARDS = ("cost", "log")
#: Goals drawn before a reset falls back to the nominal goal (counted in ``info``).
GOAL_DRAWS = 20
#: ``reset(options=...)`` keys.
RESET_OPTIONS = ("goal", "goal_orientation", "obstacles", "obstacle_orientations")
#: How far a quaternion given in ``reset`` options may be from unit norm (it is then normalised).
QUATERNION_TOLERANCE = 1e-3


@dataclass(frozen=True)
class Task:
    """One episode's goal and obstacle poses, with what is planned for that goal."""

    goal: np.ndarray
    centres: np.ndarray  # (K, 3)
    references: np.ndarray  # (4,) scale references in criterion order
    initial_x: np.ndarray
    observation: np.ndarray
    initial_action: np.ndarray
    rotations: np.ndarray  # (K, 3, 3) world from each obstacle's frame
    goal_rotation: np.ndarray | None  # (3, 3) the tool frame's goal; None for a position goal
    goal_redraws: int = 0
    goal_fallback: bool = False

    def rows(self) -> dict[str, np.ndarray | None]:
        """This task as ``Problem.evaluate_batch``'s per-row keywords, for one row."""
        return {"goals": self.goal[None], "centres": self.centres[None], "rotations": self.rotations[None],
                "goal_rotations": None if self.goal_rotation is None else self.goal_rotation[None],
                "references": self.references[None]}

    def single(self) -> dict[str, np.ndarray | None]:
        """This task as ``Problem.gradient_at``'s keywords."""
        return {"goal": self.goal, "centres": self.centres, "rotations": self.rotations,
                "goal_rotation": self.goal_rotation, "references": self.references}


def _integer(name: str, value: Any, low: int, high: int | None = None) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name}: must be an integer, got {value!r}")
    if value < low or (high is not None and value > high):
        raise ValueError(f"{name}: must be between {low} and {high}, got {value}" if high is not None
                         else f"{name}: must be >= {low}, got {value}")
    return int(value)


def _distance(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name}: must be a number (m), got {value!r}")
    if not np.isfinite(value) or value < 0:
        raise ValueError(f"{name}: must be a finite number >= 0, got {value!r}")
    return float(value)


def _angle(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name}: must be a number (rad), got {value!r}")
    if not np.isfinite(value) or not 0 <= value <= np.pi:
        raise ValueError(f"{name}: must be an angle between 0 and pi (rad), got {value!r}")
    return float(value)


def check_arguments(kwargs: dict) -> dict:
    """The env's keyword arguments validated; ValueError names the argument and the reason."""
    out = dict(kwargs)
    if not isinstance(kwargs["scenario"], str):
        raise ValueError(f"scenario: must be a scenario name or file path, got {kwargs['scenario']!r}")
    if kwargs["variant"] is not None and not isinstance(kwargs["variant"], str):
        raise ValueError(f"variant: must be a variant name, got {kwargs['variant']!r}")
    out["via_points"] = _integer("via_points", kwargs["via_points"], 0, 20)
    out["samples"] = _integer("samples", kwargs["samples"], 3, 5000)
    weights = kwargs["weights"]
    if weights is not None and not isinstance(weights, Mapping):
        raise ValueError(f"weights: must be a mapping of criterion to weight, got {weights!r}")
    for key, value in (weights or {}).items():
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ValueError(f"weights.{key}: must be a number, got {value!r}")
    for name in ("obstacle_spread", "goal_spread"):
        out[name] = _distance(name, kwargs[name])
    for name in ("obstacle_rotation_spread", "goal_orientation_spread"):
        out[name] = _angle(name, kwargs[name])
    if kwargs.get("reward", "cost") not in REWARDS:
        raise ValueError(f"reward: must be one of {list(REWARDS)}, got {kwargs['reward']!r}")
    mode = kwargs["render_mode"]
    if mode is not None and mode not in RENDER_MODES:
        raise ValueError(f"render_mode: must be None or one of {list(RENDER_MODES)}, got {mode!r}")
    if mode == "human" and display_error():
        raise ValueError(f"render_mode: 'human' opens PyBullet's GUI window: {display_error()}")
    return out


class TaskSampler:
    """Draws tasks around a problem's nominal goal and obstacles.

    Args:
        problem: The problem (its scenario gives the nominal goal and obstacles).
        obstacle_spread: Each obstacle moves by a uniform offset in [-s, s] per axis.
        goal_spread: Likewise the goal (z kept for planar arms); a goal without an
            IK solution is drawn again, up to ``GOAL_DRAWS`` times, then the nominal
            goal is used (``Task.goal_fallback``).
        rotation_spread: Each box and cylinder turns about its centre by the rotation
            vector of a uniform draw in [-s, s] rad per world axis (about z alone for
            planar arms); spheres do not turn.
        orientation_spread: A pose goal's tool frame turns likewise, about its own axes
            (``R_goal exp(w)``, as MotionBenchMaker samples a goal region); drawn with the
            goal, and drawn again with it where it has no IK solution.
    """

    def __init__(self, problem: Problem, obstacle_spread: float, goal_spread: float,
                 rotation_spread: float = 0.0, orientation_spread: float = 0.0) -> None:
        self.problem = problem
        self.obstacle_spread, self.goal_spread = obstacle_spread, goal_spread
        self.rotation_spread, self.orientation_spread = rotation_spread, orientation_spread
        if orientation_spread > 0 and problem.goal_rotation is None:
            warnings.warn("goal_orientation_spread: the scenario's goal is a position, which has no orientation "
                          "to spread; it is ignored", stacklevel=3)
            self.orientation_spread = 0.0
        if rotation_spread > 0 and all(o.kind in _ROUND for o in problem.scene.obstacles):
            warnings.warn("obstacle_rotation_spread: the scenario has no box or cylinder to turn; it is ignored",
                          stacklevel=3)
        self.nominal = self._task(problem.goal.copy(), problem.obstacle_centres(), _references(problem.scaling),
                                  problem.initial_x.copy(), problem.obstacle_rotations(), problem.goal_rotation)

    def _task(self, goal, centres, references, initial_x, rotations, goal_rotation, redraws: int = 0,
              fallback: bool = False) -> Task:
        observation = self._observation(goal, centres, rotations, goal_rotation)
        action = self.problem.layout.encode(initial_x).astype(np.float32)
        return Task(goal, centres, references, initial_x, observation, action, rotations, goal_rotation, redraws,
                    fallback)

    def _offset(self, rng: np.random.Generator, spread: float) -> np.ndarray:
        offset = rng.uniform(-spread, spread, 3)
        if self.problem.planar:
            offset[2] = 0.0
        return offset

    def _obstacle_poses(self, rng: np.random.Generator, options: Mapping) -> tuple[np.ndarray, np.ndarray]:
        nominal, count = self.nominal, len(self.nominal.centres)
        centres, rotations = nominal.centres.copy(), nominal.rotations.copy()
        if self.obstacle_spread > 0:
            centres = centres + np.array([self._offset(rng, self.obstacle_spread) for _ in range(count)]).reshape(-1, 3)
        if self.rotation_spread > 0:
            turns = np.array([self._turn(rng) for _ in range(count)]).reshape(-1, 3)
            for k, obstacle in enumerate(self.problem.scene.obstacles):
                if obstacle.kind not in _ROUND:
                    rotations[k] = scipy_rotation().from_rotvec(turns[k]).as_matrix() @ rotations[k]
        if "obstacles" in options:
            centres = _vectors("reset options: obstacles", options["obstacles"], count)
        if "obstacle_orientations" in options:
            rotations = _quaternions("reset options: obstacle_orientations", options["obstacle_orientations"], count)
        return centres, rotations

    def _turn(self, rng: np.random.Generator) -> np.ndarray:
        """An obstacle's rotation vector (world axes): uniform in [-s, s] per axis, z alone for planar arms."""
        turn = rng.uniform(-self.rotation_spread, self.rotation_spread, 3)
        if self.problem.planar:
            turn[:2] = 0.0
        return turn

    def draw(self, rng: np.random.Generator, options: Mapping | None = None) -> Task:
        """The next task from ``rng``; ``options`` may fix ``goal``, ``goal_orientation`` (a unit
        quaternion x, y, z, w), ``obstacles`` (centres) and ``obstacle_orientations`` (quaternions)."""
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"reset options: unknown key {unknown[0]!r}; choose from {list(RESET_OPTIONS)}")
        if "goal_orientation" in options and self.problem.goal_rotation is None:
            raise ValueError("reset options: goal_orientation: the scenario's goal is a position, "
                             "it has no orientation")
        nominal = self.nominal
        if not (options or self.obstacle_spread or self.rotation_spread or self.goal_spread
                or self.orientation_spread):
            return nominal
        centres, rotations = self._obstacle_poses(rng, options)
        if "goal" in options or "goal_orientation" in options:
            goal = nominal.goal
            if "goal" in options:
                goal = _vectors("reset options: goal", [options["goal"]], 1)[0]
            goal_rotation = nominal.goal_rotation
            if "goal_orientation" in options:
                goal_rotation = _quaternions("reset options: goal_orientation", [options["goal_orientation"]], 1)[0]
            try:
                return self._planned(goal, goal_rotation, centres, rotations, 0)
            except ScenarioError:
                raise ValueError("reset options: goal: no IK solution inside the joint limits") from None
        if self.goal_spread == 0 and self.orientation_spread == 0:
            return self._task(nominal.goal, centres, nominal.references, nominal.initial_x, rotations,
                              nominal.goal_rotation)
        for redraws in range(GOAL_DRAWS):
            goal = nominal.goal + self._offset(rng, self.goal_spread) if self.goal_spread > 0 else nominal.goal
            goal_rotation = nominal.goal_rotation
            if self.orientation_spread > 0:
                turn = rng.uniform(-self.orientation_spread, self.orientation_spread, 3)
                goal_rotation = goal_rotation @ scipy_rotation().from_rotvec(turn).as_matrix()
            try:
                return self._planned(goal, goal_rotation, centres, rotations, redraws)
            except ScenarioError:
                continue
        return self._task(nominal.goal, centres, nominal.references, nominal.initial_x, rotations,
                          nominal.goal_rotation, GOAL_DRAWS, True)

    def _planned(self, goal: np.ndarray, goal_rotation: np.ndarray | None, centres: np.ndarray,
                 rotations: np.ndarray, redraws: int) -> Task:
        scaling, initial_x = self.problem.plan(goal, goal_rotation)
        return self._task(goal, centres, _references(scaling), initial_x, rotations, goal_rotation, redraws)

    @property
    def observation_size(self) -> int:
        """The observation's length: the start, the goal (its orientation too, for a pose goal)
        and ``MAX_OBSTACLES`` obstacle rows."""
        pose = 4 if self.problem.goal_rotation is not None else 0
        return self.problem.dof + 3 + pose + MAX_OBSTACLES * OBSTACLE_FEATURES

    def _observation(self, goal: np.ndarray, centres: np.ndarray, rotations: np.ndarray,
                     goal_rotation: np.ndarray | None) -> np.ndarray:
        """``[q0 (n), goal (3), its quaternion (4, pose goals only), MAX_OBSTACLES x (kind, x, y, z,
        sx, sy, sz, qx, qy, qz, qw)]`` as float32 (quaternions with qw >= 0)."""
        features = np.zeros((MAX_OBSTACLES, OBSTACLE_FEATURES))
        quaternions = _canonical(scipy_rotation().from_matrix(rotations.reshape(-1, 3, 3)).as_quat().reshape(-1, 4))
        for row, obstacle, centre, quaternion in zip(features, self.problem.scene.obstacles, centres, quaternions,
                                                     strict=False):
            row[:] = [_KIND_CODES[obstacle.kind], *centre, *obstacle.half_sizes(), *quaternion]
        orientation = [] if goal_rotation is None else _canonical(scipy_rotation().from_matrix(goal_rotation).as_quat())
        return np.concatenate([self.problem.start, goal, orientation, features.ravel()]).astype(np.float32)

    def reset_info(self, task: Task) -> dict[str, Any]:
        """A reset's ``info``: the initial action, and the goal draws when goals are drawn."""
        info: dict[str, Any] = {"initial_action": task.initial_action.copy()}
        if self.goal_spread > 0 or self.orientation_spread > 0:
            info.update(goal_redraws=task.goal_redraws, goal_fallback=task.goal_fallback)
        return info


#: An observation's obstacle kind: 0 is an empty slot.
_KIND_CODES = {"point": 1.0, "sphere": 1.0, "box": 2.0, "cylinder": 3.0}
#: Obstacles a rotation leaves as they are.
_ROUND = ("point", "sphere")


def _canonical(quaternions: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) with w >= 0: one observation per rotation."""
    return np.where(quaternions[..., 3:] < 0, -quaternions, quaternions)


def _rows(what: str, values: Any, count: int, width: int, kind: str, item: str) -> np.ndarray:
    """``values`` as ``count`` rows of ``width`` floats; ValueError says what was expected."""
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what}: must be {kind}") from None
    if array.shape != (count, width):
        raise ValueError(f"{what}: expected {count} {item}, got shape {array.shape}")
    return array


def _quaternions(what: str, values: Any, count: int) -> np.ndarray:
    """``count`` unit quaternions (x, y, z, w) as rotation matrices (count, 3, 3)."""
    array = _rows(what, values, count, 4, "quaternions [x, y, z, w]", "quaternion(s) of 4 numbers")
    norms = np.linalg.norm(array, axis=1) if np.all(np.isfinite(array)) else np.full(count, np.nan)
    if not np.all(np.abs(norms - 1.0) <= QUATERNION_TOLERANCE):
        raise ValueError(f"{what}: not a unit quaternion (norm within {QUATERNION_TOLERANCE:g} of 1)")
    return quaternion_matrix(array)


def _vectors(what: str, values: Any, count: int) -> np.ndarray:
    array = _rows(what, values, count, 3, "numbers (m)", "point(s) of 3 coordinates")
    if not np.all(np.isfinite(array)) or np.any(np.abs(array) > OBSERVATION_BOUND / 2):
        raise ValueError(f"{what}: coordinates must be finite and within ±{OBSERVATION_BOUND / 2:g} m")
    return array


def _references(scaling) -> np.ndarray:
    return np.array([scaling.references[k] for k in CRITERIA])


def _stacked(tasks: list[Task]) -> dict[str, np.ndarray | None]:
    """The tasks' rows as ``evaluate_batch``'s per-row keywords."""
    rows = [t.rows() for t in tasks]
    return {key: None if rows[0][key] is None else np.concatenate([r[key] for r in rows]) for key in rows[0]}


def as_actions(actions: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``actions`` as float64 of exactly ``shape``; ValueError names the expected shape."""
    try:
        array = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"action: expected an array of shape {shape}, got {type(actions).__name__}") from None
    if array.shape != shape:
        raise ValueError(f"action: expected shape {shape}, got {array.shape}")
    return array


def reward_of(cost: np.ndarray | float, reward: str = "cost") -> np.ndarray:
    """The reward of costs f: -f, or -log(1 + min(f, INFEASIBLE_COST)) (``REWARDS``)."""
    cost = np.asarray(cost, dtype=float)
    return -cost if reward == "cost" else -np.log1p(np.minimum(cost, INFEASIBLE_COST))


def out_of_space(actions: np.ndarray) -> None:
    """Warn (gymnasium's logger) when finite actions leave the action box: they are scored clipped to it."""
    if np.any(np.abs(actions[np.isfinite(actions)]) > 1.0):
        logger.warn("action: outside the action space [-1, 1]; it is scored clipped to the box")


def score(problem: Problem, actions: np.ndarray, tasks: list[Task], reward: str = "cost",
          ) -> tuple[np.ndarray, dict, np.ndarray]:
    """Rewards (B,) (``reward_of``), info columns and which rows were finite, for valid actions
    (B, D), each scored on its own task in one batched evaluation.

    The columns are ``BatchEvaluation.columns()`` (the cost-grid metrics) under
    ``metrics``, with ``criteria``, ``scaled`` and ``penalty`` beside them and the
    dense-grid verdict as ``feasible`` (bool) and ``violations`` (lists of names).
    """
    finite = np.all(np.isfinite(actions), axis=1)
    rows = _stacked(tasks)
    batch = problem.evaluate_batch_normalized(np.clip(np.where(finite[:, None], actions, 0.0), -1.0, 1.0), **rows)
    metrics = batch.columns()
    rows.pop("references")
    masks = problem.violations(batch, **rows)
    broken = np.column_stack(list(masks.values()))
    violations = np.empty(len(tasks), dtype=object)
    violations[:] = [[name for name, hit in zip(masks, row, strict=True) if hit] for row in broken.tolist()]
    columns = {"criteria": metrics["criteria"], "scaled": metrics["scaled"], "penalty": metrics["penalty"],
               "metrics": metrics, "feasible": ~broken.any(axis=1), "violations": violations}
    return reward_of(np.where(finite, batch.objective, INFEASIBLE_COST), reward), columns, finite
