"""A plan as a moving picture: the robot along its trajectory, obstacles and tool path shown.

Frames are rendered headless by PyBullet's TinyRenderer in a world of their own (the
problem's scene is left alone), from one camera fitted to the whole motion, and
written as an animated GIF by imageio, played in real time.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from viapoint.env.motion.render import SceneRenderer
from viapoint.env.problem.problem import Problem
from viapoint.env.robot.scene import Scene, pybullet

__all__ = ["animation_frames", "write_gif"]

#: Point obstacles are drawn as spheres of this radius (m) so that they can be seen.
POINT_MARKER_RADIUS = 0.04


def animation_frames(problem: Problem, x: np.ndarray, frames: int = 48, width: int = 480,
                     height: int = 360) -> tuple[list[np.ndarray], float]:
    """RGB frames of design ``x`` at ``frames`` evenly spaced instants, and the seconds of
    motion between two frames."""
    spline = problem.spline(np.asarray(x, dtype=float))
    duration = float(spline.knot_times[-1])
    poses = spline.sample(np.linspace(0.0, duration, frames)).q
    scene = Scene(problem.robot, problem.scenario.obstacle_list(), problem.scenario.gravity)
    try:
        client = scene.client
        point = client.createVisualShape(pybullet.GEOM_SPHERE, radius=POINT_MARKER_RADIUS,
                                         rgbaColor=[0.85, 0.2, 0.15, 1])
        for obstacle in scene.obstacles:
            if obstacle.kind == "point":
                client.createMultiBody(baseVisualShapeIndex=point, basePosition=list(obstacle.position))
        renderer = SceneRenderer(scene, width, height, ghosts=1, markers=32, top_view=problem.planar,
                                 view=problem.scenario.view())
        path = np.array([scene.end_effector(q) for q in spline.sample(np.linspace(0.0, duration, 200)).q])
        frame = renderer.frame_points(poses, path)
        images = [renderer.render(pose[None], path, frame) for pose in poses]
    finally:
        scene.close()
    return images, duration / max(frames - 1, 1)


def write_gif(problem: Problem, x: np.ndarray, target: str | Path | None = None, frames: int = 48) -> bytes:
    """The animation as GIF bytes (real-time playback, looping), also written to ``target``."""
    import imageio.v3 as iio

    images, step = animation_frames(problem, x, frames)
    buffer = io.BytesIO()
    iio.imwrite(buffer, np.stack(images), extension=".gif", duration=round(1000 * step), loop=0)
    data = buffer.getvalue()
    if target is not None:
        Path(target).write_bytes(data)
    return data
