"""Forward kinematics of the tree and its reverse mode.

``frames`` writes every link's world orientation and origin into ``Data``;
``kinematics_vjp`` pulls adjoints of those poses back onto the joint angles as a
force-like sweep to the root: a world point x with adjoint x̄ on a link below
joint j adds ``z_j . ((x - p_j) x x̄)`` to q̄_j, and an orientation adjoint adds
its "moment" ``sum_k R_k x R̄_k`` (a vector v carried by the link contributes
``v x v̄``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from viapoint.env.core.structures import LEAF, Model, new_adjoint, new_data
from viapoint.env.core.vector import add_cross, rotate

__all__ = ["frames", "kinematics_vjp", "link_point", "link_points", "tool_rotations", "tool_vjp"]


@njit(**LEAF)
def _rodrigues(axis, theta, out):
    c, s = math.cos(theta), math.sin(theta)
    v = 1.0 - c
    x, y, z = axis[0], axis[1], axis[2]
    out[0, 0] = c + x * x * v
    out[0, 1] = x * y * v - z * s
    out[0, 2] = x * z * v + y * s
    out[1, 0] = y * x * v + z * s
    out[1, 1] = c + y * y * v
    out[1, 2] = y * z * v - x * s
    out[2, 0] = z * x * v - y * s
    out[2, 1] = z * y * v + x * s
    out[2, 2] = c + z * z * v


@njit(**LEAF)
def _turn(R, link, frame, axis, theta, turn):
    """R[link] = frame turned by theta about a general joint axis (frame: parent times joint frame);
    ``frames`` turns about z itself."""
    _rodrigues(axis, theta, turn)
    for i in range(3):
        for k in range(3):
            total = 0.0
            for m in range(3):
                total += frame[i, m] * turn[m, k]
            R[link, i, k] = total


@njit(**LEAF)
def frames(model, data, q):
    """World rotation ``data.R[l]`` and origin ``data.p[l]`` of every link at configuration q."""
    # fields are read once, outside the loops: numba counts references at each read of a tuple's field
    parent, slot, rot, trans, axis = model.parent, model.slot, model.rotation, model.translation, model.axis
    R, p, frame, turn = data.R, data.p, data.joint_frame, data.turn
    for link in range(parent.shape[0]):
        up = parent[link]
        if up < 0:
            for i in range(3):
                p[link, i] = trans[link, i]
                for j in range(3):
                    frame[i, j] = rot[link, i, j]
        else:
            for i in range(3):
                acc = p[up, i]
                for j in range(3):
                    acc += R[up, i, j] * trans[link, j]
                    total = 0.0
                    for m in range(3):
                        total += R[up, i, m] * rot[link, m, j]
                    frame[i, j] = total
                p[link, i] = acc
        j = slot[link]
        if j >= 0 and axis[link, 0] == 0.0 and axis[link, 1] == 0.0 and axis[link, 2] == 1.0:
            # the common case, a turn about the joint frame's z: R = R_joint Rz(theta)
            c, s = math.cos(q[j]), math.sin(q[j])
            for i in range(3):
                R[link, i, 0] = c * frame[i, 0] + s * frame[i, 1]
                R[link, i, 1] = c * frame[i, 1] - s * frame[i, 0]
                R[link, i, 2] = frame[i, 2]
        elif j >= 0:
            _turn(R, link, frame, axis[link], q[j], turn)
        else:
            for i in range(3):
                for k in range(3):
                    R[link, i, k] = frame[i, k]


@njit(**LEAF)
def link_point(data, link, offset, out):
    """out = the world position of the point ``offset`` fixed in ``link`` (after ``frames``)."""
    R, p = data.R, data.p
    for i in range(3):
        out[i] = p[link, i] + R[link, i, 0] * offset[0] + R[link, i, 1] * offset[1] + R[link, i, 2] * offset[2]


@njit(cache=True, nogil=True)
def link_points(model, qs, point_link, point_offset):
    """World positions (S, P, 3) of points fixed in links, for each configuration row of qs."""
    model = Model(*model)
    out = np.empty((qs.shape[0], point_link.shape[0], 3))
    _points_into(model, new_data(model), qs, point_link, point_offset, out)
    return out


@njit(**LEAF)
def _points_into(model, data, qs, point_link, point_offset, out):
    for r in range(qs.shape[0]):
        frames(model, data, qs[r])
        for k in range(point_link.shape[0]):
            link_point(data, point_link[k], point_offset[k], out[r, k])


@njit(**LEAF)
def kinematics_vjp(model, data, bar):
    """bar.q += the pull-back of ``bar.point`` and ``bar.rotation`` through forward kinematics."""
    parent, slot, axis, R, p = model.parent, model.slot, model.axis, data.R, data.p
    force, torque, point, q_bar = bar.kin_force, bar.kin_moment, bar.point, bar.q
    rotation = bar.rotation
    for link in range(parent.shape[0]):
        for i in range(3):
            force[link, i] = point[link, i]
            torque[link, i] = rotation[link, i]
        add_cross(p[link], point[link], torque[link])
    for link in range(parent.shape[0] - 1, -1, -1):
        j = slot[link]
        if j >= 0:
            total = 0.0
            for i in range(3):
                z_i = R[link, i, 0] * axis[link, 0] + R[link, i, 1] * axis[link, 1] + R[link, i, 2] * axis[link, 2]
                c = p[link, (i + 1) % 3] * force[link, (i + 2) % 3] - p[link, (i + 2) % 3] * force[link, (i + 1) % 3]
                total += z_i * (torque[link, i] - c)
            q_bar[j] += total
        up = parent[link]
        if up >= 0:
            for i in range(3):
                force[up, i] += force[link, i]
                torque[up, i] += torque[link, i]


@njit(cache=True, nogil=True)
def tool_rotations(model, qs):
    """The tool frame's world orientation (S, 3, 3), ``R_ee ee_rotation``, for each row of qs."""
    model = Model(*model)
    data, out = new_data(model), np.empty((qs.shape[0], 3, 3))
    link, tool = model.ee_link, model.ee_rotation
    for r in range(qs.shape[0]):
        frames(model, data, qs[r])
        for i in range(3):
            for j in range(3):
                out[r, i, j] = (data.R[link, i, 0] * tool[0, j] + data.R[link, i, 1] * tool[1, j]
                                + data.R[link, i, 2] * tool[2, j])
    return out


@njit(cache=True, nogil=True)
def tool_vjp(model, q, point_bar, moment_bar):
    """q_bar (n,) = J(q)^T [point_bar; moment_bar] for the tool point (``point_bar``, world) and the
    tool frame's orientation, as the moment ``moment_bar``: dy = moment_bar . omega for a world
    rotation omega of the frame (zero for a position alone)."""
    model = Model(*model)
    data, bar = new_data(model), new_adjoint(model)
    frames(model, data, q)
    link = model.ee_link
    arm = np.empty(3)
    rotate(data.R[link], model.ee_offset, arm)
    bar.point[link] = point_bar
    add_cross(arm, point_bar, bar.rotation[link])
    for i in range(3):
        bar.rotation[link, i] += moment_bar[i]
    kinematics_vjp(model, data, bar)
    return bar.q
