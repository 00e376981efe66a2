"""The verdict on a trajectory: feasible or not, and which limits it breaks.

One definition, used by every result (CLI, service, sweeps, reports) and by the
environment's ``info``: it is judged on the dense grid, with these tolerances.

- ``collision``: the smallest signed distance to any obstacle is below 0.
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

__all__ = ["JOINT_TOLERANCE", "RELATIVE_TOLERANCE", "VIOLATIONS", "Verdict", "judge", "verdicts"]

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


def judge(dense: Mapping, goal_tolerance: float, cost_grid: Mapping | None = None,
          samples: int | None = None) -> Verdict:
    """The verdict of dense-grid metrics.

    Args:
        dense: Metrics on the dense grid (``Problem.report(x).metrics``).
        goal_tolerance: Largest end-effector error that reaches the goal (m).
        cost_grid: The same trajectory's cost-grid metrics, to tell a collision the
            optimiser could not see (it fell between cost samples).
        samples: The cost grid's N, for that message.
    """
    violations, reasons = [], []
    clearance = dense.get("clearance_m")
    if clearance is not None and clearance < 0:
        violations.append("collision")
        reason = f"clearance {clearance:.3g} m"
        seen = None if cost_grid is None else cost_grid.get("clearance_m")
        if seen is not None and seen >= 0:
            reason += (f"; between cost samples: the cost grid (N = {samples}) saw {seen:.3g} m, "
                       "use more samples")
        reasons.append(reason)
    error = dense["ee_error_m"]
    if error >= goal_tolerance:
        violations.append("goal")
        reasons.append(f"end-effector error {1e3 * error:.3g} mm >= {1e3 * goal_tolerance:.3g} mm")
    excess = dense.get("joint_limit_violation_rad", 0.0)
    if excess > JOINT_TOLERANCE:
        violations.append("joint_limit")
        reasons.append(f"{excess:.3g} rad beyond a joint limit")
    for name, key in (("velocity_limit", "velocity_limit_violation"), ("torque_limit", "torque_limit_violation")):
        share = dense.get(key, 0.0)
        if share > RELATIVE_TOLERANCE:
            violations.append(name)
            reasons.append(f"{100 * share:.3g} % above the limit")
    return Verdict(not violations, violations, reasons)


def verdicts(dense: Mapping[str, np.ndarray], goal_tolerance: float, cost_clearance: np.ndarray | None = None,
             samples: int | None = None) -> list[Verdict]:
    """``judge`` for B candidates at once: ``dense`` holds (B,) metric columns (clearance nan without
    obstacles); only the candidates that break something are judged one by one, for their reasons."""
    clearance = np.asarray(dense["clearance_m"], dtype=float)
    broken = (np.nan_to_num(clearance, nan=1.0) < 0) | (np.asarray(dense["ee_error_m"]) >= goal_tolerance)
    broken |= np.asarray(dense.get("joint_limit_violation_rad", 0.0)) > JOINT_TOLERANCE
    for key in ("velocity_limit_violation", "torque_limit_violation"):
        broken |= np.asarray(dense.get(key, 0.0)) > RELATIVE_TOLERANCE
    out = [FEASIBLE] * len(clearance)
    for i in np.flatnonzero(broken):
        row = {k: (None if k == "clearance_m" and np.isnan(v[i]) else float(v[i])) for k, v in dense.items()
               if np.ndim(v) == 1}
        seen = None if cost_clearance is None or np.isnan(clearance[i]) else {"clearance_m": float(cost_clearance[i])}
        out[i] = judge(row, goal_tolerance, seen, samples)
    return out


FEASIBLE = Verdict(True)
