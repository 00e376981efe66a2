"""Reverse mode of the capsule-to-obstacle distance.

The distance is a minimum over the segment's parameter s (and over capsules): by the
envelope theorem only the end points move it while the closest s stays optimal, so
the gradient is that of the distance at the closest point held fixed.  Inside a box
the depth is the least over s of the largest face excess; where it sits at the
crossing of two faces' lines that crossing moves with the segment, and is
differentiated too.  The searches are the kernel's own (``kernels._box_closest``,
``_box_deepest``), so the point differentiated is the one evaluated.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from viapoint.env.adjoint_dynamics import _add_cross
from viapoint.env.kernels import SPHERE, _box_closest, _box_deepest

__all__: list[str] = []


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
