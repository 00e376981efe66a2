"""A scenario and a via-point count become an optimisation problem.

``Problem`` owns the scene (built once), the start configuration, the initial
trajectory and the scale references, and evaluates design vectors: cost, criteria,
scaled terms, penalties and the metrics of docs/problem.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import replace
from itertools import product
from typing import NamedTuple

import numpy as np

from viapoint.env.core.evaluator import RawBatch, TrajectoryEvaluator
from viapoint.env.problem.criteria import (
    CRITERIA,
    INFEASIBLE_COST,
    Scaling,
    limit_penalty,
    obstacle_criterion,
    validate_weights,
)
from viapoint.env.problem.evaluation import BatchEvaluation, Evaluation, LazyMetrics
from viapoint.env.problem.gradient import CostTerms, clearance_gradients, design_gradient
from viapoint.env.problem.layout import DesignLayout
from viapoint.env.problem.limits import (
    RATE_STEP,
    ActuatorLimits,
    fastest_rest_to_rest,
    grid_torque_rates,
    relative_excess,
    resolve_limits,
    torque_rates,
)
from viapoint.env.problem.scenario import Scenario, ScenarioError, load_scenario
from viapoint.env.problem.spline import JointSpline
from viapoint.env.problem.verdict import (
    CHECK_INSTANTS,
    RELATIVE_TOLERANCE,
    GoalTolerance,
    Verdict,
    judge,
    orientation_term,
    rotation_angle,
    violation_masks,
    xyz_angles,
)
from viapoint.env.robot.kinematics import ik_solutions
from viapoint.env.robot.model import quaternion_matrix, scipy_rotation
from viapoint.env.robot.scene import Scene

__all__ = ["DEFAULT_WEIGHTS", "FINAL_MODES", "SAMPLES_PER_GAP", "SAMPLES_PER_INTERVAL", "Problem", "cost_grid_samples",
           "robot_and_scene"]

DEFAULT_WEIGHTS = {name: 1.0 for name in CRITERIA}
#: Most IK solutions of the goal kept as candidate final configurations.
_MAX_CANDIDATES = 8
#: How the final configuration enters (see ``Problem``).
FINAL_MODES = ("free", "on-goal")
#: Central-difference step, relative to each variable's range (box units: half of it).
FD_STEP = 1e-6
#: The mesh check asks PyBullet at the samples whose shapes come this close (m) to their closest
#: approach: the fitted hulls are within 5 mm of the meshes, so twice that (see ``_mesh_clearance``).
MESH_CHECK_MARGIN = 0.01
#: The least T_lim, as a share of T_ref: a goal next to the start would otherwise scale the
#: time criterion by a duration near zero.
MIN_LIMITED_SHARE = 0.05
#: Beyond the study's via points, the default cost grid's least samples per knot interval on
#: average, and in the narrowest interval the layout allows.  An optimiser given more via points
#: than the grid resolves finds splines whose power peaks fall between samples (8 via points on
#: the study's 50 samples: BFGS ended at 300x the f3 of its start on the dense grid, docs/problem.md).
SAMPLES_PER_INTERVAL = 16
SAMPLES_PER_GAP = 2


def cost_grid_samples(scenario_samples: int, min_gap: float, via_points: int) -> int:
    """The default cost grid for m via points: the scenario's samples, unless
    ``SAMPLES_PER_INTERVAL (m + 1) + 1`` is more (m >= 3 for the shipped 50); then that many or
    enough for ``SAMPLES_PER_GAP`` in a knot interval ``min_gap`` T wide, whichever is more."""
    average = SAMPLES_PER_INTERVAL * (via_points + 1) + 1
    if average <= scenario_samples:
        return int(scenario_samples)
    return max(average, math.ceil(SAMPLES_PER_GAP / min_gap - 1e-9) + 1)


def robot_and_scene(scenario: Scenario) -> tuple[Scene, TrajectoryEvaluator]:
    """A scenario's PyBullet scene and its kernels (the tool frame as the scenario puts it): all
    a problem's kinematics and geometry, before any planning."""
    robot = scenario.robot_spec()
    scene = Scene(robot, scenario.obstacle_list(), scenario.gravity)
    tool = scenario.ee_offset
    tool_point = scene.ee_offset if tool is None else np.asarray(tool.position, dtype=float)
    tool_rotation = None if tool is None or tool.orientation is None else quaternion_matrix(tool.quaternion())
    evaluator = TrajectoryEvaluator(robot, scene.joint_names, scene.ee_link_name, tool_point, scene.obstacles,
                                    scenario.gravity, scene.actuator_inertia, tool_rotation, scene.friction)
    return scene, evaluator


#: The limits whose excess is read from a peak of the cost grid's summary (the torque rate's: from its secants).
_PEAKED = ("velocity", "acceleration", "jerk", "torque")


class KernelRun(NamedTuple):
    """One kernel call on a batch of design vectors."""

    raw: RawBatch
    times: np.ndarray  # (B, K) knot times
    positions: np.ndarray  # (B, K, n) knot positions
    valid: np.ndarray  # (B,) rows that are trajectories at all
    x: np.ndarray  # (B, D) the design vectors run (invalid rows: a stand-in)


class Problem:
    """The trajectory-optimisation problem of one scenario.

    Args:
        scenario: A ``Scenario`` or the name/path of a scenario file.
        variant: Name of one of the scenario's variants (weights and via points).
        weights: Criterion weights; they override the variant's, key by key.
        via_points: Number of via points (overrides the variant's; default 1).
        samples: Samples N for the cost (default: the scenario's, and at least
            more with more via points than the study's; see ``cost_grid_samples``).
        final: ``"on-goal"`` (default: the design's final configuration is first
            moved onto the goal's inverse-kinematics set by damped Gauss–Newton
            steps, so the position term is met by construction wherever the goal
            is reachable and only the null-space motion is left to optimise: the
            cost is far better conditioned) or ``"free"`` (used as it is; the
            position term alone pulls it to the goal).

    Attributes:
        initial_x: The initial design: the study's clamped cubic from the start to the goal's IK
            solution of least obstacle-free f3 over T_ref (see ``plan``).
        initial_designs: (C, D) the same plan to each of the goal's distinct IK solutions, in
            the order of their obstacle-free f3 (the first is ``initial_x``): starts for a search
            in the other basins of the goal's IK set.

    Raises:
        ScenarioError: If the variant is unknown or the start/goal cannot be reached.
        ValueError: If weights, via_points or samples are out of range.
    """

    def __init__(
        self,
        scenario: Scenario | str,
        *,
        variant: str | None = None,
        weights: Mapping[str, float] | None = None,
        via_points: int | None = None,
        samples: int | None = None,
        final: str = "on-goal",
    ) -> None:
        if final not in FINAL_MODES:
            raise ValueError(f"final: must be one of {list(FINAL_MODES)}, got {final!r}")
        self.final = final
        self.initial_x: np.ndarray | None = None  # planned below; until then no stand-in exists
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        self.variant = variant
        self.weights, m = self._resolve_variant(variant, weights, via_points)
        default = cost_grid_samples(self.scenario.samples, self.scenario.min_gap_fraction, m)
        self.samples = int(default if samples is None else samples)
        if not 3 <= self.samples <= 5000:
            raise ValueError(f"samples: must be between 3 and 5000, got {samples}")
        # What rebuilds this problem elsewhere (worker processes, pickled envs).
        self._arguments = (self.scenario, variant, dict(weights or {}), via_points, samples, final)
        # The dense grid holds the scenario's cost grid, and a coarser cost grid never
        # coarsens it: reported metrics do not depend on the optimiser's sampling.
        # The via-point rule above refines only the cost grid: the dense grid (already 20x the
        # scenario's) resolves the shortest knot interval the layout allows.
        self.dense_samples = (max(samples or 0, self.scenario.samples) - 1) * self.scenario.dense_factor + 1
        self.robot = self.scenario.robot_spec()
        self.scene, self.evaluator = robot_and_scene(self.scenario)
        self._posed: tuple | None = None  # (the scene's obstacles, their centres, rotations)
        self._coefficients: tuple | None = None  # (scaling, weights, weights asked, coefficients)
        self._reach = self.scene.reach()
        self.layout = DesignLayout(
            m, self.scene.joint_limits, self.scenario.duration_range(), self.scenario.min_gap_fraction
        )
        self.held_duration: float | None = None
        self._base: Problem | None = None  # the problem a ``with_via_points`` view shares its scene with
        self.actuator_limits = self._actuator_limits()
        goal = self.scenario.goal
        self.goal = np.asarray(goal.position, dtype=float)
        #: The goal orientation of the tool frame (None: a position goal) and the tolerances.
        self.goal_rotation = None if goal.orientation is None else quaternion_matrix(goal.quaternion())
        self.goal_tolerance = GoalTolerance(self.scenario.position_tolerance, goal.position_tolerance,
                                            goal.orientation_tolerance if self.goal_rotation is not None else None)
        self.start = self._start_configuration()
        self._start_energy = float(self.evaluator.potential_energy(self.start[None])[0])  # the start is fixed
        self.scaling, self.initial_designs = self._plans(self.goal)
        self.initial_x = self.initial_designs[0]
        self.duration_range = self._duration_range()
        self.layout = replace(self.layout, duration_range=self.duration_range)

    # -- set-up -----------------------------------------------------------------------
    def _resolve_variant(self, variant, weights, via_points) -> tuple[dict[str, float], int]:
        base_weights, base_m = dict(DEFAULT_WEIGHTS), 1
        if variant is not None:
            if variant not in self.scenario.variants:
                raise ScenarioError(
                    f"variant: {variant!r} is not a variant of {self.scenario.name!r}; "
                    f"choose from {sorted(self.scenario.variants)}"
                )
            chosen = self.scenario.variants[variant]
            base_weights, base_m = dict(chosen.weights), chosen.via_points
        merged = validate_weights({**base_weights, **(weights or {})})
        m = base_m if via_points is None else int(via_points)
        if not 0 <= m <= 20:
            raise ValueError(f"via_points: must be between 0 and 20, got {via_points}")
        return merged, m

    def _duration_range(self) -> tuple[float, float]:
        """The bounds of the duration T: the scenario's ``duration_bounds`` where it gives them;
        else up to 2 T_ref, and from half of T_ref or, on an arm with velocity or acceleration
        limits, from half the least time those limits allow between the start and the initial
        plan's final configuration (``limits.fastest_rest_to_rest``) where that is less.  The
        study's arms, without limits, keep its box [0.5, 2] T_ref; an arm with limits is held
        to them by the penalty and the verdict, not by T_ref."""
        low, high = self.scenario.duration_range()
        if self.scenario.duration_bounds is not None:
            return low, high
        limited = self.limited_duration(self.initial_x[-self.dof:])
        return (low, high) if limited is None else (0.5 * limited, high)

    def limited_duration(self, final: np.ndarray) -> float | None:
        """T_lim: the least time the velocity and acceleration limits allow from the start to
        ``final`` (``limits.fastest_rest_to_rest``), at most T_ref and at least
        ``MIN_LIMITED_SHARE`` of it; None on an arm without either limit."""
        fastest = fastest_rest_to_rest(np.asarray(final) - self.start, self.actuator_limits["velocity"],
                                       self.actuator_limits["acceleration"])
        if fastest is None:
            return None
        reference = self.scenario.reference_duration
        return float(np.clip(fastest, MIN_LIMITED_SHARE * reference, reference))

    def time_scale(self, final: np.ndarray) -> float:
        """The duration the time criterion is scaled by (f2⁰ is its square): T_lim on an arm with
        velocity or acceleration limits, where plans end near it, not near T_ref, so that time
        weighs as much against the other criteria there as the study's T_ref does on its arms
        without limits (which keep T_ref: the study unchanged)."""
        limited = self.limited_duration(final)
        return self.scenario.reference_duration if limited is None else limited

    def _actuator_limits(self) -> ActuatorLimits:
        """The limits applied and their sources (``limits.resolve_limits``)."""
        chosen = self.scenario.variants.get(self.variant) if self.variant is not None else None
        return resolve_limits(self.dof, self.variant, chosen, self.scenario, self.robot.published_limits(),
                              self.robot.limits_source, self.scene.urdf_limits, self.scene.urdf_name)

    @property
    def dof(self) -> int:
        return self.scene.dof

    @property
    def planar(self) -> bool:
        """True for DH arms whose axes are all z (alpha = d = 0): they move in the x-y plane."""
        return self.robot.planar

    def retarget(self, goal: np.ndarray, rotation: np.ndarray | None = None) -> None:
        """Move the goal (and turn a pose goal's tool frame to ``rotation``, (3, 3)) and plan
        the initial trajectory and scale references anew.

        Raises:
            ScenarioError: If the new goal has no IK solution inside the limits
                (the problem is left unchanged).
            ValueError: If ``rotation`` is given for a position goal.
        """
        goal = np.asarray(goal, dtype=float)
        rotation = self._goal_rotations(None if rotation is None else np.asarray(rotation, dtype=float))
        self.scaling, self.initial_designs = self._plans(goal, rotation)
        self.initial_x = self.initial_designs[0]
        self.goal, self.goal_rotation = goal, rotation

    def hold_duration(self, duration: float | None) -> None:
        """Hold the total duration T at ``duration`` (the points of an epsilon-constraint front;
        T stays in the design vector, fixed), or let it range over ``duration_range``
        again (None).  The scale references do not change, so costs stay comparable."""
        if duration is None:
            bounds = self.duration_range
        elif not (np.isfinite(duration) and duration > 0):
            raise ValueError(f"duration: must be a positive number of seconds, got {duration}")
        else:
            bounds = (float(duration), float(duration))
        self.layout = replace(self.layout, duration_range=bounds)
        self.held_duration = duration

    def with_via_points(self, via_points: int) -> Problem:
        """This problem on ``via_points`` via points: the same scene, kernels, goal, limits, duration
        range and scale references (so its costs compare with this one's), its own layout, cost
        grid (unless ``samples`` was given) and initial design (the same trajectory).  It shares
        this problem's PyBullet client: closing it closes nothing, and it is used while this one
        is open."""
        if not 0 <= via_points <= 20:
            raise ValueError(f"via_points: must be between 0 and 20, got {via_points}")
        view = object.__new__(Problem)  # copy.copy would pickle it: a new scene
        view.__dict__.update(self.__dict__)
        view._base = self
        view.layout = replace(self.layout, via_points=int(via_points))
        samples = self._arguments[4]
        view.samples = int(samples if samples is not None else
                           cost_grid_samples(self.scenario.samples, self.scenario.min_gap_fraction, via_points))
        view.initial_designs = np.array([view._initial_design(x[-self.dof:]) for x in self.initial_designs])
        view.initial_x = view.initial_designs[0]
        return view

    @property
    def limits(self) -> np.ndarray:
        return self.scene.joint_limits

    def end_effector(self, q: np.ndarray) -> np.ndarray:
        """End-effector position at configuration ``q`` (double precision forward kinematics)."""
        return self.evaluator.end_effector(np.asarray(q, dtype=float))[0]

    def _ik(self, target: np.ndarray, extra_seeds: list[np.ndarray], wanted: int | None = None) -> list[np.ndarray]:
        centre, radius = self._reach
        # beyond the ball (from PyBullet's float32 frames, so with a margin far above their error
        # and IK's 1e-9 m acceptance) no seed can get there
        if np.linalg.norm(target - centre) > radius + 1e-4:
            return []
        lo, hi = self.limits[:, 0], self.limits[:, 1]
        if self.dof <= 3:
            grid = [np.linspace(a, b, 6)[1:-1] for a, b in zip(lo, hi, strict=True)]
            seeds = [np.array(s) for s in product(*grid)]
        else:
            rng = np.random.default_rng(0)
            seeds = list(rng.uniform(lo, hi, size=(24, self.dof)))
        return ik_solutions(self.evaluator.end_effector, target, self.limits, np.array(extra_seeds + seeds),
                            wanted=wanted)

    def _start_configuration(self) -> np.ndarray:
        start = self.scenario.start
        if start.configuration is not None:
            q = np.asarray(start.configuration, dtype=float)
            if q.shape != (self.dof,):
                raise ScenarioError(f"start.configuration: needs {self.dof} values, got {q.size}")
            if np.any(q < self.limits[:, 0]) or np.any(q > self.limits[:, 1]):
                raise ScenarioError("start.configuration: outside the joint limits")
            return q
        branch = np.asarray(start.branch or [0] * self.dof)
        if branch.shape != (self.dof,):
            raise ScenarioError(f"start.branch: needs {self.dof} signs, got {branch.size}")
        target = np.asarray(start.position, dtype=float)
        matching = [q for q in self._ik(target, []) if np.all(np.sign(q) * branch >= 0)]
        if not matching:
            raise ScenarioError(
                "start.position: no inverse-kinematics solution on that branch inside the limits"
            )
        # Several seeds can land on the same branch; the one nearest zero is canonical.
        return min(matching, key=lambda q: float(np.linalg.norm(q)))

    def _initial_design(self, final: np.ndarray) -> np.ndarray:
        reference = self.scenario.reference_duration
        spline = JointSpline(np.array([0.0, reference]), np.vstack([self.start, final]))
        m = self.layout.via_points
        times = np.arange(1, m + 1) * reference / (m + 1)
        vias = spline.sample(times).q.reshape(m, self.dof)
        return self.layout.join(times, vias, reference, final)

    def plan(self, goal: np.ndarray, rotation: np.ndarray | None = None) -> tuple[Scaling, np.ndarray]:
        """Scale references and the initial design for ``goal`` (and the tool frame's goal
        ``rotation``, (3, 3), for a pose goal; default: the scenario's), as the study plans them.

        The study plans its initial trajectory in the unrestricted (obstacle-free)
        workspace: the clamped cubic from the start to an IK solution of the goal
        over the reference duration.  All candidates share T and reach the goal,
        so the cheapest obstacle-free one is the one of lowest power criterion f3.
        It does not depend on the weights, so every variant shares it.
        """
        scaling, designs = self._plans(goal, rotation)
        return scaling, designs[0]

    def _plans(self, goal: np.ndarray, rotation: np.ndarray | None = None) -> tuple[Scaling, np.ndarray]:
        """``plan``'s scale references, and its initial designs (C, D) to each of the goal's
        distinct IK solutions, by their obstacle-free f3, least first: the first is ``plan``'s
        (the others start a search in the other basins of the goal's IK set, ``initial_designs``)."""
        rotation = self._goal_rotations(rotation)
        seeds = [self.start]
        if self.scenario.goal.ik_seed is not None:
            hint = np.asarray(self.scenario.goal.ik_seed, dtype=float)
            if hint.shape != (self.dof,):
                raise ScenarioError(f"goal.ik_seed: needs {self.dof} values, got {hint.size}")
            seeds.append(hint)
        finals = self.goal_configurations(goal, rotation, seeds)
        if not len(finals):
            raise ScenarioError("goal: no inverse-kinematics solution inside the joint limits")
        designs = np.array([self._initial_design(q) for q in finals])
        run = self._run(designs, self.samples, 1, goals=goal, goal_rotations=rotation)
        powers = self._measure(run, goal, rotation)[0]["power"]
        order = np.argsort(powers, kind="stable")
        best = int(order[0])
        references = {
            "obstacle": 1.0 / self.scenario.clearance_ref**2,
            "time": self.time_scale(designs[best][-self.dof:]) ** 2,
            "power": float(powers[best]) or 1.0,
            "position": self.goal_tolerance.position_scale**2,
        }
        return Scaling(self.weights, references), designs[order]

    def goal_configurations(self, goal: np.ndarray, rotation: np.ndarray | None = None,
                            seeds: Sequence[np.ndarray] = (), wanted: int | None = _MAX_CANDIDATES) -> np.ndarray:
        """Distinct inverse-kinematics solutions (C, n) of ``goal`` (and, for a pose goal, the tool
        frame's ``rotation``) inside the joint limits, from ``seeds`` and the problem's own; the
        obstacles are not asked (C may be 0)."""
        finals = self._ik(np.asarray(goal, dtype=float), [np.asarray(q, dtype=float) for q in seeds], wanted)
        if rotation is not None and finals:  # on to the pose: the position solutions are its seeds
            finals = [q for q in self._project(np.array(finals).reshape(-1, self.dof), goal, rotation)
                      if self._pose_reached(q, goal, rotation)]
        return np.array(finals, dtype=float).reshape(-1, self.dof)

    # -- evaluation -------------------------------------------------------------------
    def spline(self, x: np.ndarray) -> JointSpline:
        """The joint trajectory of a (valid) physical design vector."""
        self.layout.validate(x)
        return JointSpline(*self.layout.knots(x, self.start))

    def obstacle_centres(self) -> np.ndarray:
        """Where the obstacles are now, (K, 3) (read-only)."""
        return self._obstacle_poses_now()[0]

    def obstacle_rotations(self) -> np.ndarray:
        """How the obstacles are turned now, (K, 3, 3): world from each one's frame (read-only)."""
        return self._obstacle_poses_now()[1]

    def _obstacle_poses_now(self) -> tuple[np.ndarray, np.ndarray]:
        """The obstacles' centres and rotations, formed again only when the scene's obstacles are
        another tuple (``Scene.move_obstacle`` makes a new one): every evaluation asks."""
        obstacles = self.scene.obstacles
        if self._posed is None or self._posed[0] is not obstacles:
            centres = np.array([o.position for o in obstacles], dtype=float).reshape(-1, 3)
            rotations = quaternion_matrix(np.array([o.orientation for o in obstacles], dtype=float).reshape(-1, 4))
            centres.flags.writeable = rotations.flags.writeable = False
            self._posed = (obstacles, centres, rotations)
        return self._posed[1], self._posed[2]

    def _goal_rotations(self, rotations: np.ndarray | None, rows: int | None = None) -> np.ndarray | None:
        """The tool frame's goal rotations, (3, 3) or (rows, 3, 3): the given ones, else the
        scenario's; None for a position goal (which refuses rotations)."""
        if rotations is None:
            rotations = self.goal_rotation
        elif self.goal_rotation is None:
            raise ValueError("goal rotations: the scenario's goal is a position, it has no orientation")
        if rotations is None or rows is None:
            return rotations
        return np.broadcast_to(rotations, (rows, 3, 3))

    def design(self, X: np.ndarray, goals: np.ndarray | None = None,
               goal_rotations: np.ndarray | None = None) -> np.ndarray:
        """The design vector(s) as evaluated: with ``final="on-goal"`` the final configuration
        moved onto the goal's IK set (per row: ``goals`` (B, 3), ``goal_rotations`` (B, 3, 3)),
        otherwise X itself."""
        if self.final == "free":
            return X
        X = np.array(X, dtype=float)
        rows = np.atleast_2d(X)
        finite = np.all(np.isfinite(rows), axis=-1)
        goal = np.broadcast_to(self.goal if goals is None else goals, (len(rows), 3))
        rotations = self._goal_rotations(goal_rotations, len(rows))
        rows[finite, -self.dof :] = self._project(rows[finite, -self.dof :], goal[finite],
                                                  None if rotations is None else rotations[finite])
        return rows.reshape(X.shape)

    def _project(self, configurations: np.ndarray, goals: np.ndarray,
                 rotations: np.ndarray | None = None) -> np.ndarray:
        """Configurations (B, n) moved onto the goal's IK set: the position's, or the pose's
        (the tool frame at ``rotations``, (3, 3) or (B, 3, 3); default: the scenario's)."""
        goals = np.broadcast_to(goals, (len(configurations), 3))
        rotations = self._goal_rotations(rotations)
        if rotations is None:
            return self.evaluator.project_on_goal(configurations, goals, self.limits)
        return self.evaluator.project_on_pose(configurations, goals, rotations, self.limits)

    def _pose_reached(self, q: np.ndarray, goal: np.ndarray, rotation: np.ndarray) -> bool:
        """Whether configuration q puts the tool on the goal pose (1e-6 m, 1e-6 rad)."""
        tool = self.evaluator.tool_rotations(q[None])[0]
        angle = rotation_angle(rotation.T @ tool)
        return bool(np.linalg.norm(self.end_effector(q) - goal) < 1e-6 and angle < 1e-6)

    def _run(self, X: np.ndarray, samples: int, oversampling: int, centres: np.ndarray | None = None,
             goals: np.ndarray | None = None, designed: bool = False, rotations: np.ndarray | None = None,
             goal_rotations: np.ndarray | None = None, measure_obstacles: bool = True) -> KernelRun:
        """The kernel on the valid rows of X (invalid rows run the initial design instead);
        ``designed`` says X already went through ``design``; obstacle ``centres`` (B, K, 3) and
        ``rotations`` (B, K, 3, 3) default to where the obstacles are now (``measure_obstacles``:
        see ``evaluate_batch``)."""
        X = X if designed else self.design(X, goals, goal_rotations)
        finite = np.all(np.isfinite(X), axis=1)
        times, positions = self.layout.knots_batch(np.where(finite[:, None], X, 0.0), self.start)
        # rows that are trajectories at all: finite, knot times increasing, T > 0
        valid = finite & np.all(np.diff(times, axis=1) > 0, axis=1)
        if not valid.all():
            stand_in = self.initial_x if self.initial_x is not None else X[np.argmax(valid)]
            X = np.where(valid[:, None], X, stand_in)
            times, positions = self.layout.knots_batch(X, self.start)
        centres, rotations = self._obstacle_poses(X.shape[0], centres, rotations)
        raw = self.evaluator.run(times, positions, samples, oversampling, centres, rotations, measure_obstacles)
        return KernelRun(raw, times, positions, valid, X)

    def _obstacle_poses(self, rows: int, centres: np.ndarray | None,
                        rotations: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Per-row obstacle centres (rows, K, 3) and rotations (rows, K, 3, 3), defaulting to now's."""
        count = len(self.scene.obstacles)
        centres = self.obstacle_centres() if centres is None else np.asarray(centres)
        rotations = self.obstacle_rotations() if rotations is None else np.asarray(rotations)
        return _per_row(centres, rows, (count, 3)), _per_row(rotations, rows, (count, 3, 3))

    def _measure(self, run: KernelRun, goals: np.ndarray | None = None, goal_rotations: np.ndarray | None = None):
        """Criteria, limit excesses and metric arrays of a kernel run (``goals`` (B, 3) and
        ``goal_rotations`` (B, 3, 3) per row; default: the problem's)."""
        raw, times, positions = run.raw, run.times, run.positions
        summary = self.evaluator.summarize(raw, times, positions)
        offsets = raw.end_effector - (self.goal if goals is None else goals)
        ee_error = np.linalg.norm(offsets, axis=-1)
        duration = times[:, -1]
        positioning, relative = ee_error**2, None  # relative: R_goal^T R_tool, for a pose goal
        goal_rotations = self._goal_rotations(goal_rotations, len(times))
        if goal_rotations is not None:
            relative = np.einsum("bji,bjk->bik", goal_rotations, self.evaluator.tool_rotations(positions[:, -1]))
            positioning = positioning + self.goal_tolerance.orientation_weight * orientation_term(relative)
        criteria = {
            "obstacle": obstacle_criterion(summary.clearances, self.scenario.safety_distance),
            "time": duration**2,
            "power": summary.power_sq,
            "position": positioning,
        }
        lo, hi = self.limits[:, 0], self.limits[:, 1]
        excess = {"joint": np.maximum(np.maximum(summary.highest - hi, lo - summary.lowest), 0.0)}
        peaks = {"velocity": summary.top_speed, "acceleration": summary.top_acceleration, "jerk": summary.top_jerk,
                 "torque": summary.peak_torque}
        for name in self.actuator_limits.applied():
            if name in _PEAKED:
                excess[name] = relative_excess(peaks[name], self.actuator_limits[name])
        if self.actuator_limits["torque_rate"] is not None:  # the penalty's; the verdict's: ``_check_torque``
            secants = np.abs(grid_torque_rates(raw.torque, raw.t)).max(axis=-2)
            excess["torque_rate"] = relative_excess(secants, self.actuator_limits["torque_rate"])
        metrics = LazyMetrics(lambda: self._metrics(summary, positions[:, -1], duration, offsets, ee_error, relative,
                                                    excess))
        return criteria, excess, metrics

    def _metrics(self, summary, finals: np.ndarray, duration: np.ndarray, offsets: np.ndarray, ee_error: np.ndarray,
                 relative: np.ndarray | None, excess: dict) -> dict:
        """The metric arrays of ``_measure``'s batch (formed when first read: most evaluations of a
        run are only scored)."""
        work = summary.energy
        # rest to rest, the work is the potential-energy change plus what friction dissipates
        # (>= 0: tau_f qd >= 0), so by Cauchy-Schwarz f3 >= (sum_i int |u_i qd_i| dt)^2 / (n T)
        # >= dPE^2 / (n T), or with friction only max(dPE, 0)^2 / (n T)
        lift = self.evaluator.potential_energy(finals) - self._start_energy
        bound = (np.maximum(lift, 0.0) if self.scene.friction.any else lift)**2 / (self.dof * duration)
        metrics = {
            "duration_s": duration,
            "energy_J": work,
            "mean_power_W": work / duration,
            "peak_power_W": summary.peak_power,
            "peak_torque_Nm": summary.peak_torque,
            "peak_velocity_rad_s": summary.top_speed,
            "peak_acceleration_rad_s2": summary.top_acceleration,
            "peak_jerk_rad_s3": summary.top_jerk,
            "clearance_m": summary.clearance,
            "collision": summary.clearance < 0,
            "ee_error_m": ee_error,
            "ee_axis_error_m": np.abs(offsets),
            "joint_limit_violation_rad": excess["joint"].max(axis=1),
            "potential_energy_change_J": lift,
            "f3_lower_bound": bound,
            "f3_over_bound": np.divide(summary.power_sq, bound, out=np.full_like(bound, np.nan), where=bound > 0),
        }
        for name in self.actuator_limits.applied():
            if name in _PEAKED:
                metrics[f"{name}_limit_violation"] = excess[name].max(axis=1)
        axis_angles = None
        if relative is not None:
            axis_angles = xyz_angles(relative)
            metrics["ee_orientation_error_rad"] = rotation_angle(relative)
            metrics["ee_axis_orientation_error_rad"] = axis_angles
        metrics["goal_error_ratio"] = self.goal_tolerance.error_ratio(offsets, axis_angles)
        return metrics

    def coefficients(self, weights: Mapping[str, float] | None = None, references=None) -> np.ndarray:
        """Scale coefficients c_i = a_i / f_i^0 in criterion order, (4,) or (B, 4) for per-row references."""
        # every evaluation and gradient asks: the last answer on the problem's references is kept
        # (read-only), for the same weights and the same ``Scaling`` (a new plan makes a new one)
        key = (self.scaling, self.weights, None if weights is None else tuple(weights.items()))
        kept = self._coefficients
        if references is None and kept is not None and kept[0] is key[0] and kept[1] is key[1] \
                and kept[2] == key[2]:
            return kept[3]
        a = np.array([(self.weights if weights is None else validate_weights(weights))[k] for k in CRITERIA])
        f0 = references if references is not None else self.scaling.references
        f0 = np.array([f0[k] for k in CRITERIA]) if isinstance(f0, Mapping) else f0
        value = a / f0
        if references is None:
            value.flags.writeable = False
            self._coefficients = (*key, value)
        return value

    def evaluate_batch(
        self,
        X: np.ndarray,
        samples: int | None = None,
        oversampling: int | None = None,
        *,
        weights: Mapping[str, float] | None = None,
        goals: np.ndarray | None = None,
        goal_rotations: np.ndarray | None = None,
        centres: np.ndarray | None = None,
        rotations: np.ndarray | None = None,
        references: np.ndarray | None = None,
        mesh_check: bool = False,
        measure_obstacles: bool = True,
    ) -> BatchEvaluation:
        """Cost, criteria and cost-grid metrics of B physical design vectors X (B, D) in one call.

        Rows that are not trajectories (not finite, knot times not increasing)
        score ``INFEASIBLE_COST`` (see ``valid``); rows outside the box are
        evaluated as they are (their limit excess is penalised).  ``goals`` (B, 3),
        ``goal_rotations`` (B, 3, 3; pose goals), obstacle ``centres`` (B, K, 3) and
        ``rotations`` (B, K, 3, 3) and ``references`` (B, 4) give each row its own task;
        ``weights`` replaces the problem's weights.  ``mesh_check`` adds
        ``mesh_clearance_m``: PyBullet's closest-point distance to the collision meshes
        on the same samples (the cost, ``clearance_m`` and the verdict use the hot path's
        shapes, which are never farther than the meshes; this is the independent check).
        Without ``measure_obstacles`` no distance is computed, which only a cost that prices the
        obstacles at nothing may ask (``weights`` with ``obstacle: 0``): the obstacle criterion
        and ``clearance_m`` then read as with no obstacles, the cost is the same to the bit.
        """
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if X.shape[1] != self.layout.size:
            raise ValueError(f"design vectors: expected {self.layout.size} values per row, got {X.shape[1]}")
        coefficients = np.broadcast_to(self.coefficients(weights, references), (X.shape[0], len(CRITERIA)))
        if not measure_obstacles and (mesh_check or np.any(coefficients[:, 0] != 0.0)):
            raise ValueError("measure_obstacles: only a cost that prices the obstacles at 0 may skip them")
        run = self._run(X, samples or self.samples, oversampling or self.scenario.collision_oversampling, centres,
                        goals, rotations=rotations, goal_rotations=goal_rotations,
                        measure_obstacles=measure_obstacles)
        criteria, excess, metrics = self._measure(run, goals, goal_rotations)
        if mesh_check:
            metrics["mesh_clearance_m"] = self._mesh_clearance(self._fine_configurations(run), centres, rotations,
                                                               run.raw.distances)
            self._check_torque(run, metrics, np.arange(len(X)))
        scaled = {
            k: np.where(coefficients[:, i] != 0.0, coefficients[:, i] * criteria[k], 0.0)
            for i, k in enumerate(CRITERIA)
        }
        penalty = limit_penalty(excess.values())
        objective = sum(scaled.values()) + penalty
        objective = np.where(np.isfinite(objective) & run.valid, objective, INFEASIBLE_COST)
        return BatchEvaluation(objective, criteria, scaled, penalty, metrics, run.valid, run.raw, run.x)

    def _check_torque(self, run: KernelRun, metrics: dict, rows: np.ndarray) -> None:
        """Raise the rows' ``peak_torque_Nm`` to their peaks on the limit check's ``CHECK_INSTANTS``
        equally spaced instants and the knots (where the jerk, so the torque's slope, jumps: their
        union with the run's samples), and the torque-limit excess with them; where the torque rate
        is limited, its peaks ``peak_torque_rate_Nm_s`` there (a one-sided difference, also just
        before each knot, where the torque peaks are read too) and its excess (rows not checked: nan,
        which no verdict reads as broken)."""
        peaks = metrics["peak_torque_Nm"]
        rate_limit = self.actuator_limits["torque_rate"]
        rates = np.full(peaks.shape, np.nan)
        for b in rows:
            duration = run.times[b, -1]
            spline = JointSpline(run.times[b], run.positions[b])

            def torque_at(t: np.ndarray, spline=spline) -> np.ndarray:
                motion = spline.sample(t)
                return self.evaluator.torques(motion.q, motion.qd, motion.qdd)

            instants = np.union1d(np.linspace(0.0, duration, CHECK_INSTANTS), run.times[b])
            if rate_limit is None:
                peaks[b] = np.maximum(peaks[b], np.abs(torque_at(instants)).max(axis=0))
                continue
            # the rates' own instants hold the peaks' (and a few more, as valid): one torque evaluation for both
            before = np.maximum(run.times[b] - 2 * RATE_STEP * duration, 0.0)
            points = np.union1d(instants, before)
            torques = torque_at(points)
            peaks[b] = np.maximum(peaks[b], np.abs(torques).max(axis=0))
            rates[b] = np.abs(torque_rates(torque_at, points, duration, torques)).max(axis=0)
        limit = self.actuator_limits["torque"]
        if limit is not None:
            metrics["torque_limit_violation"] = relative_excess(peaks, limit).max(axis=1)
        if rate_limit is not None:
            metrics["peak_torque_rate_Nm_s"] = rates
            metrics["torque_rate_limit_violation"] = relative_excess(rates, rate_limit).max(axis=1)

    @staticmethod
    def _fine_configurations(run: KernelRun) -> np.ndarray:
        """The configurations (B, F, n) of the fine grid, where the kernel took the distances
        (the cost grid's samples with ``oversampling - 1`` more in each interval)."""
        fine = np.linspace(0.0, 1.0, run.raw.distances.shape[1])
        return np.array([JointSpline(times, positions).sample(times[-1] * fine).q
                         for times, positions in zip(run.times, run.positions, strict=True)])

    def _mesh_clearance(self, qs: np.ndarray, centres: np.ndarray | None,
                        rotations: np.ndarray | None = None, shapes: np.ndarray | None = None) -> np.ndarray:
        """PyBullet's smallest distance from the meshes to any obstacle over each candidate's
        samples qs (B, S, n); nan without obstacles.  The scene's obstacles stay where they are
        unless ``centres`` (B, K, 3) or ``rotations`` (B, K, 3, 3) move them (then they are put back).

        With ``shapes`` (B, S, K), the hot path's distances at each sample, PyBullet is asked
        only where those come within ``MESH_CHECK_MARGIN`` of their closest approach: the shapes
        contain the meshes, so a sample farther than that has its meshes farther too, and the
        minimum is the same as over every sample.  Should the meshes there be farther than the
        margin (the shapes' containment not holding), every sample is asked."""
        if not self.scene.obstacles:
            return np.full(len(qs), np.nan)
        home = self.scene.obstacles
        moved = centres is not None or rotations is not None
        centres, rotations = self._obstacle_poses(len(qs), centres, rotations)
        quaternions = scipy_rotation().from_matrix(rotations.reshape(-1, 3, 3)).as_quat()
        quaternions = quaternions.reshape((*rotations.shape[:2], 4))
        out = np.empty(len(qs))
        try:
            for b, q in enumerate(qs):
                if moved:
                    for k in range(len(home)):
                        self.scene.move_obstacle(k, centres[b, k], quaternions[b, k])
                out[b] = self._mesh_minimum(q, None if shapes is None else shapes[b])
        finally:
            if moved:
                for k, obstacle in enumerate(home):
                    self.scene.move_obstacle(k, obstacle.position, obstacle.orientation)
        return out

    def _mesh_minimum(self, q: np.ndarray, shapes: np.ndarray | None) -> float:
        """PyBullet's smallest distance over the samples q (S, n), asked where ``shapes`` (S, K) say it can be."""
        if shapes is not None and shapes.size and np.all(np.isfinite(shapes)):
            shapes = shapes.min(axis=1)
            within = shapes.min() + MESH_CHECK_MARGIN
            nearest = self.scene.distances(q[shapes <= within]).min()
            if nearest <= within:
                return float(nearest)
        return float(self.scene.distances(q).min())

    def evaluate_batch_normalized(self, Z: np.ndarray, *, clip: bool = True, **kwargs) -> BatchEvaluation:
        """``evaluate_batch`` for points of the normalised [-1, 1] box (rows that are not finite score infeasible)."""
        Z = np.atleast_2d(np.asarray(Z, dtype=float))
        finite = np.all(np.isfinite(Z), axis=1)
        X = self.layout.decode(np.where(finite[:, None], Z, 0.0), clip=clip)
        X[~finite] = np.nan
        return self.evaluate_batch(X, **kwargs)

    def evaluate(
        self,
        x: np.ndarray,
        samples: int | None = None,
        oversampling: int | None = None,
        *,
        weights: Mapping[str, float] | None = None,
    ) -> Evaluation:
        """Cost and metrics of physical design vector ``x`` on ``samples`` instants.

        Obstacle distances use a grid ``oversampling`` times finer (default: the
        scenario's ``collision_oversampling``).  ``weights`` replaces the problem's
        weights for this evaluation (the scale references stay those of the
        initial trajectory).

        Raises:
            ValueError: If ``x`` is not finite or not a valid design (the message
                names the variable).
        """
        x = np.asarray(x, dtype=float)
        self.layout.validate(x)
        return self.evaluate_batch(x[None], samples, oversampling, weights=weights).item(0)

    def evaluate_normalized(self, z: np.ndarray, **kwargs) -> Evaluation:
        """``evaluate`` for a point of the normalised [-1, 1] box."""
        return self.evaluate(self.layout.decode(z), **kwargs)

    def report(self, x: np.ndarray) -> Evaluation:
        """``evaluate`` on the dense grid (``dense_factor`` times finer than the cost grid, which it
        contains), with PyBullet's mesh check beside (``mesh_clearance_m``) and the torques on the
        limit check's ``CHECK_INSTANTS`` instants: the metrics a result reports."""
        x = np.asarray(x, dtype=float)
        self.layout.validate(x)
        return self.evaluate_batch(x[None], self.dense_samples, 1, mesh_check=True).item(0)

    def judge(self, dense: Evaluation, cost_grid: Evaluation | None = None) -> Verdict:
        """The verdict (see ``verdict``) of a report, told by the cost grid's view where given."""
        return judge(dense.metrics, self.goal_tolerance,
                     None if cost_grid is None else cost_grid.metrics, self.samples, self.actuator_limits)

    def violations(self, batch: BatchEvaluation, *, goals: np.ndarray | None = None,
                   goal_rotations: np.ndarray | None = None, centres: np.ndarray | None = None,
                   rotations: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The verdict of an evaluated batch as ``violation_masks``, for the environment's ``info``
        (each row's task as given to ``evaluate_batch``).

        The end-effector error and the joint and velocity limits are exact already;
        a negative clearance on the collision grid (a subset of the dense grid) is a
        collision already. For the other candidates the collision grid is refined to
        the dense grid where the clearance can be negative (``refine_clearance``: exact for DH
        robots; for mesh robots the fitted hulls, which can only err towards
        "collision"); where the scenario has torque limits, or the grids do not nest,
        the whole dense grid is evaluated.  A row within the torque limits on the dense grid
        whose peak, raised by the largest step between two neighbouring dense samples, would
        break one gets the limit check (``CHECK_INSTANTS``); between dense samples a smooth
        torque rises above the higher of them by less than that step.
        """
        metrics = {k: np.array(v, dtype=float) for k, v in batch.metrics.items() if np.ndim(v) == 1}
        obstacles = len(self.scene.obstacles) > 0
        span, grid = self.dense_samples - 1, (self.samples - 1) * self.scenario.collision_oversampling
        row_goals = None if goals is None else np.broadcast_to(goals, (len(batch), 3))
        row_centres, row_rotations = self._obstacle_poses(len(batch), centres, rotations)
        nested = span % grid == 0 and batch.raw.distances.shape[1] == grid + 1
        limits = self.actuator_limits
        if limits["torque"] is not None or limits["torque_rate"] is not None or (obstacles and not nested):
            run = self._run(batch.x, self.dense_samples, 1, row_centres, row_goals, designed=True,
                            rotations=row_rotations)
            measured = self._measure(run, row_goals, goal_rotations)[2]
            near = self._near_torque_limit(run.raw.torque, run.raw.t)
            self._check_torque(run, measured, np.flatnonzero(near & run.valid))
            metrics.update({k: v for k, v in measured.items() if np.ndim(v) == 1})
        elif obstacles:
            # the dense grid nests the collision grid: refine only where the minimum can be
            open_rows = ~(metrics["clearance_m"] < 0)
            if open_rows.any():
                times, positions = self.layout.knots_batch(batch.x[open_rows], self.start)
                raw = batch.raw
                # the verdict asks only whether it is negative: rows that cannot be are not computed
                refined = self.evaluator.refine_clearance(
                    replace(raw, coefficients=raw.coefficients[open_rows], distances=raw.distances[open_rows]),
                    times, positions, span // grid, row_centres[open_rows], below=0.0,
                    rotations=row_rotations[open_rows])
                metrics["clearance_m"][open_rows] = refined.min(axis=1)
        if not obstacles:
            metrics["clearance_m"] = np.full(len(batch), np.nan)
        return violation_masks(metrics, self.goal_tolerance)


    def _near_torque_limit(self, torque: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Which rows of dense-grid torques (B, S, n) at ``times`` (B, S) are within the torque
        limits but could break one between samples, and which could break a torque-rate limit
        (the secants' largest, raised by their largest step; see ``violations``)."""
        near = np.zeros(len(torque), dtype=bool)
        limit, rate_limit = self.actuator_limits["torque"], self.actuator_limits["torque_rate"]
        if limit is not None:
            allowed = limit * (1.0 + RELATIVE_TOLERANCE)
            peak = np.abs(torque).max(axis=1)
            step = np.abs(np.diff(torque, axis=1)).max(axis=1)
            near |= np.any((peak <= allowed) & (peak + step > allowed), axis=1)
        if rate_limit is not None:
            secants = np.diff(torque, axis=1) / np.diff(times, axis=1)[:, :, None]
            rise = np.abs(np.diff(secants, axis=1)).max(axis=1)
            near |= np.any(np.abs(secants).max(axis=1) + rise > rate_limit * (1.0 + RELATIVE_TOLERANCE), axis=1)
        return near

    # -- gradients --------------------------------------------------------------------
    def gradient(self, x: np.ndarray, *, weights: Mapping[str, float] | None = None,
                 method: str = "adjoint") -> tuple[float, np.ndarray]:
        """Objective and gradient at physical design ``x``.

        ``method="adjoint"`` (default) is the exact gradient in reverse mode
        (``gradient.design_gradient``: one evaluation plus its adjoint sweep, whatever
        the number of variables); with ``final="on-goal"`` the projection's Jacobian is
        a central difference of the projection alone (2 n cheap IK solves).
        ``method="central"`` differences the whole cost instead: 2 D + 1 candidates in one
        batch, each variable's step ``FD_STEP`` times its range (``layout.scales``).
        At a design that is not a trajectory the gradient is zero.
        """
        x = np.asarray(x, dtype=float)
        if method == "central":
            steps = FD_STEP * self.layout.scales()
            values = self.evaluate_batch(_central_points(x, steps), weights=weights).objective
            return float(values[0]), _central_gradient(values, steps)
        if method != "adjoint":
            raise ValueError(f"method: must be 'adjoint' or 'central', got {method!r}")
        batch = self.evaluate_batch(x[None], weights=weights)
        return float(batch.objective[0]), self.gradient_at(batch, x, weights=weights)

    def gradient_at(self, batch: BatchEvaluation, x: np.ndarray, *, weights: Mapping[str, float] | None = None,
                    goal: np.ndarray | None = None, goal_rotation: np.ndarray | None = None,
                    centres: np.ndarray | None = None, rotations: np.ndarray | None = None,
                    references: np.ndarray | None = None) -> np.ndarray:
        """The adjoint gradient at physical design ``x`` given ``batch = evaluate_batch(x[None], ...)``
        with the same ``weights``, ``goal`` (3,), ``goal_rotation`` (3, 3), obstacle ``centres``
        (K, 3) and ``rotations`` (K, 3, 3) and ``references`` (4,) (so an optimiser that has
        evaluated x pays only for the adjoint sweep)."""
        if not batch.valid[0] or batch.objective[0] >= INFEASIBLE_COST:
            return np.zeros_like(x)
        goal = self.goal if goal is None else np.asarray(goal, dtype=float)
        goal_rotation = self._goal_rotations(goal_rotation)
        centres, rotations = self._obstacle_poses(1, centres, rotations)
        grad = design_gradient(self._cost_terms(goal_rotation), batch, self.coefficients(weights, references), goal,
                               centres[0], rotations[0])
        if self.final == "on-goal":
            n = self.dof
            grad[-n:] = self._projection_jacobian(x[-n:], goal, goal_rotation).T @ grad[-n:]
        return grad

    def _cost_terms(self, goal_rotation: np.ndarray | None) -> CostTerms:
        return CostTerms(self.evaluator, self.layout, self.start, self.limits, self.actuator_limits,
                         self.scenario.safety_distance, goal_rotation, self.goal_tolerance.orientation_weight)

    def obstacle_clearances(self, batch: BatchEvaluation) -> np.ndarray:
        """(B, K) each obstacle's clearance d_k in an evaluated batch: its refined minimum
        distance on the fine grid (``criteria.refined_minimum``, at most the sampled one), what f1 reads."""
        times, positions = self.layout.knots_batch(batch.x, self.start)
        return self.evaluator.summarize(batch.raw, times, positions).clearances

    def clearance_gradients_normalized(self, batch: BatchEvaluation, z: np.ndarray,
                                       obstacles: Sequence[int]) -> np.ndarray:
        """(len(obstacles), D): the gradients of those obstacles' clearances (``obstacle_clearances``)
        at box point z, given ``batch = evaluate_batch_normalized(z[None], clip=False)``; the
        problem's own goal and obstacles."""
        z = np.asarray(z, dtype=float)
        x = self.layout.decode(z, clip=False)
        centres, rotations = self._obstacle_poses(1, None, None)
        grads = clearance_gradients(self._cost_terms(self.goal_rotation), batch, list(obstacles), centres[0],
                                    rotations[0])
        if self.final == "on-goal":
            n = self.dof
            grads[:, -n:] = grads[:, -n:] @ self._projection_jacobian(x[-n:], self.goal, self.goal_rotation)
        return grads @ self.layout.decode_jacobian(z)

    def _projection_jacobian(self, final: np.ndarray, goal: np.ndarray,
                             rotation: np.ndarray | None = None) -> np.ndarray:
        """d(on-goal projection)/d(final configuration), (n, n), by central differences."""
        n = self.dof
        steps = FD_STEP * (self.limits[:, 1] - self.limits[:, 0])
        points = np.vstack([final + np.diag(steps), final - np.diag(steps)])
        moved = self._project(points, goal, rotation)
        return ((moved[:n] - moved[n:]) / (2.0 * steps[:, None])).T

    def gradient_normalized(self, z: np.ndarray, **kwargs) -> tuple[float, np.ndarray]:
        """Objective and gradient with respect to the normalised variables, at box point ``z``
        (the encoding extended linearly beyond the box, as ``evaluate_batch_normalized(clip=False)``)."""
        z = np.asarray(z, dtype=float)
        value, grad = self.gradient(self.layout.decode(z, clip=False), **kwargs)
        return value, self.layout.decode_jacobian(z).T @ grad

    def gradient_at_normalized(self, batch: BatchEvaluation, z: np.ndarray, **task) -> np.ndarray:
        """``gradient_at`` for box point ``z`` (``batch = evaluate_batch_normalized(z[None], clip=False,
        ...)``); ``task`` as there (weights, goal, goal_rotation, centres, rotations, references)."""
        z = np.asarray(z, dtype=float)
        grad = self.gradient_at(batch, self.layout.decode(z, clip=False), **task)
        return self.layout.decode_jacobian(z).T @ grad

    def warm_up(self) -> None:
        """Run every compiled kernel once (evaluation, gradient, verdict) on the initial design:
        a fresh process loads their machine code from numba's cache on first use (about 50 ms),
        which belongs to a job's set-up, not to its first optimisation's clock."""
        z = self.layout.encode(self.initial_x)
        batch = self.evaluate_batch_normalized(z[None], clip=False)
        self.gradient_at_normalized(batch, z)
        self.violations(batch)

    def close(self) -> None:
        """Release the PyBullet client (a ``with_via_points`` view leaves it to its problem)."""
        if self._base is None:
            self.scene.close()

    def __reduce__(self):
        # A PyBullet client cannot be pickled: a copy rebuilds its own scene (a view, its problem's).
        if self._base is not None:
            return _rebuild_view, (self._base, self.layout.via_points)
        return _rebuild, (*self._arguments, self.held_duration)

    def __enter__(self) -> Problem:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _per_row(values: np.ndarray, rows: int, shape: tuple[int, ...]) -> np.ndarray:
    """``values`` of ``shape`` (or already (rows, *shape)) as (rows, *shape), read-only: a view
    (one row: without ``broadcast_to``'s cost, which every evaluation paid twice)."""
    if rows == 1 and values.shape == shape:
        view = values[None]
        view.flags.writeable = False
        return view
    return np.broadcast_to(values, (rows, *shape))


def _rebuild(scenario, variant, weights, via_points, samples, final, held_duration=None) -> Problem:
    problem = Problem(scenario, variant=variant, weights=weights, via_points=via_points, samples=samples,
                      final=final)
    if held_duration is not None:
        problem.hold_duration(held_duration)
    return problem


def _rebuild_view(base: Problem, via_points: int) -> Problem:
    return base.with_via_points(via_points)


def _central_points(x: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """x, then x + h_i e_i and x - h_i e_i for every variable: (2 D + 1, D)."""
    shifts = np.diag(steps)
    return np.vstack([x, x + shifts, x - shifts])


def _central_gradient(values: np.ndarray, steps: np.ndarray) -> np.ndarray:
    size = steps.size
    return (values[1 : size + 1] - values[size + 1 :]) / (2.0 * steps)
