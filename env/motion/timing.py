"""A timing s(t) of a geometric path q(s): toppra's, or its moving average, which bounds the jerk.

toppra's timing keeps the path acceleration s̈ constant between its grid points, so s̈ jumps
there and the jerk of q(s(t)) is unbounded (a controller with a jerk limit cannot follow it).
Its moving average over a window w, σ(t) = (1/w) ∫_{t-w}^{t} s(τ) dτ (s held at rest before
the start and after the end), runs from rest to rest in T + w with

    σ̇(t) = (s(t) - s(t-w)) / w,   σ̈(t) = (ṡ(t) - ṡ(t-w)) / w,   σ⃛(t) = (s̈(t) - s̈(t-w)) / w,

so its jerk is bounded by 2 max |s̈| / w, and every quantity is exact at any instant (s is
piecewise quadratic in t, its integral piecewise cubic).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["PathTiming"]


@dataclass(frozen=True)
class PathTiming:
    """toppra's timing of ``path`` (grid ``gridpoints`` s_i, path speeds ``speeds`` ṡ_i, constant s̈
    between them), averaged over ``window`` seconds when that is positive.

    Attributes:
        path: q(s) with derivatives up to the third (``path(s, order)``: a scipy ``CubicSpline``).
    """

    path: object
    gridpoints: np.ndarray
    speeds: np.ndarray
    window: float = 0.0
    _times: np.ndarray = field(init=False, repr=False)
    _accelerations: np.ndarray = field(init=False, repr=False)
    _integrals: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        s, v = np.asarray(self.gridpoints, dtype=float), np.asarray(self.speeds, dtype=float)
        ds = np.diff(s)
        steps = 2.0 * ds / (v[1:] + v[:-1])
        times = np.concatenate([[0.0], np.cumsum(steps)])
        accelerations = 0.5 * (v[1:] ** 2 - v[:-1] ** 2) / ds
        integrals = np.concatenate([[0.0], np.cumsum(s[:-1] * steps + v[:-1] * steps**2 / 2
                                                     + accelerations * steps**3 / 6)])
        for name, value in (("gridpoints", s), ("speeds", v), ("_times", times),
                            ("_accelerations", accelerations), ("_integrals", integrals)):
            object.__setattr__(self, name, value)

    @property
    def toppra_duration(self) -> float:
        """toppra's own duration, before any averaging."""
        return float(self._times[-1])

    @property
    def duration(self) -> float:
        return self.toppra_duration + self.window

    def averaged(self, window: float) -> PathTiming:
        """The same toppra timing averaged over ``window`` seconds."""
        return PathTiming(self.path, self.gridpoints, self.speeds, float(window))

    def breakpoints(self) -> np.ndarray:
        """The instants where σ̈ has a kink and σ⃛ jumps: toppra's grid times (and them shifted by the window)."""
        if self.window == 0.0:
            return self._times.copy()
        return np.union1d(self._times, self._times + self.window)

    def _toppra(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        """∫s, s, ṡ, s̈ of toppra's timing at times t (any: at rest before 0 and after the end)."""
        times, end = self._times, self._times[-1]
        index = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
        dt = np.clip(t, 0.0, end) - times[index]
        s0, v0, u = self.gridpoints[index], self.speeds[index], self._accelerations[index]
        inside = (t >= 0.0) & (t <= end)
        position = np.where(t < 0.0, 0.0, s0 + v0 * dt + u * dt**2 / 2)
        integral = self._integrals[index] + s0 * dt + v0 * dt**2 / 2 + u * dt**3 / 6
        integral = np.where(t < 0.0, 0.0, integral + np.maximum(t - end, 0.0) * self.gridpoints[-1])
        return integral, position, np.where(inside, v0 + u * dt, 0.0), np.where(inside, u, 0.0)

    def path_state(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        """σ, σ̇, σ̈, σ⃛ at times t (S,) (σ⃛ of toppra's own timing is 0 between its grid points)."""
        t = np.asarray(t, dtype=float)
        now = self._toppra(t)
        if self.window == 0.0:
            return now[1], now[2], now[3], np.zeros_like(t)
        before = self._toppra(t - self.window)
        return tuple((a - b) / self.window for a, b in zip(now, before, strict=True))

    def state(self, t: np.ndarray, jerk: bool = False) -> tuple[np.ndarray, ...]:
        """q, q̇, q̈ (and q⃛ with ``jerk``), each (S, n), at times t (S,)."""
        sigma, speed, acceleration, jolt = (value[:, None] for value in self.path_state(t))
        sigma = np.clip(sigma[:, 0], self.gridpoints[0], self.gridpoints[-1])
        d1, d2 = self.path(sigma, 1), self.path(sigma, 2)
        q, qd, qdd = self.path(sigma), d1 * speed, d2 * speed**2 + d1 * acceleration
        if not jerk:
            return q, qd, qdd
        return q, qd, qdd, self.path(sigma, 3) * speed**3 + 3.0 * d2 * speed * acceleration + d1 * jolt
