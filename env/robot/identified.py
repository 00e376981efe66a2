"""Published dynamics and limits written over a URDF's own.

A robot's data file (``env/robot/data/<robot>.yaml``) names its sources and gives, per
link, the mass, the centre of mass and the inertia about it, and per planned joint the
position, velocity and torque limits (written into the URDF, where PyBullet and the
kernels read them) and the acceleration, jerk and torque-rate limits (kept beside it).
PyBullet loads the patched URDF from a file whose name carries its hash, its meshes
referred to by absolute path, so that the model file a result names is the one loaded.
"""

from __future__ import annotations

import functools
import hashlib
import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import yaml

__all__ = ["ModelData", "load_model_data", "materialised_urdf", "patched_urdf"]

DATA = Path(__file__).resolve().parent / "data"


@dataclass(frozen=True)
class ModelData:
    """A robot's published inertials and limits.

    Attributes:
        source: What each group of numbers comes from (``inertials``, ``limits``).
        links: Per link name: ``mass`` (kg), ``origin`` (3,) m, ``inertia`` (xx, yy, zz, xy, xz, yz) kg m².
        limits: Per quantity (``lower``, ``upper``, ``velocity``, ``acceleration``, ``jerk``,
            ``torque``, ``torque_rate``) one value per planned joint, in the robot's joint order.
        friction: The smoothed Coulomb friction's ``amplitude``, ``slope``, ``offset`` per planned
            joint (``friction.JointFriction``; empty without).
    """

    source: dict[str, str]
    links: dict[str, dict]
    limits: dict[str, tuple[float, ...]]
    friction: dict[str, tuple[float, ...]]


@functools.cache
def load_model_data(name: str) -> ModelData:
    document = yaml.safe_load((DATA / f"{name}.yaml").read_text())
    limits = {key: tuple(float(v) for v in values) for key, values in document["limits"].items()}
    friction = {key: tuple(float(v) for v in values) for key, values in (document.get("friction") or {}).items()}
    return ModelData(dict(document["source"]), dict(document["links"]), limits, friction)


def _numbers(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def patched_urdf(text: str, data: ModelData, joints: tuple[str, ...]) -> str:
    """``text`` with each listed link's inertial and each planned joint's limits replaced."""
    root = ET.fromstring(text)
    links = {link.get("name"): link for link in root.findall("link")}
    missing = sorted(set(data.links) - set(links))
    if missing:
        raise ValueError(f"model data names links the URDF does not have: {missing}")
    for name, values in data.links.items():
        link = links[name]
        for old in link.findall("inertial"):
            link.remove(old)
        inertial = ET.Element("inertial")
        ET.SubElement(inertial, "origin", rpy="0 0 0", xyz=_numbers(values["origin"]))
        ET.SubElement(inertial, "mass", value=repr(float(values["mass"])))
        xx, yy, zz, xy, xz, yz = (repr(float(v)) for v in values["inertia"])
        ET.SubElement(inertial, "inertia", ixx=xx, iyy=yy, izz=zz, ixy=xy, ixz=xz, iyz=yz)
        link.insert(0, inertial)
    by_name = {joint.get("name"): joint for joint in root.findall("joint")}
    for i, name in enumerate(joints):
        limit = by_name[name].find("limit")
        for key, field in (("lower", "lower"), ("upper", "upper"), ("velocity", "velocity"), ("torque", "effort")):
            limit.set(field, repr(data.limits[key][i]))
    return ET.tostring(root, encoding="unicode")


def _cache_folder() -> Path:
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "viapoint" / "urdf"
    try:
        base.mkdir(parents=True, exist_ok=True)
        return base
    except OSError:  # a read-only home: the temporary folder
        fallback = Path(tempfile.gettempdir()) / "viapoint-urdf"
        fallback.mkdir(exist_ok=True)
        return fallback


def materialised_urdf(name: str, text: str, mesh_folder: Path) -> Path:
    """A file holding ``text`` with its meshes' paths made absolute (relative to ``mesh_folder``),
    named ``<name>-<sha256 prefix>.urdf``; written once, atomically."""
    root = ET.fromstring(text)
    for mesh in root.iter("mesh"):
        relative = mesh.get("filename").removeprefix("package://")
        mesh.set("filename", str((mesh_folder / relative).resolve()))
    body = ET.tostring(root, encoding="unicode")
    digest = hashlib.sha256(body.encode()).hexdigest()[:16]
    path = _cache_folder() / f"{name}-{digest}.urdf"
    if not path.is_file():
        partial = path.with_suffix(f".{os.getpid()}.part")
        partial.write_text(body)
        os.replace(partial, path)
    return path
