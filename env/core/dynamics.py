"""Recursive Newton–Euler inverse dynamics in world coordinates, and its reverse mode.

``rnea`` runs after ``kinematics.frames`` on the same ``Data`` and leaves every
per-link intermediate there (velocities, accelerations, each link's own force and
moment, the subtree totals); ``rnea_vjp`` reads them to pull torque adjoints back
onto the joint rates and onto each link's origin and orientation (``Adjoint``),
which ``kinematics.kinematics_vjp`` then takes to the joint angles.

Each sweep reads the fields it needs once, before its loop over the links, and its
loop calls nothing bigger than a cross product: numba counts references at every read
of a tuple's field and around calls it does not inline, which inside the loop cost
ten times the arithmetic.
"""

from __future__ import annotations

import math

from numba import njit

from viapoint.env.core.structures import LEAF
from viapoint.env.core.vector import add_cross, cross_into, inertia_world

__all__ = ["rnea", "rnea_vjp"]


@njit(inline="always", **LEAF)
def _outward(model, data, qd, qdd):
    """Root to leaves: each link's velocity and acceleration from its parent's, and its own
    force and moment about its origin (moment = I alpha + omega x (I omega) + arm x force)."""
    parent, slot, axis, gravity = model.parent, model.slot, model.axis, model.gravity
    mass, com, inertia = model.mass, model.com, model.inertia
    R, p, lever, zaxis, arm = data.R, data.p, data.lever, data.zaxis, data.arm
    omega, alpha, accel, force, moment = data.omega, data.alpha, data.accel, data.force, data.moment
    i_alpha, i_omega, total_force, total_moment = data.i_alpha, data.i_omega, data.total_force, data.total_moment
    tmp, tmp2, spin = data.vectors[0], data.vectors[1], data.vectors[2]
    for link in range(parent.shape[0]):
        up, j = parent[link], slot[link]
        for i in range(3):
            zaxis[link, i] = 0.0
            if up < 0:
                omega[link, i] = 0.0
                alpha[link, i] = 0.0
                accel[link, i] = -gravity[i]
            else:
                omega[link, i] = omega[up, i]
                alpha[link, i] = alpha[up, i]
                lever[link, i] = p[link, i] - p[up, i]
        if up >= 0:
            cross_into(alpha[up], lever[link], tmp)
            cross_into(omega[up], lever[link], tmp2)
            cross_into(omega[up], tmp2, spin)
            for i in range(3):
                accel[link, i] = accel[up, i] + tmp[i] + spin[i]
        if j >= 0:
            for i in range(3):
                zaxis[link, i] = R[link, i, 0] * axis[link, 0] + R[link, i, 1] * axis[link, 1] + R[
                    link, i, 2] * axis[link, 2]
                spin[i] = zaxis[link, i] * qd[j]
            cross_into(omega[link], spin, tmp)
            for i in range(3):
                alpha[link, i] += zaxis[link, i] * qdd[j] + tmp[i]
                omega[link, i] += spin[i]
        for i in range(3):
            arm[link, i] = R[link, i, 0] * com[link, 0] + R[link, i, 1] * com[link, 1] + R[link, i, 2] * com[link, 2]
        cross_into(alpha[link], arm[link], tmp)
        cross_into(omega[link], arm[link], tmp2)
        cross_into(omega[link], tmp2, spin)
        for i in range(3):
            force[link, i] = mass[link] * (accel[link, i] + tmp[i] + spin[i])
        inertia_world(R[link], inertia[link], alpha[link], i_alpha[link])
        inertia_world(R[link], inertia[link], omega[link], i_omega[link])
        cross_into(omega[link], i_omega[link], tmp)
        cross_into(arm[link], force[link], tmp2)
        for i in range(3):
            moment[link, i] = i_alpha[link, i] + tmp[i] + tmp2[i]
            total_force[link, i] = force[link, i]
            total_moment[link, i] = moment[link, i]


@njit(inline="always", **LEAF)
def _sigmoid(x):
    return 0.5 * (1.0 + math.tanh(0.5 * x))


@njit(inline="always", **LEAF)
def _friction(model, i, rate):
    """Joint i's friction torque at rate ``rate`` and its derivative (``robot.friction``)."""
    slope, offset, amplitude = model.friction_slope[i], model.friction_offset[i], model.friction_amplitude[i]
    s = _sigmoid(slope * (rate + offset))
    torque = model.viscous[i] * rate + amplitude * (s - _sigmoid(slope * offset))
    return torque, model.viscous[i] + amplitude * slope * s * (1.0 - s)


@njit(inline="always", **LEAF)
def _inward(model, data, qd, qdd, tau):
    """Leaves to root: each joint's torque from the force and moment its subtree carries, with
    its rotor's inertia and its friction."""
    parent, slot, rotor = model.parent, model.slot, model.rotor
    zaxis, lever, total_force, total_moment = data.zaxis, data.lever, data.total_force, data.total_moment
    tmp = data.vectors[0]
    for i in range(tau.shape[0]):
        tau[i] = rotor[i] * qdd[i] + _friction(model, i, qd[i])[0]
    for link in range(parent.shape[0] - 1, -1, -1):
        j = slot[link]
        if j >= 0:
            tau[j] += zaxis[link, 0] * total_moment[link, 0] + zaxis[link, 1] * total_moment[link, 1] + zaxis[
                link, 2] * total_moment[link, 2]
        up = parent[link]
        if up >= 0:
            cross_into(lever[link], total_force[link], tmp)
            for i in range(3):
                total_force[up, i] += total_force[link, i]
                total_moment[up, i] += total_moment[link, i] + tmp[i]


@njit(**LEAF)
def rnea(model, data, qd, qdd, tau):
    """Joint torques tau (n,) at (data's configuration, qd, qdd); ``data`` keeps the sweeps."""
    _outward(model, data, qd, qdd)
    _inward(model, data, qd, qdd, tau)


@njit(inline="always", **LEAF)
def _inward_vjp(model, data, qd, tau_bar, bar):
    """Reverse of the inward sweep, root first: what each link's subtree force and moment owe."""
    parent, slot, rotor = model.parent, model.slot, model.rotor
    zaxis, lever, total_force, total_moment = data.zaxis, data.lever, data.total_force, data.total_moment
    force_bar, moment_bar, lever_bar, z_bar, qdd_bar = bar.force, bar.moment, bar.lever, bar.zaxis, bar.qdd
    for i in range(tau_bar.shape[0]):
        qdd_bar[i] += rotor[i] * tau_bar[i]
        bar.qd[i] += _friction(model, i, qd[i])[1] * tau_bar[i]
    for link in range(parent.shape[0]):
        up = parent[link]
        if up >= 0:
            for i in range(3):
                moment_bar[link, i] = moment_bar[up, i]
                force_bar[link, i] = force_bar[up, i]
            add_cross(moment_bar[up], lever[link], force_bar[link])
            add_cross(total_force[link], moment_bar[up], lever_bar[link])
        j = slot[link]
        if j >= 0:
            for i in range(3):
                moment_bar[link, i] += tau_bar[j] * zaxis[link, i]
                z_bar[link, i] += tau_bar[j] * total_moment[link, i]


@njit(inline="always", **LEAF)
def _outward_vjp(model, data, qd, qdd, bar):
    """Reverse of the outward sweep, leaves first: each link's moment and force, then its joint
    and the carry from its parent, onto the rates, the origins and the orientations."""
    parent, slot, mass, inertia = model.parent, model.slot, model.mass, model.inertia
    R, zaxis, lever, arm, omega, alpha = data.R, data.zaxis, data.lever, data.arm, data.omega, data.alpha
    force, i_alpha, i_omega = data.force, data.i_alpha, data.i_omega
    point_bar, rotation_bar, force_bar, moment_bar = bar.point, bar.rotation, bar.force, bar.moment
    lever_bar, z_bar, omega_bar, alpha_bar, accel_bar = bar.lever, bar.zaxis, bar.omega, bar.alpha, bar.accel
    qd_bar, qdd_bar = bar.qd, bar.qdd
    t1, t2, spin, g, w, w_bar, arm_bar = (bar.vectors[0], bar.vectors[1], bar.vectors[2], bar.vectors[3],
                                          bar.vectors[4], bar.vectors[5], bar.vectors[6])
    for link in range(parent.shape[0] - 1, -1, -1):
        up, j, nb = parent[link], slot[link], moment_bar[link]
        # moment = I alpha + omega x (I omega) + arm x force
        add_cross(i_omega[link], nb, omega_bar[link])
        cross_into(nb, omega[link], t1)  # adjoint of I omega
        arm_bar[:] = 0.0
        add_cross(force[link], nb, arm_bar)
        add_cross(nb, arm[link], force_bar[link])
        inertia_world(R[link], inertia[link], nb, t2)
        inertia_world(R[link], inertia[link], t1, spin)
        for i in range(3):
            alpha_bar[link, i] += t2[i]
            omega_bar[link, i] += spin[i]
        # the orientation's share of I alpha and I omega: y x ybar + (R I R^T ybar) x v
        add_cross(i_alpha[link], nb, rotation_bar[link])
        add_cross(t2, alpha[link], rotation_bar[link])
        add_cross(i_omega[link], t1, rotation_bar[link])
        add_cross(spin, omega[link], rotation_bar[link])
        # force = m (accel + alpha x arm + omega x (omega x arm))
        for i in range(3):
            g[i] = mass[link] * force_bar[link, i]
            accel_bar[link, i] += g[i]
        add_cross(arm[link], g, alpha_bar[link])
        add_cross(g, alpha[link], arm_bar)
        cross_into(omega[link], arm[link], w)
        add_cross(w, g, omega_bar[link])
        cross_into(g, omega[link], w_bar)
        add_cross(arm[link], w_bar, omega_bar[link])
        add_cross(w_bar, omega[link], arm_bar)
        add_cross(arm[link], arm_bar, rotation_bar[link])
        # the joint: omega = omega_up + z qd, alpha = alpha_up + z qdd + omega_up x (z qd)
        if j >= 0:
            for i in range(3):
                z_bar[link, i] += qdd[j] * alpha_bar[link, i] + qd[j] * omega_bar[link, i]
                qdd_bar[j] += zaxis[link, i] * alpha_bar[link, i]
                qd_bar[j] += zaxis[link, i] * omega_bar[link, i]
            if up >= 0:
                for i in range(3):
                    spin[i] = zaxis[link, i] * qd[j]
                add_cross(spin, alpha_bar[link], omega_bar[up])
                cross_into(alpha_bar[link], omega[up], t1)  # adjoint of z qd
                for i in range(3):
                    z_bar[link, i] += qd[j] * t1[i]
                    qd_bar[j] += zaxis[link, i] * t1[i]
        add_cross(zaxis[link], z_bar[link], rotation_bar[link])
        if up < 0:
            continue
        # accel = accel_up + alpha_up x lever + omega_up x (omega_up x lever)
        ab = accel_bar[link]
        for i in range(3):
            accel_bar[up, i] += ab[i]
            omega_bar[up, i] += omega_bar[link, i]
            alpha_bar[up, i] += alpha_bar[link, i]
        add_cross(lever[link], ab, alpha_bar[up])
        add_cross(ab, alpha[up], lever_bar[link])
        cross_into(omega[up], lever[link], w)
        add_cross(w, ab, omega_bar[up])
        cross_into(ab, omega[up], w_bar)
        add_cross(lever[link], w_bar, omega_bar[up])
        add_cross(w_bar, omega[up], lever_bar[link])
        for i in range(3):
            point_bar[link, i] += lever_bar[link, i]
            point_bar[up, i] -= lever_bar[link, i]


@njit(**LEAF)
def rnea_vjp(model, data, qd, qdd, tau_bar, bar):
    """Adjoint of the torques tau_bar (n,) of the ``rnea`` that wrote ``data``, accumulated into
    ``bar.qd``, ``bar.qdd`` and each link's origin (``bar.point``) and orientation (``bar.rotation``)."""
    for field in (bar.force, bar.moment, bar.lever, bar.zaxis, bar.omega, bar.alpha, bar.accel):
        field[:] = 0.0
    _inward_vjp(model, data, qd, tau_bar, bar)
    _outward_vjp(model, data, qd, qdd, bar)
