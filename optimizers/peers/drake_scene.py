"""A viapoint problem's robot and obstacles as a Drake MultibodyPlant, on viapoint's own shapes.

The plant's kinematics come from the same URDF text PyBullet and the hot path read (held
joints fixed, every joint the problem does not plan welded where the hot path keeps it,
the base at the world origin). Its collision geometry is not the URDF's: each link carries
the hot path's shape (``TrajectoryEvaluator.shapes``), a capsule where the URDF gives one,
else the fitted hull of its mesh's vertices as a ``Convex``; the hull's rounding radius is
added to the distance bound instead (``DrakeScene.rounding``). The obstacles are Drake's
own boxes, cylinders and spheres at their poses. Contact of the robot with itself is
filtered out, as viapoint ignores it.
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from viapoint.env import Problem
from viapoint.env.robot.held import held_urdf
from viapoint.env.robot.scene import Obstacle

__all__ = ["DrakeScene", "drake_scene"]

_MOVING = ("revolute", "continuous", "prismatic")
#: A point obstacle as a Drake sphere (Drake's shapes need a size).
_POINT_RADIUS = 1e-6


@dataclass
class DrakeScene:
    """A built Drake diagram and what a planner needs of it.

    Attributes:
        diagram: The diagram of the plant and its scene graph.
        plant: The MultibodyPlant (double).
        context: The diagram's context; ``plant_context`` is the plant's within it.
        plant_context: The plant's context.
        order: ``order[i]`` is the plant's position index of the problem's joint i.
        rounding: The largest rounding radius of a link hull (m), added to distance bounds.
    """

    diagram: object
    plant: object
    context: object
    plant_context: object
    order: np.ndarray
    rounding: float

    def to_plant(self, q: np.ndarray) -> np.ndarray:
        """Configurations (..., n) in the problem's joint order, in the plant's."""
        out = np.empty_like(q)
        out[..., self.order] = q
        return out

    def from_plant(self, q: np.ndarray) -> np.ndarray:
        """Configurations (..., n) in the plant's order, in the problem's."""
        return np.asarray(q)[..., self.order]

    def distances(self, q: np.ndarray) -> np.ndarray:
        """Signed distances (obstacle pairs,) at configuration ``q`` (problem order), with the hulls' rounding."""
        self.plant.SetPositions(self.plant_context, self.to_plant(np.asarray(q, dtype=float)))
        query = self.plant.get_geometry_query_input_port().Eval(self.plant_context)
        return np.array([p.distance for p in query.ComputeSignedDistancePairwiseClosestPoints()]) - self.rounding


def _planned_only(text: str, joints: list[str]) -> str:
    """The URDF with every moving joint the problem does not plan fixed at 0 (where the hot path holds it)."""
    unplanned = [j.get("name") for j in ET.fromstring(text).findall("joint")
                 if j.get("type") in _MOVING and j.get("name") not in joints]
    return held_urdf(text, dict.fromkeys(unplanned, 0.0))


def _bare(text: str) -> str:
    """The URDF without visual and collision elements (the collision shapes are the hot path's)."""
    root = ET.fromstring(text)
    for link in root.findall("link"):
        for element in link.findall("visual") + link.findall("collision"):
            link.remove(element)
    return ET.tostring(root, encoding="unicode")


def _root_link(text: str) -> str:
    root = ET.fromstring(text)
    children = {j.find("child").get("link") for j in root.findall("joint")}
    (name,) = [link.get("name") for link in root.findall("link") if link.get("name") not in children]
    return name


def _hull_mesh(points: np.ndarray):
    """A Drake in-memory OBJ of the convex hull of ``points`` (H, 3)."""
    from pydrake.common import MemoryFile
    from pydrake.geometry import InMemoryMesh
    from scipy.spatial import ConvexHull

    hull = ConvexHull(points)
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in points]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in hull.simplices]
    return InMemoryMesh(mesh_file=MemoryFile("\n".join(lines) + "\n", ".obj", "hull.obj"))


def _capsule_pose(a: np.ndarray, b: np.ndarray):
    """The pose of a Drake capsule (along its own z) from ``a`` to ``b``, and its length."""
    from pydrake.math import RigidTransform, RotationMatrix

    axis = b - a
    length = float(np.linalg.norm(axis))
    rotation = RotationMatrix.MakeFromOneVector(axis / length, 2) if length > 0 else RotationMatrix()
    return RigidTransform(rotation, 0.5 * (a + b)), length


def _obstacle_shape(obstacle: Obstacle):
    from pydrake.geometry import Box, Cylinder, Sphere

    x, _, z = half = obstacle.half_sizes()
    if obstacle.kind == "box":
        return Box(*(2.0 * np.asarray(half)))
    if obstacle.kind == "cylinder":
        return Cylinder(x, 2.0 * z)
    return Sphere(x if obstacle.kind == "sphere" else _POINT_RADIUS)


def drake_scene(problem: Problem) -> DrakeScene:
    """The problem's robot (its URDF's kinematics, the hot path's shapes) and obstacles in Drake."""
    from pydrake.geometry import Capsule, CollisionFilterDeclaration, Convex, GeometrySet, Sphere
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
    from pydrake.systems.framework import DiagramBuilder

    joints = list(problem.scene.joint_names)
    text = _bare(_planned_only(problem.robot.urdf()[0], joints))
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    drake_log = logging.getLogger("drake")
    level, _ = drake_log.level, drake_log.setLevel(logging.ERROR)  # its URDF remarks (massless links, tags)
    try:
        (model,) = Parser(plant).AddModelsFromString(text, "urdf")
    finally:
        drake_log.setLevel(level)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(_root_link(text), model))
    friction = CoulombFriction(0.9, 0.8)
    robot_geometries, rounding = [], 0.0
    for k, shape in enumerate(problem.evaluator.shapes):
        body = plant.GetBodyByName(shape.capsule.link, model)
        if len(shape.hull):
            pose, geometry = RigidTransform(), Convex(_hull_mesh(shape.hull))
            rounding = max(rounding, shape.hull_radius)
        else:
            pose, length = _capsule_pose(shape.capsule.a, shape.capsule.b)
            geometry = Capsule(shape.radius, length) if length > 0 else Sphere(shape.radius)
        robot_geometries.append(plant.RegisterCollisionGeometry(body, pose, geometry, f"link{k}", friction))
    placed = zip(problem.scene.obstacles, problem.obstacle_centres(), problem.obstacle_rotations(), strict=True)
    for k, (obstacle, centre, rotation) in enumerate(placed):
        plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(RotationMatrix(rotation), centre),
                                        _obstacle_shape(obstacle), f"obstacle{k}", friction)
    plant.Finalize()
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(GeometrySet(robot_geometries)))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    order = np.array([plant.GetJointByName(name, model).position_start() for name in joints])
    assert plant.num_positions() == len(joints), "every unplanned joint is welded"
    return DrakeScene(diagram, plant, context, plant.GetMyMutableContextFromRoot(context), order, rounding)
