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

    def position_range(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact smallest and largest value of each joint over the whole motion.

        Each segment is a cubic; its extremes lie at the knots or where its
        derivative (a quadratic) vanishes inside the segment.
        """
        c = self._spline.c  # (4, segments, joints): c0 s^3 + c1 s^2 + c2 s + c3
        h = np.diff(self.knot_times)[:, None]
        a, b, d = 3.0 * c[0], 2.0 * c[1], c[2]
        disc = b * b - 4.0 * a * d
        root = np.sqrt(np.maximum(disc, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            quadratic = np.stack([(-b - root) / (2 * a), (-b + root) / (2 * a)])
            linear = np.where(b != 0, -d / b, np.nan)
        candidates = np.where(np.abs(a) > 1e-300, quadratic, linear[None])
        candidates = np.where((disc >= 0) & (candidates > 0) & (candidates < h), candidates, 0.0)
        values = ((c[0] * candidates + c[1]) * candidates + c[2]) * candidates + c[3]
        values = np.concatenate([values.reshape(-1, c.shape[2]), self.knot_positions])
        return values.min(axis=0), values.max(axis=0)

    def peak_speed(self) -> np.ndarray:
        """Exact largest |velocity| of each joint (velocity is quadratic per segment)."""
        c = self._spline.c
        h = np.diff(self.knot_times)[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            vertex = np.where(c[0] != 0, -c[1] / (3.0 * c[0]), 0.0)
        vertex = np.clip(vertex, 0.0, h)
        ends = np.stack([np.zeros_like(vertex), np.broadcast_to(h, vertex.shape), vertex])
        speeds = np.abs((3.0 * c[0] * ends + 2.0 * c[1]) * ends + c[2])
        return speeds.reshape(-1, c.shape[2]).max(axis=0)

    def sample_uniform(self, count: int) -> SampledMotion:
        """``count`` equally spaced instants over the whole duration, both ends included."""
        return self.sample(np.linspace(self.knot_times[0], self.knot_times[-1], count))
