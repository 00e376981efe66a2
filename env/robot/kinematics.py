"""Closed-form DH kinematics in numpy and a batched numerical inverse-kinematics solver.

The DH product here is the reference the PyBullet model is checked against, and it
is what inverse kinematics of DH robots uses (so IK respects the table exactly as
given, e.g. ``alpha = 1.57`` rather than pi/2).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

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


#: A run ends once this close to the target (m): far below any acceptance, so the solutions
#: are those of the equations to rounding, whatever method found them.
_DONE = 1e-14
#: A run ends once its damping has grown this far without a step that helps.
_STALLED = 1e10
#: The longest step of one iteration (rad, joint-space norm).
_MAX_STEP = 0.5


def solve_ik(
    forward: Callable[[np.ndarray], np.ndarray],
    target: np.ndarray,
    seeds: np.ndarray,
    limits: np.ndarray,
    iterations: int = 200,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint values inside ``limits`` that put ``forward`` on ``target``, from every seed at once.

    Bounded Levenberg–Marquardt, one independent run per seed batched over all of them:
    ``forward`` maps configurations (B, n) to points (B, 3) and its Jacobian is taken by forward
    differences in the same batch.  A joint on a bound that the step would push past is held
    out of the step, so a seed whose solution lies on a limit still gets there; each step is
    at most ``_MAX_STEP`` rad long, so a far seed does not leap out of its basin.

    Returns:
        The configurations reached (B, n) and their distances to the target (B,) (m).
    """
    lo, hi = limits[:, 0], limits[:, 1]
    q = np.clip(np.array(seeds, dtype=float), lo, hi)
    residual = target - forward(q)
    cost = np.einsum("bi,bi->b", residual, residual)
    damping = np.full(len(q), 1e-3)
    for _ in range(iterations):
        running = np.flatnonzero((cost > _DONE**2) & (damping < _STALLED))
        if not running.size:
            break
        qr, rr = q[running], residual[running]
        jac = _forward_jacobian(forward, qr, target - rr)
        pull = np.einsum("bij,bi->bj", jac, rr)  # J^T r: the way down
        held = ((qr <= lo) & (pull < 0)) | ((qr >= hi) & (pull > 0))
        jac = np.where(held[:, None, :], 0.0, jac)
        normal = np.einsum("bij,bkj->bik", jac, jac)
        scale = np.trace(normal, axis1=1, axis2=2) / 3 + 1e-300
        normal += (damping[running] * scale)[:, None, None] * np.eye(3)
        step = np.einsum("bij,bi->bj", jac, np.linalg.solve(normal, rr[..., None])[..., 0])
        length = np.linalg.norm(step, axis=1)
        step *= np.minimum(1.0, _MAX_STEP / np.maximum(length, 1e-300))[:, None]
        trial = np.clip(qr + step, lo, hi)
        trial_residual = target - forward(trial)
        trial_cost = np.einsum("bi,bi->b", trial_residual, trial_residual)
        better = trial_cost < cost[running]
        kept = running[better]
        q[kept], residual[kept], cost[kept] = trial[better], trial_residual[better], trial_cost[better]
        damping[kept] = np.maximum(damping[kept] / 3, 1e-12)
        damping[running[~better]] *= 10
    return q, np.sqrt(cost)


def _forward_jacobian(forward: Callable[[np.ndarray], np.ndarray], q: np.ndarray, at: np.ndarray) -> np.ndarray:
    """d forward / dq (B, 3, n) by forward differences, ``at`` = forward(q) (B, 3)."""
    n = q.shape[1]
    steps = 1e-7 * np.maximum(1.0, np.abs(q))
    shifted = q[:, None, :] + np.eye(n)[None] * steps[:, :, None]
    moved = forward(shifted.reshape(-1, n)).reshape(len(q), n, 3)
    return ((moved - at[:, None, :]) / steps[:, :, None]).transpose(0, 2, 1)


def ik_solutions(
    forward: Callable[[np.ndarray], np.ndarray],
    target: np.ndarray,
    limits: np.ndarray,
    seeds: np.ndarray,
    tol: float = 1e-9,
    distinct: float = 1e-3,
    wanted: int | None = None,
) -> list[np.ndarray]:
    """Distinct IK solutions (to ``tol`` m) found from the seeds (``solve_ik``; ``forward``
    batched, (B, n) to (B, 3)), in the order of the first seed that reaches each, the first
    ``wanted`` of them when that is given."""
    reached, error = solve_ik(forward, np.asarray(target, dtype=float), np.atleast_2d(seeds), limits)
    found: list[np.ndarray] = []
    for q in reached[error <= tol]:
        if wanted is not None and len(found) >= wanted:
            break
        if all(np.max(np.abs(q - other)) > distinct for other in found):
            found.append(q)
    return found
