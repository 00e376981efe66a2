"""Signed distance between a link's convex hull and an obstacle: GJK outside, EPA inside.

A link's collision shape is the convex hull of a few of its mesh's vertices,
rounded by a radius that covers every vertex left out (``robot.hulls``); an
obstacle is a sphere (a point rounded by its radius), a box or a cylinder, each
given by its support function.  Outside, GJK (Gilbert–Johnson–Keerthi) walks the
Minkowski difference of the two cores to the point nearest the origin; when the
cores overlap, EPA (the expanding polytope) grows GJK's last simplex to the
difference's face nearest the origin, whose distance is the penetration depth.
Both give the signed distance's unit direction ``u`` (the way the link must move
to get farther, to first order) and the link's witness point: the derivative of
the distance with respect to a rigid motion of the link is ``u`` applied at that
point, on either side (the envelope theorem on ``max_n -(h_link(n) + h_obstacle(-n))``).
The signed distance is continuous through contact and 1-Lipschitz in the link's
point motions, as the capsules' is, so the distance grid's pruning holds.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from viapoint.env.core.structures import BOX, CYLINDER, LEAF, SPHERE, new_hull_scratch

__all__ = ["fit_hull", "hull_distance", "hull_support"]

_GJK_STEPS = 256
#: Inside a cylinder EPA runs on the prism of this many sides inscribed in it (kind ``_PRISM``):
#: a curved surface gives EPA ever closer support points and slivers that fold its polytope,
#: a polytope a finite set it ends on exactly.  The prism lies within r (1 - cos(pi / 128))
#: = 3e-4 r of the cylinder.
_PRISM_SIDES = 128
_PRISM = -1
_EPA_STEPS = 48
#: GJK stops when a step gains less than this share of the squared distance, or less than
#: this many m^2 (then the distance is known to _GJK_ABSOLUTE / (2 d): 1e-14 m at 1 um).
_GJK_RELATIVE = 1e-12
_GJK_ABSOLUTE = 1e-20
#: A step that finds no nearer point (rounding, on a nearly flat simplex: parallel faces) ends
#: GJK when the distance is known to this many m: ``gain / |v|`` is the gap between its upper
#: bound ``|v|`` and its lower bound ``v.w / |v|``.  Farther than that GJK starts again from the
#: new support point, at most this many times (the same stall again is rounding's last word).
_GJK_GAP = 1e-12
_GJK_RESTARTS = 2
#: EPA stops when the nearest face is within this of the difference's boundary (m).
_EPA_TOLERANCE = 1e-14


@njit(**LEAF)
def _support_link(points, start, stop, R, p, dx, dy, dz, out):
    """The hull vertex farthest along world direction d, in world coordinates, into out."""
    lx = R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz
    ly = R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz
    lz = R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz
    best, index = -np.inf, start
    for v in range(start, stop):
        value = points[v, 0] * lx + points[v, 1] * ly + points[v, 2] * lz
        if value > best:
            best, index = value, v
    for i in range(3):
        out[i] = p[i] + R[i, 0] * points[index, 0] + R[i, 1] * points[index, 1] + R[i, 2] * points[index, 2]


@njit(**LEAF)
def hull_support(kind, size, rotation, centre, dx, dy, dz, out):
    """The obstacle core's point farthest along world direction d into out (a sphere's core is its centre)."""
    if kind == SPHERE:
        for i in range(3):
            out[i] = centre[i]
        return
    lx = rotation[0, 0] * dx + rotation[1, 0] * dy + rotation[2, 0] * dz
    ly = rotation[0, 1] * dx + rotation[1, 1] * dy + rotation[2, 1] * dz
    lz = rotation[0, 2] * dx + rotation[1, 2] * dy + rotation[2, 2] * dz
    if kind == BOX:
        x, y, z = math.copysign(size[0], lx), math.copysign(size[1], ly), math.copysign(size[2], lz)
    elif kind == _PRISM:  # the rim's vertex nearest d's bearing: the same floats for a whole sector
        turn = 2.0 * math.pi / _PRISM_SIDES
        bearing = round(math.atan2(ly, lx) / turn) * turn
        x, y, z = size[0] * math.cos(bearing), size[0] * math.sin(bearing), math.copysign(size[1], lz)
    else:  # a cylinder along its z: the rim's point towards d, on the end d points to
        across = math.sqrt(lx * lx + ly * ly)
        x, y = (size[0] * lx / across, size[0] * ly / across) if across > 0.0 else (0.0, 0.0)
        z = math.copysign(size[1], lz)
    for i in range(3):
        out[i] = centre[i] + rotation[i, 0] * x + rotation[i, 1] * y + rotation[i, 2] * z


@njit(**LEAF)
def _support(hull, obstacle, dx, dy, dz, W, A, B, slot):
    """The Minkowski difference's (link - obstacle) support along d into row ``slot`` of W, A, B."""
    points, start, stop, R, p = hull
    kind, size, rotation, centre = obstacle
    _support_link(points, start, stop, R, p, dx, dy, dz, A[slot])
    hull_support(kind, size, rotation, centre, -dx, -dy, -dz, B[slot])
    for i in range(3):
        W[slot, i] = A[slot, i] - B[slot, i]


@njit(**LEAF)
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(**LEAF)
def _volume(V, o, i, j, k):
    """(V_i - V_o) . ((V_j - V_o) x (V_k - V_o)): six times the signed volume of the tetrahedron."""
    ax, ay, az = V[i, 0] - V[o, 0], V[i, 1] - V[o, 1], V[i, 2] - V[o, 2]
    bx, by, bz = V[j, 0] - V[o, 0], V[j, 1] - V[o, 1], V[j, 2] - V[o, 2]
    cx, cy, cz = V[k, 0] - V[o, 0], V[k, 1] - V[o, 1], V[k, 2] - V[o, 2]
    return ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)


@njit(**LEAF)
def _triangle(W, i, j, k, weights):
    """The point of triangle (W_i, W_j, W_k) nearest the origin, as weights on its rows (the others
    untouched), by its Voronoi regions (Ericson, Real-Time Collision Detection, 5.1.5); its
    squared norm."""
    abx, aby, abz = W[j, 0] - W[i, 0], W[j, 1] - W[i, 1], W[j, 2] - W[i, 2]
    acx, acy, acz = W[k, 0] - W[i, 0], W[k, 1] - W[i, 1], W[k, 2] - W[i, 2]
    d1 = -(abx * W[i, 0] + aby * W[i, 1] + abz * W[i, 2])
    d2 = -(acx * W[i, 0] + acy * W[i, 1] + acz * W[i, 2])
    d3 = -(abx * W[j, 0] + aby * W[j, 1] + abz * W[j, 2])
    d4 = -(acx * W[j, 0] + acy * W[j, 1] + acz * W[j, 2])
    d5 = -(abx * W[k, 0] + aby * W[k, 1] + abz * W[k, 2])
    d6 = -(acx * W[k, 0] + acy * W[k, 1] + acz * W[k, 2])
    vc, vb, va = d1 * d4 - d3 * d2, d5 * d2 - d1 * d6, d3 * d6 - d5 * d4
    u, v, w = 0.0, 0.0, 0.0
    if d1 <= 0.0 and d2 <= 0.0:
        u = 1.0
    elif d3 >= 0.0 and d4 <= d3:
        v = 1.0
    elif d6 >= 0.0 and d5 <= d6:
        w = 1.0
    elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        u = 1.0 - v
    elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        u = 1.0 - w
    elif va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        v = 1.0 - w
    else:
        total = va + vb + vc
        v, w = vb / total, vc / total
        u = 1.0 - v - w
    weights[i], weights[j], weights[k] = u, v, w
    x = u * W[i, 0] + v * W[j, 0] + w * W[k, 0]
    y = u * W[i, 1] + v * W[j, 1] + w * W[k, 1]
    z = u * W[i, 2] + v * W[j, 2] + w * W[k, 2]
    return x * x + y * y + z * z


@njit(**LEAF)
def _nearest_face(W, A, B, count, weights, nearest):
    """The simplex's (rows < count) point nearest the origin as weights into ``nearest``: whether
    the origin is inside it, and the squared distance."""
    for i in range(4):
        nearest[i] = 0.0
    if count == 1:
        nearest[0], best = 1.0, _dot(W[0], W[0])
    elif count == 2:
        ex, ey, ez = W[1, 0] - W[0, 0], W[1, 1] - W[0, 1], W[1, 2] - W[0, 2]
        length_sq = ex * ex + ey * ey + ez * ez
        t = -(ex * W[0, 0] + ey * W[0, 1] + ez * W[0, 2]) / length_sq if length_sq > 0.0 else 0.0
        t = min(max(t, 0.0), 1.0)
        nearest[0], nearest[1] = 1.0 - t, t
        x, y, z = W[0, 0] + t * ex, W[0, 1] + t * ey, W[0, 2] + t * ez
        best = x * x + y * y + z * z
    elif count == 3:
        best = _triangle(W, 0, 1, 2, nearest)
    else:
        # the faces whose plane has the origin and the fourth vertex on opposite sides; a flat
        # tetrahedron (its volume lost to rounding) has no inside, and every face is a candidate
        reach = 0.0
        for r in range(1, 4):
            reach = max(reach, (W[r, 0] - W[0, 0]) ** 2 + (W[r, 1] - W[0, 1]) ** 2 + (W[r, 2] - W[0, 2]) ** 2)
        flat = abs(_volume(W, 0, 1, 2, 3)) <= 1e-10 * reach ** 1.5
        best, inside = np.inf, not flat
        for face in range(4):
            i, j, k = (1, 2, 3) if face == 0 else (0, 2, 3) if face == 1 else (0, 1, 3) if face == 2 else (0, 1, 2)
            opposite = face
            nx = (W[j, 1] - W[i, 1]) * (W[k, 2] - W[i, 2]) - (W[j, 2] - W[i, 2]) * (W[k, 1] - W[i, 1])
            ny = (W[j, 2] - W[i, 2]) * (W[k, 0] - W[i, 0]) - (W[j, 0] - W[i, 0]) * (W[k, 2] - W[i, 2])
            nz = (W[j, 0] - W[i, 0]) * (W[k, 1] - W[i, 1]) - (W[j, 1] - W[i, 1]) * (W[k, 0] - W[i, 0])
            origin_side = -(nx * W[i, 0] + ny * W[i, 1] + nz * W[i, 2])
            vertex_side = (nx * (W[opposite, 0] - W[i, 0]) + ny * (W[opposite, 1] - W[i, 1])
                           + nz * (W[opposite, 2] - W[i, 2]))
            if not flat and origin_side * vertex_side >= 0.0:
                continue
            inside = False
            for r in range(4):
                weights[r] = 0.0
            value = _triangle(W, i, j, k, weights)
            if value < best:
                best = value
                for r in range(4):
                    nearest[r] = weights[r]
        if inside:
            return True, 0.0
    return False, best


@njit(**LEAF)
def _compact(W, A, B, count, nearest):
    """Drop the simplex rows the nearest point does not use; the rows kept."""
    kept = 0
    for i in range(count):
        if nearest[i] > 0.0:
            for j in range(3):
                W[kept, j], A[kept, j], B[kept, j] = W[i, j], A[i, j], B[i, j]
            nearest[kept] = nearest[i]
            kept += 1
    for i in range(kept, 4):
        nearest[i] = 0.0
    return kept


@njit(**LEAF)
def _gjk(hull, obstacle, scratch, gx, gy, gz, cutoff):
    """GJK on the cores from a guess g of the link-from-obstacle direction: (squared distance,
    simplex size); the simplex and its weights stay in scratch.  A size of 4 means the cores
    overlap (the origin is inside the simplex); a size of 0 that the distance is past ``cutoff``,
    whose square is returned (a lower bound of the distance's; no witness, the direction so far
    in ``scratch.point[2]``)."""
    W, A, B = scratch.simplex[0], scratch.simplex[1], scratch.simplex[2]
    weights, nearest, previous = scratch.weights[0], scratch.weights[1], scratch.weights[2]
    _support(hull, obstacle, -gx, -gy, -gz, W, A, B, 0)
    count, vv = 1, _dot(W[0], W[0])
    nearest[0] = 1.0
    vx, vy, vz = W[0, 0], W[0, 1], W[0, 2]
    restarts = 0
    for _ in range(_GJK_STEPS):
        if vv <= 1e-28:
            return 0.0, count
        _support(hull, obstacle, -vx, -vy, -vz, W, A, B, count)
        reach = vx * W[count, 0] + vy * W[count, 1] + vz * W[count, 2]
        if reach > 0.0 and reach * reach > cutoff * cutoff * vv:  # v.w / |v| bounds the distance below
            length = math.sqrt(vv)
            scratch.point[2, 0], scratch.point[2, 1], scratch.point[2, 2] = vx / length, vy / length, vz / length
            return reach * reach / vv, 0
        gain = vv - reach
        if gain <= _GJK_RELATIVE * vv or gain <= _GJK_ABSOLUTE:
            break
        for i in range(4):
            previous[i] = nearest[i]
        inside, nearer = _nearest_face(W, A, B, count + 1, weights, nearest)
        if inside:
            return 0.0, 4
        if nearer >= vv:  # no progress: rounding on a nearly flat simplex
            if gain <= 1e-9 * vv or gain <= _GJK_GAP * math.sqrt(vv) or restarts == _GJK_RESTARTS:
                for i in range(4):  # converged as far as rounding allows
                    nearest[i] = previous[i]
                break
            # still far from the bound: start again from the new support point
            restarts += 1
            for j in range(3):
                W[0, j], A[0, j], B[0, j] = W[count, j], A[count, j], B[count, j]
            for i in range(4):
                nearest[i] = 0.0
            nearest[0], count, vv = 1.0, 1, _dot(W[0], W[0])
            vx, vy, vz = W[0, 0], W[0, 1], W[0, 2]
            continue
        count, vv = _compact(W, A, B, count + 1, nearest), nearer
        vx, vy, vz = 0.0, 0.0, 0.0
        for i in range(count):
            vx += nearest[i] * W[i, 0]
            vy += nearest[i] * W[i, 1]
            vz += nearest[i] * W[i, 2]
    return vv, count


@njit(**LEAF)
def _add_face(V, faces, planes, count, i, j, k):
    """Face (i, j, k) of the polytope V (counter-clockwise seen from outside) at row ``count``."""
    ax, ay, az = V[j, 0] - V[i, 0], V[j, 1] - V[i, 1], V[j, 2] - V[i, 2]
    bx, by, bz = V[k, 0] - V[i, 0], V[k, 1] - V[i, 1], V[k, 2] - V[i, 2]
    nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    length = math.sqrt(nx * nx + ny * ny + nz * nz)
    faces[count, 0], faces[count, 1], faces[count, 2] = i, j, k
    if length <= 1e-30:
        faces[count, 0] = -1  # a sliver: never the nearest, removed when seen
        planes[count, 3] = np.inf
        return
    planes[count, 0], planes[count, 1], planes[count, 2] = nx / length, ny / length, nz / length
    planes[count, 3] = (nx * V[i, 0] + ny * V[i, 1] + nz * V[i, 2]) / length


@njit(**LEAF)
def _complete(hull, obstacle, V, A, B, count):
    """Grow a simplex that touches the origin to a tetrahedron with support points; its size."""
    for _ in range(3):
        if count == 4:
            break
        found = False
        for trial in range(6):
            axis, sign = trial // 2, 1.0 - 2.0 * (trial % 2)
            dx, dy, dz = (sign if axis == 0 else 0.0), (sign if axis == 1 else 0.0), (sign if axis == 2 else 0.0)
            if count == 2:  # across the edge
                ex, ey, ez = V[1, 0] - V[0, 0], V[1, 1] - V[0, 1], V[1, 2] - V[0, 2]
                dx, dy, dz = ey * dz - ez * dy, ez * dx - ex * dz, ex * dy - ey * dx
            elif count == 3:  # off the triangle
                if trial > 1:
                    break
                ax, ay, az = V[1, 0] - V[0, 0], V[1, 1] - V[0, 1], V[1, 2] - V[0, 2]
                bx, by, bz = V[2, 0] - V[0, 0], V[2, 1] - V[0, 1], V[2, 2] - V[0, 2]
                dx, dy, dz = sign * (ay * bz - az * by), sign * (az * bx - ax * bz), sign * (ax * by - ay * bx)
            if dx * dx + dy * dy + dz * dz <= 1e-30:
                continue
            _support(hull, obstacle, dx, dy, dz, V, A, B, count)
            # new if it lies off the affine hull of the rows before it
            ox, oy, oz = V[count, 0] - V[0, 0], V[count, 1] - V[0, 1], V[count, 2] - V[0, 2]
            if count == 1:
                off = ox * ox + oy * oy + oz * oz
            elif count == 2:
                ex, ey, ez = V[1, 0] - V[0, 0], V[1, 1] - V[0, 1], V[1, 2] - V[0, 2]
                cx, cy, cz = ey * oz - ez * oy, ez * ox - ex * oz, ex * oy - ey * ox
                off = (cx * cx + cy * cy + cz * cz) / max(ex * ex + ey * ey + ez * ez, 1e-300)
            else:
                off = _volume(V, 0, count, 1, 2) ** 2
            if off > 1e-18:
                found = True
                break
        if not found:
            return count
        count += 1
    return count


@njit(**LEAF)
def _epa(hull, obstacle, scratch, count):
    """Penetration depth of overlapping cores, from GJK's simplex of ``count`` rows; the link's
    witness into scratch.point[0] and the difference's outward face normal into scratch.point[1]."""
    V, A, B = scratch.vertices[0], scratch.vertices[1], scratch.vertices[2]
    faces, planes, edges = scratch.faces, scratch.planes, scratch.edges
    witness, normal = scratch.point[0], scratch.point[1]
    for r in range(count):
        for i in range(3):
            V[r, i], A[r, i], B[r, i] = scratch.simplex[0, r, i], scratch.simplex[1, r, i], scratch.simplex[2, r, i]
    count = _complete(hull, obstacle, V, A, B, count)
    for i in range(3):
        witness[i], normal[i] = A[0, i], 0.0
    if count < 4:  # the cores only touch (no volume between them)
        return 0.0
    # the tetrahedron's faces, turned outwards
    if _volume(V, 0, 3, 1, 2) > 0.0:
        for i in range(3):
            V[1, i], V[2, i] = V[2, i], V[1, i]
            A[1, i], A[2, i] = A[2, i], A[1, i]
            B[1, i], B[2, i] = B[2, i], B[1, i]
    _add_face(V, faces, planes, 0, 0, 1, 2)
    _add_face(V, faces, planes, 1, 0, 3, 1)
    _add_face(V, faces, planes, 2, 0, 2, 3)
    _add_face(V, faces, planes, 3, 1, 3, 2)
    face_count, vertex_count = 4, 4
    # the nearest face of the last sound polytope: rounding on nearly flat faces (a cylinder's
    # end) can fold a face past the origin, and then the step before stands
    i, j, k, depth, nx, ny, nz = -1, -1, -1, 0.0, 0.0, 0.0, 0.0
    for _ in range(_EPA_STEPS):
        nearest, least = -1, np.inf
        for f in range(face_count):
            if faces[f, 0] >= 0 and planes[f, 3] < least:
                nearest, least = f, planes[f, 3]
        if nearest < 0 or least < -1e-12:
            break
        i, j, k, depth = faces[nearest, 0], faces[nearest, 1], faces[nearest, 2], least
        nx, ny, nz = planes[nearest, 0], planes[nearest, 1], planes[nearest, 2]
        if vertex_count == V.shape[0]:
            break
        _support(hull, obstacle, nx, ny, nz, V, A, B, vertex_count)
        new = vertex_count
        if nx * V[new, 0] + ny * V[new, 1] + nz * V[new, 2] - depth <= _EPA_TOLERANCE:
            break
        edge_count = 0
        for f in range(face_count):
            first = faces[f, 0]
            if first < 0:
                continue
            if (planes[f, 0] * (V[new, 0] - V[first, 0]) + planes[f, 1] * (V[new, 1] - V[first, 1])
                    + planes[f, 2] * (V[new, 2] - V[first, 2])) <= 1e-14:
                continue
            for side in range(3):  # the horizon: edges of exactly one removed face
                a, b = faces[f, side], faces[f, (side + 1) % 3]
                shared = -1
                for e in range(edge_count):
                    if edges[e, 0] == b and edges[e, 1] == a:
                        shared = e
                        break
                if shared >= 0:
                    edge_count -= 1
                    edges[shared, 0], edges[shared, 1] = edges[edge_count, 0], edges[edge_count, 1]
                elif edge_count < edges.shape[0]:
                    edges[edge_count, 0], edges[edge_count, 1] = a, b
                    edge_count += 1
            faces[f, 0] = -1
        if face_count + edge_count > faces.shape[0]:
            break
        for e in range(edge_count):
            _add_face(V, faces, planes, face_count, edges[e, 0], edges[e, 1], new)
            face_count += 1
        vertex_count += 1
    if i < 0:
        return 0.0
    normal[0], normal[1], normal[2] = nx, ny, nz
    # the origin's projection onto the face, in barycentric weights
    px, py, pz = depth * normal[0] - V[i, 0], depth * normal[1] - V[i, 1], depth * normal[2] - V[i, 2]
    ux, uy, uz = V[j, 0] - V[i, 0], V[j, 1] - V[i, 1], V[j, 2] - V[i, 2]
    wx, wy, wz = V[k, 0] - V[i, 0], V[k, 1] - V[i, 1], V[k, 2] - V[i, 2]
    d00, d01, d11 = ux * ux + uy * uy + uz * uz, ux * wx + uy * wy + uz * wz, wx * wx + wy * wy + wz * wz
    d20, d21 = px * ux + py * uy + pz * uz, px * wx + py * wy + pz * wz
    denominator = d00 * d11 - d01 * d01
    lj = (d11 * d20 - d01 * d21) / denominator if denominator > 0.0 else 0.0
    lk = (d00 * d21 - d01 * d20) / denominator if denominator > 0.0 else 0.0
    for c in range(3):
        witness[c] = (1.0 - lj - lk) * A[i, c] + lj * A[j, c] + lk * A[k, c]
    return depth


@njit(**LEAF)
def _apart(scratch, count, distance):
    """GJK's result apart: the link's witness (the simplex's link points, weighted) and the unit
    direction from the obstacle into ``scratch.point``; returns ``distance``."""
    W, A, weights, witness, direction = (scratch.simplex[0], scratch.simplex[1], scratch.weights[1],
                                         scratch.point[0], scratch.point[2])
    for i in range(3):
        witness[i], direction[i] = 0.0, 0.0
        for r in range(count):
            witness[i] += weights[r] * A[r, i]
            direction[i] += weights[r] * W[r, i] / distance
    return distance


@njit(**LEAF)
def hull_distance(points, start, stop, R, p, kind, size, rotation, centre, scratch, gx, gy, gz, cutoff):
    """Signed distance between the hull of ``points[start:stop]`` (link frame; the link at R, p) and
    an obstacle's core (a sphere's centre, a box, a cylinder), radii not subtracted.  g guesses
    the direction from the obstacle to the link (any nonzero vector; a good one saves steps).
    Past ``cutoff`` GJK stops at its first lower bound beyond it: the value returned is then
    only known to be larger than ``cutoff``.

    Writes the link's witness point into ``scratch.point[0]`` and the unit direction that
    increases the distance when the link moves along it into ``scratch.point[2]``.
    """
    hull, obstacle = (points, start, stop, R, p), (kind, size, rotation, centre)
    vv, count = _gjk(hull, obstacle, scratch, gx, gy, gz, cutoff)
    scratch.count[0] = 0
    if count == 0:
        return math.sqrt(vv)
    scratch.count[0] = count
    if count < 4 and vv > 1e-28:
        return _apart(scratch, count, math.sqrt(vv))
    if kind == CYLINDER:  # EPA on the inscribed prism (see _PRISM_SIDES), from its own simplex
        obstacle = (_PRISM, size, rotation, centre)
        vv, count = _gjk(hull, obstacle, scratch, gx, gy, gz, np.inf)
        if count < 4 and vv > 1e-28:  # clear of the prism: within its sag of the cylinder's surface
            _apart(scratch, count, math.sqrt(vv))
            return 0.0
    depth = _epa(hull, obstacle, scratch, count)
    for i in range(3):
        scratch.point[2, i] = -scratch.point[1, i]
    return -depth


@njit(cache=True, nogil=True)
def _farthest_first(vertices, tolerance, most):
    """Greedy farthest-first choice of hull vertices: each step adds the vertex farthest outside the
    hull of those chosen.  The chosen count (their rows moved to the front) and the farthest
    remaining vertex's distance."""
    chosen = vertices.copy()
    scratch = new_hull_scratch()
    rotation, origin, size = np.eye(3), np.zeros(3), np.zeros(3)
    # start from the vertex farthest from the centroid
    centre = np.zeros(3)
    for v in range(chosen.shape[0]):
        centre += chosen[v] / chosen.shape[0]
    first = 0
    for v in range(chosen.shape[0]):
        if np.sum((chosen[v] - centre) ** 2) > np.sum((chosen[first] - centre) ** 2):
            first = v
    for i in range(3):
        chosen[0, i], chosen[first, i] = chosen[first, i], chosen[0, i]
    count, worst = 1, np.inf
    while True:
        worst, farthest = -np.inf, -1
        for v in range(count, chosen.shape[0]):
            gx, gy, gz = chosen[0, 0] - chosen[v, 0], chosen[0, 1] - chosen[v, 1], chosen[0, 2] - chosen[v, 2] + 1e-9
            gap = hull_distance(chosen, 0, count, rotation, origin, SPHERE, size, rotation, chosen[v], scratch,
                                gx, gy, gz, np.inf)
            if gap > worst:
                worst, farthest = gap, v
        if farthest < 0 or worst <= tolerance or count == most:
            return chosen[:count].copy(), max(worst, 0.0)
        for i in range(3):
            chosen[count, i], chosen[farthest, i] = chosen[farthest, i], chosen[count, i]
        count += 1


def fit_hull(points: np.ndarray, tolerance: float, most: int) -> tuple[np.ndarray, float]:
    """A few of the points whose hull, rounded by the returned radius, contains all their hull.

    Args:
        points: (V, 3) a link's vertices.
        tolerance: Stop adding vertices once every other vertex is this close to their hull (m).
        most: Never more vertices than this.

    Returns:
        The chosen vertices (at most ``most``) and the distance of the farthest vertex left out
        from their hull: every point of the full hull is within it, so the rounded hull is
        conservative.
    """
    from scipy.spatial import ConvexHull

    vertices = np.ascontiguousarray(points[ConvexHull(points).vertices], dtype=float)
    return _farthest_first(vertices, float(tolerance), int(most))
