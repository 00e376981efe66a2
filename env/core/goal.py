"""The on-goal projection: a configuration moved onto the goal's inverse-kinematics set."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from viapoint.env.core.kinematics import frames, link_point
from viapoint.env.core.structures import LEAF, Model, new_data

__all__ = ["ORIENTATION_LENGTH", "project_on_goal", "project_on_pose"]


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
def _block_outward(jac, q, limits, joints):
    """Joints on a limit whose step (joints[0]) points out of it, blocked (joints[1] = 1, their
    Jacobian columns zeroed) so that the next solve moves the others; whether any was new.
    Clipping such a step instead would leave the free joints a step made for all of them, and
    the projection would creep along the limit, never settling (a second projection moving on)."""
    newly = False
    for j in range(q.shape[0]):
        if joints[1, j] == 0.0 and ((q[j] <= limits[j, 0] and joints[0, j] < 0.0)
                                    or (q[j] >= limits[j, 1] and joints[0, j] > 0.0)):
            joints[1, j] = 1.0
            newly = True
            for a in range(jac.shape[0]):
                jac[a, j] = 0.0
    return newly


@njit(**LEAF)
def _joint_steps(jac, solution, joints):
    """joints[0] = J^T solution."""
    for j in range(jac.shape[1]):
        step = 0.0
        for a in range(jac.shape[0]):
            step += jac[a, j] * solution[a]
        joints[0, j] = step


@njit(**LEAF)
def _free_step(jac, error, q, limits, joints, system, cramer, solution):
    """One damped Gauss-Newton step of q (in place) towards the residual ``error`` by the joints
    free to move (``_block_outward``), held inside the limits; False if the solve is singular.
    A position residual (3 rows) is solved by Cramer's rule on system (3, 3) with ``cramer``, a
    pose residual (6 rows) by elimination on system (6, 7)."""
    joints[1, :] = 0.0
    for _ in range(q.shape[0] + 1):
        if jac.shape[0] == 3:
            solved = _damped_step(jac, error, system, cramer, solution)
        else:
            solved = _solve_damped(jac, error, system, solution)
        if not solved:
            return False
        _joint_steps(jac, solution, joints)
        if not _block_outward(jac, q, limits, joints):
            break
    for j in range(q.shape[0]):
        q[j] = min(max(q[j] + joints[0, j], limits[j, 0]), limits[j, 1])
    return True


@njit(**LEAF)
def _project(model, data, q, goal, limits, iterations, jac, scratch, joints):
    """q moved onto goal's IK set in place (see ``project_on_goal``); jac (3, n), scratch (9, 3),
    joints (2, n)."""
    normal, cramer, ee, error, solution = scratch[0:3], scratch[3:6], scratch[6], scratch[7], scratch[8]
    for _ in range(iterations):
        frames(model, data, q)
        link_point(data, model.ee_link, model.ee_offset, ee)
        for i in range(3):
            error[i] = goal[i] - ee[i]
        if error[0] ** 2 + error[1] ** 2 + error[2] ** 2 < 1e-26:
            break
        _position_jacobian(model, data, ee, jac)
        if not _free_step(jac, error, q, limits, joints, normal, cramer, solution):
            break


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
    joints = np.empty((2, out.shape[1]))
    for r in range(out.shape[0]):
        _project(model, data, out[r], goals[r], limits, iterations, jac, scratch, joints)
    return out


#: Metres per radian in the pose projection's residual: an orientation error of 1 rad weighs
#: as a position error of 10 cm (the links' scale).
ORIENTATION_LENGTH = 0.1
#: The largest residual one step of the pose projection aims to remove (m, or 10 cm per rad).
_STEP = 0.05


@njit(**LEAF)
def _pose_error(data, model, goal, rotation, error):
    """error (6,) = [goal - p_tool; L * log(R_goal R_tool^T)] (the world rotation vector that
    takes the tool frame to the goal's); returns its squared norm."""
    R, link, tool = data.R, model.ee_link, model.ee_rotation
    ee = error[3:6]  # scratch for the tool point, overwritten below
    link_point(data, link, model.ee_offset, ee)
    for i in range(3):
        error[i] = goal[i] - ee[i]
    # N = R_goal R_tool^T with R_tool = R_link tool
    n = data.joint_frame  # scratch (3, 3)
    for i in range(3):
        for j in range(3):
            total = 0.0
            for k in range(3):
                tool_jk = R[link, j, 0] * tool[0, k] + R[link, j, 1] * tool[1, k] + R[link, j, 2] * tool[2, k]
                total += rotation[i, k] * tool_jk
            n[i, j] = total
    trace = n[0, 0] + n[1, 1] + n[2, 2]
    skew0, skew1, skew2 = n[2, 1] - n[1, 2], n[0, 2] - n[2, 0], n[1, 0] - n[0, 1]
    cosine = min(max(0.5 * (trace - 1.0), -1.0), 1.0)
    angle = math.acos(cosine)
    sine = math.sin(angle)
    scale = 0.5 if sine < 1e-9 else 0.5 * angle / sine
    error[3], error[4], error[5] = (ORIENTATION_LENGTH * scale * skew0, ORIENTATION_LENGTH * scale * skew1,
                                    ORIENTATION_LENGTH * scale * skew2)
    total = 0.0
    for i in range(6):
        total += error[i] * error[i]
    return total


@njit(**LEAF)
def _pose_jacobian(model, data, jac):
    """The tool's position rows and (scaled by ORIENTATION_LENGTH) angular rows, (6, n)."""
    slot, axis, R = model.slot, model.axis, data.R
    ee = data.vectors[1]
    link_point(data, model.ee_link, model.ee_offset, ee)
    _position_jacobian(model, data, ee, jac)  # rows 0-2
    for link in range(slot.shape[0]):
        j = slot[link]
        if j < 0:
            continue
        for i in range(3):  # the joint's world axis
            jac[3 + i, j] = ORIENTATION_LENGTH * (R[link, i, 0] * axis[link, 0] + R[link, i, 1] * axis[link, 1]
                                                  + R[link, i, 2] * axis[link, 2])


@njit(**LEAF)
def _solve_damped(jac, error, system, solution):
    """solution (6,) of (J J^T + mu I) solution = error by Gaussian elimination with partial
    pivoting on system (6, 7); False if singular."""
    n, m = jac.shape[1], 6
    scale = 0.0
    for a in range(m):
        for b in range(m):
            total = 0.0
            for j in range(n):
                total += jac[a, j] * jac[b, j]
            system[a, b] = total
        system[a, m] = error[a]
        scale = max(scale, system[a, a])
    for a in range(m):
        system[a, a] += 1e-12 * scale + 1e-300
    for c in range(m):
        pivot = c
        for r in range(c + 1, m):
            if abs(system[r, c]) > abs(system[pivot, c]):
                pivot = r
        if system[pivot, c] == 0.0:
            return False
        for k in range(m + 1):
            system[c, k], system[pivot, k] = system[pivot, k], system[c, k]
        for r in range(c + 1, m):
            factor = system[r, c] / system[c, c]
            for k in range(c, m + 1):
                system[r, k] -= factor * system[c, k]
    for c in range(m - 1, -1, -1):
        total = system[c, m]
        for k in range(c + 1, m):
            total -= system[c, k] * solution[k]
        solution[c] = total / system[c, c]
    return True


@njit(**LEAF)
def _project_pose(model, data, q, goal, rotation, limits, iterations, jac, system, vectors, joints):
    """q moved onto the goal pose's IK set in place (see ``project_on_pose``)."""
    error, solution = vectors[0], vectors[1]
    for _ in range(iterations):
        frames(model, data, q)
        size = _pose_error(data, model, goal, rotation, error)
        if size < 1e-26:
            break
        if size > _STEP * _STEP:  # far away: a step towards it, not a leap the linearisation cannot hold
            shrink = _STEP / math.sqrt(size)
            for a in range(6):
                error[a] *= shrink
        _pose_jacobian(model, data, jac)
        if not _free_step(jac, error, q, limits, joints, system, system, solution):
            break


@njit(cache=True, nogil=True)
def project_on_pose(model, configurations, goals, rotations, limits, iterations):
    """``project_on_goal`` for a goal pose: each row moved onto the set where the tool point is at
    goals[r] and the tool frame at rotations[r], by damped Gauss–Newton steps on the six-row
    residual [position; ORIENTATION_LENGTH x rotation vector]."""
    model = Model(*model)
    out = configurations.copy()
    data, jac = new_data(model), np.empty((6, out.shape[1]))
    system, vectors, joints = np.empty((6, 7)), np.empty((2, 6)), np.empty((2, out.shape[1]))
    for r in range(out.shape[0]):
        _project_pose(model, data, out[r], goals[r], rotations[r], limits, iterations, jac, system, vectors, joints)
    return out
