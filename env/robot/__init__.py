"""The robot model and its geometry: descriptions, the rigid-body tree, collision capsules,
DH kinematics and the PyBullet scene that is the source of truth."""

from viapoint.env.robot.capsules import Capsule, link_capsules
from viapoint.env.robot.model import RigidBodyModel
from viapoint.env.robot.robots import CATALOGUE, DHRobot, RobotSpec, URDFRobot, get_robot
from viapoint.env.robot.scene import Obstacle, Scene

__all__ = [
    "CATALOGUE",
    "Capsule",
    "DHRobot",
    "Obstacle",
    "RigidBodyModel",
    "RobotSpec",
    "Scene",
    "URDFRobot",
    "get_robot",
    "link_capsules",
]
