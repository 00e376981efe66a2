"""Capsules that stand for each link's collision geometry in the hot path.

A URDF capsule or sphere is taken as it is (the DH robots' links are capsules,
so their distances are exact).  Any other shape (mesh, box, cylinder) is
enclosed in one capsule per link: its axis is the principal axis of the
shape's vertices and its radius and ends are the smallest that contain every
vertex.  PyBullet collides a mesh as its convex hull, and a capsule that holds
all the vertices holds their hull, so such a capsule is conservative: its
distance to an obstacle is never larger than the mesh's.
"""

from __future__ import annotations

import struct
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from viapoint.env.robot.model import rpy_matrix

__all__ = ["HULL_PAD", "Capsule", "enclosing_capsule", "link_capsules", "mesh_vertices"]

#: Added to an enclosing capsule's radius: PyBullet pads convex hulls by a collision
#: margin (about 1 mm) and its GJK distances are accurate to about 0.6 mm.
HULL_PAD = 2e-3


@dataclass(frozen=True)
class Capsule:
    """Points within ``radius`` of the segment ``a``–``b`` (link coordinates)."""

    link: str
    a: np.ndarray
    b: np.ndarray
    radius: float
    exact: bool
    points: np.ndarray | None = None  # the link's vertices it encloses (link frame), when not exact


def mesh_vertices(path: Path) -> np.ndarray:
    """Vertices (V, 3) of an STL (binary or ASCII) or OBJ file."""
    data = path.read_bytes()
    suffix = path.suffix.lower()
    if suffix == ".obj":
        rows = [line.split()[1:4] for line in data.decode(errors="replace").splitlines() if line.startswith("v ")]
        return np.array(rows, dtype=float)
    if suffix == ".stl":
        if data[:5] == b"solid" and b"vertex" in data[:1000]:
            rows = [line.split()[1:4] for line in data.decode(errors="replace").splitlines()
                    if line.strip().startswith("vertex")]
            return np.array(rows, dtype=float)
        (count,) = struct.unpack_from("<I", data, 80)
        records = np.frombuffer(data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]),
                                count=count, offset=84)
        return records["v"].reshape(-1, 3).astype(float)
    raise ValueError(f"{path}: only STL and OBJ meshes are supported")


def enclosing_capsule(points: np.ndarray, pad: float = 0.0) -> tuple[np.ndarray, np.ndarray, float]:
    """A capsule (a, b, radius) along the points' principal axis that contains every point."""
    centre = points.mean(axis=0)
    offsets = points - centre
    _, _, axes = np.linalg.svd(offsets, full_matrices=False)
    axis = axes[0]
    along = offsets @ axis
    across = np.linalg.norm(offsets - np.outer(along, axis), axis=1)
    radius = float(across.max())
    # A point at (along, across) lies in the end cap when (end - along)^2 + across^2 <= radius^2.
    reach = np.sqrt(np.maximum(radius**2 - across**2, 0.0))
    low, high = float(np.min(along + reach)), float(np.max(along - reach))
    if low > high:
        low = high = 0.5 * (low + high)
    return centre + low * axis, centre + high * axis, radius + pad


def _shape_points(geometry: ET.Element, base: Path) -> tuple[str, np.ndarray, float] | None:
    """(kind, points or ends, radius) of one URDF geometry in its own frame."""
    shape = geometry[0]
    if shape.tag == "capsule":
        half = float(shape.get("length")) / 2.0
        return "capsule", np.array([[0.0, 0.0, -half], [0.0, 0.0, half]]), float(shape.get("radius"))
    if shape.tag == "sphere":
        return "capsule", np.zeros((2, 3)), float(shape.get("radius"))
    if shape.tag == "box":
        size = np.array([float(v) for v in shape.get("size").split()]) / 2.0
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * size
        return "points", corners, 0.0
    if shape.tag == "cylinder":
        radius, half = float(shape.get("radius")), float(shape.get("length")) / 2.0
        return "enclosing", np.array([[0.0, 0.0, -half], [0.0, 0.0, half]]), radius
    if shape.tag == "mesh":
        name = shape.get("filename").removeprefix("package://")
        scale = np.array([float(v) for v in (shape.get("scale") or "1 1 1").split()])
        return "points", mesh_vertices(base / name) * scale, 0.0
    return None


def link_capsules(urdf: str, base: Path) -> list[Capsule]:
    """One capsule per collision element that is a capsule or sphere, else one enclosing each link."""
    out: list[Capsule] = []
    for link in ET.fromstring(urdf).findall("link"):
        name, cloud, exact = link.get("name"), [], True
        for collision in link.findall("collision"):
            origin = collision.find("origin")
            xyz = np.array([float(v) for v in (origin.get("xyz") if origin is not None else "0 0 0").split()])
            rpy = np.array([float(v) for v in ((origin.get("rpy") if origin is not None else None) or "0 0 0").split()])
            shape = _shape_points(collision.find("geometry"), base)
            if shape is None:
                continue
            kind, points, radius = shape
            placed = points @ rpy_matrix(rpy).T + xyz
            if kind in ("capsule", "enclosing"):
                exact_shape = kind == "capsule"
                pad = 0.0 if exact_shape else HULL_PAD
                out.append(Capsule(name, placed[0], placed[1], radius + pad, exact_shape))
            else:
                cloud.append(placed)
                exact = False
        if cloud:
            a, b, radius = enclosing_capsule(np.vstack(cloud), HULL_PAD)
            out.append(Capsule(name, a, b, radius, exact, np.vstack(cloud)))
    return out
