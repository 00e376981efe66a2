"""PyBullet's GUI window for ``render_mode="human"``: the problem's robot and obstacles in a
client of their own (the headless scene that scores plans is left alone), the motion played in
real time and the tool path drawn.

PyBullet opens one GUI window per process, and only where there is a display.
"""

from __future__ import annotations

import os
import time

import numpy as np

from viapoint.env.problem.problem import Problem
from viapoint.env.robot.scene import Obstacle, Scene, pybullet

__all__ = ["GuiViewer", "display_error"]

_PATH_COLOUR = (0.1, 0.7, 0.2)
#: GUI windows open in this process (PyBullet allows one).
_open_windows = 0


def display_error() -> str | None:
    """Why a GUI window cannot open here, or None when a display is set."""
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return None
    return ("it needs a display and neither DISPLAY nor WAYLAND_DISPLAY is set; use "
            "render_mode='rgb_array' for images (headless), or run under xvfb-run")


class GuiViewer:
    """A GUI window showing a problem's robot, its obstacles where a task puts them, and motions.

    Raises:
        RuntimeError: If the window cannot open (no display, or one is open in this process).
    """

    def __init__(self, problem: Problem) -> None:
        reason = display_error()
        if reason:
            raise RuntimeError(f"render_mode='human' opens PyBullet's GUI window: {reason}")
        global _open_windows
        if _open_windows:
            raise RuntimeError("render_mode='human': PyBullet opens one GUI window per process and one is "
                               "open; close that env first, or use render_mode='rgb_array'")
        self.scene = Scene(problem.robot, problem.scene.obstacles, problem.scenario.gravity,
                           connection_mode=pybullet.GUI)
        _open_windows += 1
        client = self.scene.client
        for option in (pybullet.COV_ENABLE_GUI, pybullet.COV_ENABLE_SHADOWS):
            client.configureDebugVisualizer(option, 0)
        self.view = (0.0, -89.0) if problem.planar else problem.scenario.view()

    def play(self, obstacles: tuple[Obstacle, ...], poses: np.ndarray, path: np.ndarray, duration: float) -> None:
        """Put the obstacles in place, draw ``path`` and move the robot through ``poses`` in
        ``duration`` seconds (real time), ending on the last pose."""
        client = self.scene.client
        for k, obstacle in enumerate(obstacles):
            self.scene.move_obstacle(k, obstacle.position, obstacle.orientation)
        client.removeAllUserDebugItems()
        client.addUserDebugPoints(path.tolist(), [_PATH_COLOUR] * len(path), pointSize=4.0)
        low, high = path.min(axis=0), path.max(axis=0)
        reach = float(np.max(np.abs(np.vstack([low, high]))))
        client.resetDebugVisualizerCamera(max(2.2 * reach, 1.0), *self.view, ((low + high) / 2).tolist())
        # paced by the clock: a pose the window is too slow to draw in time is skipped
        step, started = duration / max(len(poses) - 1, 1), time.monotonic()
        for k, q in enumerate(poses):
            late = time.monotonic() - started - k * step
            if late > step and k < len(poses) - 1:
                continue
            self.scene.set_configuration(q)
            time.sleep(max(0.0, started + (k + 1) * step - time.monotonic()) if k < len(poses) - 1 else 0.0)

    def close(self) -> None:
        global _open_windows
        if self.scene is not None:
            self.scene.close()
            self.scene, _open_windows = None, _open_windows - 1
