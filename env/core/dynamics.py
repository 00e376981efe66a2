"""Recursive Newton–Euler inverse dynamics in world coordinates, and its reverse mode.

``rnea`` runs after ``kinematics.frames`` on the same ``Data`` and leaves every
per-link intermediate there (velocities, accelerations, each link's own force and
moment, the subtree totals); ``rnea_vjp`` reads them to pull torque adjoints back
onto the joint rates and onto each link's origin and orientation (``Adjoint``),
which ``kinematics.kinematics_vjp`` then takes to the joint angles.
"""

from __future__ import annotations

from numba import njit

from viapoint.env.core.vector import add_cross, cross_into, inertia_world

__all__ = ["rnea", "rnea_vjp"]


@njit(cache=True, nogil=True)
def _outward(model, data, link, qd, qdd):
    """Velocity and acceleration of ``link`` from its parent's, and its own force and moment."""
    up, j = model.parent[link], model.slot[link]
    omega, alpha, accel, lever, zaxis = data.omega, data.alpha, data.accel, data.lever, data.zaxis
    tmp, tmp2, spin = data.vectors[0], data.vectors[1], data.vectors[2]
    R = data.R[link]
    for i in range(3):
        zaxis[link, i] = 0.0
        if up < 0:
            omega[link, i] = 0.0
            alpha[link, i] = 0.0
            accel[link, i] = -model.gravity[i]
        else:
            omega[link, i] = omega[up, i]
            alpha[link, i] = alpha[up, i]
            lever[link, i] = data.p[link, i] - data.p[up, i]
    if up >= 0:
        cross_into(alpha[up], lever[link], tmp)
        cross_into(omega[up], lever[link], tmp2)
        cross_into(omega[up], tmp2, spin)
        for i in range(3):
            accel[link, i] = accel[up, i] + tmp[i] + spin[i]
    if j >= 0:
        axis = model.axis[link]
        for i in range(3):
            zaxis[link, i] = R[i, 0] * axis[0] + R[i, 1] * axis[1] + R[i, 2] * axis[2]
            spin[i] = zaxis[link, i] * qd[j]
        cross_into(omega[link], spin, tmp)
        for i in range(3):
            alpha[link, i] += zaxis[link, i] * qdd[j] + tmp[i]
            omega[link, i] += spin[i]
    com, arm = model.com[link], data.arm[link]
    for i in range(3):
        arm[i] = R[i, 0] * com[0] + R[i, 1] * com[1] + R[i, 2] * com[2]
    cross_into(alpha[link], arm, tmp)
    cross_into(omega[link], arm, tmp2)
    cross_into(omega[link], tmp2, spin)
    for i in range(3):
        data.force[link, i] = model.mass[link] * (accel[link, i] + tmp[i] + spin[i])
    # moment about the origin = I alpha + omega x (I omega) + arm x force
    inertia_world(R, model.inertia[link], alpha[link], data.i_alpha[link])
    inertia_world(R, model.inertia[link], omega[link], data.i_omega[link])
    cross_into(omega[link], data.i_omega[link], tmp)
    cross_into(arm, data.force[link], tmp2)
    for i in range(3):
        data.moment[link, i] = data.i_alpha[link, i] + tmp[i] + tmp2[i]
        data.total_force[link, i] = data.force[link, i]
        data.total_moment[link, i] = data.moment[link, i]


@njit(cache=True, nogil=True)
def rnea(model, data, qd, qdd, tau):
    """Joint torques tau (n,) at (data's configuration, qd, qdd); ``data`` keeps the sweeps."""
    links = model.parent.shape[0]
    for link in range(links):
        _outward(model, data, link, qd, qdd)
    for i in range(tau.shape[0]):
        tau[i] = model.rotor[i] * qdd[i]
    tmp = data.vectors[0]
    for link in range(links - 1, -1, -1):
        j = model.slot[link]
        if j >= 0:
            tau[j] += data.zaxis[link, 0] * data.total_moment[link, 0] + data.zaxis[link, 1] * data.total_moment[
                link, 1] + data.zaxis[link, 2] * data.total_moment[link, 2]
        up = model.parent[link]
        if up >= 0:
            cross_into(data.lever[link], data.total_force[link], tmp)
            for i in range(3):
                data.total_force[up, i] += data.total_force[link, i]
                data.total_moment[up, i] += data.total_moment[link, i] + tmp[i]


@njit(cache=True, nogil=True)
def _inward_vjp(model, data, tau_bar, bar):
    """Reverse of the inward sweep, root first: what each link's subtree force and moment owe."""
    for i in range(tau_bar.shape[0]):
        bar.qdd[i] += model.rotor[i] * tau_bar[i]
    for link in range(model.parent.shape[0]):
        up = model.parent[link]
        if up >= 0:
            for i in range(3):
                bar.moment[link, i] = bar.moment[up, i]
                bar.force[link, i] = bar.force[up, i]
            add_cross(bar.moment[up], data.lever[link], bar.force[link])
            add_cross(data.total_force[link], bar.moment[up], bar.lever[link])
        j = model.slot[link]
        if j >= 0:
            for i in range(3):
                bar.moment[link, i] += tau_bar[j] * data.zaxis[link, i]
                bar.zaxis[link, i] += tau_bar[j] * data.total_moment[link, i]


@njit(cache=True, nogil=True)
def _moment_vjp(model, data, link, bar, arm_bar):
    """Reverse of moment = I alpha + omega x (I omega) + arm x force, onto rates and orientation."""
    nb, t1, t2, spin = bar.moment[link], bar.vectors[0], bar.vectors[1], bar.vectors[2]
    R, inertia, omega, alpha = data.R[link], model.inertia[link], data.omega[link], data.alpha[link]
    add_cross(data.i_omega[link], nb, bar.omega[link])
    cross_into(nb, omega, t1)  # adjoint of I omega
    add_cross(data.force[link], nb, arm_bar)
    add_cross(nb, data.arm[link], bar.force[link])
    inertia_world(R, inertia, nb, t2)
    inertia_world(R, inertia, t1, spin)
    for i in range(3):
        bar.alpha[link, i] += t2[i]
        bar.omega[link, i] += spin[i]
    # the orientation's share of I alpha and I omega: y x ybar + (R I R^T ybar) x v
    add_cross(data.i_alpha[link], nb, bar.rotation[link])
    add_cross(t2, alpha, bar.rotation[link])
    add_cross(data.i_omega[link], t1, bar.rotation[link])
    add_cross(spin, omega, bar.rotation[link])


@njit(cache=True, nogil=True)
def _force_vjp(model, data, link, bar, arm_bar):
    """Reverse of force = m (accel + alpha x arm + omega x (omega x arm))."""
    g, w, w_bar = bar.vectors[3], bar.vectors[4], bar.vectors[5]
    arm, omega, alpha = data.arm[link], data.omega[link], data.alpha[link]
    for i in range(3):
        g[i] = model.mass[link] * bar.force[link, i]
        bar.accel[link, i] += g[i]
    add_cross(arm, g, bar.alpha[link])
    add_cross(g, alpha, arm_bar)
    cross_into(omega, arm, w)
    add_cross(w, g, bar.omega[link])
    cross_into(g, omega, w_bar)
    add_cross(arm, w_bar, bar.omega[link])
    add_cross(w_bar, omega, arm_bar)
    add_cross(arm, arm_bar, bar.rotation[link])


@njit(cache=True, nogil=True)
def _joint_vjp(model, data, link, qd, qdd, bar):
    """Reverse of omega = omega_up + z qd, alpha = alpha_up + z qdd + omega_up x (z qd)."""
    up, j = model.parent[link], model.slot[link]
    ab, ob, zb, z = bar.alpha[link], bar.omega[link], bar.zaxis[link], data.zaxis[link]
    for i in range(3):
        zb[i] += qdd[j] * ab[i] + qd[j] * ob[i]
        bar.qdd[j] += z[i] * ab[i]
        bar.qd[j] += z[i] * ob[i]
    if up >= 0:
        spin, t1 = bar.vectors[2], bar.vectors[0]
        for i in range(3):
            spin[i] = z[i] * qd[j]
        add_cross(spin, ab, bar.omega[up])
        cross_into(ab, data.omega[up], t1)  # adjoint of z qd
        for i in range(3):
            zb[i] += qd[j] * t1[i]
            bar.qd[j] += z[i] * t1[i]


@njit(cache=True, nogil=True)
def _carry_vjp(data, link, up, bar):
    """Reverse of accel = accel_up + alpha_up x lever + omega_up x (omega_up x lever)."""
    ab, w, w_bar, lever = bar.accel[link], bar.vectors[4], bar.vectors[5], data.lever[link]
    for i in range(3):
        bar.accel[up, i] += ab[i]
        bar.omega[up, i] += bar.omega[link, i]
        bar.alpha[up, i] += bar.alpha[link, i]
    add_cross(lever, ab, bar.alpha[up])
    add_cross(ab, data.alpha[up], bar.lever[link])
    cross_into(data.omega[up], lever, w)
    add_cross(w, ab, bar.omega[up])
    cross_into(ab, data.omega[up], w_bar)
    add_cross(lever, w_bar, bar.omega[up])
    add_cross(w_bar, data.omega[up], bar.lever[link])
    for i in range(3):
        bar.point[link, i] += bar.lever[link, i]
        bar.point[up, i] -= bar.lever[link, i]


@njit(cache=True, nogil=True)
def rnea_vjp(model, data, qd, qdd, tau_bar, bar):
    """Adjoint of the torques tau_bar (n,) of the ``rnea`` that wrote ``data``, accumulated into
    ``bar.qd``, ``bar.qdd`` and each link's origin (``bar.point``) and orientation (``bar.rotation``)."""
    for field in (bar.force, bar.moment, bar.lever, bar.zaxis, bar.omega, bar.alpha, bar.accel):
        field[:] = 0.0
    _inward_vjp(model, data, tau_bar, bar)
    arm_bar = bar.vectors[6]
    for link in range(model.parent.shape[0] - 1, -1, -1):  # reverse of the outward sweep, leaves first
        arm_bar[:] = 0.0
        _moment_vjp(model, data, link, bar, arm_bar)
        _force_vjp(model, data, link, bar, arm_bar)
        if model.slot[link] >= 0:
            _joint_vjp(model, data, link, qd, qdd, bar)
        add_cross(data.zaxis[link], bar.zaxis[link], bar.rotation[link])
        if model.parent[link] >= 0:
            _carry_vjp(data, link, model.parent[link], bar)
