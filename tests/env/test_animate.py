"""Animations: real frames of a moving robot, obstacles in view, GIF written headless."""

from __future__ import annotations

import imageio.v3 as iio
import numpy as np
import pytest

from tests.test_cli import run_cli
from viapoint.env import Problem
from viapoint.env.motion.animate import animation_frames, write_gif


def _red(image: np.ndarray) -> np.ndarray:
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return (r > 150) & (g < 90) & (b < 90)


@pytest.mark.slow  # ~30 s of rendering; make test stays under ten minutes
def test_frames_show_the_robot_moving_past_its_obstacles():
    with Problem("paper-two-link", variant="test2") as problem:
        frames, step = animation_frames(problem, problem.initial_x, frames=12, width=240, height=180)
    assert len(frames) == 12 and frames[0].shape == (180, 240, 3)
    assert step == 10.0 / 11  # real time: T over the gaps between frames
    assert all(_red(f).sum() > 20 for f in frames)  # both point obstacles drawn in every frame
    assert np.abs(frames[0].astype(int) - frames[-1]).mean() > 1  # the arm moved
    background = frames[0][0, 0]
    assert all((f != background).any(axis=-1).mean() > 0.005 for f in frames)  # something is drawn


def test_a_gif_plays_the_motion_in_real_time(tmp_path):
    with Problem("paper-elbow", variant="test2") as problem:
        data = write_gif(problem, problem.initial_x, tmp_path / "motion.gif", frames=8)
    assert data[:6] == b"GIF89a" and (tmp_path / "motion.gif").read_bytes() == data
    frames = iio.imread(data, index=None, extension=".gif")
    assert frames.shape[0] == 8
    assert iio.immeta(data, index=0, extension=".gif")["duration"] == round(1000 * 7.0 / 7)


@pytest.mark.slow  # ~50 s of rendering; make test stays under ten minutes
def test_animate_from_the_command_line(tmp_path):
    result, gif = tmp_path / "r.json", tmp_path / "m.gif"
    solved = run_cli("solve", "--scenario", "paper-two-link", "--variant", "test2", "--budget", "200",
                     "--out", str(result), "--animate", str(gif))
    assert solved.returncode == 0, solved.stderr
    assert gif.read_bytes()[:6] == b"GIF89a"
    again = tmp_path / "again.gif"
    done = run_cli("animate", str(result), "--out", str(again), "--frames", "6")
    assert done.returncode == 0, done.stderr
    assert iio.imread(again, index=None).shape[0] == 6
    refused = run_cli("animate", str(result), "--out", str(tmp_path / "m.png"))
    assert refused.returncode == 2 and "must end in .gif" in refused.stderr
