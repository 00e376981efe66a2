"""The on-goal projection: a configuration moved onto the goal's inverse-kinematics set."""

from __future__ import annotations

import numpy as np
from numba import njit

from viapoint.env.core.kinematics import frames, link_point
from viapoint.env.core.structures import LEAF, Model, new_data

__all__ = ["project_on_goal"]


@njit(**LEAF)
def _det3(m):
    return (m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1]) - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
            + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]))


@njit(**LEAF)
def _position_jacobian(model, data, ee, jac):
    """The end effector's position Jacobian (3, n) at the configuration ``data`` holds."""
    z, slot, axis, R, p = data.vectors[0], model.slot, model.axis, data.R, data.p
    for link in range(slot.shape[0]):
        j = slot[link]
        if j < 0:
            continue
        for i in range(3):
            z[i] = R[link, i, 0] * axis[link, 0] + R[link, i, 1] * axis[link, 1] + R[link, i, 2] * axis[link, 2]
        dx, dy, dz = ee[0] - p[link, 0], ee[1] - p[link, 1], ee[2] - p[link, 2]
        jac[0, j] = z[1] * dz - z[2] * dy
        jac[1, j] = z[2] * dx - z[0] * dz
        jac[2, j] = z[0] * dy - z[1] * dx


@njit(**LEAF)
def _damped_step(jac, error, normal, cramer, solution):
    """solution of (J J^T + mu I) solution = error by Cramer's rule; False if singular."""
    n = jac.shape[1]
    scale = 0.0
    for a in range(3):
        for b in range(3):
            total = 0.0
            for j in range(n):
                total += jac[a, j] * jac[b, j]
            normal[a, b] = total
        scale = max(scale, normal[a, a])
    for a in range(3):
        normal[a, a] += 1e-12 * scale + 1e-300
    det = _det3(normal)
    if det == 0.0:
        return False
    for c in range(3):
        for i in range(3):
            for k in range(3):
                cramer[i, k] = error[i] if k == c else normal[i, k]
        solution[c] = _det3(cramer) / det
    return True


@njit(**LEAF)
def _project(model, data, q, goal, limits, iterations, jac, scratch):
    """q moved onto goal's IK set in place (see ``project_on_goal``); jac (3, n), scratch (9, 3)."""
    normal, cramer, ee, error, solution = scratch[0:3], scratch[3:6], scratch[6], scratch[7], scratch[8]
    n = q.shape[0]
    for _ in range(iterations):
        frames(model, data, q)
        link_point(data, model.ee_link, model.ee_offset, ee)
        for i in range(3):
            error[i] = goal[i] - ee[i]
        if error[0] ** 2 + error[1] ** 2 + error[2] ** 2 < 1e-26:
            break
        _position_jacobian(model, data, ee, jac)
        if not _damped_step(jac, error, normal, cramer, solution):
            break
        for j in range(n):
            step = jac[0, j] * solution[0] + jac[1, j] * solution[1] + jac[2, j] * solution[2]
            q[j] = min(max(q[j] + step, limits[j, 0]), limits[j, 1])


@njit(cache=True, nogil=True)
def project_on_goal(model, configurations, goals, limits, iterations):
    """Each row moved onto the goal's inverse-kinematics set by damped Gauss–Newton steps.

    From a configuration w, steps ``J^T (J J^T + mu I)^-1 (goal - p)`` (held inside
    the joint limits) lead to the nearest point of the set in the sense of
    minimum-norm corrections: for a redundant arm a smooth map of w, for a
    non-redundant one the IK solution of w's basin.  Rows that cannot reach the
    goal end where the steps stall (the position term then prices the miss).
    """
    model = Model(*model)
    out = configurations.copy()
    data, jac, scratch = new_data(model), np.empty((3, out.shape[1])), np.empty((9, 3))
    for r in range(out.shape[0]):
        _project(model, data, out[r], goals[r], limits, iterations, jac, scratch)
    return out
