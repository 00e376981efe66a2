"""The verdict on a trajectory: feasible or not, and which limits it breaks.

One definition, used by every result (CLI, service, sweeps, reports) and by the
environment's ``info``: it is judged on the dense grid, with these tolerances.

- ``collision``: the smallest signed distance to any obstacle is below 0, measured on the
  shapes the cost sees (exact capsules, fitted hulls that are never farther than the
  meshes); PyBullet's mesh distance is reported beside it, as ``mesh_clearance_m``.
- ``goal``: the end-effector error is at or above the scenario's
  ``position_tolerance`` (1 mm unless the scenario says otherwise).
- ``joint_limit``: a joint leaves its limits anywhere on the spline (exact
  extrema of each cubic) by more than ``JOINT_TOLERANCE``.
- ``velocity_limit`` / ``torque_limit``: where the scenario gives such limits, a
  joint's exact peak speed, or its torque on the dense grid, exceeds the limit by
  more than ``RELATIVE_TOLERANCE`` of it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

__all__ = ["JOINT_TOLERANCE", "RELATIVE_TOLERANCE", "VIOLATIONS", "Verdict", "judge", "verdicts", "violation_masks"]

VIOLATIONS = ("collision", "goal", "joint_limit", "velocity_limit", "torque_limit")
#: rad: the smooth limit penalty lets an optimum pressed on a limit overshoot it by about 1e-6 rad.
JOINT_TOLERANCE = 1e-5
#: Share of a velocity or torque limit an excess may have.
RELATIVE_TOLERANCE = 1e-4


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


def violation_masks(dense: Mapping[str, np.ndarray], goal_tolerance: float) -> dict[str, np.ndarray]:
    """Which of B candidates break each limit (``VIOLATIONS`` order, the ones that apply).

    ``dense`` holds (B,) dense-grid metric columns; a clearance of nan (or a
    missing column) means no obstacles, a missing limit column no such limit.
    """
    error = np.asarray(dense["ee_error_m"], dtype=float)
    masks = {}
    clearance = dense.get("clearance_m")
    if clearance is not None:
        masks["collision"] = np.nan_to_num(np.asarray(clearance, dtype=float), nan=1.0) < 0
    masks["goal"] = error >= goal_tolerance
    masks["joint_limit"] = np.asarray(dense.get("joint_limit_violation_rad", 0.0)) > JOINT_TOLERANCE
    for name in ("velocity_limit", "torque_limit"):
        if f"{name}_violation" in dense:
            masks[name] = np.asarray(dense[f"{name}_violation"]) > RELATIVE_TOLERANCE
    return {name: np.broadcast_to(mask, error.shape) for name, mask in masks.items()}


def judge(dense: Mapping, goal_tolerance: float, cost_grid: Mapping | None = None,
          samples: int | None = None) -> Verdict:
    """The verdict of one trajectory's dense-grid metrics, with a reason per violation.

    Args:
        dense: Metrics on the dense grid (``Problem.report(x).metrics``).
        goal_tolerance: Largest end-effector error that reaches the goal (m).
        cost_grid: The same trajectory's cost-grid metrics, to tell a collision the
            optimiser could not see (it fell between cost samples).
        samples: The cost grid's N, for that message.
    """
    columns = {k: np.array([np.nan if v is None else v], dtype=float) for k, v in dense.items()
               if v is None or isinstance(v, int | float | np.number | np.bool_)}
    broken = [name for name, mask in violation_masks(columns, goal_tolerance).items() if mask[0]]
    return Verdict(not broken, broken, [_reason(name, dense, goal_tolerance, cost_grid, samples) for name in broken])


def _reason(name: str, dense: Mapping, goal_tolerance: float, cost_grid: Mapping | None, samples: int | None) -> str:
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
        return f"end-effector error {1e3 * dense['ee_error_m']:.3g} mm >= {1e3 * goal_tolerance:.3g} mm"
    if name == "joint_limit":
        return f"{dense['joint_limit_violation_rad']:.3g} rad beyond a joint limit"
    return f"{100 * dense[name + '_violation']:.3g} % above the limit"


def verdicts(dense: Mapping[str, np.ndarray], goal_tolerance: float, cost_clearance: np.ndarray | None = None,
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
