"""The design vector: its layout in physical units and its normalised [-1, 1] encoding.

Physical layout: ``[t1..tm, q1..qm (n each), T, qf (n)]``.  In the normalised box,
``T`` and joint values map linearly onto their bounds, and each via-point time is a
fraction of the room left between the previous knot and the end, keeping a minimum
gap ``g * T`` on both sides.  Every point of the box therefore decodes to strictly
increasing knot times and joint values inside the limits.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = ["DesignLayout"]


@dataclass(frozen=True)
class DesignLayout:
    """Where each design variable lives and how it is bounded.

    Attributes:
        via_points: Number m of via points.
        limits: Joint limits, shape ``(n, 2)``.
        duration_range: Bounds of the total duration T (s).
        min_gap: Smallest knot spacing as a fraction of T.
    """

    via_points: int
    limits: np.ndarray
    duration_range: tuple[float, float]
    min_gap: float = 0.01

    def __post_init__(self) -> None:
        assert (self.via_points + 1) * self.min_gap < 1.0, "too many via points for the minimum gap"

    @property
    def dof(self) -> int:
        return int(self.limits.shape[0])

    @property
    def size(self) -> int:
        m, n = self.via_points, self.dof
        return m + m * n + 1 + n

    @cached_property
    def _joint_map(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The columns of the via points' and the final configuration's joints, and each one's
        lower limit and range (every decode asks)."""
        m, n = self.via_points, self.dof
        columns = np.r_[m : m + m * n, m + m * n + 1 : self.size]
        return columns, np.tile(self.limits[:, 0], m + 1), np.tile(self.limits[:, 1] - self.limits[:, 0], m + 1)

    def names(self) -> list[str]:
        m, n = self.via_points, self.dof
        times = [f"t{j}" for j in range(1, m + 1)]
        vias = [f"q{j}[{i}]" for j in range(1, m + 1) for i in range(n)]
        return times + vias + ["T"] + [f"qf[{i}]" for i in range(n)]

    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """(via times, via joint values (m, n), duration, final configuration)."""
        m, n = self.via_points, self.dof
        x = np.asarray(x, dtype=float)
        return x[:m], x[m : m + m * n].reshape(m, n), float(x[m + m * n]), x[m + m * n + 1 :]

    def retimed(self, x: np.ndarray, duration: float) -> np.ndarray:
        """Design ``x`` with total duration ``duration``: via times scaled with it, joint values kept."""
        times, vias, old, final = self.split(x)
        return self.join(times * (duration / old), vias, duration, final)

    @staticmethod
    def join(times: np.ndarray, vias: np.ndarray, duration: float, final: np.ndarray) -> np.ndarray:
        return np.concatenate([np.ravel(times), np.ravel(vias), [duration], np.ravel(final)])

    def knots(self, x: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Knot times and positions (start, via points, final) of design vector ``x``."""
        times, vias, duration, final = self.split(x)
        return np.concatenate([[0.0], times, [duration]]), np.vstack([start, vias, final])

    # -- normalised encoding ----------------------------------------------------------
    def _time_room(self, j: int, previous: float) -> tuple[float, float]:
        """Admissible fraction interval for via time j (1-based) after ``previous``."""
        g, m = self.min_gap, self.via_points
        return previous + g, 1.0 - (m + 1 - j) * g

    def decode(self, z: np.ndarray, clip: bool = True) -> np.ndarray:
        """Physical design vector(s) of point(s) ``z`` of the normalised box, shape (D,) or (B, D).

        ``clip=False`` extends the map linearly beyond the box (finite differences
        at its faces use it); points just outside still decode to increasing times.
        """
        z = np.asarray(z, dtype=float)
        self._check_finite(z, "normalised design vector")
        if z.shape[-1:] != (self.size,) or z.ndim > 2:
            raise ValueError(f"normalised design vector: expected {self.size} values, got {z.shape}")
        rows = np.atleast_2d(z)
        s = ((np.clip(rows, -1.0, 1.0) if clip else rows) + 1.0) / 2.0
        m, n = self.via_points, self.dof
        lo_t, hi_t = self.duration_range
        duration = lo_t + s[:, m + m * n] * (hi_t - lo_t)
        fractions, previous = np.empty((rows.shape[0], m)), np.zeros(rows.shape[0])
        for j in range(1, m + 1):
            lo, hi = self._time_room(j, previous)
            previous = lo + s[:, j - 1] * (hi - lo)
            fractions[:, j - 1] = previous
        x = np.empty_like(s)
        x[:, :m] = fractions * duration[:, None]
        x[:, m + m * n] = duration
        joints, low, span = self._joint_map
        x[:, joints] = low + s[:, joints] * span
        return x if z.ndim == 2 else x[0]

    def decode_jacobian(self, z: np.ndarray) -> np.ndarray:
        """d decode(z, clip=False) / dz, (D, D): the map is linear in T and the joints, and each
        via time is its fraction times T, the fraction depending on the earlier ones."""
        z = np.asarray(z, dtype=float)
        s = (z + 1.0) / 2.0
        m, n = self.via_points, self.dof
        lo_t, hi_t = self.duration_range
        size, t_index = self.size, m + m * n
        duration = lo_t + s[t_index] * (hi_t - lo_t)
        jac = np.zeros((size, size))
        span = self.limits[:, 1] - self.limits[:, 0]
        joints = np.r_[m : m + m * n, t_index + 1 : size]
        jac[joints, joints] = 0.5 * np.concatenate([np.tile(span, m), span])
        jac[t_index, t_index] = 0.5 * (hi_t - lo_t)
        fractions = np.zeros((m, m))  # d fraction_j / d s_k
        previous = 0.0
        for j in range(1, m + 1):
            lo, hi = self._time_room(j, previous)
            fractions[j - 1, j - 1] = hi - lo
            if j > 1:
                fractions[j - 1, : j - 1] = (1.0 - s[j - 1]) * fractions[j - 2, : j - 1]
            previous = lo + s[j - 1] * (hi - lo)
            jac[j - 1, t_index] = previous * jac[t_index, t_index]
        jac[:m, :m] = 0.5 * duration * fractions
        return jac

    def knots_batch(self, X: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Knot times (B, m + 2) and positions (B, m + 2, n) of design vectors X (B, D)."""
        m, n = self.via_points, self.dof
        rows = X.shape[0]
        times, positions = np.empty((rows, m + 2)), np.empty((rows, m + 2, n))
        times[:, 0], times[:, 1:-1], times[:, -1] = 0.0, X[:, :m], X[:, m + m * n]
        positions[:, 0], positions[:, 1:-1] = start, X[:, m : m + m * n].reshape(rows, m, n)
        positions[:, -1] = X[:, m + m * n + 1 :]
        return times, positions

    def scales(self) -> np.ndarray:
        """A typical size of each physical variable (its range): finite-difference steps scale with it."""
        m = self.via_points
        lo_t, hi_t = self.duration_range
        span = self.limits[:, 1] - self.limits[:, 0]
        return np.concatenate([np.full(m, hi_t), np.tile(span, m), [(hi_t - lo_t) or hi_t], span])

    def encode(self, x: np.ndarray) -> np.ndarray:
        """Point of the normalised box for a valid physical design vector ``x``."""
        self.validate(x)
        times, vias, duration, final = self.split(x)
        lo_t, hi_t = self.duration_range
        s_duration = (duration - lo_t) / (hi_t - lo_t) if hi_t > lo_t else 0.0  # a held duration
        s_times, previous = [], 0.0
        for j, t in enumerate(times, start=1):
            lo, hi = self._time_room(j, previous)
            previous = t / duration
            # The room collapses when earlier knots sit at their latest: any s fits.
            s_times.append((previous - lo) / (hi - lo) if hi - lo > 1e-12 else 0.0)
        span = self.limits[:, 1] - self.limits[:, 0]
        s_joints = (np.vstack([vias, final]) - self.limits[:, 0]) / span
        s = self.join(np.array(s_times), s_joints[:-1], s_duration, s_joints[-1])
        return np.clip(2.0 * s - 1.0, -1.0, 1.0)

    # -- validation -------------------------------------------------------------------
    def _check_finite(self, v: np.ndarray, what: str) -> None:
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            names = self.names() if v.size == self.size else None
            label = names[bad[0]] if names else f"element {bad[0]}"
            raise ValueError(f"{what}: {label} is {v[bad[0]]} (must be finite)")

    def validate(self, x: np.ndarray, tol: float = 1e-9) -> None:
        """Raise ValueError naming the first variable that makes ``x`` invalid."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.size,):
            raise ValueError(f"design vector: expected {self.size} values, got shape {x.shape}")
        self._check_finite(x, "design vector")
        times, vias, duration, final = self.split(x)
        lo_t, hi_t = self.duration_range
        if not lo_t - tol <= duration <= hi_t + tol:
            raise ValueError(f"design vector: T = {duration} outside [{lo_t}, {hi_t}]")
        knots = np.concatenate([[0.0], times, [duration]])
        gaps = np.diff(knots) / duration
        if np.any(gaps < self.min_gap - tol):
            j = int(np.argmax(gaps < self.min_gap - tol))
            raise ValueError(
                f"design vector: knot times must increase by at least {self.min_gap:g} T "
                f"(gap {j} is {gaps[j]:.4g} T)"
            )
        joints = np.vstack([vias, final])
        outside = (joints < self.limits[:, 0] - tol) | (joints > self.limits[:, 1] + tol)
        if np.any(outside):
            row, col = np.argwhere(outside)[0]
            label = f"q{row + 1}[{col}]" if row < self.via_points else f"qf[{col}]"
            raise ValueError(f"design vector: {label} = {joints[row, col]} outside the joint limits")
