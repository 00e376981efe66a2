"""Separating-axis lower bounds of a fitted hull's signed distance to an obstacle.

For convex shapes A and B and any unit direction n, the signed distance is at
least ``max(lo_A - hi_B, lo_B - hi_A)``, the intervals being the shapes'
projections on n: apart, the gap along n is at most the gap itself; inside,
pushing A out along n takes at least the penetration depth.  The hull's interval
is read off its points in one pass; the obstacle's is its half-size along the
axes of its own frame (a box's three, a cylinder's axis and its radial direction
towards the link, a sphere's centre-to-link direction).  One pass over the hull's
points costs a fraction of GJK and EPA, and inside a box the bound along the
nearest face's normal is the depth itself, so rows that cannot be nearest are
passed over without an exact distance (``distance._nearest``, ``evaluate._settle``).
"""

from __future__ import annotations

import math

from numba import njit

from viapoint.env.core.structures import BOX, CYLINDER, LEAF

__all__ = ["hull_bound"]

#: How much shallower than the bound the deepest point may be for the bound to be the depth
#: (EPA's own tolerance is coarser).
_TOLERANCE = 1e-12


@njit(**LEAF)
def _interval_bound(low, high, half):
    """The bound from the hull's interval [low, high] on an axis where the obstacle spans [-half, half]."""
    return max(low - half, -half - high)


@njit(**LEAF)
def _unit_or_zero(v):
    """v scaled to unit length in place; False (v left as is) when it is zero."""
    length = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
    if length == 0.0:
        return False
    for i in range(3):
        v[i] /= length
    return True


@njit(**LEAF)
def _half_width(kind, size, n):
    """Half the obstacle's extent along unit n (its frame; spans are centred on its origin)."""
    if kind == BOX:
        return abs(n[0]) * size[0] + abs(n[1]) * size[1] + abs(n[2]) * size[2]
    if kind == CYLINDER:
        return size[0] * math.sqrt(n[0] ** 2 + n[1] ** 2) + size[1] * abs(n[2])
    return size[0]


@njit(**LEAF)
def _directions(rotation, centre, ends, guesses, guess, radial, c, k, kind):
    """The directions besides a box's axes, in the obstacle's frame: the pair's last exact
    direction (GJK's warm start, ``data.vectors[3]``) and, for a sphere or a cylinder, the one from
    its centre or axis to the capsule's middle (``data.vectors[7]``).  Whether each is usable."""
    warm = k < guesses.shape[1]
    for i in range(3):
        guess[i], radial[i] = 0.0, 0.0
        for j in range(3):
            if warm:
                guess[i] += rotation[j, i] * guesses[c, k, j]
            radial[i] += rotation[j, i] * (0.5 * (ends[c, 0, j] + ends[c, 1, j]) - centre[j])
    if kind == CYLINDER:
        radial[2] = 0.0
    return _unit_or_zero(guess), kind != BOX and _unit_or_zero(radial)


@njit(fastmath=True, **LEAF)  # lets the loop's min and max vectorise (the points are finite)
def _extents(points, start, stop, turn, guess, low, high):
    """The points' smallest and largest u = turn @ v per row into low, high (3,), and of guess . v
    (returned): one pass, the running extremes in registers."""
    l0 = l1 = l2 = lg = math.inf
    h0 = h1 = h2 = hg = -math.inf
    g0, g1, g2 = guess[0], guess[1], guess[2]
    for v in range(start, stop):
        x, y, z = points[v, 0], points[v, 1], points[v, 2]
        u0 = turn[0, 0] * x + turn[0, 1] * y + turn[0, 2] * z
        u1 = turn[1, 0] * x + turn[1, 1] * y + turn[1, 2] * z
        u2 = turn[2, 0] * x + turn[2, 1] * y + turn[2, 2] * z
        ug = g0 * x + g1 * y + g2 * z
        l0, h0, l1, h1 = min(l0, u0), max(h0, u0), min(l1, u1), max(h1, u1)
        l2, h2, lg, hg = min(l2, u2), max(h2, u2), min(lg, ug), max(hg, ug)
    low[0], low[1], low[2], high[0], high[1], high[2] = l0, l1, l2, h0, h1, h2
    return lg, hg


@njit(**LEAF)
def hull_bound(model, obstacles, poses, data, c, k):
    """A lower bound of the signed distance from capsule c's rounded hull to obstacle k (after
    ``frames`` and ``capsule_ends``), radii subtracted as ``distance._hull_gap`` does, and whether
    it is the distance itself (a box's depth, ``_deepest_point``: its witness and direction are
    then in ``data.hull.point``)."""
    link, start, stop = model.capsule_link[c], model.hull_start[c], model.hull_start[c + 1]
    kind, size, centre, rotation = obstacles.kind[k], obstacles.size[k], poses[k, 0], poses[k, 1:]
    R, p = (data.hull.root[0], data.hull.root[1, 0]) if link < 0 else (data.R[link], data.p[link])
    guess, axis = data.vectors[3], data.vectors[7]
    guessed, radial = _directions(rotation, centre, data.ends, data.guesses, guess, axis, c, k, kind)
    turn, offset = data.turn, data.vectors[6]  # obstacle from link: rotation^T R, the link's origin
    for i in range(3):
        offset[i] = 0.0
        for j in range(3):
            turn[i, j] = rotation[0, i] * R[0, j] + rotation[1, i] * R[1, j] + rotation[2, i] * R[2, j]
            offset[i] += rotation[j, i] * (p[j] - centre[j])
    guess_offset = guess[0] * offset[0] + guess[1] * offset[1] + guess[2] * offset[2]
    for j in range(3):  # the guess in the link's frame (joint_frame is scratch after ``frames``)
        data.joint_frame[0, j] = guess[0] * turn[0, j] + guess[1] * turn[1, j] + guess[2] * turn[2, j]
    if kind != BOX:  # the radial direction in the x axis's place (the y axis unused)
        for j in range(3):
            turn[0, j] = axis[0] * turn[0, j] + axis[1] * turn[1, j] + axis[2] * turn[2, j]
        offset[0] = axis[0] * offset[0] + axis[1] * offset[1] + axis[2] * offset[2]
    low, high = data.vectors[4], data.vectors[5]
    low_guess, high_guess = _extents(model.hull_points, start, stop, turn, data.joint_frame[0], low, high)
    for i in range(3):
        low[i] += offset[i]
        high[i] += offset[i]
    radius = model.hull_radius[c]
    bound = -math.inf
    if guessed:
        bound = _interval_bound(low_guess + guess_offset - radius, high_guess + guess_offset + radius,
                                _half_width(kind, size, guess))
    if kind != BOX:
        if radial:
            bound = max(bound, _interval_bound(low[0] - radius, high[0] + radius, _half_width(kind, size, axis)))
        if kind == CYLINDER:
            bound = max(bound, _interval_bound(low[2] - radius, high[2] + radius, size[1]))
        return bound, False
    best, face, side = -math.inf, 0, 1.0
    for i in range(3):
        below, above = low[i] - radius - size[i], -size[i] - high[i] - radius  # beyond +face, -face
        if below > best:
            best, face, side = below, i, 1.0
        if above > best:
            best, face, side = above, i, -1.0
    if best >= 0.0 or best < bound:
        return max(best, bound), False
    return best, _deepest_point(model, data, c, R, p, size, rotation, face, side, best)


@njit(**LEAF)
def _deepest_point(model, data, c, R, p, size, rotation, face, side, bound):
    """Whether a box's separating-axis bound is the penetration depth itself; then the witness and
    direction into ``data.hull.point`` (rows 0 and 2), as ``hull.hull_distance`` leaves them;
    the link at R, p.

    Pushing the hull out through face ``side`` * ``face`` by -bound separates it; a point of the
    rounded hull as deep as that inside the box needs at least as long a push, so then the two
    agree.  The point: the hull's extreme vertex against that push, moved by the rounding."""
    turn, offset, points = data.turn, data.vectors[6], model.hull_points
    start, stop = model.hull_start[c], model.hull_start[c + 1]
    extreme, deepest = start, math.inf
    for v in range(start, stop):
        along = side * (offset[face] + turn[face, 0] * points[v, 0] + turn[face, 1] * points[v, 1]
                        + turn[face, 2] * points[v, 2])
        if along < deepest:
            extreme, deepest = v, along
    x, y, z = points[extreme, 0], points[extreme, 1], points[extreme, 2]
    depth = math.inf
    for i in range(3):
        inside = offset[i] + turn[i, 0] * x + turn[i, 1] * y + turn[i, 2] * z
        if i == face:  # into the box by the rounding
            inside -= side * model.hull_radius[c]
        depth = min(depth, size[i] - abs(inside))
    if depth < -bound - _TOLERANCE:
        return False
    witness, direction = data.hull.point[0], data.hull.point[2]
    for i in range(3):
        witness[i] = p[i] + R[i, 0] * x + R[i, 1] * y + R[i, 2] * z
        direction[i] = side * rotation[i, face]
    return True
