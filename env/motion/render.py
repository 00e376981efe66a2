"""Headless renders of a scene with PyBullet's TinyRenderer (CPU, no GPU, no display).

Ghost copies of the robot show it at several instants of a trajectory, small
markers trace the end-effector path.  They are added to the scene's own client
the first time a frame is drawn; distance queries never look at them.
"""

from __future__ import annotations

import numpy as np

from viapoint.env.robot.scene import Scene, pybullet

__all__ = ["SceneRenderer"]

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

    def _camera(self, points: np.ndarray) -> tuple[list, list]:
        low, high = points.min(axis=0), points.max(axis=0)
        target = (low + high) / 2
        extent = float(max(np.max(high - low), 0.5))
        yaw, pitch = self.view
        view = self.scene.client.computeViewMatrixFromYawPitchRoll(
            target.tolist(), 1.5 * extent, yaw, pitch, 0.0, 2
        )
        projection = self.scene.client.computeProjectionMatrixFOV(45.0, self.width / self.height, 0.05, 50.0)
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
        obstacles = np.array([o.position for o in self.scene.obstacles]).reshape(-1, 3)
        chain = self.scene.chain_points(poses[picks]).reshape(-1, 3)
        view, projection = self._camera(np.vstack([chain, obstacles, path]) if frame is None else frame)
        _, _, rgba, _, _ = client.getCameraImage(
            self.width, self.height, view, projection, renderer=pybullet.ER_TINY_RENDERER
        )
        self.scene.set_configuration(poses[-1])
        return np.asarray(rgba, dtype=np.uint8).reshape(self.height, self.width, 4)[..., :3].copy()
