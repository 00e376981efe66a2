"""Signed distances from the robot's capsules to spheres and boxes, and their reverse mode.

A capsule is a segment with a radius; its distance to an obstacle is the
segment's less the radius.  The segment-to-box distance is a convex piecewise
quadratic (outside) or piecewise linear (inside, the depth) in the segment's
parameter; the searches below find its exact minimum.  The reverse mode uses
the same searches, so the point differentiated is the point evaluated: by the
envelope theorem only the segment's ends move a minimum while the closest
parameter stays optimal; inside a box, where the depth sits at the crossing of
two faces' lines, that crossing moves with the segment and is differentiated too.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from viapoint.env.core.structures import LEAF, SPHERE
from viapoint.env.core.vector import add_cross

__all__ = ["capsule_ends", "distance_vjp", "distances", "segment_box", "segment_box_gradient"]


@njit(**LEAF)
def _segment_point(ax, ay, az, dx, dy, dz, cx, cy, cz):
    """Distance from the segment a + s d (s in [0, 1]) to point c."""
    ox, oy, oz = cx - ax, cy - ay, cz - az
    length_sq = dx * dx + dy * dy + dz * dz
    s = 0.0
    if length_sq > 0.0:
        s = min(max((ox * dx + oy * dy + oz * dz) / length_sq, 0.0), 1.0)
    ex, ey, ez = ox - s * dx, oy - s * dy, oz - s * dz
    return math.sqrt(ex * ex + ey * ey + ez * ez)


@njit(**LEAF)
def _box_gap_sq(o, d, h, s):
    total = 0.0
    for a in range(3):
        excess = abs(o[a] + s * d[a]) - h[a]
        if excess > 0.0:
            total += excess * excess
    return total


@njit(**LEAF)
def _box_depth(o, d, h, s):
    worst = -np.inf
    for a in range(3):
        worst = max(worst, abs(o[a] + s * d[a]) - h[a])
    return worst


@njit(**LEAF)
def _face_crossings(o, d, h, breaks):
    """0, 1 and every s in (0, 1) where o + s d crosses a face plane, sorted into breaks; their count."""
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
    return count


@njit(**LEAF)
def _box_closest(o, d, h, breaks):
    """Squared gap and parameter s of the closest point of the segment o + s d (s in [0, 1],
    box-centred coordinates) to the box of half sizes h; the gap is 0 where they meet.

    Each piece between face crossings is a quadratic: its vertex (clamped to it) is exact.
    """
    count = _face_crossings(o, d, h, breaks)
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


@njit(**LEAF)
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


@njit(**LEAF)
def segment_box(o, d, h, breaks):
    """Signed distance from the segment o + s d (box-centred coordinates) to the box of half
    sizes h: the gap outside, minus the depth inside."""
    gap_sq, _ = _box_closest(o, d, h, breaks)
    if gap_sq > 0.0:
        return math.sqrt(gap_sq)
    return _box_deepest(o, d, h)[0]


@njit(**LEAF)
def capsule_ends(model, data):
    """World ends of every capsule's segment into ``data.ends`` (after ``frames``)."""
    R, p, ends = data.R, data.p, data.ends
    for c in range(model.capsule_link.shape[0]):
        link = model.capsule_link[c]
        for i in range(3):
            if link < 0:  # the fixed root: world coordinates
                ends[c, 0, i] = model.capsule_a[c, i]
                ends[c, 1, i] = model.capsule_b[c, i]
                continue
            a_i, b_i = p[link, i], p[link, i]
            for j in range(3):
                a_i += R[link, i, j] * model.capsule_a[c, j]
                b_i += R[link, i, j] * model.capsule_b[c, j]
            ends[c, 0, i] = a_i
            ends[c, 1, i] = b_i


@njit(**LEAF)
def _segment_from(ends, capsule, centre, o, d):
    """The capsule's segment as o (its start, from ``centre``) and d (start to end)."""
    for i in range(3):
        o[i] = ends[capsule, 0, i] - centre[i]
        d[i] = ends[capsule, 1, i] - ends[capsule, 0, i]


@njit(**LEAF)
def distances(model, obstacles, centres, data, out):
    """Smallest signed distance from any capsule to each obstacle (centres (K, 3)) into out (K,)."""
    capsule_ends(model, data)
    ends, o, d = data.ends, data.vectors[0], data.vectors[1]
    for k in range(obstacles.kind.shape[0]):
        best = np.inf
        for c in range(model.capsule_link.shape[0]):
            if obstacles.kind[k] == SPHERE:
                gap = _segment_point(
                    ends[c, 0, 0], ends[c, 0, 1], ends[c, 0, 2],
                    ends[c, 1, 0] - ends[c, 0, 0], ends[c, 1, 1] - ends[c, 0, 1], ends[c, 1, 2] - ends[c, 0, 2],
                    centres[k, 0], centres[k, 1], centres[k, 2],
                ) - obstacles.size[k, 0]
            else:
                _segment_from(ends, c, centres[k], o, d)
                gap = segment_box(o, d, obstacles.size[k], data.breaks)
            best = min(best, gap - model.capsule_radius[c])
        out[k] = best


@njit(**LEAF)
def segment_box_gradient(o, d, h, grad_o, grad_d, breaks):
    """``segment_box`` and its gradient with respect to o and d (into grad_o, grad_d)."""
    for a in range(3):
        grad_o[a], grad_d[a] = 0.0, 0.0
    gap_sq, closest = _box_closest(o, d, h, breaks)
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


@njit(**LEAF)
def _segment_sphere_gradient(o, d, grad_o, grad_d):
    """Distance from the segment o + s d to the origin and its gradient (the closest s held)."""
    length_sq = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    s = 0.0
    if length_sq > 0.0:
        s = min(max(-(o[0] * d[0] + o[1] * d[1] + o[2] * d[2]) / length_sq, 0.0), 1.0)
    for i in range(3):
        grad_d[i] = o[i] + s * d[i]  # the closest point, for now
    distance = math.sqrt(grad_d[0] * grad_d[0] + grad_d[1] * grad_d[1] + grad_d[2] * grad_d[2])
    for i in range(3):
        unit = grad_d[i] / distance if distance > 0.0 else 0.0
        grad_o[i], grad_d[i] = unit, s * unit
    return distance


@njit(**LEAF)
def distance_vjp(model, obstacles, centres, data, obstacle, weight, bar):
    """Add weight * d(distance to ``obstacle``)/d(link poses) into ``bar.point`` and
    ``bar.rotation``: the closest capsule's share (after ``frames``); returns the distance."""
    capsule_ends(model, data)
    o, d, grad_o, grad_d = bar.vectors[0], bar.vectors[1], bar.vectors[2], bar.vectors[3]
    best_o, best_d, end_a, end_b = bar.vectors[4], bar.vectors[5], bar.vectors[6], bar.vectors[7]
    best, best_capsule = np.inf, -1
    for c in range(model.capsule_link.shape[0]):
        _segment_from(data.ends, c, centres[obstacle], o, d)
        if obstacles.kind[obstacle] == SPHERE:
            gap = _segment_sphere_gradient(o, d, grad_o, grad_d) - obstacles.size[obstacle, 0]
        else:
            gap = segment_box_gradient(o, d, obstacles.size[obstacle], grad_o, grad_d, data.breaks)
        if gap - model.capsule_radius[c] < best:
            best, best_capsule = gap - model.capsule_radius[c], c
            for i in range(3):
                best_o[i], best_d[i] = grad_o[i], grad_d[i]
    link = model.capsule_link[best_capsule]
    if link < 0:
        return best
    for i in range(3):  # o = a - centre, d = b - a
        end_a[i] = weight * (best_o[i] - best_d[i])
        end_b[i] = weight * best_d[i]
        bar.point[link, i] += end_a[i] + end_b[i]
    arm = o  # its segment is no longer needed
    for end in range(2):
        for i in range(3):
            arm[i] = data.ends[best_capsule, end, i] - data.p[link, i]
        add_cross(arm, end_a if end == 0 else end_b, bar.rotation[link])
    return best
