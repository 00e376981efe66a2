"""The four criteria, limit penalties, scaling and the metrics of a sampled trajectory.

All functions are pure: they take sampled arrays (rows per instant) and return
numbers, so they can be checked against hand calculations.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

__all__ = [
    "CRITERIA",
    "INFEASIBLE_COST",
    "LIMIT_PENALTY",
    "Scaling",
    "energy",
    "limit_excess",
    "limit_penalty",
    "obstacle_criterion",
    "power_criterion",
    "validate_weights",
]

#: Criterion names, in the order f1..f4.
CRITERIA = ("obstacle", "time", "power", "position")
#: Cost given to a candidate whose evaluation is not finite (large, but finite).
INFEASIBLE_COST = 1e15
#: Penalty per squared unit of limit excess: rad^2 for joint limits, and squared
#: relative excess (excess / limit) for velocity and torque limits.
LIMIT_PENALTY = 1e6


def obstacle_criterion(clearances: np.ndarray, safety_distance: float) -> np.ndarray:
    """f1 = sum_k (1 / d_k)^2 over the smallest signed distance d_k to each obstacle (last axis).

    Below ``safety_distance`` the term continues along its tangent, so it stays
    finite, continuous and grows linearly with penetration depth.
    """
    d = np.asarray(clearances, dtype=float)
    s = safety_distance
    far = 1.0 / np.maximum(d, s) ** 2
    near = 1.0 / s**2 + 2.0 * (s - d) / s**3
    return np.sum(np.where(d >= s, far, near), axis=-1)


def refined_minimum(values: np.ndarray) -> np.ndarray:
    """Per column, the vertex of the parabola through the smallest sample and its neighbours.

    ``values`` is (..., samples, columns); the result is (..., columns).  The
    samples of a sweep past an obstacle straddle its closest approach; the vertex
    estimates the continuous-time minimum, so it does not jump or stall as the
    motion slides past a sample instant.  It is never above the sampled minimum;
    at an end sample, or where the samples are not convex, it is the sampled
    minimum.  Rows may be ``inf`` (not sampled) except next to a minimum.
    """
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    rows = values.shape[-2]
    index = np.argmin(values, axis=-2)[..., None, :]
    lowest = np.take_along_axis(values, index, axis=-2)[..., 0, :]
    if rows < 3:
        return lowest
    inner = np.clip(index, 1, rows - 2)
    left, mid, right = (np.take_along_axis(values, inner + k, axis=-2)[..., 0, :] for k in (-1, 0, 1))
    with np.errstate(invalid="ignore"):
        curvature = left - 2.0 * mid + right
        interior = (index[..., 0, :] == inner[..., 0, :]) & (curvature > 0) & np.isfinite(curvature)
        safe = np.where(interior, curvature, 1.0)
        vertex = np.where(interior, mid - (right - left) ** 2 / (8.0 * safe), lowest)
    return np.minimum(vertex, lowest)


def joint_power(torque: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Mechanical power u_i * qd_i per joint, rows per instant (W)."""
    return np.asarray(torque) * np.asarray(qd)


def power_criterion(t: np.ndarray, torque: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """f3 = integral of sum_i (u_i qd_i)^2 dt, trapezoid rule on the samples (W^2 s).

    ``t`` is (..., N), ``torque`` and ``qd`` (..., N, n).
    """
    return np.trapezoid(np.sum(joint_power(torque, qd) ** 2, axis=-1), t, axis=-1)


def energy(t: np.ndarray, torque: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Integral of sum_i |u_i qd_i| dt (J): the work the actuators put in or take out."""
    return np.trapezoid(np.sum(np.abs(joint_power(torque, qd)), axis=-1), t, axis=-1)


def limit_excess(values: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Largest excess beyond [lower, upper] per column over all rows, (..., N, n) -> (..., n) (0 inside)."""
    values = np.asarray(values)
    above = np.max(values - upper, axis=-2)
    below = np.max(lower - values, axis=-2)
    return np.maximum(np.maximum(above, below), 0.0)


def limit_penalty(excesses) -> np.ndarray:
    """Penalty of limit excesses (each an array, >= 0), quadratic so the cost stays smooth.

    An exact (linear) term would pin optima on the limits but puts a kink there
    that stalls BFGS; with 1e6 per rad^2 an optimum pressed against a limit
    overshoots it by about 1e-6 rad (gradient / 2e6), far below encoder resolution.
    """
    return sum(LIMIT_PENALTY * np.sum(np.asarray(e) ** 2, axis=-1) for e in excesses)


def validate_weights(weights: Mapping[str, float]) -> dict[str, float]:
    """Full weight dict (missing criteria get 0); raises ValueError naming a bad entry."""
    unknown = sorted(set(weights) - set(CRITERIA))
    if unknown:
        raise ValueError(f"weights: unknown criterion {unknown[0]!r}; choose from {list(CRITERIA)}")
    out = {}
    for name in CRITERIA:
        value = float(weights.get(name, 0.0))
        if not np.isfinite(value) or value < 0:
            raise ValueError(f"weights.{name}: must be a finite number >= 0, got {weights[name]!r}")
        out[name] = value
    return out


@dataclass(frozen=True)
class Scaling:
    """Scale references f_i^0 and weights a_i; coefficients c_i = a_i / f_i^0."""

    weights: Mapping[str, float]
    references: Mapping[str, float]

    def coefficients(self) -> dict[str, float]:
        return {k: self.weights[k] / self.references[k] for k in CRITERIA}

    def scaled(self, criteria: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """c_i f_i for each criterion (exactly 0 where a_i = 0, even if f_i is huge)."""
        c = self.coefficients()
        return {k: (c[k] * criteria[k] if c[k] != 0.0 else np.zeros_like(criteria[k])) for k in CRITERIA}
