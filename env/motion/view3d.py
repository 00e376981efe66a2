"""A plan in 3-D, in the browser: meshcat's three.js viewer, with the robot's collision
geometry (the shapes the verdict checks), the obstacles, the goal frame, the tool path and
the motion as an animation (play, pause and a time slider in the viewer's Animations panel).

The scene is a list of meshcat commands built here, in-process. ``standalone_html`` packs them
with the viewer's script from the meshcat package into one file that needs no server and no
CDN (what ``viapoint view --html`` writes and the job page embeds); ``viapoint view`` without
``--html`` sends the same commands to meshcat's own server (``viapoint.viewer``).
"""

from __future__ import annotations

import base64
import math
from pathlib import Path

import numpy as np
import umsgpack
from meshcat import commands, geometry
from meshcat.animation import Animation
from meshcat.path import Path as ScenePath

from viapoint.env.problem.problem import Problem
from viapoint.env.robot.model import quaternion_matrix
from viapoint.env.robot.scene import Scene, pybullet

__all__ = ["VIEWER_SCRIPT", "scene_commands", "standalone_html"]

#: The viewer's script, shipped inside the meshcat package.
VIEWER_SCRIPT = Path(geometry.__file__).parent / "viewer" / "dist" / "main.min.js"
#: Animation frames per second of motion, and at most this many frames in all.
FRAME_RATE, MAX_FRAMES = 30, 300
#: Point obstacles are drawn as balls of this radius (m) so that they can be seen.
POINT_MARKER_RADIUS = 0.03

_ROBOT_COLOUR, _OBSTACLE_COLOUR, _PATH_COLOUR = 0x6f8fd8, 0xd81a26, 0x1a9a3a
#: three.js cylinders stand along their y axis, Bullet's along z.
_Z_FROM_Y = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])


def _pose(position, quaternion) -> np.ndarray:
    """4 × 4 transform of a position and a unit quaternion ``(x, y, z, w)``."""
    matrix = np.eye(4)
    matrix[:3, :3] = quaternion_matrix(quaternion)
    matrix[:3, 3] = position
    return matrix


def _translation(z: float) -> np.ndarray:
    matrix = np.eye(4)
    matrix[2, 3] = z
    return matrix


class _MeshFile(geometry.MeshGeometry):
    """A mesh file as the viewer of today reads it (``_meshfile`` is its deprecated spelling)."""

    def lower(self, object_data):
        return {"type": "_meshfile_geometry", "uuid": self.uuid, "format": self.mesh_format, "data": self.contents}


def _mesh(filename: str) -> geometry.MeshGeometry:
    if filename.lower().endswith(".stl"):
        return _MeshFile(geometry.StlMeshGeometry.from_file(filename).contents, "stl")
    return _MeshFile(Path(filename).read_text(encoding="utf-8", errors="replace"), "obj")


def _shapes(kind: int, dimensions, filename: bytes) -> list[tuple[geometry.Geometry, np.ndarray]]:
    """meshcat geometries of one Bullet shape, each with its transform in the shape's frame."""
    if kind == pybullet.GEOM_SPHERE:
        return [(geometry.Sphere(dimensions[0]), np.eye(4))]
    if kind == pybullet.GEOM_BOX:
        return [(geometry.Box(list(dimensions[:3])), np.eye(4))]
    if kind in (pybullet.GEOM_CYLINDER, pybullet.GEOM_CAPSULE):
        length, radius = dimensions[0], dimensions[1]
        parts = [(geometry.Cylinder(length, radius), _Z_FROM_Y)]
        if kind == pybullet.GEOM_CAPSULE:
            parts += [(geometry.Sphere(radius), _translation(end * length / 2)) for end in (-1, 1)]
        return parts
    if kind == pybullet.GEOM_MESH:
        return [(_mesh(filename.decode()), np.diag([*dimensions[:3], 1.0]))]
    return []


def _link_frames(scene: Scene, q: np.ndarray) -> list[np.ndarray]:
    """Each link's inertial frame in the world at ``q``, base first: the frame Bullet gives its
    collision shapes in."""
    client, body = scene.client, scene.body
    scene.set_configuration(q)
    frames = [_pose(*client.getBasePositionAndOrientation(body))]
    states = client.getLinkStates(body, list(range(client.getNumJoints(body))), computeForwardKinematics=True)
    return frames + [_pose(state[0], state[1]) for state in states]


def _robot(scene: Scene) -> list:
    out = []
    material = geometry.MeshLambertMaterial(color=_ROBOT_COLOUR)
    for link in range(-1, scene.client.getNumJoints(scene.body)):
        shapes = scene.client.getCollisionShapeData(scene.body, link)
        for k, (_, _, kind, dimensions, filename, position, orientation) in enumerate(shapes):
            local = _pose(position, orientation)
            for part, (shape, transform) in enumerate(_shapes(kind, dimensions, filename)):
                path = ScenePath(("meshcat", "robot", f"link{link + 1}", f"shape{k}-{part}"))
                out += [commands.SetObject(shape, material, path), commands.SetTransform(local @ transform, path)]
    return out


def _obstacles(scene: Scene) -> list:
    out = []
    material = geometry.MeshLambertMaterial(color=_OBSTACLE_COLOUR, opacity=0.6, transparent=True)
    for k, obstacle in enumerate(scene.obstacles):
        path = ScenePath(("meshcat", "obstacles", f"obstacle{k}"))
        pose = _pose(obstacle.position, obstacle.orientation)
        if obstacle.kind == "box":
            shape = geometry.Box([2 * h for h in obstacle.half_extents])
        elif obstacle.kind == "cylinder":
            shape, pose = geometry.Cylinder(obstacle.length, obstacle.radius), pose @ _Z_FROM_Y
        else:
            shape = geometry.Sphere(obstacle.radius if obstacle.kind == "sphere" else POINT_MARKER_RADIUS)
        out += [commands.SetObject(shape, material, path), commands.SetTransform(pose, path)]
    return out


def _goal(problem: Problem) -> list:
    pose = np.eye(4)
    if problem.goal_rotation is not None:
        pose[:3, :3] = problem.goal_rotation
    pose[:3, 3] = problem.goal
    path = ScenePath(("meshcat", "goal"))
    return [commands.SetObject(geometry.triad(0.15), path=path), commands.SetTransform(pose, path)]


def _tool_path(points: np.ndarray) -> list:
    line = geometry.Line(geometry.PointsGeometry(np.asarray(points, dtype=np.float32).T),
                         geometry.LineBasicMaterial(color=_PATH_COLOUR, linewidth=3))
    return [commands.SetObject(line, path=ScenePath(("meshcat", "tool_path")))]


def _animation(scene: Scene, times: np.ndarray, poses: np.ndarray) -> commands.SetAnimation:
    duration = float(times[-1] - times[0])
    animation = Animation(default_framerate=(len(times) - 1) / duration if duration > 0 else FRAME_RATE)
    robot = ScenePath(("meshcat", "robot"))
    for frame, q in enumerate(poses):
        for link, pose in enumerate(_link_frames(scene, q)):
            animation.at_frame(_At(robot), frame)[f"link{link}"].set_transform(pose)
    return commands.SetAnimation(animation, play=True, repetitions=0)


def _camera(scene: Scene, points: np.ndarray, view: tuple[float, float]) -> list:
    """The orbit camera from the scenario's yaw and pitch (PyBullet's convention), far enough
    back to see ``points``. It orbits the world origin, the robot's base: this viewer's orbit
    controls cannot be aimed elsewhere while the camera sits in its turned frame."""
    reach = float(max(np.linalg.norm(points, axis=1).max(), 0.3))
    unit = np.reshape(scene.client.computeViewMatrixFromYawPitchRoll([0, 0, 0], 1.0, *view, 0.0, 2), (4, 4)).T
    eye = 1.6 * reach * -unit[:3, :3].T @ unit[:3, 3]
    # the viewer's camera frame is turned +90 degrees about x, to three.js's y-up axes
    position = [float(eye[0]), float(eye[2]), float(-eye[1])]
    return [commands.SetProperty("position", position, ScenePath(("Cameras", "default", "rotated", "<object>")))]


class _At:
    """What ``Animation.at_frame`` needs of a visualizer: its path."""

    def __init__(self, path: ScenePath) -> None:
        self.path = path


def scene_commands(problem: Problem, x: np.ndarray) -> list:
    """The meshcat commands that draw design ``x`` of ``problem``: robot, obstacles, goal frame,
    tool path, the robot at its start, and the motion as an animation played in real time."""
    spline = problem.spline(np.asarray(x, dtype=float))
    duration = float(spline.knot_times[-1])
    frames = min(MAX_FRAMES, max(2, math.ceil(duration * FRAME_RATE) + 1))
    times = np.linspace(0.0, duration, frames)
    poses = spline.sample(times).q
    scene = problem.scene
    path = np.array([scene.end_effector(q) for q in spline.sample(np.linspace(0.0, duration, 200)).q])
    start = [commands.SetTransform(pose, ScenePath(("meshcat", "robot", f"link{link}")))
             for link, pose in enumerate(_link_frames(scene, poses[0]))]
    view = (0.0, -70.0) if problem.planar else problem.scenario.view()
    points = np.vstack([scene.chain_points(poses[:: max(1, frames // 12)]).reshape(-1, 3), path, problem.goal])
    return [*_robot(scene), *start, *_obstacles(scene), *_goal(problem), *_tool_path(path),
            *_camera(scene, points, view), _animation(scene, times, poses)]


def _packed(command) -> str:
    return base64.b64encode(umsgpack.packb(command.lower())).decode("ascii")


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head><meta charset="utf-8"><title>{title}</title>
<style>body {{ margin: 0; }} #viewer {{ width: 100vw; height: 100vh; overflow: hidden; }}</style></head>
<body><div id="viewer"></div>
<script>{script}</script>
<script>
const viewer = new MeshCat.Viewer(document.getElementById("viewer"));
for (const packed of {commands}) {{
  viewer.handle_command_bytearray(Uint8Array.from(atob(packed), (c) => c.charCodeAt(0)));
}}
</script>
</body>
</html>
"""


def standalone_html(problem: Problem, x: np.ndarray, title: str = "viapoint plan") -> str:
    """One HTML file that shows the plan: the viewer's script inlined, the scene as data."""
    import html
    import json

    packed = json.dumps([_packed(c) for c in scene_commands(problem, x)])
    return _PAGE.format(title=html.escape(title), script=VIEWER_SCRIPT.read_text(encoding="utf-8"),
                        commands=packed)
