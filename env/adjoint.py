"""Reverse mode of the hot path: from the cost's sensitivities to its samples back to the spline.

``trajectory_vjp`` takes, for one candidate, the adjoint of every quantity the cost
reads from the kernel of ``kernels.evaluate_trajectories`` — the torques and
velocities on the cost grid, the distances at the few fine-grid rows where a
refined minimum sits, and the spline's coefficients directly (the limit extremes) —
and adds what they imply to the adjoints of its knot times and positions (the
clamped spline's tridiagonal solve in reverse, ``spline_vjp``).  Each sample is
differentiated by hand in reverse:

* recursive Newton–Euler and forward kinematics (``adjoint_dynamics``);
* the capsule-to-obstacle distance at its closest pair (``adjoint_distance``);
* the sample's instant, T s / (N - 1) in a segment that starts at a knot time.

Its cost is a few times one sample's primal work, whatever the number of design
variables.  The tests (tests/env/test_gradient.py) hold it against extrapolated
central differences of the cost itself.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from viapoint.env.adjoint_distance import _distance_vjp
from viapoint.env.adjoint_dynamics import _kinematics_vjp, _rnea_vjp, point_vjp
from viapoint.env.kernels import _frames

__all__ = ["point_vjp", "spline_vjp", "trajectory_vjp"]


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
