"""Headless renders of a scene with PyBullet's TinyRenderer (CPU, no GPU, no display).

Ghost copies of the robot show it at several instants of a trajectory, small
markers trace the end-effector path.  They are added to the scene's own client
the first time a frame is drawn; distance queries never look at them.
"""

from __future__ import annotations

import numpy as np

from viapoint.env.robot.scene import Scene, pybullet

__all__ = ["SceneRenderer"]

#: The camera's vertical field of view (degrees).
_FIELD_OF_VIEW = 45.0
_GHOST_COLOURS = np.linspace([0.65, 0.75, 0.95, 1.0], [0.1, 0.25, 0.7, 1.0], 5)


class SceneRenderer:
    """Draws a scene from a fixed camera fitted to the robot's reach.

    Args:
        scene: The scene (its client receives the ghost bodies and markers).
        width: Image width in pixels.
        height: Image height in pixels.
        ghosts: Number of robot poses drawn per frame.
        markers: Number of path markers.
        top_view: Look straight down the z axis (for planar arms).
        view: The camera's yaw and pitch in degrees otherwise (a scenario's ``camera``).
    """

    def __init__(
        self, scene: Scene, width: int = 480, height: int = 360, ghosts: int = 5, markers: int = 24,
        top_view: bool = False, view: tuple[float, float] = (50.0, -28.0),
    ) -> None:
        self.scene, self.width, self.height, self.top_view = scene, width, height, top_view
        self.view = (0.0, -89.99) if top_view else tuple(view)
        client = scene.client
        self._ghosts = [scene._load_robot(scene.robot) for _ in range(ghosts)]
        for k, body in enumerate(self._ghosts):
            colour = _GHOST_COLOURS[round(k * (len(_GHOST_COLOURS) - 1) / max(ghosts - 1, 1))].tolist()
            for link in range(-1, client.getNumJoints(body)):
                client.changeVisualShape(body, link, rgbaColor=colour)
        marker = client.createVisualShape(pybullet.GEOM_SPHERE, radius=0.015, rgbaColor=[0.1, 0.7, 0.2, 1])
        self._markers = [client.createMultiBody(baseVisualShapeIndex=marker) for _ in range(markers)]

    def frame_points(self, poses: np.ndarray, path: np.ndarray) -> np.ndarray:
        """Points that must be in view: the corners of every link's bounding box at each of
        ``poses`` (joint origins alone miss a hand or a wrist), the path, and the obstacles
        where they lie near the robot (a table top would otherwise shrink the robot to a dot)."""
        client, body = self.scene.client, self.scene.body
        corners = []
        for q in np.atleast_2d(poses):
            self.scene.set_configuration(q)
            for link in range(-1, client.getNumJoints(body)):
                corners.extend(client.getAABB(body, link))
        robot = np.vstack([np.asarray(corners, dtype=float), np.reshape(path, (-1, 3))])
        low, high = robot.min(axis=0), robot.max(axis=0)
        margin = 0.25 * (high - low) + 0.05
        near = [np.clip(client.getAABB(b), low - margin, high + margin) for b in self.scene._obstacle_bodies]
        return np.vstack([robot, *near]) if near else robot

    def _camera(self, points: np.ndarray) -> tuple[list, list]:
        client, (yaw, pitch) = self.scene.client, self.view
        target = (points.min(axis=0) + points.max(axis=0)) / 2
        unit = client.computeViewMatrixFromYawPitchRoll(target.tolist(), 1.0, yaw, pitch, 0.0, 2)
        rotation = np.reshape(unit, (4, 4)).T[:3, :3]  # world to camera axes (column-major list)
        local = (points - target) @ rotation.T
        centre = (local[:, :2].min(axis=0) + local[:, :2].max(axis=0)) / 2
        target = target + rotation[:2].T @ centre
        local = (points - target) @ rotation.T
        # the nearest camera on the view line that sees every point, with a 8 % margin
        tan_y = 0.92 * np.tan(np.radians(_FIELD_OF_VIEW) / 2)
        tan_x = tan_y * self.width / self.height
        distance = float(max(np.max(local[:, 2] + np.maximum(np.abs(local[:, 0]) / tan_x,
                                                               np.abs(local[:, 1]) / tan_y)), 0.3))
        view = client.computeViewMatrixFromYawPitchRoll(target.tolist(), distance, yaw, pitch, 0.0, 2)
        depth = float(np.ptp(local[:, 2])) + distance
        projection = client.computeProjectionMatrixFOV(_FIELD_OF_VIEW, self.width / self.height, 0.02, depth + 1.0)
        return view, projection

    def render(self, poses: np.ndarray, path: np.ndarray, frame: np.ndarray | None = None) -> np.ndarray:
        """RGB image ``(height, width, 3)`` uint8 of ``poses`` (rows of joint values) and ``path``;
        the camera is fitted to ``frame`` (points that must be in view) if given, so that the
        frames of an animation share one camera."""
        client = self.scene.client
        poses = np.atleast_2d(poses)
        picks = np.linspace(0, len(poses) - 1, len(self._ghosts)).astype(int)
        for body, index in zip(self._ghosts, picks, strict=True):
            client.resetJointStatesMultiDof(body, self.scene.joint_indices, [[float(v)] for v in poses[index]])
        trace = path[np.linspace(0, len(path) - 1, len(self._markers)).astype(int)]
        for body, point in zip(self._markers, trace, strict=True):
            client.resetBasePositionAndOrientation(body, point.tolist(), (0, 0, 0, 1))
        view, projection = self._camera(self.frame_points(poses[picks], path) if frame is None else frame)
        _, _, rgba, _, _ = client.getCameraImage(
            self.width, self.height, view, projection, renderer=pybullet.ER_TINY_RENDERER
        )
        self.scene.set_configuration(poses[-1])
        return np.asarray(rgba, dtype=np.uint8).reshape(self.height, self.width, 4)[..., :3].copy()
