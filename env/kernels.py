"""Compiled (numba) loops of the hot path: splines, kinematics, dynamics and distances.

One call evaluates a whole batch of trajectories: for each candidate it builds the
clamped spline, walks the fine sample grid once, and at every sample computes the
link frames, the capsule-to-obstacle distances and, on the cost grid, the
recursive Newton–Euler torques.  The same physics in numpy (``model.py``) and
PyBullet itself are what the tests hold it against.

Every array argument is float64 or int64 and C-contiguous; ``batch.py`` packs them.
The kernels release the GIL (``nogil``): a job's progress reporter and its time-limit
watchdog keep running while a long batch is evaluated.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["evaluate_trajectories", "link_points", "spline_coefficients"]

SPHERE, BOX = 0, 1


@njit(cache=True, nogil=True)
def _clamped_coefficients(times, positions, out):
    """Cubic coefficients (segments, 4, n) of the clamped spline through one candidate's knots."""
    count, n = positions.shape
    segments = count - 1
    h = np.empty(segments)
    for j in range(segments):
        h[j] = times[j + 1] - times[j]
    velocity = np.zeros((count, n))
    inner = count - 2
    if inner > 0:
        # Thomas algorithm on the tridiagonal C2 system for the interior knot velocities.
        diag = np.empty(inner)
        upper = np.empty(inner)
        rhs = np.empty((inner, n))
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
    for j in range(segments):
        for i in range(n):
            slope = (positions[j + 1, i] - positions[j, i]) / h[j]
            v0, v1 = velocity[j, i], velocity[j + 1, i]
            out[j, 0, i] = (v0 + v1 - 2.0 * slope) / (h[j] * h[j])
            out[j, 1, i] = (3.0 * slope - 2.0 * v0 - v1) / h[j]
            out[j, 2, i] = v0
            out[j, 3, i] = positions[j, i]


@njit(cache=True, nogil=True)
def spline_coefficients(knot_times, knot_positions):
    """Coefficients ``(B, K - 1, 4, n)`` of each candidate's clamped spline (``c0 s^3 + ... + c3``)."""
    batch, count, n = knot_positions.shape
    out = np.empty((batch, count - 1, 4, n))
    for b in range(batch):
        _clamped_coefficients(knot_times[b], knot_positions[b], out[b])
    return out


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
def _frames(q, parent, slot, rot, trans, axis, R, p, scratch_a, scratch_b):
    """World rotation R[l] and origin p[l] of every link at configuration q."""
    for link in range(parent.shape[0]):
        up = parent[link]
        if up < 0:
            for i in range(3):
                p[link, i] = trans[link, i]
                for j in range(3):
                    scratch_a[i, j] = rot[link, i, j]
        else:
            for i in range(3):
                acc = p[up, i]
                for j in range(3):
                    acc += R[up, i, j] * trans[link, j]
                    total = 0.0
                    for m in range(3):
                        total += R[up, i, m] * rot[link, m, j]
                    scratch_a[i, j] = total
                p[link, i] = acc
        if slot[link] >= 0 and axis[link, 0] == 0.0 and axis[link, 1] == 0.0 and axis[link, 2] == 1.0:
            # the common case, a turn about the joint frame's z: R = R_joint Rz(theta)
            c, s = math.cos(q[slot[link]]), math.sin(q[slot[link]])
            for i in range(3):
                R[link, i, 0] = c * scratch_a[i, 0] + s * scratch_a[i, 1]
                R[link, i, 1] = c * scratch_a[i, 1] - s * scratch_a[i, 0]
                R[link, i, 2] = scratch_a[i, 2]
        elif slot[link] >= 0:
            _rodrigues(axis[link], q[slot[link]], scratch_b)
            for i in range(3):
                for j in range(3):
                    total = 0.0
                    for m in range(3):
                        total += scratch_a[i, m] * scratch_b[m, j]
                    R[link, i, j] = total
        else:
            for i in range(3):
                for j in range(3):
                    R[link, i, j] = scratch_a[i, j]


@njit(cache=True, nogil=True)
def _segment_point(ax, ay, az, dx, dy, dz, cx, cy, cz):
    """Distance from the segment a + s d (s in [0, 1]) to point c."""
    ox, oy, oz = cx - ax, cy - ay, cz - az
    length_sq = dx * dx + dy * dy + dz * dz
    s = 0.0
    if length_sq > 0.0:
        s = min(max((ox * dx + oy * dy + oz * dz) / length_sq, 0.0), 1.0)
    ex, ey, ez = ox - s * dx, oy - s * dy, oz - s * dz
    return math.sqrt(ex * ex + ey * ey + ez * ez)


@njit(cache=True, nogil=True)
def _box_gap_sq(o, d, h, s):
    total = 0.0
    for a in range(3):
        excess = abs(o[a] + s * d[a]) - h[a]
        if excess > 0.0:
            total += excess * excess
    return total


@njit(cache=True, nogil=True)
def _box_depth(o, d, h, s):
    worst = -np.inf
    for a in range(3):
        worst = max(worst, abs(o[a] + s * d[a]) - h[a])
    return worst


@njit(cache=True, nogil=True)
def _box_closest(o, d, h, breaks):
    """Squared gap and parameter s of the closest point of the segment o + s d (s in [0, 1],
    box-centred coordinates) to the box of half sizes h; the gap is 0 where they meet.

    The squared distance is a convex piecewise quadratic in s whose pieces end where a
    coordinate crosses a face plane: each piece's vertex (clamped to it) is exact.
    """
    count = 0
    breaks[count] = 0.0
    count += 1
    breaks[count] = 1.0
    count += 1
    for a in range(3):
        if d[a] != 0.0:
            for sign in (-1.0, 1.0):
                s = (sign * h[a] - o[a]) / d[a]
                if 0.0 < s < 1.0:
                    breaks[count] = s
                    count += 1
    for i in range(1, count):  # insertion sort of at most 8 values, in place
        value, j = breaks[i], i - 1
        while j >= 0 and breaks[j] > value:
            breaks[j + 1] = breaks[j]
            j -= 1
        breaks[j + 1] = value
    best, best_s = np.inf, 0.0
    for k in range(count - 1):
        lo, hi = breaks[k], breaks[k + 1]
        middle = 0.5 * (lo + hi)
        quadratic, linear = 0.0, 0.0
        for a in range(3):
            v = o[a] + middle * d[a]
            if v > h[a]:
                quadratic += d[a] * d[a]
                linear += (o[a] - h[a]) * d[a]
            elif v < -h[a]:
                quadratic += d[a] * d[a]
                linear += (o[a] + h[a]) * d[a]
        vertex = lo
        if quadratic > 0.0:
            vertex = min(max(-linear / quadratic, lo), hi)
        # the middle too: a piece inside the box has gap 0 there, while its ends lie on faces
        # where rounding can leave a gap of 1e-17 (and hide the penetration)
        for s in (vertex, lo, hi, middle):
            gap = _box_gap_sq(o, d, h, s)
            if gap < best:
                best, best_s = gap, s
    return best, best_s


@njit(cache=True, nogil=True)
def _box_deepest(o, d, h):
    """Depth and parameter s of the segment's deepest point in the box it meets: the least over
    s of the convex piecewise-linear max_a(|o_a + s d_a| - h_a), at an end or where two of its
    lines cross."""
    depth, where = _box_depth(o, d, h, 0.0), 0.0
    if _box_depth(o, d, h, 1.0) < depth:
        depth, where = _box_depth(o, d, h, 1.0), 1.0
    for a in range(3):
        for sa in (-1.0, 1.0):
            for b in range(a, 3):
                for sb in (-1.0, 1.0):
                    slope = sa * d[a] - sb * d[b]
                    if (b == a and sa == sb) or slope == 0.0:
                        continue
                    s = (h[a] - h[b] - sa * o[a] + sb * o[b]) / slope
                    if 0.0 < s < 1.0:
                        value = _box_depth(o, d, h, s)
                        if value < depth:
                            depth, where = value, s
    return depth, where


@njit(cache=True, nogil=True)
def _segment_box(o, d, h, breaks):
    """Signed distance from the segment o + s d (box-centred coordinates) to the box of half
    sizes h: the gap outside (``_box_closest``), minus the depth inside (``_box_deepest``)."""
    gap_sq, _ = _box_closest(o, d, h, breaks)
    if gap_sq > 0.0:
        return math.sqrt(gap_sq)
    return _box_deepest(o, d, h)[0]


@njit(cache=True, nogil=True)
def _distances(R, p, cap_link, cap_a, cap_b, cap_r, kinds, centres, sizes, out, ends, o, d, h, breaks):
    """Smallest signed distance from any capsule to each obstacle, into out (obstacles,)."""
    for c in range(cap_link.shape[0]):
        link = cap_link[c]
        for i in range(3):
            if link < 0:  # the fixed root: world coordinates
                ends[c, 0, i] = cap_a[c, i]
                ends[c, 1, i] = cap_b[c, i]
                continue
            a_i, b_i = p[link, i], p[link, i]
            for j in range(3):
                a_i += R[link, i, j] * cap_a[c, j]
                b_i += R[link, i, j] * cap_b[c, j]
            ends[c, 0, i] = a_i
            ends[c, 1, i] = b_i
    for k in range(kinds.shape[0]):
        best = np.inf
        for c in range(cap_link.shape[0]):
            if kinds[k] == SPHERE:
                gap = _segment_point(
                    ends[c, 0, 0], ends[c, 0, 1], ends[c, 0, 2],
                    ends[c, 1, 0] - ends[c, 0, 0], ends[c, 1, 1] - ends[c, 0, 1], ends[c, 1, 2] - ends[c, 0, 2],
                    centres[k, 0], centres[k, 1], centres[k, 2],
                ) - sizes[k, 0]
            else:
                for i in range(3):
                    o[i] = ends[c, 0, i] - centres[k, i]
                    d[i] = ends[c, 1, i] - ends[c, 0, i]
                    h[i] = sizes[k, i]
                gap = _segment_box(o, d, h, breaks)
            best = min(best, gap - cap_r[c])
        out[k] = best


@njit(cache=True, nogil=True)
def _cross_into(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True, nogil=True)
def _rnea(qd, qdd, R, p, parent, slot, axis, mass, com, inertia, gravity, rotor, tau, work):
    """Recursive Newton–Euler in world coordinates for one configuration, into tau (n,)."""
    links = parent.shape[0]
    omega, alpha, accel = work[0], work[1], work[2]
    force, moment, zaxis = work[3], work[4], work[5]
    lever, arm, tmp, tmp2, spin = work[6, 0], work[6, 1], work[6, 2], work[6, 3], work[6, 4]
    for link in range(links):
        up = parent[link]
        for i in range(3):
            zaxis[link, i] = 0.0
            if up < 0:
                omega[link, i] = 0.0
                alpha[link, i] = 0.0
                accel[link, i] = -gravity[i]
            else:
                omega[link, i] = omega[up, i]
                alpha[link, i] = alpha[up, i]
                lever[i] = p[link, i] - p[up, i]
        if up >= 0:
            _cross_into(alpha[up], lever, tmp)
            _cross_into(omega[up], lever, tmp2)
            _cross_into(omega[up], tmp2, spin)
            for i in range(3):
                accel[link, i] = accel[up, i] + tmp[i] + spin[i]
        j = slot[link]
        if j >= 0:
            for i in range(3):
                zaxis[link, i] = R[link, i, 0] * axis[link, 0] + R[link, i, 1] * axis[link, 1] + R[link, i, 2] * axis[
                    link, 2]
                spin[i] = zaxis[link, i] * qd[j]
            _cross_into(omega[link], spin, tmp)
            for i in range(3):
                alpha[link, i] += zaxis[link, i] * qdd[j] + tmp[i]
                omega[link, i] += spin[i]
        for i in range(3):
            arm[i] = R[link, i, 0] * com[link, 0] + R[link, i, 1] * com[link, 1] + R[link, i, 2] * com[link, 2]
        _cross_into(alpha[link], arm, tmp)
        _cross_into(omega[link], arm, tmp2)
        _cross_into(omega[link], tmp2, spin)
        for i in range(3):
            force[link, i] = mass[link] * (accel[link, i] + tmp[i] + spin[i])
        # I_world v = R I R^T v, for v = alpha and v = omega
        for i in range(3):
            local_a = R[link, 0, i] * alpha[link, 0] + R[link, 1, i] * alpha[link, 1] + R[link, 2, i] * alpha[link, 2]
            local_w = R[link, 0, i] * omega[link, 0] + R[link, 1, i] * omega[link, 1] + R[link, 2, i] * omega[link, 2]
            lever[i] = local_a
            tmp[i] = local_w
        for i in range(3):
            tmp2[i] = inertia[link, i, 0] * lever[0] + inertia[link, i, 1] * lever[1] + inertia[link, i, 2] * lever[2]
            spin[i] = inertia[link, i, 0] * tmp[0] + inertia[link, i, 1] * tmp[1] + inertia[link, i, 2] * tmp[2]
        for i in range(3):
            lever[i] = R[link, i, 0] * tmp2[0] + R[link, i, 1] * tmp2[1] + R[link, i, 2] * tmp2[2]  # I alpha
            tmp[i] = R[link, i, 0] * spin[0] + R[link, i, 1] * spin[1] + R[link, i, 2] * spin[2]  # I omega
        _cross_into(omega[link], tmp, tmp2)
        _cross_into(arm, force[link], spin)
        for i in range(3):
            moment[link, i] = lever[i] + tmp2[i] + spin[i]
    for i in range(tau.shape[0]):
        tau[i] = rotor[i] * qdd[i]
    for link in range(links - 1, -1, -1):
        j = slot[link]
        if j >= 0:
            tau[j] += zaxis[link, 0] * moment[link, 0] + zaxis[link, 1] * moment[link, 1] + zaxis[link, 2] * moment[
                link, 2]
        up = parent[link]
        if up >= 0:
            for i in range(3):
                lever[i] = p[link, i] - p[up, i]
            _cross_into(lever, force[link], tmp)
            for i in range(3):
                force[up, i] += force[link, i]
                moment[up, i] += moment[link, i] + tmp[i]


@njit(cache=True, nogil=True)
def evaluate_trajectories(
    knot_times, coefficients, samples, stride,
    parent, slot, rot, trans, axis, mass, com, inertia, gravity, rotor,
    cap_link, cap_a, cap_b, cap_r, reach, kinds, centres, sizes, ee_link, ee_offset,
):
    """Sample, kinematics, distances and dynamics of a batch of splines.

    Distances are wanted on a grid ``stride`` times finer than the cost grid, but
    only where they can matter: a fine sample between cost samples i and i + 1 is
    computed only if the robot could be closer to some obstacle there than the
    closest distance found so far.  No point of the robot moves more than
    ``sum_j reach_j |q_j(f) - q_j(i)|`` from its place at sample i, so the distance
    at f is at least ``d_i`` minus that (and likewise from i + 1).  Rows skipped
    are ``inf``; the minimum of every obstacle column and its two neighbours are
    always computed, so they equal those of the full fine grid.

    Args:
        knot_times: (B, K) knot times per candidate (first 0, last T).
        coefficients: (B, K - 1, 4, n) from ``spline_coefficients``.
        samples: N, the cost grid (both ends included).
        stride: Distances are sampled ``stride`` times finer than the cost grid.
        reach: (n,) bound on the distance of any robot point from each joint's axis.
        centres: (B, obstacles, 3) obstacle centres per candidate.

    Returns:
        q, qd, qdd, torque on the cost grid (B, N, n); distances on the fine grid
        (B, F, obstacles); end-effector position at t = T (B, 3).
    """
    batch, segments, _, n = coefficients.shape
    links = parent.shape[0]
    fine = (samples - 1) * stride + 1
    obstacles = kinds.shape[0]
    q_out = np.empty((batch, samples, n))
    qd_out = np.empty((batch, samples, n))
    qdd_out = np.empty((batch, samples, n))
    tau_out = np.empty((batch, samples, n))
    dist_out = np.full((batch, fine, obstacles), np.inf)
    ee_out = np.empty((batch, 3))
    R = np.empty((links, 3, 3))
    p = np.empty((links, 3))
    scratch_a, scratch_b = np.empty((3, 3)), np.empty((3, 3))
    ends = np.empty((cap_link.shape[0], 2, 3))
    o, d, h, breaks = np.empty(3), np.empty(3), np.empty(3), np.empty(8)
    work = np.empty((7, max(links, 5), 3))
    qd, qdd = np.empty(n), np.empty(n)
    q_fine = np.empty((fine, n))
    best = np.empty(obstacles)
    done = np.zeros(fine, dtype=np.bool_)
    for b in range(batch):
        duration = knot_times[b, segments]
        segment = 0
        for row in range(fine):
            t = duration * row / (fine - 1)
            while segment < segments - 1 and t >= knot_times[b, segment + 1]:
                segment += 1
            s = t - knot_times[b, segment]
            for i in range(n):
                c0, c1 = coefficients[b, segment, 0, i], coefficients[b, segment, 1, i]
                c2, c3 = coefficients[b, segment, 2, i], coefficients[b, segment, 3, i]
                q_fine[row, i] = ((c0 * s + c1) * s + c2) * s + c3
                qd[i] = (3.0 * c0 * s + 2.0 * c1) * s + c2
                qdd[i] = 6.0 * c0 * s + 2.0 * c1
            if row % stride:
                continue
            k = row // stride
            _frames(q_fine[row], parent, slot, rot, trans, axis, R, p, scratch_a, scratch_b)
            if obstacles:
                _distances(R, p, cap_link, cap_a, cap_b, cap_r, kinds, centres[b], sizes, dist_out[b, row],
                           ends, o, d, h, breaks)
            _rnea(qd, qdd, R, p, parent, slot, axis, mass, com, inertia, gravity, rotor, tau_out[b, k], work)
            for i in range(n):
                q_out[b, k, i] = q_fine[row, i]
                qd_out[b, k, i] = qd[i]
                qdd_out[b, k, i] = qdd[i]
            if row == fine - 1:
                for i in range(3):
                    ee_out[b, i] = p[ee_link, i] + R[ee_link, i, 0] * ee_offset[0] + R[ee_link, i, 1] * ee_offset[
                        1] + R[ee_link, i, 2] * ee_offset[2]
        if obstacles == 0 or stride == 1:
            continue
        for k in range(obstacles):
            best[k] = np.inf
            for row in range(0, fine, stride):
                best[k] = min(best[k], dist_out[b, row, k])
        for row in range(fine):
            done[row] = row % stride == 0
        for row in range(fine):
            if done[row]:
                continue
            left = row - row % stride
            right = left + stride
            move_left, move_right = 0.0, 0.0
            for i in range(n):
                move_left += reach[i] * abs(q_fine[row, i] - q_fine[left, i])
                move_right += reach[i] * abs(q_fine[row, i] - q_fine[right, i])
            wanted = False
            for k in range(obstacles):
                bound = max(dist_out[b, left, k] - move_left, dist_out[b, right, k] - move_right)
                if bound < best[k]:
                    wanted = True
            if wanted:
                _frames(q_fine[row], parent, slot, rot, trans, axis, R, p, scratch_a, scratch_b)
                _distances(R, p, cap_link, cap_a, cap_b, cap_r, kinds, centres[b], sizes, dist_out[b, row],
                           ends, o, d, h, breaks)
                done[row] = True
                for k in range(obstacles):
                    best[k] = min(best[k], dist_out[b, row, k])
        for k in range(obstacles):  # the neighbours of each minimum are real samples
            lowest = 0
            for row in range(fine):
                if dist_out[b, row, k] < dist_out[b, lowest, k]:
                    lowest = row
            for row in (lowest - 1, lowest + 1):
                if 0 <= row < fine and not done[row]:
                    _frames(q_fine[row], parent, slot, rot, trans, axis, R, p, scratch_a, scratch_b)
                    _distances(R, p, cap_link, cap_a, cap_b, cap_r, kinds, centres[b], sizes, dist_out[b, row],
                               ends, o, d, h, breaks)
                    done[row] = True
    return q_out, qd_out, qdd_out, tau_out, dist_out, ee_out


@njit(cache=True, nogil=True)
def _spline_row(knot_times, coefficients, b, t, out):
    """q(t) of candidate b into out (n,)."""
    segments = coefficients.shape[1]
    segment = 0
    while segment < segments - 1 and t >= knot_times[b, segment + 1]:
        segment += 1
    s = t - knot_times[b, segment]
    for i in range(out.shape[0]):
        out[i] = ((coefficients[b, segment, 0, i] * s + coefficients[b, segment, 1, i]) * s
                  + coefficients[b, segment, 2, i]) * s + coefficients[b, segment, 3, i]


@njit(cache=True, nogil=True)
def _reach_speed(knot_times, coefficients, b, t0, t1, reach):
    """A bound on how fast any capsule point of candidate b moves on [t0, t1]: the sum over
    joints of reach_i * max |qd_i| there (each segment's qd is a quadratic, largest in
    magnitude at an end or at its vertex)."""
    total = 0.0
    for i in range(coefficients.shape[3]):
        fastest = 0.0
        for segment in range(coefficients.shape[1]):
            start = knot_times[b, segment]
            low, high = max(t0, start) - start, min(t1, knot_times[b, segment + 1]) - start
            if high < low:
                continue
            a2, a1, a0 = 3.0 * coefficients[b, segment, 0, i], 2.0 * coefficients[b, segment, 1, i], \
                coefficients[b, segment, 2, i]
            fastest = max(fastest, abs((a2 * low + a1) * low + a0), abs((a2 * high + a1) * high + a0))
            if a2 != 0.0 and low < -a1 / (2.0 * a2) < high:
                vertex = -a1 / (2.0 * a2)
                fastest = max(fastest, abs((a2 * vertex + a1) * vertex + a0))
        total += reach[i] * fastest
    return total


@njit(cache=True, nogil=True)
def refine_clearance(
    knot_times, coefficients, known, factor,
    parent, slot, rot, trans, axis, cap_link, cap_a, cap_b, cap_r, reach, kinds, centres, sizes, below,
):
    """Exact minimum distance per obstacle over a grid ``factor`` times finer than a computed one.

    ``known`` (B, F, obstacles) are the distances of a fine grid from
    ``evaluate_trajectories`` (rows not computed are ``inf``; every ``stride``-th
    is).  Each new row lies between two computed rows a and b; it is computed only
    if the reach bound ``max(d_a - move_a, d_b - move_b)`` (see
    ``evaluate_trajectories``) is below the smallest distance known so far, which
    starts at the known grid's minimum: so the result is the minimum over all
    (F - 1) * factor + 1 rows, at the cost of the few rows that could hold it.
    Only rows that could be closer than ``below`` are computed: a result under
    ``below`` is the exact minimum, one at or above it says only that the minimum
    is not under ``below`` (``below = inf``: always exact; 0: enough for a verdict).
    A whole interval is passed over without sampling the spline when even its
    fastest point (``_reach_speed``) could not bring a row that close.

    Returns:
        (B, obstacles) smallest distance per obstacle on the refined grid.
    """
    batch, rows, obstacles = known.shape
    n = coefficients.shape[3]
    links = parent.shape[0]
    dense = (rows - 1) * factor + 1
    out = np.empty((batch, obstacles))
    R, p = np.empty((links, 3, 3)), np.empty((links, 3))
    scratch_a, scratch_b = np.empty((3, 3)), np.empty((3, 3))
    ends = np.empty((cap_link.shape[0], 2, 3))
    o, d, h, breaks = np.empty(3), np.empty(3), np.empty(3), np.empty(8)
    q_left, q_right, q = np.empty(n), np.empty(n), np.empty(n)
    row_distances = np.empty(obstacles)
    for b in range(batch):
        duration = knot_times[b, coefficients.shape[1]]
        for k in range(obstacles):
            out[b, k] = np.min(known[b, :, k])
        left = 0
        _spline_row(knot_times, coefficients, b, 0.0, q_left)
        while left < rows - 1:
            right = left + 1
            while not math.isfinite(known[b, right, 0]):
                right += 1
            _spline_row(knot_times, coefficients, b, duration * right / (rows - 1), q_right)
            t_left, t_right = duration * left / (rows - 1), duration * right / (rows - 1)
            sweep = _reach_speed(knot_times, coefficients, b, t_left, t_right, reach) * (t_right - t_left)
            last = left * factor + 1  # no row between is wanted unless one could be closer:
            for k in range(obstacles):  # none is closer than the ends' mean less the sweep
                if 0.5 * (known[b, left, k] + known[b, right, k] - sweep) < min(out[b, k], below):
                    last = right * factor
            for row in range(left * factor + 1, last):
                _spline_row(knot_times, coefficients, b, duration * row / (dense - 1), q)
                move_left, move_right = 0.0, 0.0
                for i in range(n):
                    move_left += reach[i] * abs(q[i] - q_left[i])
                    move_right += reach[i] * abs(q[i] - q_right[i])
                wanted = False
                for k in range(obstacles):
                    if max(known[b, left, k] - move_left, known[b, right, k] - move_right) < min(out[b, k], below):
                        wanted = True
                if wanted:
                    _frames(q, parent, slot, rot, trans, axis, R, p, scratch_a, scratch_b)
                    _distances(R, p, cap_link, cap_a, cap_b, cap_r, kinds, centres[b], sizes, row_distances,
                               ends, o, d, h, breaks)
                    for k in range(obstacles):
                        out[b, k] = min(out[b, k], row_distances[k])
            left = right
            for i in range(n):
                q_left[i] = q_right[i]
    return out


@njit(cache=True, nogil=True)
def link_points(qs, parent, slot, rot, trans, axis, point_link, point_offset):
    """World positions (S, P, 3) of points fixed in links, for each configuration row of qs."""
    rows, links = qs.shape[0], parent.shape[0]
    out = np.empty((rows, point_link.shape[0], 3))
    R = np.empty((links, 3, 3))
    p = np.empty((links, 3))
    scratch_a, scratch_b = np.empty((3, 3)), np.empty((3, 3))
    for r in range(rows):
        _frames(qs[r], parent, slot, rot, trans, axis, R, p, scratch_a, scratch_b)
        for k in range(point_link.shape[0]):
            link = point_link[k]
            for i in range(3):
                out[r, k, i] = p[link, i] + R[link, i, 0] * point_offset[k, 0] + R[link, i, 1] * point_offset[
                    k, 1] + R[link, i, 2] * point_offset[k, 2]
    return out


@njit(cache=True, nogil=True)
def _refined_minimum(column):
    """Vertex of the parabola through the smallest sample and its neighbours (never above it)."""
    rows = column.shape[0]
    index = 0
    for row in range(1, rows):
        if column[row] < column[index]:
            index = row
    lowest = column[index]
    if 0 < index < rows - 1:
        left, right = column[index - 1], column[index + 1]
        curvature = left - 2.0 * lowest + right
        if curvature > 0.0 and math.isfinite(curvature):
            return min(lowest - (right - left) ** 2 / (8.0 * curvature), lowest)
    return lowest


@njit(cache=True, nogil=True)
def summarize(t, torque, qd, distances, coefficients, knot_times, knot_positions):
    """Per-candidate reductions of an evaluated batch, in one pass.

    Returns:
        clearances (B, K): refined minimum distance per obstacle (the d_k of f1);
        clearance (B,): plain minimum over samples and obstacles (nan without obstacles);
        power_sq (B,): trapezoid integral of sum_i (u_i qd_i)^2 (f3);
        energy (B,): trapezoid integral of sum_i |u_i qd_i|;
        peak_power (B,): largest sum_i |u_i qd_i|;
        peak_torque, peak_velocity (B, n): largest |u_i| and |qd_i| on the samples;
        lowest, highest (B, n): exact joint range over the spline;
        top_speed (B, n): exact largest |qd_i| over the spline.
    """
    batch, samples, n = torque.shape
    obstacles = distances.shape[2]
    segments = coefficients.shape[1]
    clearances = np.empty((batch, obstacles))
    clearance = np.full(batch, np.nan)
    power_sq, energy, peak_power = np.zeros(batch), np.zeros(batch), np.zeros(batch)
    peak_torque, peak_velocity = np.zeros((batch, n)), np.zeros((batch, n))
    lowest, highest, top_speed = np.empty((batch, n)), np.empty((batch, n)), np.zeros((batch, n))
    for b in range(batch):
        for k in range(obstacles):
            clearances[b, k] = _refined_minimum(distances[b, :, k])
            smallest = np.min(distances[b, :, k])
            if k == 0 or smallest < clearance[b]:
                clearance[b] = smallest
        previous_sq, previous_abs = 0.0, 0.0
        for s in range(samples):
            total_sq, total_abs = 0.0, 0.0
            for i in range(n):
                power = torque[b, s, i] * qd[b, s, i]
                total_sq += power * power
                total_abs += abs(power)
                peak_torque[b, i] = max(peak_torque[b, i], abs(torque[b, s, i]))
                peak_velocity[b, i] = max(peak_velocity[b, i], abs(qd[b, s, i]))
            peak_power[b] = max(peak_power[b], total_abs)
            if s:
                dt = t[b, s] - t[b, s - 1]
                power_sq[b] += 0.5 * dt * (total_sq + previous_sq)
                energy[b] += 0.5 * dt * (total_abs + previous_abs)
            previous_sq, previous_abs = total_sq, total_abs
        for i in range(n):
            lowest[b, i], highest[b, i] = knot_positions[b, 0, i], knot_positions[b, 0, i]
            for j in range(segments):
                c0, c1, c2, c3 = coefficients[b, j, 0, i], coefficients[b, j, 1, i], coefficients[b, j, 2, i], \
                    coefficients[b, j, 3, i]
                h = knot_times[b, j + 1] - knot_times[b, j]
                end = knot_positions[b, j + 1, i]
                lowest[b, i], highest[b, i] = min(lowest[b, i], end), max(highest[b, i], end)
                # extremes of the cubic where its derivative 3 c0 s^2 + 2 c1 s + c2 vanishes inside
                a, bq = 3.0 * c0, 2.0 * c1
                if abs(a) > 1e-300:
                    disc = bq * bq - 4.0 * a * c2
                    if disc >= 0.0:
                        root = math.sqrt(disc)
                        for s in ((-bq - root) / (2.0 * a), (-bq + root) / (2.0 * a)):
                            if 0.0 < s < h:
                                value = ((c0 * s + c1) * s + c2) * s + c3
                                lowest[b, i], highest[b, i] = min(lowest[b, i], value), max(highest[b, i], value)
                elif bq != 0.0:
                    s = -c2 / bq
                    if 0.0 < s < h:
                        value = (c1 * s + c2) * s + c3
                        lowest[b, i], highest[b, i] = min(lowest[b, i], value), max(highest[b, i], value)
                # the velocity is quadratic: its largest |value| is at an end or at its vertex
                speed = max(abs(c2), abs((3.0 * c0 * h + 2.0 * c1) * h + c2))
                if c0 != 0.0:
                    s = -c1 / (3.0 * c0)
                    if 0.0 < s < h:
                        speed = max(speed, abs((3.0 * c0 * s + 2.0 * c1) * s + c2))
                top_speed[b, i] = max(top_speed[b, i], speed)
    return clearances, clearance, power_sq, energy, peak_power, peak_torque, peak_velocity, lowest, highest, top_speed


@njit(cache=True, nogil=True)
def _det3(m):
    return (m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1]) - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
            + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]))


@njit(cache=True, nogil=True)
def project_on_goal(configurations, goals, limits, parent, slot, rot, trans, axis, ee_link, ee_offset, iterations):
    """Each row moved onto the goal's inverse-kinematics set by damped Gauss–Newton steps.

    From a configuration w, steps ``J^T (J J^T + mu I)^-1 (goal - p)`` (held inside
    the joint limits) lead to the nearest point of the set in the sense of
    minimum-norm corrections: for a redundant arm a smooth map of w, for a
    non-redundant one the IK solution of w's basin.  Rows that cannot reach the
    goal end where the steps stall (the position term then prices the miss).
    """
    rows, n = configurations.shape
    links = parent.shape[0]
    out = configurations.copy()
    R = np.empty((links, 3, 3))
    p = np.empty((links, 3))
    scratch_a, scratch_b = np.empty((3, 3)), np.empty((3, 3))
    jac = np.empty((3, n))
    normal = np.empty((3, 3))
    ee, error, solution, z = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    for r in range(rows):
        q = out[r]
        goal = goals[r]
        for _ in range(iterations):
            _frames(q, parent, slot, rot, trans, axis, R, p, scratch_a, scratch_b)
            for i in range(3):
                ee[i] = p[ee_link, i] + R[ee_link, i, 0] * ee_offset[0] + R[ee_link, i, 1] * ee_offset[1] + R[
                    ee_link, i, 2] * ee_offset[2]
                error[i] = goal[i] - ee[i]
            if error[0] ** 2 + error[1] ** 2 + error[2] ** 2 < 1e-26:
                break
            for link in range(links):
                j = slot[link]
                if j < 0:
                    continue
                for i in range(3):
                    z[i] = R[link, i, 0] * axis[link, 0] + R[link, i, 1] * axis[link, 1] + R[link, i, 2] * axis[link, 2]
                dx, dy, dz = ee[0] - p[link, 0], ee[1] - p[link, 1], ee[2] - p[link, 2]
                jac[0, j] = z[1] * dz - z[2] * dy
                jac[1, j] = z[2] * dx - z[0] * dz
                jac[2, j] = z[0] * dy - z[1] * dx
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
            # solve the 3 x 3 system normal @ solution = error (Cramer's rule)
            det = _det3(normal)
            if det == 0.0:
                break
            for c in range(3):
                for i in range(3):
                    for k in range(3):
                        scratch_b[i, k] = error[i] if k == c else normal[i, k]
                solution[c] = _det3(scratch_b) / det
            for j in range(n):
                step = jac[0, j] * solution[0] + jac[1, j] * solution[1] + jac[2, j] * solution[2]
                q[j] = min(max(q[j] + step, limits[j, 0]), limits[j, 1])
    return out
