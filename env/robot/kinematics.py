"""Closed-form DH kinematics in numpy and a numerical inverse-kinematics solver.

The DH product here is the reference the PyBullet model is checked against, and it
is what inverse kinematics of DH robots uses (so IK respects the table exactly as
given, e.g. ``alpha = 1.57`` rather than pi/2).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import least_squares

__all__ = ["dh_end_effector", "dh_frames", "dh_transform", "ik_solutions", "solve_ik"]


def dh_transform(theta: float, a: float, alpha: float, d: float) -> np.ndarray:
    """Homogeneous transform Rz(theta) Tz(d) Tx(a) Rx(alpha) of standard DH."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_frames(dh: Sequence[Sequence[float]], q: Sequence[float]) -> np.ndarray:
    """World transforms of DH frames 0..n, shape ``(n + 1, 4, 4)``."""
    frames = [np.eye(4)]
    for (a, alpha, d), theta in zip(dh, q, strict=True):
        frames.append(frames[-1] @ dh_transform(theta, a, alpha, d))
    return np.stack(frames)


def dh_end_effector(dh: Sequence[Sequence[float]], q: Sequence[float]) -> np.ndarray:
    """Origin of the last DH frame."""
    return dh_frames(dh, q)[-1, :3, 3]


def solve_ik(
    forward: Callable[[np.ndarray], np.ndarray],
    target: np.ndarray,
    guess: np.ndarray,
    limits: np.ndarray,
    tol: float = 1e-9,
    diff_step: float | None = None,
) -> np.ndarray | None:
    """Joint values inside ``limits`` that put ``forward(q)`` on ``target``, or None."""
    result = least_squares(
        lambda q: forward(q) - target,
        np.clip(guess, limits[:, 0], limits[:, 1]),
        bounds=(limits[:, 0], limits[:, 1]),
        xtol=1e-15,
        ftol=1e-15,
        gtol=1e-15,
        max_nfev=200 * len(guess),
        diff_step=diff_step,
    )
    error = float(np.linalg.norm(forward(result.x) - target))
    return result.x if error <= tol else None


def ik_solutions(
    forward: Callable[[np.ndarray], np.ndarray],
    target: np.ndarray,
    limits: np.ndarray,
    seeds: np.ndarray,
    tol: float = 1e-9,
    distinct: float = 1e-3,
    diff_step: float | None = None,
    wanted: int | None = None,
) -> list[np.ndarray]:
    """Distinct IK solutions found from each seed (order of first discovery), the first
    ``wanted`` of them when that is given (the seeds after are not tried)."""
    found: list[np.ndarray] = []
    for seed in seeds:
        if wanted is not None and len(found) >= wanted:
            break
        q = solve_ik(forward, target, seed, limits, tol, diff_step)
        if q is not None and all(np.max(np.abs(q - other)) > distinct for other in found):
            found.append(q)
    return found
