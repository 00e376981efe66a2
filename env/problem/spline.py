"""Clamped cubic splines through joint-space knots."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["JointSpline", "SampledMotion", "peak_speed", "position_range"]


@dataclass(frozen=True)
class SampledMotion:
    """Joint positions, velocities and accelerations at instants ``t`` (rows per instant)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


class JointSpline:
    """Per-joint cubic spline through knots with zero velocity at both ends.

    The knot velocities solve the usual tridiagonal C2 system (clamped ends);
    each segment is then the cubic Hermite piece between its knots, kept as
    coefficients ``c0 s^3 + c1 s^2 + c2 s + c3`` in the local time ``s``.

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
        h = np.diff(times)
        if np.any(h <= 0):
            raise ValueError("knot_times must be strictly increasing")
        self.knot_times = times
        self.knot_positions = positions
        velocities = _clamped_velocities(h, positions)
        slope = np.diff(positions, axis=0) / h[:, None]
        v0, v1 = velocities[:-1], velocities[1:]
        hh = h[:, None]
        self._c = np.stack([(v0 + v1 - 2 * slope) / hh**2, (3 * slope - 2 * v0 - v1) / hh, v0, positions[:-1]])

    @property
    def duration(self) -> float:
        return float(self.knot_times[-1] - self.knot_times[0])

    def sample(self, t: np.ndarray) -> SampledMotion:
        """Positions, velocities and accelerations at instants ``t``."""
        t = np.asarray(t, dtype=float)
        segment = np.clip(np.searchsorted(self.knot_times, t, side="right") - 1, 0, len(self.knot_times) - 2)
        s = (t - self.knot_times[segment])[:, None]
        c0, c1, c2, c3 = (c[segment] for c in self._c)
        q = ((c0 * s + c1) * s + c2) * s + c3
        qd = (3 * c0 * s + 2 * c1) * s + c2
        qdd = 6 * c0 * s + 2 * c1
        return SampledMotion(t, q, qd, qdd)

    def position_range(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact smallest and largest value of each joint over the whole motion."""
        lowest, highest = position_range(
            self._c[None].swapaxes(1, 2), np.diff(self.knot_times)[None], self.knot_positions[None]
        )
        return lowest[0], highest[0]

    def peak_speed(self) -> np.ndarray:
        """Exact largest |velocity| of each joint."""
        return peak_speed(self._c[None].swapaxes(1, 2), np.diff(self.knot_times)[None])[0]

    def sample_uniform(self, count: int) -> SampledMotion:
        """``count`` equally spaced instants over the whole duration, both ends included."""
        return self.sample(np.linspace(self.knot_times[0], self.knot_times[-1], count))


def _clamped_velocities(h: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """Knot velocities of the C2 cubic spline with zero end velocities.

    Continuity of acceleration at interior knot i gives
    ``h_i v_{i-1} + 2 (h_{i-1} + h_i) v_i + h_{i-1} v_{i+1} = 3 (h_i s_{i-1} + h_{i-1} s_i)``
    with segment slopes ``s``; the ends are ``v_0 = v_K = 0``.
    """
    count = positions.shape[0]
    velocities = np.zeros_like(positions)
    if count <= 2:
        return velocities
    slope = np.diff(positions, axis=0) / h[:, None]
    inner = count - 2
    matrix = np.zeros((inner, inner))
    index = np.arange(inner)
    matrix[index, index] = 2.0 * (h[:-1] + h[1:])
    matrix[index[1:], index[:-1]] = h[2:]
    matrix[index[:-1], index[1:]] = h[:-2]
    rhs = 3.0 * (h[1:, None] * slope[:-1] + h[:-1, None] * slope[1:])
    velocities[1:-1] = np.linalg.solve(matrix, rhs)
    return velocities


def position_range(coefficients: np.ndarray, h: np.ndarray, knots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact smallest and largest value of each joint over each candidate's motion.

    Each segment is a cubic; its extremes lie at the knots or where its derivative
    (a quadratic) vanishes inside the segment.

    Args:
        coefficients: (B, segments, 4, n), highest power first, in local time.
        h: (B, segments) segment durations.
        knots: (B, K, n) knot positions.

    Returns:
        (lowest, highest), each (B, n).
    """
    c0, c1, c2, c3 = (coefficients[:, :, k] for k in range(4))
    span = h[:, :, None]
    a, b, d = 3.0 * c0, 2.0 * c1, c2
    disc = b * b - 4.0 * a * d
    root = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        quadratic = np.stack([(-b - root) / (2 * a), (-b + root) / (2 * a)])
        linear = np.where(b != 0, -d / b, np.nan)
    candidates = np.where(np.abs(a) > 1e-300, quadratic, linear[None])
    candidates = np.where((disc >= 0) & (candidates > 0) & (candidates < span), candidates, 0.0)
    values = ((c0 * candidates + c1) * candidates + c2) * candidates + c3  # (2, B, segments, n)
    lowest = np.minimum(values.min(axis=(0, 2)), knots.min(axis=1))
    highest = np.maximum(values.max(axis=(0, 2)), knots.max(axis=1))
    return lowest, highest


def peak_speed(coefficients: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Exact largest |velocity| of each joint, (B, n) (velocity is quadratic per segment)."""
    c0, c1, c2 = (coefficients[:, :, k] for k in range(3))
    span = np.broadcast_to(h[:, :, None], c0.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(c0 != 0, -c1 / (3.0 * c0), 0.0)
    vertex = np.clip(vertex, 0.0, span)
    ends = np.stack([np.zeros_like(vertex), span, vertex])
    speeds = np.abs((3.0 * c0 * ends + 2.0 * c1) * ends + c2)
    return speeds.max(axis=(0, 2))
