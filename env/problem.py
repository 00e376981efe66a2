"""A scenario and a via-point count become an optimisation problem.

``Problem`` owns the scene (built once), the start configuration, the initial
trajectory and the scale references, and evaluates design vectors: cost, criteria,
scaled terms, penalties and the metrics of DESIGN §2.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from itertools import product

import numpy as np
from viapoint.env import criteria as C
from viapoint.env.kinematics import dh_end_effector, ik_solutions
from viapoint.env.layout import DesignLayout
from viapoint.env.robots import DHRobot
from viapoint.env.scenario import Scenario, ScenarioError, load_scenario
from viapoint.env.scene import Scene
from viapoint.env.spline import JointSpline, SampledMotion

__all__ = ["DEFAULT_WEIGHTS", "Evaluation", "Problem"]

DEFAULT_WEIGHTS = {name: 1.0 for name in C.CRITERIA}
#: Most IK solutions of the goal kept as candidate final configurations.
_MAX_CANDIDATES = 8


@dataclass(frozen=True)
class Evaluation:
    """Everything one evaluation of a design vector produced."""

    objective: float
    criteria: dict[str, float]
    scaled: dict[str, float]
    penalty: float
    metrics: dict
    motion: SampledMotion
    torque: np.ndarray
    distances: np.ndarray


class Problem:
    """The trajectory-optimisation problem of one scenario.

    Args:
        scenario: A ``Scenario`` or the name/path of a scenario file.
        variant: Name of one of the scenario's variants (weights and via points).
        weights: Criterion weights; they override the variant's, key by key.
        via_points: Number of via points (overrides the variant's; default 1).
        samples: Samples N for the cost (default: the scenario's).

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
    ) -> None:
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        self.variant = variant
        self.weights, m = self._resolve_variant(variant, weights, via_points)
        self.samples = int(samples or self.scenario.samples)
        if not 3 <= self.samples <= 5000:
            raise ValueError(f"samples: must be between 3 and 5000, got {samples}")
        # What rebuilds this problem elsewhere (worker processes, pickled envs).
        self._arguments = (self.scenario, variant, dict(weights or {}), via_points, samples)
        self.dense_samples = self.samples * self.scenario.dense_factor
        self.robot = self.scenario.robot_spec()
        self.scene = Scene(self.robot, self.scenario.obstacle_list(), self.scenario.gravity)
        self.layout = DesignLayout(
            m, self.scene.joint_limits, self.scenario.duration_range(), self.scenario.min_gap_fraction
        )
        self._check_limit_lengths()
        self.goal = np.asarray(self.scenario.goal, dtype=float)
        self.start = self._start_configuration()
        self.scaling, self.initial_x = self._initial_trajectory()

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
        merged = C.validate_weights({**base_weights, **(weights or {})})
        m = base_m if via_points is None else int(via_points)
        if not 0 <= m <= 20:
            raise ValueError(f"via_points: must be between 0 and 20, got {via_points}")
        return merged, m

    def _check_limit_lengths(self) -> None:
        for field in ("velocity_limits", "torque_limits"):
            value = getattr(self.scenario, field)
            if value is not None and len(value) != self.dof:
                raise ScenarioError(f"{field}: needs {self.dof} entries (one per joint), got {len(value)}")

    @property
    def dof(self) -> int:
        return self.scene.dof

    @property
    def planar(self) -> bool:
        """True for DH arms whose axes are all z (alpha = d = 0): they move in the x-y plane."""
        return isinstance(self.robot, DHRobot) and all(alpha == 0 and d == 0 for _, alpha, d in self.robot.dh)

    def retarget(self, goal: np.ndarray) -> None:
        """Move the goal and plan the initial trajectory and scale references anew.

        Raises:
            ScenarioError: If the new goal has no IK solution inside the limits
                (the problem is left unchanged).
        """
        previous = self.goal
        self.goal = np.asarray(goal, dtype=float)
        try:
            self.scaling, self.initial_x = self._initial_trajectory()
        except ScenarioError:
            self.goal = previous
            raise

    @property
    def limits(self) -> np.ndarray:
        return self.scene.joint_limits

    def end_effector(self, q: np.ndarray) -> np.ndarray:
        """End-effector position: the exact DH product for DH robots, PyBullet otherwise."""
        if isinstance(self.robot, DHRobot):
            return dh_end_effector(self.robot.dh, q)
        return self.scene.end_effector(q)

    def _ik(self, target: np.ndarray, extra_seeds: list[np.ndarray]) -> list[np.ndarray]:
        lo, hi = self.limits[:, 0], self.limits[:, 1]
        if self.dof <= 3:
            grid = [np.linspace(a, b, 6)[1:-1] for a, b in zip(lo, hi, strict=True)]
            seeds = [np.array(s) for s in product(*grid)]
        else:
            rng = np.random.default_rng(0)
            seeds = list(rng.uniform(lo, hi, size=(24, self.dof)))
        precise = isinstance(self.robot, DHRobot)
        return ik_solutions(
            self.end_effector,
            target,
            self.limits,
            np.array(extra_seeds + seeds),
            tol=1e-9 if precise else 1e-6,
            diff_step=None if precise else 1e-6,
        )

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

    def _initial_trajectory(self) -> tuple[C.Scaling, np.ndarray]:
        """Scale references and the initial design, as the study plans them.

        The study plans its initial trajectory in the unrestricted (obstacle-free)
        workspace: the clamped cubic from the start to an IK solution of the goal
        over the reference duration.  All candidates share T and reach the goal,
        so the cheapest obstacle-free one is the one of lowest power criterion f3.
        It does not depend on the weights, so every variant shares it.
        """
        finals = self._ik(self.goal, [self.start])[:_MAX_CANDIDATES]
        if not finals:
            raise ScenarioError("goal: no inverse-kinematics solution inside the joint limits")
        designs = [self._initial_design(q) for q in finals]
        powers = [self._raw(x, self.samples, 1)[0]["power"] for x in designs]
        best = int(np.argmin(powers))
        references = {
            "obstacle": 1.0 / self.scenario.clearance_ref**2,
            "time": self.scenario.reference_duration**2,
            "power": powers[best] or 1.0,
            "position": self.scenario.position_tolerance**2,
        }
        return C.Scaling(self.weights, references), designs[best]

    # -- evaluation -------------------------------------------------------------------
    def spline(self, x: np.ndarray) -> JointSpline:
        """The joint trajectory of a (valid) physical design vector."""
        self.layout.validate(x)
        return JointSpline(*self.layout.knots(x, self.start))

    def _raw(self, x: np.ndarray, samples: int, oversampling: int):
        spline = self.spline(x)
        # Distances are checked on a grid `oversampling` times finer than the cost
        # grid (which it contains), so that a fast link cannot slip past an obstacle
        # between two cost samples; dynamics need only the cost grid.
        fine = spline.sample_uniform((samples - 1) * oversampling + 1)
        k = oversampling
        motion = SampledMotion(fine.t[::k], fine.q[::k], fine.qd[::k], fine.qdd[::k])
        torque = self.scene.inverse_dynamics(motion.q, motion.qd, motion.qdd)
        distances = self.scene.swept_distances(fine.q, k)
        ee_error = float(np.linalg.norm(self.end_effector(motion.q[-1]) - self.goal))
        clearances = C.refined_minimum(distances) if distances.size else np.zeros(0)
        criteria = {
            "obstacle": C.obstacle_criterion(clearances, self.scenario.safety_distance),
            "time": spline.duration**2,
            "power": C.power_criterion(motion.t, torque, motion.qd),
            "position": ee_error**2,
        }
        excess = self._limit_excess(spline, torque)
        penalty = C.limit_penalty(excess.values())
        return criteria, penalty, motion, torque, distances, ee_error, excess

    def _limit_excess(self, spline: JointSpline, torque: np.ndarray) -> dict[str, np.ndarray]:
        """Excess beyond each limit: exact over the spline for joint values and speeds
        (so no optimiser can slip an overshoot between samples), sampled for torques."""
        lowest, highest = spline.position_range()
        lo, hi = self.limits[:, 0], self.limits[:, 1]
        excess = {"joint": np.maximum(np.maximum(highest - hi, lo - lowest), 0.0)}
        if self.scenario.velocity_limits is not None:
            limit = np.asarray(self.scenario.velocity_limits)
            excess["velocity"] = np.maximum(spline.peak_speed() - limit, 0.0) / limit
        if self.scenario.torque_limits is not None:
            limit = np.asarray(self.scenario.torque_limits)
            excess["torque"] = C.limit_excess(torque, -limit, limit) / limit
        return excess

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
        criteria, penalty, motion, torque, distances, ee_error, excess = self._raw(
            np.asarray(x, dtype=float),
            samples or self.samples,
            oversampling or self.scenario.collision_oversampling,
        )
        scaling = self.scaling if weights is None else C.Scaling(C.validate_weights(weights), self.scaling.references)
        scaled = scaling.scaled(criteria)
        objective = sum(scaled.values()) + penalty
        if not np.isfinite(objective):
            objective = C.INFEASIBLE_COST
        metrics = self._metrics(motion, torque, distances, ee_error, excess)
        metrics.update(power_sq_integral=criteria["power"], criteria=criteria, scaled=scaled, penalty=penalty,
                       objective=objective)
        return Evaluation(objective, criteria, scaled, penalty, metrics, motion, torque, distances)

    def evaluate_normalized(self, z: np.ndarray, **kwargs) -> Evaluation:
        """``evaluate`` for a point of the normalised [-1, 1] box."""
        return self.evaluate(self.layout.decode(z), **kwargs)

    def report(self, x: np.ndarray) -> Evaluation:
        """``evaluate`` on the dense grid (``dense_factor`` x samples): reported metrics."""
        return self.evaluate(x, self.dense_samples, oversampling=1)

    def _metrics(self, motion, torque, distances, ee_error, excess) -> dict:
        power = np.sum(np.abs(C.joint_power(torque, motion.qd)), axis=1)
        duration = float(motion.t[-1] - motion.t[0])
        work = C.energy(motion.t, torque, motion.qd)
        clearance = float(distances.min()) if distances.size else None
        metrics = {
            "duration_s": duration,
            "energy_J": work,
            "mean_power_W": work / duration,
            "peak_power_W": float(power.max()),
            "peak_torque_Nm": np.abs(torque).max(axis=0).tolist(),
            "peak_velocity_rad_s": np.abs(motion.qd).max(axis=0).tolist(),
            "clearance_m": clearance,
            "collision": bool(clearance is not None and clearance < 0),
            "ee_error_m": ee_error,
            "joint_limit_violation_rad": float(excess["joint"].max()),
        }
        for name in ("velocity", "torque"):
            if name in excess:
                metrics[f"{name}_limit_violation"] = float(excess[name].max())
        return metrics

    def close(self) -> None:
        """Release the PyBullet client."""
        self.scene.close()

    def __reduce__(self):
        # A PyBullet client cannot be pickled: a copy rebuilds its own scene.
        return _rebuild, self._arguments

    def __enter__(self) -> Problem:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _rebuild(scenario, variant, weights, via_points, samples) -> Problem:
    return Problem(scenario, variant=variant, weights=weights, via_points=via_points, samples=samples)
