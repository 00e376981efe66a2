"""Scenario files: schema, validation with field-level messages, and the loader.

A scenario names a robot (from the catalogue, or inline as a DH table or a URDF
path), the gravity, the start (a configuration, or a position with an IK branch),
the goal position, the reference duration, the obstacles and named variants
(weights and via-point counts).  Files are YAML under ``env/scenarios/``.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, field_validator, model_validator

from viapoint.env.problem.criteria import CRITERIA
from viapoint.env.problem.validation import read_yaml, validate_mapping
from viapoint.env.robot.model import scipy_rotation
from viapoint.env.robot.robots import CATALOGUE, DHRobot, RobotSpec, URDFRobot
from viapoint.env.robot.scene import Obstacle

__all__ = [
    "SCENARIO_DIR",
    "GoalModel",
    "PoseModel",
    "Scenario",
    "ScenarioError",
    "URDFRobotModel",
    "Variant",
    "list_scenarios",
    "load_scenario",
    "parse_scenario",
]

SCENARIO_DIR = Path(__file__).parents[1] / "scenarios"

Vector3 = tuple[float, float, float]
#: Longest name of a scenario, its robot or a variant: names go into titles, tables and listings.
NAME_LENGTH = 100
#: Every length, mass and time in a scenario is bounded: a robot arm is not 1e308 m long.
NonNegative = Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)]
Finite = Annotated[float, Field(ge=-1e3, le=1e3, allow_inf_nan=False)]


class ScenarioError(ValueError):
    """A scenario that cannot be used; the message names the field and the reason."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _unit(quaternion: tuple[float, float, float, float], field: str) -> tuple[float, float, float, float]:
    """A quaternion (x, y, z, w) within 1e-3 of unit norm, normalised; else a ValueError naming the field."""
    norm = math.hypot(*quaternion)
    if abs(norm - 1.0) > 1e-3:
        raise ValueError(f"{field}: {list(quaternion)} is not a unit quaternion (x, y, z, w); its norm is {norm:.6g}")
    return tuple(v / norm for v in quaternion)


Quaternion = tuple[Finite, Finite, Finite, Finite]


class PoseModel(_Strict):
    """A pose: a position and, optionally, a unit quaternion (x, y, z, w)."""

    position: tuple[Finite, Finite, Finite] = (0.0, 0.0, 0.0)
    orientation: Quaternion | None = None

    @model_validator(mode="after")
    def _unit_orientation(self) -> PoseModel:
        if self.orientation is not None:
            _unit(self.orientation, "orientation")
        return self

    def quaternion(self) -> tuple[float, float, float, float] | None:
        return None if self.orientation is None else _unit(self.orientation, "orientation")


class CameraModel(_Strict):
    """Where figures and animations look from: the camera's yaw about the world's z axis and
    its pitch, in degrees (PyBullet's yaw-pitch camera), aimed at the motion's middle."""

    yaw: Annotated[float, Field(ge=-360, le=360, allow_inf_nan=False)] = 50.0
    pitch: Annotated[float, Field(ge=-89.99, le=89.99, allow_inf_nan=False)] = -28.0

    def view(self) -> tuple[float, float]:
        return self.yaw, self.pitch


class GoalModel(PoseModel):
    """A goal pose of the tool frame, with MotionBenchMaker's tolerances: ``position_tolerance``
    the full side lengths of a box centred on the goal along the world axes (the tool point
    anywhere inside it), ``orientation_tolerance`` the largest |angle| about each of the goal
    frame's x, y, z (the X-Y-Z Euler angles of R_goal^T R_tool, as MoveIt's orientation
    constraint reads them).  Without them, the scenario's ``position_tolerance`` (a distance)
    holds."""

    position: tuple[Finite, Finite, Finite]
    position_tolerance: tuple[Positive, Positive, Positive] | None = None
    orientation_tolerance: tuple[Positive, Positive, Positive] | None = None
    #: A configuration known to reach the goal (as a MotionBenchMaker import grounds it): the
    #: inverse-kinematics search starts from it too.
    ik_seed: list[Finite] | None = Field(None, max_length=64)

    @model_validator(mode="after")
    def _tolerances(self) -> GoalModel:
        if self.orientation_tolerance is not None and self.orientation is None:
            raise ValueError("orientation_tolerance needs an orientation")
        if self.orientation_tolerance is not None and max(self.orientation_tolerance) >= math.pi / 2:
            raise ValueError("orientation_tolerance: each angle must be below pi/2 rad")
        return self


class ObstacleModel(_Strict):
    type: Literal["point", "sphere", "box", "cylinder"]
    position: tuple[Finite, Finite, Finite]
    radius: NonNegative = 0.0
    half_extents: tuple[Positive, Positive, Positive] | None = None
    length: Positive | None = None
    #: A unit quaternion (x, y, z, w), PyBullet's order; or ``rpy``, never both.
    orientation: Quaternion | None = None
    #: Fixed-axis roll, pitch, yaw (rad), as a URDF ``<origin rpy>``.
    rpy: tuple[Finite, Finite, Finite] | None = None

    @model_validator(mode="after")
    def _shape_fields(self) -> ObstacleModel:
        if self.type == "box" and self.half_extents is None:
            raise ValueError("a box needs half_extents")
        if self.type != "box" and self.half_extents is not None:
            raise ValueError(f"half_extents only apply to boxes, not to a {self.type}")
        if self.type == "cylinder" and (self.length is None or self.radius <= 0):
            raise ValueError("a cylinder needs a radius > 0 and a length > 0 (along its own z axis)")
        if self.type != "cylinder" and self.length is not None:
            raise ValueError(f"length only applies to cylinders, not to a {self.type}")
        if self.type == "point" and self.radius != 0:
            raise ValueError("a point has no radius; use type: sphere")
        if self.type == "sphere" and self.radius <= 0:
            raise ValueError("a sphere needs a radius > 0")
        posed = self.orientation is not None or self.rpy is not None
        if posed and self.type in ("point", "sphere"):
            raise ValueError(f"orientation and rpy only apply to boxes and cylinders, not to a {self.type}")
        if self.orientation is not None and self.rpy is not None:
            raise ValueError("give orientation (a quaternion) or rpy, not both")
        if self.orientation is not None:
            _unit(self.orientation, "orientation")
        return self

    def quaternion(self) -> tuple[float, float, float, float]:
        """The obstacle's orientation as a unit quaternion (x, y, z, w)."""
        if self.rpy is not None:
            # fixed axes, as URDF's
            return tuple(float(v) for v in scipy_rotation().from_euler("xyz", self.rpy).as_quat())
        if self.orientation is not None:
            return _unit(self.orientation, "orientation")
        return (0.0, 0.0, 0.0, 1.0)

    def to_obstacle(self) -> Obstacle:
        return Obstacle(self.type, self.position, self.radius, self.half_extents or (0.0, 0.0, 0.0),
                        self.length or 0.0, self.quaternion())


class DHRobotModel(_Strict):
    name: str = Field("custom-dh", max_length=NAME_LENGTH)
    dh: list[tuple[Finite, Finite, Finite]] = Field(min_length=1, max_length=12)
    masses: list[Positive]
    inertia_radius: NonNegative
    joint_limits: list[tuple[Finite, Finite]]
    actuator_inertia: list[NonNegative] | None = None
    collision_radius: Positive = 0.05

    @model_validator(mode="after")
    def _lengths(self) -> DHRobotModel:
        n = len(self.dh)
        for field in ("masses", "joint_limits", "actuator_inertia"):
            value = getattr(self, field)
            if value is not None and len(value) != n:
                raise ValueError(f"{field} needs {n} entries (one per DH row), got {len(value)}")
        for i, (lo, hi) in enumerate(self.joint_limits):
            if lo >= hi:
                raise ValueError(f"joint_limits[{i}]: lower {lo} must be below upper {hi}")
        return self

    def to_spec(self) -> DHRobot:
        return DHRobot(
            name=self.name,
            dh=tuple(self.dh),
            masses=tuple(self.masses),
            inertia_radius=self.inertia_radius,
            joint_limits=tuple(self.joint_limits),
            actuator_inertia=tuple(self.actuator_inertia or ()),
            collision_radius=self.collision_radius,
        )


class URDFRobotModel(_Strict):
    name: str = Field("custom-urdf", max_length=NAME_LENGTH)
    urdf: str
    ee_link: str
    joints: list[str] = []
    actuator_inertia: list[NonNegative] | None = None

    def to_spec(self) -> URDFRobot:
        return URDFRobot(
            self.name, self.urdf, self.ee_link, tuple(self.joints), tuple(self.actuator_inertia or ())
        )


class StartModel(_Strict):
    configuration: list[Finite] | None = None
    position: tuple[Finite, Finite, Finite] | None = None
    branch: list[Literal[-1, 0, 1]] | None = None

    @model_validator(mode="after")
    def _one_of(self) -> StartModel:
        if (self.configuration is None) == (self.position is None):
            raise ValueError("give exactly one of configuration or position")
        if self.branch is not None and self.position is None:
            raise ValueError("branch only applies with position")
        return self


class Variant(_Strict):
    """Weights per criterion, a number of via points and, optionally, actuator limits (they
    replace the scenario's)."""

    weights: dict[str, NonNegative]
    via_points: int = Field(1, ge=0, le=20)
    velocity_limits: list[Positive] | None = None
    acceleration_limits: list[Positive] | None = None
    jerk_limits: list[Positive] | None = None
    torque_limits: list[Positive] | None = None
    torque_rate_limits: list[Positive] | None = None

    @field_validator("weights")
    @classmethod
    def _known_criteria(cls, value: dict[str, float]) -> dict[str, float]:
        unknown = sorted(set(value) - set(CRITERIA))
        if unknown:
            raise ValueError(f"unknown criterion {unknown[0]!r}; choose from {list(CRITERIA)}")
        return {k: float(value.get(k, 0.0)) for k in CRITERIA}


def _robot_kind(value: Any) -> str | None:
    """Which robot form a value is: a catalogue name, a DH table or a URDF (None: neither)."""
    if isinstance(value, str):
        return "name"
    if isinstance(value, dict | DHRobotModel | URDFRobotModel):
        is_urdf = isinstance(value, URDFRobotModel) or (isinstance(value, dict) and "urdf" in value)
        return "urdf" if is_urdf else "dh"
    return None


#: A robot by name, DH table or URDF; errors name the form's own fields (``robot.masses``),
#: not pydantic's union members.
RobotField = Annotated[
    Annotated[str, Tag("name")] | Annotated[DHRobotModel, Tag("dh")] | Annotated[URDFRobotModel, Tag("urdf")],
    Discriminator(_robot_kind, custom_error_type="robot",
                  custom_error_message="give a catalogue name, a DH table (dh: ...) or a URDF (urdf: ...)"),
]


class Scenario(_Strict):
    """A validated scenario (see the module docstring for the fields)."""

    name: str = Field(min_length=1, max_length=NAME_LENGTH)
    description: str = Field("", max_length=2000)
    robot: RobotField
    gravity: tuple[Finite, Finite, Finite] = (0.0, 0.0, -9.81)
    start: StartModel
    goal: GoalModel
    #: The tool frame in the end-effector link's frame (a pose): where the goal's position and
    #: orientation apply.  Without it, the robot's own end-effector point and the link's axes.
    ee_offset: PoseModel | None = None
    #: Unplanned joints held at a position (m or rad; e.g. a gripper's fingers open); the others
    #: stand at 0.  Only for a URDF robot.
    held_joints: dict[Annotated[str, Field(min_length=1, max_length=NAME_LENGTH)], Finite] = Field(
        default_factory=dict, max_length=16)
    #: The renders' viewpoint (default: yaw 50, pitch -28; planar arms are drawn from above).
    camera: CameraModel | None = None
    reference_duration: Annotated[float, Field(gt=0, le=3600, allow_inf_nan=False)]
    duration_bounds: tuple[Positive, Positive] | None = None
    samples: int = Field(50, ge=3, le=5000)
    dense_factor: int = Field(20, ge=1, le=100)
    collision_oversampling: int = Field(4, ge=1, le=50)
    obstacles: list[ObstacleModel] = Field(default_factory=list, max_length=64)
    variants: dict[Annotated[str, Field(min_length=1, max_length=NAME_LENGTH)], Variant] = Field(
        default_factory=dict, max_length=32)
    clearance_ref: Positive = 0.1
    position_tolerance: Positive = 1e-3
    safety_distance: Positive = 0.01
    min_gap_fraction: Annotated[float, Field(gt=0, lt=0.5)] = 0.01
    velocity_limits: list[Positive] | None = None
    acceleration_limits: list[Positive] | None = None
    jerk_limits: list[Positive] | None = None
    torque_limits: list[Positive] | None = None
    torque_rate_limits: list[Positive] | None = None

    @field_validator("goal", mode="before")
    @classmethod
    def _bare_position(cls, value: Any) -> Any:
        """A bare [x, y, z] is a position goal, as before pose goals."""
        if isinstance(value, list | tuple):
            return {"position": value}
        return value

    @field_validator("robot")
    @classmethod
    def _known_robot(cls, value: Any) -> Any:
        if isinstance(value, str) and value not in CATALOGUE:
            raise ValueError(f"unknown robot {value!r}; choose from {sorted(CATALOGUE)}")
        return value

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        if self.duration_bounds is not None:
            lo, hi = self.duration_bounds
            if not lo <= self.reference_duration <= hi:
                raise ValueError("duration_bounds must contain reference_duration")
        return self

    def view(self) -> tuple[float, float]:
        """The renders' camera yaw and pitch (degrees)."""
        return (self.camera or CameraModel()).view()

    def robot_spec(self) -> RobotSpec:
        spec = CATALOGUE[self.robot] if isinstance(self.robot, str) else self.robot.to_spec()
        if not self.held_joints:
            return spec
        if not isinstance(spec, URDFRobot):
            raise ScenarioError("held_joints: only a URDF robot has joints to hold")
        spec = dataclasses.replace(spec, held=tuple(sorted(self.held_joints.items())))
        try:
            spec.urdf()
        except ValueError as error:
            raise ScenarioError(f"held_joints: {error}") from None
        return spec

    def obstacle_list(self) -> list[Obstacle]:
        return [o.to_obstacle() for o in self.obstacles]

    def duration_range(self) -> tuple[float, float]:
        if self.duration_bounds is not None:
            return self.duration_bounds
        return 0.5 * self.reference_duration, 2.0 * self.reference_duration


def parse_scenario(data: Any, source: str = "scenario") -> Scenario:
    """Validate a mapping as a scenario; raises ScenarioError naming each bad field."""
    return validate_mapping(Scenario, data, source, ScenarioError)


def list_scenarios() -> list[str]:
    """Names of the scenarios shipped under ``env/scenarios/``."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A shipped scenario by name, or a scenario file by path."""
    path = Path(name_or_path)
    if not path.is_file():
        path = SCENARIO_DIR / f"{name_or_path}.yaml"
        if not path.is_file():
            raise ScenarioError(
                f"unknown scenario {str(name_or_path)!r}; choose from {list_scenarios()} or give a file"
            )
    return parse_scenario(read_yaml(path, ScenarioError, str(path)), str(path.name))
