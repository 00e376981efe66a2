"""Reverse mode of the dynamics and kinematics of one configuration.

``_rnea_vjp`` is recursive Newton–Euler (the kernel's ``kernels._rnea``, world frame)
differentiated line by line: torque adjoints become velocity and acceleration
adjoints and adjoints of each link's origin and orientation.  ``_kinematics_vjp``
pulls those back onto the joint angles as a force-like sweep to the root: a world
point x with adjoint x̄ on a link below joint j adds ``z_j . ((x - p_j) x x̄)`` to
q̄_j, and an orientation adjoint adds its "moment" ``sum_k R_k x R̄_k`` (a vector v
carried by the link contributes ``v x v̄``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from viapoint.env.kernels import _cross_into, _frames

__all__ = ["point_vjp"]


@njit(cache=True, nogil=True)
def _add_cross(a, b, out):
    """out += a x b."""
    out[0] += a[1] * b[2] - a[2] * b[1]
    out[1] += a[2] * b[0] - a[0] * b[2]
    out[2] += a[0] * b[1] - a[1] * b[0]


@njit(cache=True, nogil=True)
def _inertia_world(R, inertia, v, out):
    """out = R I R^T v."""
    l0 = R[0, 0] * v[0] + R[1, 0] * v[1] + R[2, 0] * v[2]
    l1 = R[0, 1] * v[0] + R[1, 1] * v[1] + R[2, 1] * v[2]
    l2 = R[0, 2] * v[0] + R[1, 2] * v[1] + R[2, 2] * v[2]
    s0 = inertia[0, 0] * l0 + inertia[0, 1] * l1 + inertia[0, 2] * l2
    s1 = inertia[1, 0] * l0 + inertia[1, 1] * l1 + inertia[1, 2] * l2
    s2 = inertia[2, 0] * l0 + inertia[2, 1] * l1 + inertia[2, 2] * l2
    for i in range(3):
        out[i] = R[i, 0] * s0 + R[i, 1] * s1 + R[i, 2] * s2

@njit(cache=True, nogil=True)
def _rnea_vjp(qd, qdd, tau_bar, R, p, parent, slot, axis, mass, com, inertia, gravity, rotor,
              point_bar, moment_bar, qd_bar, qdd_bar, work):
    """Adjoint of the torques tau_bar (n,) pulled back onto qd_bar, qdd_bar (n,) and onto each
    link's origin (point_bar, (L, 3)) and orientation (moment_bar, (L, 3)); all accumulated.

    ``work`` is scratch space of shape (21, L, 3)."""
    links = parent.shape[0]
    work[:] = 0.0
    omega, alpha, accel, zaxis, arm, lever = work[0], work[1], work[2], work[3], work[4], work[5]
    force, moment, i_alpha, i_omega = work[6], work[7], work[8], work[9]
    total_force, total_moment = work[10], work[11]
    force_bar, moment_bar_n, lever_bar, z_bar = work[12], work[13], work[14], work[15]
    omega_bar, alpha_bar, accel_bar = work[16], work[17], work[18]
    t1, t2, spin = work[19, 0], work[19, 1], work[19, 2]
    arm_bar, g, w, w_bar = work[20, 0], work[20, 1], work[20, 2], work[20, 3]
    # forward sweep, as in kernels._rnea, keeping every intermediate
    for link in range(links):
        up = parent[link]
        if up < 0:
            for i in range(3):
                accel[link, i] = -gravity[i]
        else:
            for i in range(3):
                omega[link, i], alpha[link, i] = omega[up, i], alpha[up, i]
                lever[link, i] = p[link, i] - p[up, i]
            _cross_into(alpha[up], lever[link], t1)
            _cross_into(omega[up], lever[link], t2)
            _cross_into(omega[up], t2, spin)
            for i in range(3):
                accel[link, i] = accel[up, i] + t1[i] + spin[i]
        j = slot[link]
        for i in range(3):
            zaxis[link, i] = R[link, i, 0] * axis[link, 0] + R[link, i, 1] * axis[link, 1] + R[link, i, 2] * axis[
                link, 2]
        if j >= 0:
            for i in range(3):
                spin[i] = zaxis[link, i] * qd[j]
            _cross_into(omega[link], spin, t1)
            for i in range(3):
                alpha[link, i] += zaxis[link, i] * qdd[j] + t1[i]
                omega[link, i] += spin[i]
        for i in range(3):
            arm[link, i] = R[link, i, 0] * com[link, 0] + R[link, i, 1] * com[link, 1] + R[link, i, 2] * com[link, 2]
        _cross_into(alpha[link], arm[link], t1)
        _cross_into(omega[link], arm[link], t2)
        _cross_into(omega[link], t2, spin)
        for i in range(3):
            force[link, i] = mass[link] * (accel[link, i] + t1[i] + spin[i])
        _inertia_world(R[link], inertia[link], alpha[link], i_alpha[link])
        _inertia_world(R[link], inertia[link], omega[link], i_omega[link])
        _cross_into(omega[link], i_omega[link], t1)
        _cross_into(arm[link], force[link], t2)
        for i in range(3):
            moment[link, i] = i_alpha[link, i] + t1[i] + t2[i]
    total_force[:] = force
    total_moment[:] = moment
    for link in range(links - 1, -1, -1):
        up = parent[link]
        if up >= 0:
            _cross_into(lever[link], total_force[link], t1)
            for i in range(3):
                total_force[up, i] += total_force[link, i]
                total_moment[up, i] += total_moment[link, i] + t1[i]
    # reverse of the inward sweep, root first: what each link's force and moment owe
    for i in range(tau_bar.shape[0]):
        qdd_bar[i] += rotor[i] * tau_bar[i]
    for link in range(links):
        up = parent[link]
        if up >= 0:
            for i in range(3):
                moment_bar_n[link, i] = moment_bar_n[up, i]
                force_bar[link, i] = force_bar[up, i]
            _add_cross(moment_bar_n[up], lever[link], force_bar[link])
            _add_cross(total_force[link], moment_bar_n[up], lever_bar[link])
        j = slot[link]
        if j >= 0:
            for i in range(3):
                moment_bar_n[link, i] += tau_bar[j] * zaxis[link, i]
                z_bar[link, i] += tau_bar[j] * total_moment[link, i]
    # reverse of the outward sweep, leaves first
    for link in range(links - 1, -1, -1):
        up = parent[link]
        j = slot[link]
        nb = moment_bar_n[link]
        # moment = I alpha + omega x (I omega) + arm x force
        _add_cross(i_omega[link], nb, omega_bar[link])
        _cross_into(nb, omega[link], t1)  # adjoint of I omega
        for i in range(3):
            arm_bar[i] = 0.0
        _add_cross(force[link], nb, arm_bar)
        _add_cross(nb, arm[link], force_bar[link])
        _inertia_world(R[link], inertia[link], nb, t2)
        _inertia_world(R[link], inertia[link], t1, spin)
        for i in range(3):
            alpha_bar[link, i] += t2[i]
            omega_bar[link, i] += spin[i]
        # the orientation's share of I alpha and I omega: y x ybar + (R I R^T ybar) x v
        _add_cross(i_alpha[link], nb, moment_bar[link])
        _add_cross(t2, alpha[link], moment_bar[link])
        _add_cross(i_omega[link], t1, moment_bar[link])
        _add_cross(spin, omega[link], moment_bar[link])
        # force = m (accel + alpha x arm + omega x (omega x arm))
        for i in range(3):
            g[i] = mass[link] * force_bar[link, i]
            accel_bar[link, i] += g[i]
        _add_cross(arm[link], g, alpha_bar[link])
        _add_cross(g, alpha[link], arm_bar)
        _cross_into(omega[link], arm[link], w)
        _add_cross(w, g, omega_bar[link])
        _cross_into(g, omega[link], w_bar)
        _add_cross(arm[link], w_bar, omega_bar[link])
        _add_cross(w_bar, omega[link], arm_bar)
        _add_cross(arm[link], arm_bar, moment_bar[link])
        # the joint: omega = omega_up + z qd, alpha = alpha_up + z qdd + omega_up x (z qd)
        if j >= 0:
            ab, ob = alpha_bar[link], omega_bar[link]
            for i in range(3):
                z_bar[link, i] += qdd[j] * ab[i] + qd[j] * ob[i]
                qdd_bar[j] += zaxis[link, i] * ab[i]
                qd_bar[j] += zaxis[link, i] * ob[i]
            if up >= 0:
                for i in range(3):
                    spin[i] = zaxis[link, i] * qd[j]
                _add_cross(spin, ab, omega_bar[up])
                _cross_into(ab, omega[up], t1)  # adjoint of z qd
                for i in range(3):
                    z_bar[link, i] += qd[j] * t1[i]
                    qd_bar[j] += zaxis[link, i] * t1[i]
        _add_cross(zaxis[link], z_bar[link], moment_bar[link])
        if up < 0:
            continue
        # accel = accel_up + alpha_up x lever + omega_up x (omega_up x lever)
        ab = accel_bar[link]
        for i in range(3):
            accel_bar[up, i] += ab[i]
            omega_bar[up, i] += omega_bar[link, i]
            alpha_bar[up, i] += alpha_bar[link, i]
        _add_cross(lever[link], ab, alpha_bar[up])
        _add_cross(ab, alpha[up], lever_bar[link])
        _cross_into(omega[up], lever[link], w)
        _add_cross(w, ab, omega_bar[up])
        _cross_into(ab, omega[up], w_bar)
        _add_cross(lever[link], w_bar, omega_bar[up])
        _add_cross(w_bar, omega[up], lever_bar[link])
        for i in range(3):
            point_bar[link, i] += lever_bar[link, i]
            point_bar[up, i] -= lever_bar[link, i]


@njit(cache=True, nogil=True)
def _kinematics_vjp(R, p, parent, slot, axis, point_bar, moment_bar, q_bar):
    """q_bar += the pull-back of link-origin and orientation adjoints through forward kinematics."""
    links = parent.shape[0]
    force, torque = point_bar.copy(), moment_bar.copy()
    for link in range(links):
        _add_cross(p[link], point_bar[link], torque[link])
    for link in range(links - 1, -1, -1):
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
def point_vjp(q, point_bar, parent, slot, rot, trans, axis, link, offset):
    """q_bar (n,) = J(q)^T point_bar for the world point ``offset`` fixed in ``link``."""
    links = parent.shape[0]
    R, p = np.empty((links, 3, 3)), np.empty((links, 3))
    _frames(q, parent, slot, rot, trans, axis, R, p, np.empty((3, 3)), np.empty((3, 3)))
    bars, moments = np.zeros((links, 3)), np.zeros((links, 3))
    arm = np.empty(3)
    for i in range(3):
        arm[i] = R[link, i, 0] * offset[0] + R[link, i, 1] * offset[1] + R[link, i, 2] * offset[2]
        bars[link, i] = point_bar[i]
    _add_cross(arm, point_bar, moments[link])
    q_bar = np.zeros(q.shape[0])
    _kinematics_vjp(R, p, parent, slot, axis, bars, moments, q_bar)
    return q_bar
