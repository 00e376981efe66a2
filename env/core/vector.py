"""3-vector and 3x3 helpers shared by the compiled sweeps (no allocation; inlined where they are
called, so that a sweep's loop makes no call)."""

from __future__ import annotations

from numba import njit

from viapoint.env.core.structures import LEAF

__all__ = ["add_cross", "cross_into", "inertia_world", "rotate"]


@njit(**LEAF)
def cross_into(a, b, out):
    """out = a x b."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(**LEAF)
def add_cross(a, b, out):
    """out += a x b."""
    out[0] += a[1] * b[2] - a[2] * b[1]
    out[1] += a[2] * b[0] - a[0] * b[2]
    out[2] += a[0] * b[1] - a[1] * b[0]


@njit(**LEAF)
def rotate(R, v, out):
    """out = R v."""
    for i in range(3):
        out[i] = R[i, 0] * v[0] + R[i, 1] * v[1] + R[i, 2] * v[2]


@njit(**LEAF)
def inertia_world(R, inertia, v, out):
    """out = R I R^T v: a link-frame inertia applied to a world vector."""
    l0 = R[0, 0] * v[0] + R[1, 0] * v[1] + R[2, 0] * v[2]
    l1 = R[0, 1] * v[0] + R[1, 1] * v[1] + R[2, 1] * v[2]
    l2 = R[0, 2] * v[0] + R[1, 2] * v[1] + R[2, 2] * v[2]
    s0 = inertia[0, 0] * l0 + inertia[0, 1] * l1 + inertia[0, 2] * l2
    s1 = inertia[1, 0] * l0 + inertia[1, 1] * l1 + inertia[1, 2] * l2
    s2 = inertia[2, 0] * l0 + inertia[2, 1] * l1 + inertia[2, 2] * l2
    for i in range(3):
        out[i] = R[i, 0] * s0 + R[i, 1] * s1 + R[i, 2] * s2
