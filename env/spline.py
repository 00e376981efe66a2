"""Clamped cubic splines through joint-space knots."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

__all__ = ["JointSpline", "SampledMotion"]


@dataclass(frozen=True)
class SampledMotion:
    """Joint positions, velocities and accelerations at instants ``t`` (rows per instant)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


class JointSpline:
    """Per-joint cubic spline through knots with zero velocity at both ends.

    Args:
        knot_times: Strictly increasing times, shape ``(K,)``, ``K >= 2``.
        knot_positions: Joint values at the knots, shape ``(K, n)``.

    Raises:
        ValueError: If the knots are not finite or the times do not increase.
    """

    def __init__(self, knot_times: np.ndarray, knot_positions: np.ndarray) -> None:
        times = np.asarray(knot_times, dtype=float)
        positions = np.asarray(knot_positions, dtype=float)
        if times.ndim != 1 or times.size < 2:
            raise ValueError("knot_times must be a 1-D array of at least two times")
        if positions.ndim != 2 or positions.shape[0] != times.size:
            raise ValueError("knot_positions must have one row per knot time")
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(positions))):
            raise ValueError("knots must be finite")
        if np.any(np.diff(times) <= 0):
            raise ValueError("knot_times must be strictly increasing")
        self.knot_times = times
        self.knot_positions = positions
        self._spline = CubicSpline(times, positions, bc_type="clamped", axis=0)
        self._velocity = self._spline.derivative(1)
        self._acceleration = self._spline.derivative(2)

    @property
    def duration(self) -> float:
        return float(self.knot_times[-1] - self.knot_times[0])

    def sample(self, t: np.ndarray) -> SampledMotion:
        """Positions, velocities and accelerations at instants ``t``."""
        t = np.asarray(t, dtype=float)
        return SampledMotion(t, self._spline(t), self._velocity(t), self._acceleration(t))

    def sample_uniform(self, count: int) -> SampledMotion:
        """``count`` equally spaced instants over the whole duration, both ends included."""
        return self.sample(np.linspace(self.knot_times[0], self.knot_times[-1], count))
