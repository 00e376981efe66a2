"""Reverse mode of the hot path: from the cost's sensitivities to its samples back to the spline.

``trajectory_vjp`` takes, for one candidate, the adjoint of every quantity the cost
reads from the kernel of ``kernels.evaluate_trajectories`` — the torques and
velocities on the cost grid, the distances at the few fine-grid rows where a
refined minimum sits, and the spline's coefficients directly (the limit extremes) —
and adds what they imply to the adjoints of its knot times and positions (the
clamped spline's tridiagonal solve in reverse, ``spline_vjp``).  Each sample is
differentiated by hand in reverse:

* recursive Newton–Euler (world frame, the kernel's ``_rnea`` line by line);
* the capsule-to-obstacle distance at its closest pair (envelope theorem: the
  closest point's parameter is optimal, so only the end points move the value);
* forward kinematics as a force-like sweep to the root: a world point x with
  adjoint x̄ on a link below joint j contributes ``z_j . ((x - p_j) x x̄)`` to q̄_j,
  and a rotation adjoint contributes its "moment" ``sum_k R_k x R̄_k`` likewise.

Its cost is a few times one sample's primal work, whatever the number of design
variables.  The tests (tests/env/test_gradient.py) hold it against extrapolated
central differences of the cost itself.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from viapoint.env.kernels import SPHERE, _box_closest, _box_deepest, _frames

__all__ = ["point_vjp", "spline_vjp", "trajectory_vjp"]


@njit(cache=True, nogil=True, inline="always")
def _cross(a, b, out):
    x = a[1] * b[2] - a[2] * b[1]
    y = a[2] * b[0] - a[0] * b[2]
    z = a[0] * b[1] - a[1] * b[0]
    out[0], out[1], out[2] = x, y, z


@njit(cache=True, nogil=True)
def _add_cross(a, b, out, scale=1.0):
    """out += scale * (a x b)."""
    out[0] += scale * (a[1] * b[2] - a[2] * b[1])
    out[1] += scale * (a[2] * b[0] - a[0] * b[2])
    out[2] += scale * (a[0] * b[1] - a[1] * b[0])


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
            _cross(alpha[up], lever[link], t1)
            _cross(omega[up], lever[link], t2)
            _cross(omega[up], t2, spin)
            for i in range(3):
                accel[link, i] = accel[up, i] + t1[i] + spin[i]
        j = slot[link]
        for i in range(3):
            zaxis[link, i] = R[link, i, 0] * axis[link, 0] + R[link, i, 1] * axis[link, 1] + R[link, i, 2] * axis[
                link, 2]
        if j >= 0:
            for i in range(3):
                spin[i] = zaxis[link, i] * qd[j]
            _cross(omega[link], spin, t1)
            for i in range(3):
                alpha[link, i] += zaxis[link, i] * qdd[j] + t1[i]
                omega[link, i] += spin[i]
        for i in range(3):
            arm[link, i] = R[link, i, 0] * com[link, 0] + R[link, i, 1] * com[link, 1] + R[link, i, 2] * com[link, 2]
        _cross(alpha[link], arm[link], t1)
        _cross(omega[link], arm[link], t2)
        _cross(omega[link], t2, spin)
        for i in range(3):
            force[link, i] = mass[link] * (accel[link, i] + t1[i] + spin[i])
        _inertia_world(R[link], inertia[link], alpha[link], i_alpha[link])
        _inertia_world(R[link], inertia[link], omega[link], i_omega[link])
        _cross(omega[link], i_omega[link], t1)
        _cross(arm[link], force[link], t2)
        for i in range(3):
            moment[link, i] = i_alpha[link, i] + t1[i] + t2[i]
    total_force[:] = force
    total_moment[:] = moment
    for link in range(links - 1, -1, -1):
        up = parent[link]
        if up >= 0:
            _cross(lever[link], total_force[link], t1)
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
        _cross(nb, omega[link], t1)  # adjoint of I omega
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
        _cross(omega[link], arm[link], w)
        _add_cross(w, g, omega_bar[link])
        _cross(g, omega[link], w_bar)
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
                _cross(ab, omega[up], t1)  # adjoint of z qd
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
        _cross(omega[up], lever[link], w)
        _add_cross(w, ab, omega_bar[up])
        _cross(ab, omega[up], w_bar)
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
def _segment_box_gradient(o, d, h, grad_o, grad_d):
    """Signed distance from the segment o + s d (s in [0, 1], box-centred) to the box of half
    sizes h, as ``kernels._segment_box`` finds it, and its gradient with respect to o and d."""
    for a in range(3):
        grad_o[a], grad_d[a] = 0.0, 0.0
    gap_sq, closest = _box_closest(o, d, h, np.empty(8))
    if gap_sq > 0.0:  # outside: the closest point's s is optimal, so it is held
        distance = math.sqrt(gap_sq)
        for a in range(3):
            v = o[a] + closest * d[a]
            excess = abs(v) - h[a]
            if excess > 0.0:
                slope = math.copysign(excess, v) / distance
                grad_o[a], grad_d[a] = slope, closest * slope
        return distance
    depth, where = _box_deepest(o, d, h)
    # the two highest lines sa (o_a + s d_a) - h_a there: tied inside the segment, it is where
    # they cross, and that point moves with o and d; otherwise s is held
    first, first_sign, second, second_sign = -1, 1.0, -1, 1.0
    top, runner_up = -np.inf, -np.inf
    for a in range(3):
        for sa in (-1.0, 1.0):
            value = sa * (o[a] + where * d[a]) - h[a]
            if value > top:
                second, second_sign, runner_up = first, first_sign, top
                first, first_sign, top = a, sa, value
            elif value > runner_up:
                second, second_sign, runner_up = a, sa, value
    slope = first_sign * d[first] - second_sign * d[second]
    crossing = 0.0 < where < 1.0 and top - runner_up <= 1e-12 * (1.0 + abs(top)) and slope != 0.0
    share = first_sign * d[first] / slope if crossing else 0.0
    # value = sa (o_a + s d_a) - h_a at the s where it meets sb (o_b + s d_b) - h_b
    grad_o[first] += first_sign * (1.0 - share)
    grad_d[first] += first_sign * where * (1.0 - share)
    grad_o[second] += second_sign * share
    grad_d[second] += second_sign * where * share
    return depth


@njit(cache=True, nogil=True)
def _distance_vjp(R, p, obstacle, weight, cap_link, cap_a, cap_b, cap_r, kinds, centres, sizes,
                  point_bar, moment_bar):
    """weight * d(distance to obstacle)/d(link frames), accumulated: the closest capsule's share."""
    capsules = cap_link.shape[0]
    ends = np.empty((capsules, 2, 3))
    for c in range(capsules):
        link = cap_link[c]
        for i in range(3):
            if link < 0:
                ends[c, 0, i], ends[c, 1, i] = cap_a[c, i], cap_b[c, i]
                continue
            a_i, b_i = p[link, i], p[link, i]
            for j in range(3):
                a_i += R[link, i, j] * cap_a[c, j]
                b_i += R[link, i, j] * cap_b[c, j]
            ends[c, 0, i], ends[c, 1, i] = a_i, b_i
    o, d, grad_o, grad_d = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    best, best_capsule = np.inf, -1
    best_o, best_d = np.zeros(3), np.zeros(3)
    for c in range(capsules):
        for i in range(3):
            o[i] = ends[c, 0, i] - centres[obstacle, i]
            d[i] = ends[c, 1, i] - ends[c, 0, i]
        if kinds[obstacle] == SPHERE:
            gap = _segment_sphere_gradient(o, d, grad_o, grad_d) - sizes[obstacle, 0]
        else:
            gap = _segment_box_gradient(o, d, sizes[obstacle], grad_o, grad_d)
        if gap - cap_r[c] < best:
            best, best_capsule = gap - cap_r[c], c
            best_o[:], best_d[:] = grad_o, grad_d
    link = cap_link[best_capsule]
    if link < 0:
        return best
    end_a, end_b = np.empty(3), np.empty(3)
    for i in range(3):  # o = a - centre, d = b - a
        end_a[i] = weight * (best_o[i] - best_d[i])
        end_b[i] = weight * best_d[i]
        point_bar[link, i] += end_a[i] + end_b[i]
    arm = np.empty(3)
    for end, bar in ((0, end_a), (1, end_b)):
        for i in range(3):
            arm[i] = ends[best_capsule, end, i] - p[link, i]
        _add_cross(arm, bar, moment_bar[link])
    return best


@njit(cache=True, nogil=True)
def _segment_sphere_gradient(o, d, grad_o, grad_d):
    """Distance from the segment o + s d to the origin and its gradient (the closest s held)."""
    length_sq = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    s = 0.0
    if length_sq > 0.0:
        s = min(max(-(o[0] * d[0] + o[1] * d[1] + o[2] * d[2]) / length_sq, 0.0), 1.0)
    e = np.empty(3)
    for i in range(3):
        e[i] = o[i] + s * d[i]
    distance = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    for i in range(3):
        unit = e[i] / distance if distance > 0.0 else 0.0
        grad_o[i], grad_d[i] = unit, s * unit
    return distance


@njit(cache=True, nogil=True)
def _sample_vjp(knot_times, coefficients, t, fraction, q_bar, qd_bar, qdd_bar, coefficient_bar, time_bar):
    """Pull (q, qd, qdd)(t)'s adjoints back onto the coefficients and the knot times, t = T * fraction."""
    segments = coefficients.shape[0]
    segment = 0
    while segment < segments - 1 and t >= knot_times[segment + 1]:
        segment += 1
    s = t - knot_times[segment]
    s_bar = 0.0
    for i in range(coefficients.shape[2]):
        c0, c1, c2 = coefficients[segment, 0, i], coefficients[segment, 1, i], coefficients[segment, 2, i]
        qb, qdb, qddb = q_bar[i], qd_bar[i], qdd_bar[i]
        coefficient_bar[segment, 0, i] += qb * s * s * s + qdb * 3.0 * s * s + qddb * 6.0 * s
        coefficient_bar[segment, 1, i] += qb * s * s + qdb * 2.0 * s + qddb * 2.0
        coefficient_bar[segment, 2, i] += qb * s + qdb
        coefficient_bar[segment, 3, i] += qb
        velocity = (3.0 * c0 * s + 2.0 * c1) * s + c2
        acceleration = 6.0 * c0 * s + 2.0 * c1
        s_bar += qb * velocity + qdb * acceleration + qddb * 6.0 * c0
    time_bar[segments] += s_bar * fraction
    time_bar[segment] -= s_bar


@njit(cache=True, nogil=True)
def _spline_state(knot_times, coefficients, t, q, qd, qdd):
    segments = coefficients.shape[0]
    segment = 0
    while segment < segments - 1 and t >= knot_times[segment + 1]:
        segment += 1
    s = t - knot_times[segment]
    for i in range(q.shape[0]):
        c0, c1 = coefficients[segment, 0, i], coefficients[segment, 1, i]
        c2, c3 = coefficients[segment, 2, i], coefficients[segment, 3, i]
        q[i] = ((c0 * s + c1) * s + c2) * s + c3
        qd[i] = (3.0 * c0 * s + 2.0 * c1) * s + c2
        qdd[i] = 6.0 * c0 * s + 2.0 * c1


@njit(cache=True, nogil=True)
def _tridiagonal_solve(lower, diag, upper, rhs):
    """x with lower[r] x[r-1] + diag[r] x[r] + upper[r] x[r+1] = rhs[r] (one column per joint)."""
    size = diag.shape[0]
    d, r = diag.copy(), rhs.copy()
    for k in range(1, size):
        factor = lower[k] / d[k - 1]
        d[k] -= factor * upper[k - 1]
        r[k] -= factor * r[k - 1]
    x = np.empty_like(rhs)
    x[size - 1] = r[size - 1] / d[size - 1]
    for k in range(size - 2, -1, -1):
        x[k] = (r[k] - upper[k] * x[k + 1]) / d[k]
    return x


@njit(cache=True, nogil=True)
def spline_vjp(times, positions, coefficients, coefficient_bar, time_bar, position_bar):
    """Add the knot times' (K,) and positions' (K, n) adjoints from those of the clamped spline's
    coefficients (K - 1, 4, n) (``kernels._clamped_coefficients`` in reverse)."""
    count, n = positions.shape
    segments = count - 1
    h = times[1:] - times[:-1]
    slope = np.empty((segments, n))
    velocity = np.zeros((count, n))
    for j in range(segments):
        for i in range(n):
            slope[j, i] = (positions[j + 1, i] - positions[j, i]) / h[j]
            velocity[j, i] = coefficients[j, 2, i]
    velocity[0, :] = 0.0
    velocity_bar = np.zeros((count, n))
    slope_bar = np.empty((segments, n))
    h_bar = np.zeros(segments)
    for j in range(segments):
        hj = h[j]
        for i in range(n):
            c0, c1 = coefficient_bar[j, 0, i], coefficient_bar[j, 1, i]
            velocity_bar[j, i] += c0 / hj**2 - 2.0 * c1 / hj + coefficient_bar[j, 2, i]
            velocity_bar[j + 1, i] += c0 / hj**2 - c1 / hj
            slope_bar[j, i] = -2.0 * c0 / hj**2 + 3.0 * c1 / hj
            v0, v1, sl = velocity[j, i], velocity[j + 1, i], slope[j, i]
            h_bar[j] += -2.0 * c0 * (v0 + v1 - 2.0 * sl) / hj**3 - c1 * (3.0 * sl - 2.0 * v0 - v1) / hj**2
            position_bar[j, i] += coefficient_bar[j, 3, i]
    inner = count - 2
    if inner > 0:
        # the interior velocities solve A(h) v = rhs(h, slopes), A's row r reading
        # h[r+1] v_r + 2 (h[r] + h[r+1]) v_{r+1} + h[r] v_{r+2}: here A^T lam = v_bar
        lower, diag, upper = np.zeros(inner), np.empty(inner), np.zeros(inner)
        for r in range(inner):
            diag[r] = 2.0 * (h[r] + h[r + 1])
            if r > 0:
                lower[r] = h[r - 1]  # A[r - 1, r]
            if r < inner - 1:
                upper[r] = h[r + 2]  # A[r + 1, r]
        lam = _tridiagonal_solve(lower, diag, upper, velocity_bar[1:-1])
        for r in range(inner):
            for i in range(n):
                v0, v1, v2 = velocity[r, i], velocity[r + 1, i], velocity[r + 2, i]
                h_bar[r] += -lam[r, i] * (2.0 * v1 + v2) + 3.0 * lam[r, i] * slope[r + 1, i]
                h_bar[r + 1] += -lam[r, i] * (v0 + 2.0 * v1) + 3.0 * lam[r, i] * slope[r, i]
                slope_bar[r, i] += 3.0 * h[r + 1] * lam[r, i]
                slope_bar[r + 1, i] += 3.0 * h[r] * lam[r, i]
    for j in range(segments):
        for i in range(n):
            position_bar[j + 1, i] += slope_bar[j, i] / h[j]
            position_bar[j, i] -= slope_bar[j, i] / h[j]
            h_bar[j] -= slope_bar[j, i] * slope[j, i] / h[j]
        time_bar[j + 1] += h_bar[j]
        time_bar[j] -= h_bar[j]


@njit(cache=True, nogil=True)
def trajectory_vjp(
    knot_times, knot_positions, coefficients, samples, stride, tau_bar, qd_bar, rows, row_obstacle, row_weight,
    coefficient_bar, time_bar, position_bar,
    parent, slot, rot, trans, axis, mass, com, inertia, gravity, rotor,
    cap_link, cap_a, cap_b, cap_r, kinds, centres, sizes,
):
    """Add to one candidate's knot adjoints (times (K,), positions (K, n)) what the cost's
    sensitivities to its samples and to its coefficients (``coefficient_bar``, (K - 1, 4, n),
    overwritten) imply.

    Args:
        knot_times, knot_positions, coefficients: The candidate's knots and spline (K - 1, 4, n).
        samples, stride: The cost grid N and the distance grid's refinement, as evaluated.
        tau_bar, qd_bar: (N, n) adjoints of the torques and (directly) of the velocities
            on the cost grid.
        rows, row_obstacle, row_weight: Fine-grid rows whose distance to obstacle
            ``row_obstacle`` the cost reads, with its adjoint.
        centres: (obstacles, 3) this candidate's obstacle centres.
    """
    segments, _, n = coefficients.shape
    links = parent.shape[0]
    duration = knot_times[segments]
    R, p = np.empty((links, 3, 3)), np.empty((links, 3))
    scratch_a, scratch_b = np.empty((3, 3)), np.empty((3, 3))
    q, qd, qdd = np.empty(n), np.empty(n), np.empty(n)
    q_bar, v_bar, a_bar = np.empty(n), np.empty(n), np.empty(n)
    point_bar, moment_bar = np.empty((links, 3)), np.empty((links, 3))
    work = np.empty((21, max(links, 4), 3))
    for sample in range(samples):
        fraction = sample / (samples - 1)
        t = duration * fraction
        _spline_state(knot_times, coefficients, t, q, qd, qdd)
        _frames(q, parent, slot, rot, trans, axis, R, p, scratch_a, scratch_b)
        q_bar[:], a_bar[:], point_bar[:], moment_bar[:] = 0.0, 0.0, 0.0, 0.0
        v_bar[:] = qd_bar[sample]
        _rnea_vjp(qd, qdd, tau_bar[sample], R, p, parent, slot, axis, mass, com, inertia, gravity, rotor,
                  point_bar, moment_bar, v_bar, a_bar, work)
        _kinematics_vjp(R, p, parent, slot, axis, point_bar, moment_bar, q_bar)
        _sample_vjp(knot_times, coefficients, t, fraction, q_bar, v_bar, a_bar, coefficient_bar, time_bar)
    fine = (samples - 1) * stride + 1
    a_bar[:], v_bar[:] = 0.0, 0.0
    for r in range(rows.shape[0]):
        fraction = rows[r] / (fine - 1)
        t = duration * fraction
        _spline_state(knot_times, coefficients, t, q, qd, qdd)
        _frames(q, parent, slot, rot, trans, axis, R, p, scratch_a, scratch_b)
        q_bar[:], point_bar[:], moment_bar[:] = 0.0, 0.0, 0.0
        _distance_vjp(R, p, row_obstacle[r], row_weight[r], cap_link, cap_a, cap_b, cap_r, kinds, centres, sizes,
                      point_bar, moment_bar)
        _kinematics_vjp(R, p, parent, slot, axis, point_bar, moment_bar, q_bar)
        _sample_vjp(knot_times, coefficients, t, fraction, q_bar, v_bar, a_bar, coefficient_bar, time_bar)
    spline_vjp(knot_times, knot_positions, coefficients, coefficient_bar, time_bar, position_bar)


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
