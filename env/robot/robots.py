"""Robot descriptions: standard-DH revolute chains and URDF files, plus the catalogue.

A DH robot is turned into a URDF whose link ``i`` is the body moved by joint ``i``:
its frame is DH frame ``i-1`` turned by ``theta_i`` about ``z``, and it carries a solid
cylinder from the origin of frame ``i-1`` to the origin of frame ``i``.  Joint ``i+1``
sits at ``Tz(d_i) Tx(a_i) Rx(alpha_i)`` in that frame, so no fixed joints are needed
and PyBullet's link ``i`` is exactly the moving body of joint ``i``.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from abc import ABC, abstractmethod
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet_data

from viapoint.env.robot.held import held_urdf
from viapoint.env.robot.identified import load_model_data, materialised_urdf, patched_urdf

__all__ = [
    "CATALOGUE",
    "DHRobot",
    "RobotSpec",
    "URDFRobot",
    "cylinder_inertia",
    "dh_to_urdf",
    "get_robot",
    "robot_urdf",
]


class RobotSpec(ABC):
    """What every robot description gives the scene and the compiled model.

    Both kinds, ``DHRobot`` and ``URDFRobot``, implement it; nothing else asks which
    kind a robot is.
    """

    name: str
    actuator_inertia: tuple[float, ...]

    @abstractmethod
    def urdf(self) -> tuple[str, Path]:
        """The URDF text PyBullet loads and the folder its meshes are relative to."""

    @abstractmethod
    @contextlib.contextmanager
    def urdf_file(self) -> Iterator[str]:
        """A path of a URDF file PyBullet can load while the block runs."""

    @abstractmethod
    def controlled_joints(self, movable: Sequence[str], revolute: Sequence[str]) -> list[str]:
        """The planned joints, in configuration order, of the file's movable and revolute joints.

        Raises:
            ValueError: If a joint it names is not movable.
        """

    @abstractmethod
    def end_effector(self, link_names: Sequence[str]) -> tuple[int, np.ndarray]:
        """The end effector's link index (of the file's links) and its point in that link.

        Raises:
            ValueError: If the file has no such link.
        """

    @property
    @abstractmethod
    def limits_in_file(self) -> bool:
        """Whether the URDF's effort and velocity limits are the actuators' (a generated one has none)."""

    @property
    @abstractmethod
    def base_at_origin(self) -> bool:
        """Whether the first joint sits at the world origin (else the chain starts there)."""

    @property
    def planar(self) -> bool:
        """True for arms that move in the x-y plane (every axis z, no offsets along it)."""
        return False

    def published_limits(self) -> dict[str, tuple[float, ...]]:
        """The robot data file's limits per planned joint, by quantity (empty without one)."""
        return {}

    def published_friction(self) -> dict[str, tuple[float, ...]]:
        """The robot data file's smoothed Coulomb friction per planned joint (empty without)."""
        return {}

    @property
    def limits_source(self) -> str:
        """What the published limits come from (empty without any)."""
        return ""


@dataclass(frozen=True)
class DHRobot(RobotSpec):
    """A serial chain of revolute joints given by a standard Denavit–Hartenberg table.

    Attributes:
        name: Catalogue name.
        dh: Rows ``(a, alpha, d)`` in metres and radians, one per joint.
        masses: Link masses in kg.
        inertia_radius: Radius R of the solid cylinder used for link inertia (m).
        joint_limits: ``(lower, upper)`` per joint in rad.
        actuator_inertia: Rotor inertia per joint (kg m^2), adds ``I_a * qdd``.
        collision_radius: Radius of the capsule around each link segment (m).
    """

    name: str
    dh: tuple[tuple[float, float, float], ...]
    masses: tuple[float, ...]
    inertia_radius: float
    joint_limits: tuple[tuple[float, float], ...]
    actuator_inertia: tuple[float, ...] = ()
    collision_radius: float = 0.05
    description: str = ""

    def __post_init__(self) -> None:
        n = len(self.dh)
        assert n > 0, "a DH robot needs at least one joint"
        assert len(self.masses) == n, "one mass per DH row"
        assert len(self.joint_limits) == n, "one joint limit pair per DH row"
        if not self.actuator_inertia:
            object.__setattr__(self, "actuator_inertia", (0.0,) * n)
        assert len(self.actuator_inertia) == n, "one actuator inertia per DH row"

    @property
    def dof(self) -> int:
        return len(self.dh)

    @property
    def limits(self) -> np.ndarray:
        return np.asarray(self.joint_limits, dtype=float)

    def urdf(self) -> tuple[str, Path]:
        return dh_to_urdf(self), Path(".")

    @contextlib.contextmanager
    def urdf_file(self) -> Iterator[str]:
        fd, path = tempfile.mkstemp(suffix=".urdf", prefix=f"viapoint-{self.name}-")
        try:
            with os.fdopen(fd, "w") as handle:
                handle.write(dh_to_urdf(self))
            yield path
        finally:
            os.unlink(path)

    def controlled_joints(self, movable: Sequence[str], revolute: Sequence[str]) -> list[str]:
        return list(movable)

    def end_effector(self, link_names: Sequence[str]) -> tuple[int, np.ndarray]:
        a, _, d = self.dh[-1]
        return len(link_names) - 1, np.array([a, 0.0, d])

    @property
    def limits_in_file(self) -> bool:
        return False

    @property
    def base_at_origin(self) -> bool:
        return True

    @property
    def planar(self) -> bool:
        return all(alpha == 0 and d == 0 for _, alpha, d in self.dh)


@dataclass(frozen=True)
class URDFRobot(RobotSpec):
    """A robot read from a URDF file; masses and inertias come from the file, or from the
    published data written over it (``model_data``; see ``identified``).

    Attributes:
        name: Catalogue name.
        urdf_path: Absolute path, or a path relative to ``pybullet_data``.
        ee_link: Name of the link whose frame origin is the end effector.
        joints: Names of the controlled joints (default: every revolute joint).
        actuator_inertia: Rotor inertia per controlled joint (kg m^2).
        model_data: The name of a data file in ``env/robot/data`` whose inertials and joint
            limits replace the URDF's ("": the URDF as it is).
        held: Unplanned joints held at a position, ``((joint, position), ...)`` (``held_urdf``);
            the others stand at 0.
    """

    name: str
    urdf_path: str
    ee_link: str
    joints: tuple[str, ...] = ()
    actuator_inertia: tuple[float, ...] = ()
    description: str = ""
    model_data: str = ""
    held: tuple[tuple[str, float], ...] = ()

    def resolved_path(self) -> str:
        path = Path(self.urdf_path)
        if not path.is_absolute():
            path = Path(pybullet_data.getDataPath()) / path
        if not path.is_file():
            raise FileNotFoundError(f"URDF file not found: {path}")
        return str(path)

    def urdf(self) -> tuple[str, Path]:
        path = Path(self.resolved_path())
        text = path.read_text()
        if self.model_data:
            text = patched_urdf(text, load_model_data(self.model_data), self.joints)
        planned = sorted(set(self.joints) & {name for name, _ in self.held})
        if planned:
            raise ValueError(f"robot {self.name!r}: held joint {planned[0]!r} is a planned joint")
        return held_urdf(text, dict(self.held)), path.parent

    @contextlib.contextmanager
    def urdf_file(self) -> Iterator[str]:
        if not self.model_data and not self.held:
            yield self.resolved_path()
            return
        text, folder = self.urdf()
        yield str(materialised_urdf(self.name, text, folder))

    def published_limits(self) -> dict[str, tuple[float, ...]]:
        return dict(load_model_data(self.model_data).limits) if self.model_data else {}

    def published_friction(self) -> dict[str, tuple[float, ...]]:
        return dict(load_model_data(self.model_data).friction) if self.model_data else {}

    @property
    def limits_source(self) -> str:
        return f"{self.model_data}.yaml, {load_model_data(self.model_data).source['limits']}" if self.model_data else ""

    def controlled_joints(self, movable: Sequence[str], revolute: Sequence[str]) -> list[str]:
        wanted = list(self.joints) or list(revolute)
        missing = sorted(set(wanted) - set(movable))
        if missing:
            raise ValueError(f"robot {self.name!r}: no movable joints named {missing}")
        return wanted

    def end_effector(self, link_names: Sequence[str]) -> tuple[int, np.ndarray]:
        if self.ee_link not in link_names:
            raise ValueError(f"robot {self.name!r}: no link named {self.ee_link!r}")
        return list(link_names).index(self.ee_link), np.zeros(3)

    @property
    def limits_in_file(self) -> bool:
        return True

    @property
    def base_at_origin(self) -> bool:
        return False


def robot_urdf(robot: RobotSpec) -> tuple[str, Path]:
    """The URDF text PyBullet loads for ``robot`` and the folder its meshes are relative to."""
    return robot.urdf()


def cylinder_inertia(mass: float, radius: float, length: float) -> tuple[float, float]:
    """Principal inertias of a solid cylinder about its centre: (axial, transverse)."""
    axial = 0.5 * mass * radius**2
    transverse = mass * (3.0 * radius**2 + length**2) / 12.0
    return axial, transverse


def _axis_rpy(direction: np.ndarray) -> tuple[float, float, float]:
    """URDF rpy turning local x onto ``direction`` (which lies in the x–z plane)."""
    return 0.0, -math.atan2(direction[2], direction[0]), 0.0


def _fmt(values) -> str:
    return " ".join(f"{float(v):.17g}" for v in values)


def dh_to_urdf(robot: DHRobot) -> str:
    """URDF text for a DH robot (see the module docstring for the frame layout)."""
    parts = [f'<?xml version="1.0"?>\n<robot name="{robot.name}">']
    parts.append(
        '  <link name="base"><inertial><mass value="0"/>'
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>'
    )
    parent, origin_xyz, origin_rpy = "base", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    for i, ((a, alpha, d), mass, (lo, hi)) in enumerate(
        zip(robot.dh, robot.masses, robot.joint_limits, strict=True), start=1
    ):
        segment = np.array([a, 0.0, d])
        length = float(np.linalg.norm(segment))
        axial, transverse = cylinder_inertia(mass, robot.inertia_radius, length)
        rpy = _axis_rpy(segment) if length > 0 else (0.0, 0.0, 0.0)
        centre = segment / 2.0
        # Collision and visual: a capsule along the segment (URDF capsules run along local z).
        if length > 0:
            cap_rpy = (0.0, math.atan2(a, d), 0.0)
            origin = f'<origin xyz="{_fmt(centre)}" rpy="{_fmt(cap_rpy)}"/>'
            geometry = f'<geometry><capsule radius="{robot.collision_radius!r}" length="{length!r}"/></geometry>'
        else:
            origin, geometry = "", f'<geometry><sphere radius="{robot.collision_radius!r}"/></geometry>'
        colour = '<material name="link"><color rgba="0.2 0.4 0.8 1"/></material>'
        shapes = f"<collision>{origin}{geometry}</collision><visual>{origin}{geometry}{colour}</visual>"
        parts.append(
            f'  <link name="link{i}"><inertial><origin xyz="{_fmt(centre)}" rpy="{_fmt(rpy)}"/>'
            f'<mass value="{mass!r}"/><inertia ixx="{axial!r}" ixy="0" ixz="0" '
            f'iyy="{transverse!r}" iyz="0" izz="{transverse!r}"/></inertial>{shapes}</link>'
        )
        parts.append(
            f'  <joint name="joint{i}" type="revolute"><parent link="{parent}"/>'
            f'<child link="link{i}"/><origin xyz="{_fmt(origin_xyz)}" rpy="{_fmt(origin_rpy)}"/>'
            f'<axis xyz="0 0 1"/><limit lower="{lo!r}" upper="{hi!r}" effort="1e9" velocity="1e9"/>'
            "<dynamics damping=\"0\" friction=\"0\"/></joint>"
        )
        parent, origin_xyz, origin_rpy = f"link{i}", (a, 0.0, d), (alpha, 0.0, 0.0)
    parts.append("</robot>\n")
    return "\n".join(parts)


CATALOGUE: dict[str, RobotSpec] = {
    r.name: r
    for r in (
        DHRobot(
            name="two-link-planar",
            dh=((1.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
            masses=(10.0, 10.0),
            inertia_radius=0.27,
            joint_limits=((-1.7, 1.7), (-2.967, 2.967)),
            collision_radius=0.05,
            description="The study's planar 2R arm: 1 m links of 10 kg.",
        ),
        DHRobot(
            name="elbow-3r",
            dh=((0.0, 1.57, 1.0), (1.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
            masses=(1.0, 1.0, 1.0),
            inertia_radius=0.27,
            joint_limits=((-3.0, 3.0),) * 3,
            collision_radius=0.05,
            description="The study's 3R elbow manipulator (alpha1 = 1.57 as published).",
        ),
        URDFRobot(
            name="kuka-iiwa",
            urdf_path="kuka_iiwa/model.urdf",
            ee_link="lbr_iiwa_link_7",
            joints=tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 8)),
            description="KUKA LBR iiwa 14 R820 7-DoF: pybullet_data's URDF with KUKA's velocity and torque limits.",
            model_data="kuka-iiwa",
        ),
        URDFRobot(
            name="franka-panda",
            urdf_path="franka_panda/panda.urdf",
            ee_link="panda_grasptarget",
            joints=tuple(f"panda_joint{i}" for i in range(1, 8)),
            description="Franka Emika Panda 7-DoF arm: pybullet_data's meshes, Gaz et al. 2019's identified "
                        "inertials, Franka's datasheet limits (fingers held at 0).",
            model_data="franka-panda",
        ),
    )
}


def get_robot(name: str) -> RobotSpec:
    """The catalogue entry called ``name``; raises ``KeyError`` naming the choices."""
    try:
        return CATALOGUE[name]
    except KeyError:
        raise KeyError(f"unknown robot {name!r}; choose one of {sorted(CATALOGUE)}") from None
