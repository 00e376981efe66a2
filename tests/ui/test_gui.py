"""``render_mode="human"``: PyBullet's GUI window under a virtual display (Xvfb, installed by
``make test-browser``), the motion played in it in real time."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

pytestmark = pytest.mark.browser

SCRIPT = """
import json, time
import gymnasium as gym, numpy as np, pybullet
from gymnasium.utils.env_checker import check_env
import viapoint

checked = gym.make("viapoint/PandaReach-v0", render_mode="rgb_array")
check_env(checked.unwrapped, skip_render_check=False)  # and one env per render mode, human too
checked.close()
env = gym.make("viapoint/PandaReach-v0", render_mode="human")
env.reset(seed=0)
action = env.unwrapped.initial_action()
env.step(action)  # opens the window, then plays
env.reset(seed=0)
started = time.perf_counter()
env.step(action)
played = time.perf_counter() - started
problem = env.unwrapped.problem
x = problem.design(problem.layout.decode(action)[None], env.unwrapped.task.goal[None])[0]
spline = problem.spline(x)
scene = env.unwrapped._renderer.scene
shown = [scene.client.getJointState(scene.body, j)[0] for j in scene.joint_indices]
_, _, rgb, _, _ = scene.client.getCameraImage(320, 240, renderer=pybullet.ER_BULLET_HARDWARE_OPENGL)
print(json.dumps({"method": scene.client.getConnectionInfo()["connectionMethod"], "gui": pybullet.GUI,
                  "played": played, "duration": float(spline.knot_times[-1]),
                  "shown": shown, "final": spline.sample(spline.knot_times[-1:]).q[0].tolist(),
                  "spread": float(np.asarray(rgb, dtype=float)[..., :3].std())}))
env.close()
"""


def test_human_mode_plays_the_motion_in_pybullets_window():
    if not shutil.which("xvfb-run"):
        pytest.fail("xvfb-run is missing: run `make test-browser`, which installs it")
    done = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1280x800x24", sys.executable, "-c", SCRIPT],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    report = json.loads(next(line for line in done.stdout.splitlines() if line.startswith("{")))
    assert report["method"] == report["gui"]  # a window, not the headless client
    assert report["played"] == pytest.approx(report["duration"], rel=0.3)  # in real time
    assert report["shown"] == pytest.approx(report["final"], abs=1e-9)  # ending on the plan's last pose
    assert report["spread"] > 5  # the window shows something, not a blank
