"""The verdict on a trajectory: feasible or not, and which limits it breaks.

One definition, used by every result (CLI, service, sweeps, reports) and by the
environment's ``info``: it is judged on the dense grid, with these tolerances.

- ``collision``: the smallest signed distance to any obstacle is below 0, measured on the
  shapes the cost sees (exact capsules, fitted hulls that are never farther than the
  meshes); PyBullet's mesh distance is reported beside it, as ``mesh_clearance_m``.
- ``goal``: the tool point is at or beyond the scenario's ``position_tolerance`` from the
  goal (1 mm unless the scenario says otherwise), or, for a goal with MotionBenchMaker's
  tolerances, outside the box of side lengths ``goal.position_tolerance`` centred on it,
  or turned about any of the goal frame's axes by more than ``goal.orientation_tolerance``
  (the X-Y-Z Euler angles of R_goal^T R_tool; 0.01 rad each for an orientation given
  without tolerances).  ``goal_error_ratio`` is the largest error over its tolerance.
- ``joint_limit``: a joint leaves its limits anywhere on the spline (exact
  extrema of each cubic) by more than ``JOINT_TOLERANCE``.
- ``velocity_limit`` / ``acceleration_limit`` / ``jerk_limit`` / ``torque_limit`` /
  ``torque_rate_limit``: where the problem has such limits (``limits``), a joint's exact peak
  speed, acceleration or jerk over the spline, or its peak torque or torque rate (a one-sided
  difference over 1e-7 T, so the rate on each side of a knot) on the limit check's
  ``CHECK_INSTANTS`` instants and the knots, exceeds the limit by more than
  ``RELATIVE_TOLERANCE`` of it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "ACTUATOR_VIOLATIONS",
    "CHECK_INSTANTS",
    "DEFAULT_ORIENTATION_TOLERANCE",
    "JOINT_TOLERANCE",
    "RELATIVE_TOLERANCE",
    "VIOLATIONS",
    "GoalTolerance",
    "Verdict",
    "judge",
    "orientation_term",
    "rotation_angle",
    "verdicts",
    "violation_masks",
    "xyz_angles",
]

VIOLATIONS = ("collision", "goal", "joint_limit", "velocity_limit", "acceleration_limit", "jerk_limit",
              "torque_limit", "torque_rate_limit")
#: Actuator limits the verdict checks, by violation.
ACTUATOR_VIOLATIONS = ("velocity_limit", "acceleration_limit", "jerk_limit", "torque_limit", "torque_rate_limit")
#: rad: the smooth limit penalty lets an optimum pressed on a limit overshoot it by about 1e-6 rad.
JOINT_TOLERANCE = 1e-5
#: Share of an actuator limit an excess may have.
RELATIVE_TOLERANCE = 1e-4
#: Equally spaced instants over [0, T] on which the torque limit is checked (with the dense grid's).
CHECK_INSTANTS = 20001
#: rad about each goal axis, for a goal orientation given without tolerances.
DEFAULT_ORIENTATION_TOLERANCE = 0.01


@dataclass(frozen=True)
class GoalTolerance:
    """How near the goal the tool must end: within ``distance`` (m) of it, or inside the ``box``
    of full side lengths (m, world axes) when given; and with ``angles`` (rad about the goal
    frame's x, y, z) when the goal has an orientation."""

    distance: float
    box: tuple[float, float, float] | None = None
    angles: tuple[float, float, float] | None = None

    @property
    def position_scale(self) -> float:
        """The positioning criterion's scale reference (m): the distance, or the box's nearest face."""
        return self.distance if self.box is None else 0.5 * min(self.box)

    @property
    def orientation_weight(self) -> float:
        """m^2 per unit of ``orientation_term`` in f4: (position scale / angle tolerance)^2, so that
        each tolerance reached costs alike."""
        return (self.position_scale / min(self.angles or (DEFAULT_ORIENTATION_TOLERANCE,)))**2

    def error_ratio(self, offsets: np.ndarray, axis_angles: np.ndarray | None) -> np.ndarray:
        """(B,) the largest error over its tolerance, from the tool point's offsets (B, 3) and
        the X-Y-Z angles (B, 3) of R_goal^T R_tool (None: no orientation goal)."""
        if self.box is None:
            ratio = np.linalg.norm(offsets, axis=-1) / self.distance
        else:
            ratio = np.max(np.abs(offsets) / (0.5 * np.asarray(self.box)), axis=-1)
        if axis_angles is not None:
            angles = np.asarray(self.angles or (DEFAULT_ORIENTATION_TOLERANCE,) * 3)
            ratio = np.maximum(ratio, np.max(np.abs(axis_angles) / angles, axis=-1))
        return ratio


def orientation_term(relative: np.ndarray) -> np.ndarray:
    """3 - tr(R_goal^T R_tool) = 2 (1 - cos angle), about angle^2 near the goal (smooth everywhere)."""
    return 3.0 - np.trace(relative, axis1=-2, axis2=-1)


def rotation_angle(relative: np.ndarray) -> np.ndarray:
    """The angle (rad) of rotation matrices (..., 3, 3)."""
    return np.arccos(np.clip(0.5 * (np.trace(relative, axis1=-2, axis2=-1) - 1.0), -1.0, 1.0))


def xyz_angles(relative: np.ndarray) -> np.ndarray:
    """(B, 3) the intrinsic X-Y-Z Euler angles of R_goal^T R_tool, the per-axis errors MoveIt's
    orientation constraint (MotionBenchMaker's) compares with its tolerances.  MoveIt then wraps
    each as min(|a|, pi - |a|), which accepts a half turn as no error; that is not done here.

    From R = Rx(a) Ry(b) Rz(c): b = asin R[0, 2], a = atan2(-R[1, 2], R[2, 2]), c = atan2(-R[0, 1],
    R[0, 0]).  At |b| = pi/2 (gimbal lock) a and c are not defined apart; b alone is then past
    any tolerance under a quarter turn."""
    r = np.asarray(relative, dtype=float).reshape(-1, 3, 3)
    return np.stack([np.arctan2(-r[:, 1, 2], r[:, 2, 2]), np.arcsin(np.clip(r[:, 0, 2], -1.0, 1.0)),
                     np.arctan2(-r[:, 0, 1], r[:, 0, 0])], axis=-1)


@dataclass(frozen=True)
class Verdict:
    """``feasible`` and, when not, the violations with a reason each (same order)."""

    feasible: bool
    violations: list[str] = field(default_factory=list)
    reasons: list[str] = field(default_factory=list)

    def summary(self) -> str:
        """``feasible`` or ``infeasible: collision (clearance -0.024 m), goal (...)``."""
        if self.feasible:
            return "feasible"
        return "infeasible: " + ", ".join(f"{v} ({r})" for v, r in zip(self.violations, self.reasons, strict=True))

    def as_dict(self) -> dict:
        return {"feasible": self.feasible, "violations": list(self.violations), "reasons": list(self.reasons)}


def violation_masks(dense: Mapping[str, np.ndarray], goal_tolerance: GoalTolerance | float) -> dict[str, np.ndarray]:
    """Which of B candidates break each limit (``VIOLATIONS`` order, the ones that apply).

    ``dense`` holds (B,) dense-grid metric columns; a clearance of nan (or a
    missing column) means no obstacles, a missing limit column no such limit.
    ``goal_error_ratio`` decides the goal where it is given; otherwise the error's distance.
    """
    error = np.asarray(dense["ee_error_m"], dtype=float)
    masks = {}
    clearance = dense.get("clearance_m")
    if clearance is not None:
        masks["collision"] = np.nan_to_num(np.asarray(clearance, dtype=float), nan=1.0) < 0
    if "goal_error_ratio" in dense:
        masks["goal"] = np.asarray(dense["goal_error_ratio"], dtype=float) >= 1.0
    else:
        masks["goal"] = error >= _tolerance(goal_tolerance).distance
    masks["joint_limit"] = np.asarray(dense.get("joint_limit_violation_rad", 0.0)) > JOINT_TOLERANCE
    for name in ACTUATOR_VIOLATIONS:
        if f"{name}_violation" in dense:
            masks[name] = np.asarray(dense[f"{name}_violation"]) > RELATIVE_TOLERANCE
    return {name: np.broadcast_to(mask, error.shape) for name, mask in masks.items()}


def _tolerance(goal_tolerance: GoalTolerance | float) -> GoalTolerance:
    return goal_tolerance if isinstance(goal_tolerance, GoalTolerance) else GoalTolerance(float(goal_tolerance))


def judge(dense: Mapping, goal_tolerance: GoalTolerance | float, cost_grid: Mapping | None = None,
          samples: int | None = None, limits: Mapping | None = None) -> Verdict:
    """The verdict of one trajectory's dense-grid metrics, with a reason per violation.

    Args:
        dense: Metrics on the dense grid (``Problem.report(x).metrics``).
        goal_tolerance: How near the goal the tool must end (a ``GoalTolerance``, or a distance in m).
        cost_grid: The same trajectory's cost-grid metrics, to tell a collision the
            optimiser could not see (it fell between cost samples).
        samples: The cost grid's N, for that message.
        limits: The actuator limits applied (``limits.ActuatorLimits``), for the reasons to name
            the joint, its peak and its limit.
    """
    columns = {k: np.array([np.nan if v is None else v], dtype=float) for k, v in dense.items()
               if v is None or isinstance(v, int | float | np.number | np.bool_)}
    broken = [name for name, mask in violation_masks(columns, goal_tolerance).items() if mask[0]]
    reasons = [_reason(name, dense, goal_tolerance, cost_grid, samples) for name in broken]
    return Verdict(not broken, broken, [reason + _worst_joint(name, dense, limits) for name, reason in
                                        zip(broken, reasons, strict=True)])


#: The metric holding each actuator limit's peaks per joint, and its unit.
_PEAKS = {"velocity_limit": ("peak_velocity_rad_s", "rad/s"), "acceleration_limit": ("peak_acceleration_rad_s2",
          "rad/s²"), "jerk_limit": ("peak_jerk_rad_s3", "rad/s³"), "torque_limit": ("peak_torque_Nm", "N m"),
          "torque_rate_limit": ("peak_torque_rate_Nm_s", "N m/s")}


def _worst_joint(name: str, dense: Mapping, limits: Mapping | None) -> str:
    """``: joint 2 at 8.78 rad/s² against 7.5`` for an actuator limit, where the peaks are known."""
    if name not in _PEAKS or limits is None or limits[name.removesuffix("_limit")] is None:
        return ""
    metric, unit = _PEAKS[name]
    peaks, limit = np.asarray(dense.get(metric, ()), dtype=float), limits[name.removesuffix("_limit")]
    if peaks.shape != limit.shape:
        return ""
    joint = int(np.argmax(peaks / limit))
    return f": joint {joint + 1} at {peaks[joint]:.4g} {unit} against {limit[joint]:.4g}"


def _reason(name: str, dense: Mapping, goal_tolerance: GoalTolerance | float, cost_grid: Mapping | None,
            samples: int | None) -> str:
    if name == "collision":
        reason = f"clearance {dense['clearance_m']:.3g} m"
        mesh = dense.get("mesh_clearance_m")
        if mesh is not None and abs(mesh - dense["clearance_m"]) > 1e-6:
            reason += f" (judged on the cost's shapes; PyBullet's meshes: {mesh:.3g} m)"
        seen = None if cost_grid is None else cost_grid.get("clearance_m")
        if seen is not None and seen >= 0:
            reason += (f"; between cost samples: the cost grid (N = {samples}) saw {seen:.3g} m, "
                       "use more samples")
        return reason
    if name == "goal":
        tolerance = _tolerance(goal_tolerance)
        if tolerance.box is None:
            reason = f"end-effector error {1e3 * dense['ee_error_m']:.3g} mm >= {1e3 * tolerance.distance:.3g} mm"
        else:
            axes = dense.get("ee_axis_error_m") or [dense["ee_error_m"]] * 3
            reason = ("end-effector offset (" + ", ".join(f"{1e3 * v:.3g}" for v in axes) + ") mm against a box "
                      "of half sides (" + ", ".join(f"{500 * v:.3g}" for v in tolerance.box) + ") mm")
        angles = dense.get("ee_axis_orientation_error_rad")
        if angles is not None:
            limits = tolerance.angles or (DEFAULT_ORIENTATION_TOLERANCE,) * 3
            reason += ("; orientation error about the goal's x, y, z (" + ", ".join(f"{v:.3g}" for v in angles)
                       + ") rad against (" + ", ".join(f"{v:.3g}" for v in limits) + ")")
        return reason
    if name == "joint_limit":
        return f"{dense['joint_limit_violation_rad']:.3g} rad beyond a joint limit"
    return f"{100 * dense[name + '_violation']:.3g} % above the limit"


def verdicts(dense: Mapping[str, np.ndarray], goal_tolerance: GoalTolerance | float,
             cost_clearance: np.ndarray | None = None,
             samples: int | None = None) -> list[Verdict]:
    """``judge`` for B candidates at once (``dense`` as for ``violation_masks``); only the
    candidates that break something are judged one by one, for their reasons."""
    broken = np.logical_or.reduce(list(violation_masks(dense, goal_tolerance).values()))
    out = [FEASIBLE] * len(broken)
    for i in np.flatnonzero(broken):
        row = {k: float(v[i]) for k, v in dense.items() if np.ndim(v) == 1}
        if np.isnan(row.get("clearance_m", 0.0)):
            row["clearance_m"] = None
        seen = None if cost_clearance is None or row.get("clearance_m") is None else {
            "clearance_m": float(cost_clearance[i])}
        out[i] = judge(row, goal_tolerance, seen, samples)
    return out


FEASIBLE = Verdict(True)
