"""Headless figures of trajectories: workspace poses, obstacles, paths and joint plots.

Uses matplotlib's object API with the Agg canvas (no pyplot state, no display).
"""

from __future__ import annotations

from itertools import product
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from matplotlib.ticker import MaxNLocator

from viapoint.env.problem.problem import Problem
from viapoint.env.robot.model import quaternion_matrix

__all__ = ["draw_workspace", "save_figure", "trajectory_figure", "workspace_axes"]

POSES = 7


def save_figure(figure: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(figure)
    figure.savefig(path, dpi=110)
    return path


def workspace_axes(figure: Figure, problem: Problem, position: int | tuple = 111):
    spec = position if isinstance(position, tuple) else (position,)
    if problem.planar:
        ax = figure.add_subplot(*spec)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        return ax
    ax = figure.add_subplot(*spec, projection="3d")
    # four ticks an axis, smaller, the labels set off: matplotlib's default crowds a 3-D panel's ticks together
    for axis, label in ((ax.xaxis, "x (m)"), (ax.yaxis, "y (m)"), (ax.zaxis, "z (m)")):
        axis.set_major_locator(MaxNLocator(4))
        axis.set_tick_params(labelsize=7, pad=0)
        axis.set_label_text(label, fontsize=8)
        axis.labelpad = 2
    return ax


def _draw_obstacles(ax, problem: Problem, planar: bool) -> None:
    for obstacle in problem.scene.obstacles:
        c = np.asarray(obstacle.position)
        if obstacle.kind == "point":
            coords = c[:2] if planar else c
            ax.scatter(*coords, color="crimson", marker="X", s=70, zorder=5)
        elif obstacle.kind == "sphere":
            if planar:
                ax.add_patch(Circle(c[:2], obstacle.radius, color="crimson", alpha=0.35))
            else:
                u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 16), np.linspace(0, np.pi, 9))
                r = obstacle.radius
                ax.plot_wireframe(c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v),
                                  c[2] + r * np.cos(v), color="crimson", linewidth=0.5)
        else:
            for a, b in _outline(obstacle):
                points = np.array([a, b])[:, :2] if planar else np.array([a, b])
                ax.plot(*points.T, color="crimson", linewidth=1)


def _outline(obstacle) -> list[tuple[np.ndarray, np.ndarray]]:
    """World segments that draw a box's edges or a cylinder's rims and sides."""
    rotation, centre = quaternion_matrix(obstacle.orientation), np.asarray(obstacle.position)
    if obstacle.kind == "box":
        corners = np.array(list(product(*[(-1, 1)] * 3))) * np.asarray(obstacle.half_extents)
        pairs = [(corners[a], corners[b]) for a, b in product(range(8), range(8))
                 if a < b and np.sum(np.abs(corners[a] - corners[b]) > 1e-12) == 1]
    else:
        angles = np.linspace(0.0, 2 * np.pi, 25)
        rims = [np.column_stack([obstacle.radius * np.cos(angles), obstacle.radius * np.sin(angles),
                                 np.full(25, z)]) for z in (-obstacle.length / 2, obstacle.length / 2)]
        pairs = [(rim[i], rim[i + 1]) for rim in rims for i in range(24)]
        pairs += [(rims[0][i], rims[1][i]) for i in range(0, 24, 6)]
    return [(centre + rotation @ a, centre + rotation @ b) for a, b in pairs]


def draw_workspace(ax, problem: Problem, x: np.ndarray, colour: str, label: str, poses: int = POSES) -> None:
    """Ghost poses at ``poses`` instants and the end-effector path of design ``x``."""
    planar = problem.planar
    motion = problem.spline(x).sample_uniform(200)
    chain = problem.scene.chain_points(motion.q)
    dims = 2 if planar else 3
    path = chain[:, -1, :dims]
    ax.plot(*path.T, color=colour, linewidth=1.8, label=label)
    for k, index in enumerate(np.linspace(0, len(chain) - 1, poses).astype(int)):
        shade = 0.25 + 0.75 * k / max(poses - 1, 1)
        ax.plot(*chain[index, :, :dims].T, color=colour, alpha=shade, linewidth=2.5, marker="o", markersize=3)


def trajectory_figure(problem: Problem, x: np.ndarray, title: str = "", compare_initial: bool = True) -> Figure:
    """Workspace poses, obstacles and path (left) and joint positions over time (right)."""
    figure = Figure(figsize=(12, 5.2))
    planar = problem.planar
    ax = workspace_axes(figure, problem, (1, 2, 1))
    if compare_initial:
        draw_workspace(ax, problem, problem.initial_x, "0.6", "initial", poses=3)
    draw_workspace(ax, problem, x, "tab:blue", "optimised")
    _draw_obstacles(ax, problem, planar)
    ax.scatter(*problem.goal[: 2 if planar else 3], color="green", marker="*", s=140, label="goal", zorder=6)
    ax.legend(loc="best", fontsize=8)
    joints = figure.add_subplot(1, 2, 2)
    for label, design, style in (("initial", problem.initial_x, "--"), ("optimised", x, "-")):
        if label == "initial" and not compare_initial:
            continue
        spline = problem.spline(design)
        motion = spline.sample_uniform(300)
        for j in range(problem.dof):
            joints.plot(motion.t, motion.q[:, j], style, color=f"C{j}", label=f"q{j + 1} {label}")
        joints.plot(spline.knot_times, spline.knot_positions, "o", color="k", markersize=3)
    joints.set_xlabel("t (s)")
    joints.set_ylabel("joint position (rad)")
    joints.legend(fontsize=7, ncol=2)
    joints.grid(alpha=0.3)
    figure.suptitle(title or problem.scenario.name, parse_math=False)  # a user's text, never mathtext
    figure.tight_layout()
    return figure
