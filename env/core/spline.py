"""The clamped cubic spline, compiled: coefficients, samples, and their reverse mode.

Segment j runs from knot j to knot j + 1 as ``c0 s^3 + c1 s^2 + c2 s + c3`` in the
time s since knot j; the end velocities are zero and the interior ones make the
spline C2 (a tridiagonal solve).  ``spline_vjp`` is that construction in reverse,
``sample_vjp`` the reverse of one sample at t = T * fraction (which moves with T).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from viapoint.env.core.structures import LEAF

__all__ = [
    "clamped_coefficients",
    "reach_speed",
    "sample_vjp",
    "segment_of",
    "spline_coefficients",
    "spline_state",
    "spline_vjp",
]


@njit(cache=True, nogil=True)
def _interior_velocities(h, positions, velocity):
    """Thomas algorithm on the tridiagonal C2 system for the interior knot velocities."""
    count, n = positions.shape
    inner = count - 2
    if inner <= 0:
        return
    diag, upper, rhs = np.empty(inner), np.empty(inner), np.empty((inner, n))
    for r in range(inner):
        diag[r] = 2.0 * (h[r] + h[r + 1])
        upper[r] = h[r]
        for i in range(n):
            slope_left = (positions[r + 1, i] - positions[r, i]) / h[r]
            slope_right = (positions[r + 2, i] - positions[r + 1, i]) / h[r + 1]
            rhs[r, i] = 3.0 * (h[r + 1] * slope_left + h[r] * slope_right)
    for r in range(1, inner):
        factor = h[r + 1] / diag[r - 1]
        diag[r] -= factor * upper[r - 1]
        for i in range(n):
            rhs[r, i] -= factor * rhs[r - 1, i]
    for r in range(inner - 1, -1, -1):
        for i in range(n):
            value = rhs[r, i]
            if r + 1 < inner:
                value -= upper[r] * velocity[r + 2, i]
            velocity[r + 1, i] = value / diag[r]


@njit(cache=True, nogil=True)
def clamped_coefficients(times, positions, out):
    """Cubic coefficients (K - 1, 4, n) of the clamped spline through one candidate's knots, into out."""
    count, n = positions.shape
    h = np.empty(count - 1)
    for j in range(count - 1):
        h[j] = times[j + 1] - times[j]
    velocity = np.zeros((count, n))
    _interior_velocities(h, positions, velocity)
    for j in range(count - 1):
        for i in range(n):
            slope = (positions[j + 1, i] - positions[j, i]) / h[j]
            v0, v1 = velocity[j, i], velocity[j + 1, i]
            out[j, 0, i] = (v0 + v1 - 2.0 * slope) / (h[j] * h[j])
            out[j, 1, i] = (3.0 * slope - 2.0 * v0 - v1) / h[j]
            out[j, 2, i] = v0
            out[j, 3, i] = positions[j, i]


@njit(cache=True, nogil=True)
def spline_coefficients(knot_times, knot_positions):
    """Coefficients ``(B, K - 1, 4, n)`` of each candidate's clamped spline."""
    batch, count, n = knot_positions.shape
    out = np.empty((batch, count - 1, 4, n))
    for b in range(batch):
        clamped_coefficients(knot_times[b], knot_positions[b], out[b])
    return out


@njit(**LEAF)
def segment_of(times, t, first):
    """The segment holding instant t, searching forward from segment ``first``."""
    segment, segments = first, times.shape[0] - 1
    while segment < segments - 1 and t >= times[segment + 1]:
        segment += 1
    return segment


@njit(**LEAF)
def spline_state(spline, t, segment, q, qd, qdd):
    """q, qd, qdd (n,) at instant t of segment ``segment`` (see ``segment_of``)."""
    s = t - spline.times[segment]
    c = spline.coefficients[segment]
    for i in range(q.shape[0]):
        c0, c1, c2, c3 = c[0, i], c[1, i], c[2, i], c[3, i]
        q[i] = ((c0 * s + c1) * s + c2) * s + c3
        qd[i] = (3.0 * c0 * s + 2.0 * c1) * s + c2
        qdd[i] = 6.0 * c0 * s + 2.0 * c1


@njit(**LEAF)
def reach_speed(spline, t0, t1, reach):
    """A bound on how fast any capsule point moves on [t0, t1]: the sum over joints of
    reach_i * max |qd_i| there (each segment's qd is a quadratic, largest in magnitude at an
    end or at its vertex)."""
    coefficients, times = spline.coefficients, spline.times
    total = 0.0
    for i in range(coefficients.shape[2]):
        fastest = 0.0
        for segment in range(coefficients.shape[0]):
            start = times[segment]
            low, high = max(t0, start) - start, min(t1, times[segment + 1]) - start
            if high < low:
                continue
            a2, a1 = 3.0 * coefficients[segment, 0, i], 2.0 * coefficients[segment, 1, i]
            a0 = coefficients[segment, 2, i]
            fastest = max(fastest, abs((a2 * low + a1) * low + a0), abs((a2 * high + a1) * high + a0))
            if a2 != 0.0 and low < -a1 / (2.0 * a2) < high:
                vertex = -a1 / (2.0 * a2)
                fastest = max(fastest, abs((a2 * vertex + a1) * vertex + a0))
        total += reach[i] * fastest
    return total


@njit(**LEAF)
def sample_vjp(spline, t, fraction, bar, knot):
    """Pull the adjoints of (q, qd, qdd)(t) in ``bar`` (an ``Adjoint``) back onto the coefficients
    and knot times of ``knot`` (a ``KnotAdjoint``), t = T * fraction."""
    coefficients, segments = spline.coefficients, spline.coefficients.shape[0]
    segment = segment_of(spline.times, t, 0)
    s = t - spline.times[segment]
    s_bar = 0.0
    out = knot.coefficients[segment]
    for i in range(coefficients.shape[2]):
        c0, c1, c2 = coefficients[segment, 0, i], coefficients[segment, 1, i], coefficients[segment, 2, i]
        qb, qdb, qddb = bar.q[i], bar.qd[i], bar.qdd[i]
        out[0, i] += qb * s * s * s + qdb * 3.0 * s * s + qddb * 6.0 * s
        out[1, i] += qb * s * s + qdb * 2.0 * s + qddb * 2.0
        out[2, i] += qb * s + qdb
        out[3, i] += qb
        velocity = (3.0 * c0 * s + 2.0 * c1) * s + c2
        acceleration = 6.0 * c0 * s + 2.0 * c1
        s_bar += qb * velocity + qdb * acceleration + qddb * 6.0 * c0
    knot.times[segments] += s_bar * fraction
    knot.times[segment] -= s_bar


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
def _coefficient_vjp(h, slope, velocity, knot, velocity_bar, slope_bar, h_bar):
    """Reverse of each segment's coefficients from its ends' positions and velocities."""
    bar = knot.coefficients
    for j in range(h.shape[0]):
        hj = h[j]
        for i in range(slope.shape[1]):
            c0, c1 = bar[j, 0, i], bar[j, 1, i]
            velocity_bar[j, i] += c0 / hj**2 - 2.0 * c1 / hj + bar[j, 2, i]
            velocity_bar[j + 1, i] += c0 / hj**2 - c1 / hj
            slope_bar[j, i] = -2.0 * c0 / hj**2 + 3.0 * c1 / hj
            v0, v1, sl = velocity[j, i], velocity[j + 1, i], slope[j, i]
            h_bar[j] += -2.0 * c0 * (v0 + v1 - 2.0 * sl) / hj**3 - c1 * (3.0 * sl - 2.0 * v0 - v1) / hj**2
            knot.positions[j, i] += bar[j, 3, i]


@njit(cache=True, nogil=True)
def _velocity_vjp(h, slope, velocity, velocity_bar, slope_bar, h_bar):
    """Reverse of the interior velocities' solve A(h) v = rhs(h, slopes), A's row r reading
    h[r+1] v_r + 2 (h[r] + h[r+1]) v_{r+1} + h[r] v_{r+2}: here A^T lam = v_bar."""
    inner = h.shape[0] - 1
    if inner <= 0:
        return
    lower, diag, upper = np.zeros(inner), np.empty(inner), np.zeros(inner)
    for r in range(inner):
        diag[r] = 2.0 * (h[r] + h[r + 1])
        if r > 0:
            lower[r] = h[r - 1]  # A[r - 1, r]
        if r < inner - 1:
            upper[r] = h[r + 2]  # A[r + 1, r]
    lam = _tridiagonal_solve(lower, diag, upper, velocity_bar[1:-1])
    for r in range(inner):
        for i in range(slope.shape[1]):
            v0, v1, v2 = velocity[r, i], velocity[r + 1, i], velocity[r + 2, i]
            h_bar[r] += -lam[r, i] * (2.0 * v1 + v2) + 3.0 * lam[r, i] * slope[r + 1, i]
            h_bar[r + 1] += -lam[r, i] * (v0 + 2.0 * v1) + 3.0 * lam[r, i] * slope[r, i]
            slope_bar[r, i] += 3.0 * h[r + 1] * lam[r, i]
            slope_bar[r + 1, i] += 3.0 * h[r] * lam[r, i]


@njit(cache=True, nogil=True)
def spline_vjp(spline, knot):
    """Add to ``knot.times`` (K,) and ``knot.positions`` (K, n) what the adjoints of the
    spline's coefficients ``knot.coefficients`` (K - 1, 4, n) imply."""
    times, positions, coefficients = spline.times, spline.positions, spline.coefficients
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
    velocity_bar, slope_bar, h_bar = np.zeros((count, n)), np.empty((segments, n)), np.zeros(segments)
    _coefficient_vjp(h, slope, velocity, knot, velocity_bar, slope_bar, h_bar)
    _velocity_vjp(h, slope, velocity, velocity_bar, slope_bar, h_bar)
    for j in range(segments):
        for i in range(n):
            knot.positions[j + 1, i] += slope_bar[j, i] / h[j]
            knot.positions[j, i] -= slope_bar[j, i] / h[j]
            h_bar[j] -= slope_bar[j, i] * slope[j, i] / h[j]
        knot.times[j + 1] += h_bar[j]
        knot.times[j] -= h_bar[j]
