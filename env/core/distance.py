"""Signed distances from the robot's capsules to spheres, boxes and cylinders, and their reverse mode.

A capsule is a segment with a radius; its distance to an obstacle is the
segment's less the radius.  Boxes and cylinders have a pose: the segment is
taken into the obstacle's frame, where the box is axis-aligned and the cylinder's
axis is z.  The segment-to-box distance is a convex piecewise quadratic (outside)
or piecewise linear (inside, the depth) in the segment's parameter; the searches
below find its exact minimum.  A cylinder's signed distance function is convex, so
along the segment it is a convex function of the parameter: a golden-section search
of 64 steps brackets its minimiser to 1e-13.  Inside either shape the distance is
minus the depth of the segment's deepest point (a penetration measure; PyBullet's
EPA depth is defined differently).  The reverse mode uses the same searches, so the
point differentiated is the point evaluated: by the envelope theorem only the
segment's ends move a minimum while the closest parameter stays optimal; inside a
box, where the depth sits at the crossing of two faces' lines, that crossing moves
with the segment and is differentiated too.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from viapoint.env.core.hull import hull_distance, hull_support
from viapoint.env.core.separation import hull_bound
from viapoint.env.core.structures import BOX, CYLINDER, LEAF, SPHERE
from viapoint.env.core.vector import add_cross

__all__ = [
    "capsule_ends",
    "cylinder_sdf",
    "distance_to",
    "distance_vjp",
    "distances",
    "lower_bounds",
    "segment_box",
    "segment_box_gradient",
    "segment_cylinder",
    "segment_cylinder_gradient",
    "tight_bound",
]

#: The golden section's steps: 0.618^64 < 1e-13 of the segment.
_GOLDEN_STEPS = 64
_GOLDEN = 0.6180339887498949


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
def cylinder_sdf(x, y, z, radius, half):
    """Signed distance from the point (x, y, z) to the cylinder of ``radius`` and half length
    ``half`` about the z axis (negative inside)."""
    radial, axial = math.sqrt(x * x + y * y) - radius, abs(z) - half
    out_r, out_z = max(radial, 0.0), max(axial, 0.0)
    return min(max(radial, axial), 0.0) + math.sqrt(out_r * out_r + out_z * out_z)


@njit(**LEAF)
def _cylinder_at(o, d, radius, half, s):
    return cylinder_sdf(o[0] + s * d[0], o[1] + s * d[1], o[2] + s * d[2], radius, half)


@njit(**LEAF)
def _cylinder_closest(o, d, radius, half):
    """Least signed distance along the segment o + s d (s in [0, 1], cylinder frame) and its s."""
    lo, hi = 0.0, 1.0
    left, right = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
    f_left, f_right = _cylinder_at(o, d, radius, half, left), _cylinder_at(o, d, radius, half, right)
    for _ in range(_GOLDEN_STEPS):
        if f_left <= f_right:
            hi, right, f_right = right, left, f_left
            left = hi - _GOLDEN * (hi - lo)
            f_left = _cylinder_at(o, d, radius, half, left)
        else:
            lo, left, f_left = left, right, f_right
            right = lo + _GOLDEN * (hi - lo)
            f_right = _cylinder_at(o, d, radius, half, right)
    best, where = _cylinder_at(o, d, radius, half, 0.0), 0.0
    for s in (1.0, 0.5 * (lo + hi)):
        value = _cylinder_at(o, d, radius, half, s)
        if value < best:
            best, where = value, s
    return best, where


@njit(**LEAF)
def segment_cylinder(o, d, radius, half):
    """Signed distance from the segment o + s d (cylinder frame) to the cylinder."""
    return _cylinder_closest(o, d, radius, half)[0]


@njit(**LEAF)
def segment_cylinder_gradient(o, d, radius, half, grad_o, grad_d):
    """``segment_cylinder`` and its gradient with respect to o and d (the closest s held)."""
    distance, s = _cylinder_closest(o, d, radius, half)
    x, y, z = o[0] + s * d[0], o[1] + s * d[1], o[2] + s * d[2]
    rho = math.sqrt(x * x + y * y)
    ux, uy = (x / rho, y / rho) if rho > 0.0 else (1.0, 0.0)
    sz = 1.0 if z >= 0.0 else -1.0
    radial, axial = rho - radius, abs(z) - half
    if radial > 0.0 and axial > 0.0:  # beyond the rim: towards the circle's nearest point
        norm = math.sqrt(radial * radial + axial * axial)
        gx, gy, gz = radial * ux / norm, radial * uy / norm, axial * sz / norm
    elif radial >= axial:
        gx, gy, gz = ux, uy, 0.0
    else:
        gx, gy, gz = 0.0, 0.0, sz
    deepest_inside = radial <= 0.0 and axial <= 0.0 and 0.0 < s < 1.0
    if deepest_inside and radial < axial and abs(z) <= 1e-12:
        gz = 0.0  # on the mid-plane, the deepest the end's depth gets: it holds as the segment moves
    if deepest_inside and radial > axial and rho <= 1e-12:
        gx, gy = 0.0, 0.0  # on the axis, likewise for the side's depth
    if deepest_inside and abs(radial - axial) <= 1e-10 and rho > 0.0:
        # inside, the deepest point where the side's and the end's depths cross: that crossing
        # moves with the segment, and the depth's change is their slopes' weighted mean
        slope_r, slope_z = (x * d[0] + y * d[1]) / rho, sz * d[2]
        if slope_r != slope_z:
            share_r = -slope_z / (slope_r - slope_z)
            if 0.0 <= share_r <= 1.0:
                gx, gy, gz = share_r * ux, share_r * uy, (1.0 - share_r) * sz
    grad_o[0], grad_o[1], grad_o[2] = gx, gy, gz
    grad_d[0], grad_d[1], grad_d[2] = s * gx, s * gy, s * gz
    return distance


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
def _segment_from(ends, capsule, centre, rotation, o, d):
    """The capsule's segment in an obstacle's frame (``centre``, ``rotation`` world from it):
    o its start, d start to end."""
    for i in range(3):
        o_i, d_i = 0.0, 0.0
        for j in range(3):
            o_i += rotation[j, i] * (ends[capsule, 0, j] - centre[j])
            d_i += rotation[j, i] * (ends[capsule, 1, j] - ends[capsule, 0, j])
        o[i], d[i] = o_i, d_i


@njit(**LEAF)
def _to_world(rotation, v):
    """v, a vector of an obstacle's frame, in world coordinates (in place)."""
    x, y, z = v[0], v[1], v[2]
    for i in range(3):
        v[i] = rotation[i, 0] * x + rotation[i, 1] * y + rotation[i, 2] * z


@njit(**LEAF)
def _capsule_gap(model, obstacles, poses, data, c, k):
    """Signed distance from capsule c to obstacle k (after ``capsule_ends``)."""
    ends, kind, size = data.ends, obstacles.kind[k], obstacles.size[k]
    if kind == SPHERE:
        gap = _segment_point(
            ends[c, 0, 0], ends[c, 0, 1], ends[c, 0, 2],
            ends[c, 1, 0] - ends[c, 0, 0], ends[c, 1, 1] - ends[c, 0, 1], ends[c, 1, 2] - ends[c, 0, 2],
            poses[k, 0, 0], poses[k, 0, 1], poses[k, 0, 2],
        ) - size[0]
    else:
        o, d = data.vectors[0], data.vectors[1]
        _segment_from(ends, c, poses[k, 0], poses[k, 1:], o, d)
        gap = segment_box(o, d, size, data.breaks) if kind == BOX else segment_cylinder(o, d, size[0], size[1])
    return gap - model.capsule_radius[c]


@njit(**LEAF)
def _hull_gap(model, obstacles, poses, data, c, k, cutoff):
    """Signed distance from capsule c's fitted hull to obstacle k, or a value >= ``cutoff`` when it
    is larger; its witness and direction in ``data.hull.point`` (``hull.hull_distance``)."""
    link, start, stop = model.capsule_link[c], model.hull_start[c], model.hull_start[c + 1]
    kind, size, ends, centre, guesses = obstacles.kind[k], obstacles.size[k], data.ends, poses[k, 0], data.guesses
    # GJK's first direction: this pair's last one (the configuration moved a little since), or
    # the capsule's middle from the obstacle's centre
    warm = k < guesses.shape[1] and guesses[c, k, 0] ** 2 + guesses[c, k, 1] ** 2 + guesses[c, k, 2] ** 2 > 0.0
    if warm:
        gx, gy, gz = guesses[c, k, 0], guesses[c, k, 1], guesses[c, k, 2]
    else:
        gx = 0.5 * (ends[c, 0, 0] + ends[c, 1, 0]) - centre[0]
        gy = 0.5 * (ends[c, 0, 1] + ends[c, 1, 1]) - centre[1]
        gz = 0.5 * (ends[c, 0, 2] + ends[c, 1, 2]) - centre[2] + 1e-12
    radii = model.hull_radius[c] + (size[0] if kind == SPHERE else 0.0)
    # the fixed root's hull is in world coordinates
    R, p = (data.hull.root[0], data.hull.root[1, 0]) if link < 0 else (data.R[link], data.p[link])
    gap = hull_distance(model.hull_points, start, stop, R, p, kind, size, poses[k, 1:], centre,
                        data.hull, gx, gy, gz, cutoff + radii)
    if kind == CYLINDER and gap > 0.0 and gap <= cutoff + radii:
        gap = _polish_on_cylinder(obstacles, poses, data, k, gap)
    if k < guesses.shape[1]:
        for i in range(3):
            guesses[c, k, i] = data.hull.point[2, i]
    return gap - radii


@njit(**LEAF)
def _same(A, r, q):
    return A[r, 0] == A[q, 0] and A[r, 1] == A[q, 1] and A[r, 2] == A[q, 2]


@njit(**LEAF)
def _polish_on_cylinder(obstacles, poses, data, k, gap):
    """A cylinder's distance and direction again, exactly, from the link's feature GJK ended on.

    Against a curved surface GJK's value converges but its direction only to the square root
    of its tolerance, too coarse for an exact gradient; the link's side of its last simplex
    (``data.hull.count`` rows) is a vertex, an edge or a face of the hull, whose distance to a cylinder
    is exact here: the segment search for a vertex or an edge, the cylinder's support along a
    face's normal for a face.  Returns the distance (``gap`` when the feature does not confirm
    it, as on a tie between features) and leaves its witness and direction in ``data.hull.point``."""
    scratch, size, rotation, centre = data.hull, obstacles.size[k], poses[k, 1:], poses[k, 0]
    A, point, count = scratch.simplex[1], scratch.point, scratch.count[0]
    # the link's distinct points among the rows (a hull vertex met twice is the same floats)
    first, second, third, distinct = 0, -1, -1, 1
    for r in range(1, count):
        if _same(A, r, first) or (second >= 0 and _same(A, r, second)):
            continue
        if second < 0:
            second = r
        elif third < 0:
            third = r
        distinct += 1
    o, d, grad_o, grad_d = data.vectors[0], data.vectors[1], data.vectors[2], data.vectors[3]
    if distinct < 3:
        last = second if second >= 0 else first
        for i in range(3):
            o[i], d[i] = 0.0, 0.0
            for j in range(3):
                o[i] += rotation[j, i] * (A[first, j] - centre[j])
                d[i] += rotation[j, i] * (A[last, j] - A[first, j])
        exact = segment_cylinder_gradient(o, d, size[0], size[1], grad_o, grad_d)
        if abs(exact - gap) > 1e-9:
            return gap
        _to_world(rotation, grad_o)
        norm_sq = grad_o[0] ** 2 + grad_o[1] ** 2 + grad_o[2] ** 2
        # grad_d is s grad_o (cylinder frame): the closest s from their lengths' ratio
        s = math.sqrt((grad_d[0] ** 2 + grad_d[1] ** 2 + grad_d[2] ** 2) / norm_sq) if norm_sq > 0.0 else 0.0
        for i in range(3):
            point[0, i] = A[first, i] + s * (A[last, i] - A[first, i])
            point[2, i] = grad_o[i]
        return exact
    a, b, c = first, second, third
    nx = (A[b, 1] - A[a, 1]) * (A[c, 2] - A[a, 2]) - (A[b, 2] - A[a, 2]) * (A[c, 1] - A[a, 1])
    ny = (A[b, 2] - A[a, 2]) * (A[c, 0] - A[a, 0]) - (A[b, 0] - A[a, 0]) * (A[c, 2] - A[a, 2])
    nz = (A[b, 0] - A[a, 0]) * (A[c, 1] - A[a, 1]) - (A[b, 1] - A[a, 1]) * (A[c, 0] - A[a, 0])
    length = math.sqrt(nx * nx + ny * ny + nz * nz)
    if length <= 0.0:
        return gap
    nx, ny, nz = nx / length, ny / length, nz / length
    if nx * point[2, 0] + ny * point[2, 1] + nz * point[2, 2] < 0.0:  # from the obstacle to the link
        nx, ny, nz = -nx, -ny, -nz
    hull_support(obstacles.kind[k], size, rotation, centre, nx, ny, nz, o)
    exact = nx * (A[a, 0] - o[0]) + ny * (A[a, 1] - o[1]) + nz * (A[a, 2] - o[2])
    if abs(exact - gap) > 1e-9:
        return gap
    point[2, 0], point[2, 1], point[2, 2] = nx, ny, nz
    for i in range(3):
        point[0, i] = o[i] + exact * point[2, i]
    return exact


@njit(**LEAF)
def _capsule_bound(model, obstacles, data, c, k, gap):
    """A lower bound of the signed distance of anything capsule c encloses to obstacle k, from its
    own ``gap`` (``_capsule_gap``, which leaves the segment in the obstacle's frame in
    ``data.vectors``).  Apart, and for spheres, the gap is the capsule's exact signed distance,
    and a smaller shape is farther.  Inside a box or a cylinder the gap measures the axis's depth
    instead; there the bound is minus the overlap along the obstacle's own axes (and a cylinder's
    radial direction towards the segment): each is at least the capsule's penetration depth,
    which is at least any enclosed shape's."""
    kind = obstacles.kind[k]
    if gap >= 0.0 or kind == SPHERE:
        return gap
    o, d, size, radius = data.vectors[0], data.vectors[1], obstacles.size[k], model.capsule_radius[c]
    overlap = np.inf
    for a in range(3 if kind == BOX else 1):
        axis = a if kind == BOX else 2
        half = size[a] if kind == BOX else size[1]
        low, high = min(o[axis], o[axis] + d[axis]), max(o[axis], o[axis] + d[axis])
        overlap = min(overlap, half - low + radius, half + high + radius)
    if kind == CYLINDER:  # along the bearing of the segment's middle
        mx, my = o[0] + 0.5 * d[0], o[1] + 0.5 * d[1]
        bearing = math.sqrt(mx * mx + my * my)
        if bearing > 0.0:
            nx, ny = mx / bearing, my / bearing
            nearest = min(nx * o[0] + ny * o[1], nx * (o[0] + d[0]) + ny * (o[1] + d[1]))
            overlap = min(overlap, size[0] - nearest + radius)
    return min(gap, -overlap)


@njit(**LEAF)
def _capsule_bounds(model, obstacles, poses, data, k):
    """Each hulled capsule's lower bound for obstacle k into ``data.gaps`` (inf for the others);
    returns the smallest exact distance of the capsules without a hull, and which one."""
    gaps, best, best_capsule = data.gaps, np.inf, -1
    for c in range(model.capsule_link.shape[0]):
        gap = _capsule_gap(model, obstacles, poses, data, c, k)
        if model.hull_start[c + 1] > model.hull_start[c]:
            gaps[c] = _capsule_bound(model, obstacles, data, c, k, gap)
            continue
        gaps[c] = np.inf
        if gap < best:
            best, best_capsule = gap, c
    return best, best_capsule


@njit(**LEAF)
def _nearest(model, obstacles, poses, data, k):
    """The smallest signed distance to obstacle k and the capsule whose shape gives it.

    A capsule's own distance is exact where it has no hull.  Where it has one, the capsule
    encloses the rounded hull, so it bounds the hull's distance from below (``_capsule_bound``),
    and so does the hull's separating-axis bound (``separation.hull_bound``), cheaper than the
    exact distance and often equal to it inside a box.  Hulls are visited lowest bound first:
    one whose bound cannot beat the best is skipped, one whose capsule bound can has its
    separating-axis bound taken first and is visited again in its turn.  The winning hull's
    witness and direction are left in ``data.hull.best``.
    """
    gaps, tight = data.gaps, data.tight
    best, best_capsule = _capsule_bounds(model, obstacles, poses, data, k)
    tight[:] = False
    while True:
        c, bound = -1, np.inf
        for i in range(gaps.shape[0]):
            if gaps[i] < bound:
                c, bound = i, gaps[i]
        if c < 0 or bound >= best:
            return best, best_capsule
        exact = False
        if not tight[c]:
            tight[c] = True
            gap, exact = hull_bound(model, obstacles, poses, data, c, k)
            if not exact:
                gaps[c] = max(bound, gap)
                continue
        gaps[c] = np.inf
        if not exact:
            gap = _hull_gap(model, obstacles, poses, data, c, k, best)
        if gap < best:
            best, best_capsule = gap, c
            for i in range(3):
                data.hull.best[0, i], data.hull.best[1, i] = data.hull.point[0, i], data.hull.point[2, i]


@njit(**LEAF)
def tight_bound(model, obstacles, poses, data, k, ceiling):
    """A lower bound of the smallest signed distance to obstacle k (after ``frames`` and
    ``capsule_ends``) and whether it is that distance: the enclosing capsules' bounds, raised
    by the hulls' separating-axis bounds where a capsule's is under ``ceiling`` (where a bound
    at ``ceiling`` is all that is asked).  It is exact where the nearest shape's is: a capsule
    without a hull, or a hull whose separating-axis bound is its depth in a box."""
    best, _ = _capsule_bounds(model, obstacles, poses, data, k)  # exact, as are boxes' depths
    bound = np.inf
    for c in range(data.gaps.shape[0]):
        if data.gaps[c] < min(ceiling, best):
            gap, exact = hull_bound(model, obstacles, poses, data, c, k)
            if exact:
                best = min(best, gap)
                continue
            data.gaps[c] = max(data.gaps[c], gap)
        bound = min(bound, data.gaps[c])
    return min(bound, best), best <= bound


@njit(**LEAF)
def _ball_gap(model, obstacles, poses, data, c, k):
    """A lower bound of capsule c's signed distance to obstacle k wherever it is positive: the
    ball about its segment's middle that encloses it, the middle's distance to the obstacle less
    the ball's radius (after ``capsule_ends``; a few flops against the segment's search)."""
    ends, centre, rotation, size = data.ends, poses[k, 0], poses[k, 1:], obstacles.size[k]
    dx = 0.5 * (ends[c, 0, 0] + ends[c, 1, 0]) - centre[0]
    dy = 0.5 * (ends[c, 0, 1] + ends[c, 1, 1]) - centre[1]
    dz = 0.5 * (ends[c, 0, 2] + ends[c, 1, 2]) - centre[2]
    ex, ey, ez = ends[c, 1, 0] - ends[c, 0, 0], ends[c, 1, 1] - ends[c, 0, 1], ends[c, 1, 2] - ends[c, 0, 2]
    radius = 0.5 * math.sqrt(ex * ex + ey * ey + ez * ez) + model.capsule_radius[c]
    kind = obstacles.kind[k]
    if kind == SPHERE:
        return math.sqrt(dx * dx + dy * dy + dz * dz) - size[0] - radius
    x = rotation[0, 0] * dx + rotation[1, 0] * dy + rotation[2, 0] * dz  # in the obstacle's frame
    y = rotation[0, 1] * dx + rotation[1, 1] * dy + rotation[2, 1] * dz
    z = rotation[0, 2] * dx + rotation[1, 2] * dy + rotation[2, 2] * dz
    if kind == BOX:
        gx, gy, gz = max(abs(x) - size[0], 0.0), max(abs(y) - size[1], 0.0), max(abs(z) - size[2], 0.0)
    else:  # a cylinder along its z
        gx, gy, gz = max(math.sqrt(x * x + y * y) - size[0], 0.0), 0.0, max(abs(z) - size[1], 0.0)
    return math.sqrt(gx * gx + gy * gy + gz * gz) - radius


@njit(**LEAF)
def lower_bounds(model, obstacles, poses, data, out, exact):
    """Per obstacle a lower bound of the smallest signed distance into out (K,) and whether it
    is that distance itself into exact (K,), from the enclosing capsules alone (after ``frames``):
    exact where a capsule without a hull is nearer than every hulled capsule's bound.

    Capsules are visited by their enclosing balls' bounds (``_ball_gap``), least first, and the
    visit ends at a ball that is apart from the obstacle and no nearer than the least bound so
    far: its capsule, and every later one, is at least that far (apart, a capsule's bound is its
    distance).  The bound is the one visiting every capsule gives, to the bit."""
    capsule_ends(model, data)
    balls = data.gaps  # scratch: each capsule's ball bound, inf once visited
    for k in range(obstacles.kind.shape[0]):
        for c in range(balls.shape[0]):
            balls[c] = _ball_gap(model, obstacles, poses, data, c, k)
        best, bound = np.inf, np.inf
        for _ in range(balls.shape[0]):
            c, ball = 0, balls[0]
            for i in range(1, balls.shape[0]):
                if balls[i] < ball:
                    c, ball = i, balls[i]
            if ball > 0.0 and ball >= bound:
                break
            balls[c] = np.inf
            gap = _capsule_gap(model, obstacles, poses, data, c, k)
            if model.hull_start[c + 1] > model.hull_start[c]:
                bound = min(bound, _capsule_bound(model, obstacles, data, c, k, gap))
            else:
                best = min(best, gap)
                bound = min(bound, gap)
        out[k], exact[k] = bound, best <= bound


@njit(**LEAF)
def distance_to(model, obstacles, poses, data, k):
    """The smallest signed distance to obstacle k (after ``frames`` and ``capsule_ends``)."""
    return _nearest(model, obstacles, poses, data, k)[0]


@njit(**LEAF)
def distances(model, obstacles, poses, data, out):
    """Smallest signed distance from the robot's shapes to each obstacle into out (K,), the
    obstacles at ``poses`` (K, 4, 3; see ``structures.Obstacles``)."""
    capsule_ends(model, data)
    for k in range(obstacles.kind.shape[0]):
        out[k] = _nearest(model, obstacles, poses, data, k)[0]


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
def _capsule_gradient(obstacles, poses, data, c, k, grad_o, grad_d):
    """The gradient of capsule c's distance to obstacle k with respect to o (its start less the
    obstacle's centre) and d (start to end), world frame, into grad_o, grad_d."""
    o, d = data.vectors[0], data.vectors[1]
    kind, size, rotation = obstacles.kind[k], obstacles.size[k], poses[k, 1:]
    _segment_from(data.ends, c, poses[k, 0], rotation, o, d)
    if kind == SPHERE:  # rotation-invariant: its frame's gradient is the world's
        _segment_sphere_gradient(o, d, grad_o, grad_d)
        return
    if kind == BOX:
        segment_box_gradient(o, d, size, grad_o, grad_d, data.breaks)
    else:
        segment_cylinder_gradient(o, d, size[0], size[1], grad_o, grad_d)
    _to_world(rotation, grad_o)
    _to_world(rotation, grad_d)


@njit(**LEAF)
def distance_vjp(model, obstacles, poses, data, obstacle, weight, bar):
    """Add weight * d(distance to ``obstacle``)/d(link poses) into ``bar.point`` and
    ``bar.rotation``: the nearest shape's share (after ``frames``); returns the distance.

    A force ``f`` at a world point ``x`` of link l adds ``f`` to its point adjoint and
    ``(x - p_l) x f`` to its rotation's: a capsule's two ends, or a hull's witness point."""
    capsule_ends(model, data)
    best, c = _nearest(model, obstacles, poses, data, obstacle)
    link = model.capsule_link[c]
    if link < 0:
        return best
    force, arm = bar.vectors[0], bar.vectors[1]
    if model.hull_start[c + 1] > model.hull_start[c]:
        for i in range(3):
            force[i] = weight * data.hull.best[1, i]
            arm[i] = data.hull.best[0, i] - data.p[link, i]
            bar.point[link, i] += force[i]
        add_cross(arm, force, bar.rotation[link])
        return best
    grad_o, grad_d = bar.vectors[2], bar.vectors[3]
    _capsule_gradient(obstacles, poses, data, c, obstacle, grad_o, grad_d)
    for end in range(2):  # o = a - centre, d = b - a
        for i in range(3):
            force[i] = weight * (grad_o[i] - grad_d[i] if end == 0 else grad_d[i])
            arm[i] = data.ends[c, end, i] - data.p[link, i]
            bar.point[link, i] += force[i]
        add_cross(arm, force, bar.rotation[link])
    return best
