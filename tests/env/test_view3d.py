"""The 3-D view: shapes where Bullet has them, the whole motion in the page, and the command."""

from __future__ import annotations

import base64
import json
import re
import signal
import subprocess
import sys

import httpx
import numpy as np
import pytest
import umsgpack

from tests.test_cli import run_cli
from viapoint.env import Problem
from viapoint.env.motion.view3d import FRAME_RATE, _link_frames, _pose, scene_commands, standalone_html


def _commands(page: str) -> list[dict]:
    packed = json.loads(re.search(r"for \(const packed of (\[.*?\])\)", page, re.S).group(1))
    return [umsgpack.unpackb(base64.b64decode(p)) for p in packed]


def _obj_vertices(path: str) -> np.ndarray:
    with open(path, encoding="utf-8", errors="replace") as handle:
        return np.array([[float(v) for v in line.split()[1:4]] for line in handle if line.startswith("v ")])


def test_each_shape_sits_where_bullet_has_it():
    """At a random configuration, every Panda link mesh (its vertices read from the OBJ file here)
    placed by the view's transforms has the centre of the box PyBullet reports for that link."""
    problem = Problem("panda-shelf", variant="avoid")
    try:
        scene, client = problem.scene, problem.scene.client
        low, high = scene.joint_limits.T
        q = np.random.default_rng(3).uniform(low, high)
        frames = _link_frames(scene, q)
        checked = 0
        for link in range(-1, client.getNumJoints(scene.body)):
            for shape in client.getCollisionShapeData(scene.body, link):
                vertices = _obj_vertices(shape[4].decode())
                placed = frames[link + 1] @ _pose(shape[5], shape[6])
                centre = (vertices.min(axis=0) + vertices.max(axis=0)) / 2
                bullet_low, bullet_high = np.array(client.getAABB(scene.body, link))
                np.testing.assert_allclose(placed[:3, :3] @ centre + placed[:3, 3], (bullet_low + bullet_high) / 2,
                                           atol=1e-4)
                checked += 1
        assert checked == 11  # base, seven links, hand, two fingers
    finally:
        problem.close()


def test_the_page_holds_the_scene_and_the_whole_motion():
    problem = Problem("paper-elbow", variant="test3")
    try:
        x = problem.initial_x
        page = standalone_html(problem, x, "a <title>")
        assert "MeshCat.Viewer" in page and "<title>a &lt;title&gt;</title>" in page
        assert "http://" not in page.split("<script>", 1)[0] and 'src="http' not in page  # nothing fetched
        sent = _commands(page)
        kinds = [c["type"] for c in sent]
        assert kinds.count("set_animation") == 1
        objects = [c["path"] for c in sent if c["type"] == "set_object"]
        links = problem.scene.client.getNumJoints(problem.scene.body)
        assert sum(p.startswith("/meshcat/robot/") for p in objects) >= links
        assert sum(p.startswith("/meshcat/obstacles/") for p in objects) == len(problem.scene.obstacles)
        spline = problem.spline(x)
        duration = float(spline.knot_times[-1])
        end_q = spline.sample(np.array([duration])).q[0]
        # the goal frame stands on the goal, the tool path ends at the end effector's final place
        goal = next(c for c in sent if c["type"] == "set_transform" and c["path"] == "/meshcat/goal")
        np.testing.assert_allclose(np.reshape(goal["matrix"], (4, 4)).T[:3, 3], problem.goal)
        path = next(c for c in sent if c["path"] == "/meshcat/tool_path")["object"]["geometries"][0]
        points = np.frombuffer(path["data"]["attributes"]["position"]["array"].data, dtype=np.float32)
        np.testing.assert_allclose(points.reshape(-1, 3)[-1], problem.scene.end_effector(end_q), atol=1e-5)
        # the animation plays in real time and its last frame is the plan's final pose, per link
        (animation,) = (c for c in sent if c["type"] == "set_animation")
        tracks = {a["path"]: a["clip"] for a in animation["animations"]}
        client, body = problem.scene.client, problem.scene.body
        problem.scene.set_configuration(end_q)
        for link in range(links):
            clip = tracks[f"/meshcat/robot/link{link + 1}"]
            keys = next(t for t in clip["tracks"] if t["name"] == ".position")["keys"]
            assert len(keys) == int(np.ceil(duration * FRAME_RATE)) + 1
            assert keys[-1]["time"] / clip["fps"] == pytest.approx(duration)
            state = client.getLinkState(body, link, computeForwardKinematics=True)
            np.testing.assert_allclose(keys[-1]["value"], state[0], atol=1e-9)
    finally:
        problem.close()


def test_every_shipped_robot_draws(tmp_path):
    for name in ("iiwa-reach", "paper-two-link"):
        problem = Problem(name)
        try:
            shapes = [c for c in scene_commands(problem, problem.initial_x) if c.lower()["type"] == "set_object"]
            assert len(shapes) > problem.scene.client.getNumJoints(problem.scene.body)
        finally:
            problem.close()


@pytest.fixture(scope="module")
def result_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("view") / "plan.json"
    solved = run_cli("solve", "--scenario", "paper-two-link", "--variant", "test1", "--optimizer", "random",
                     "--budget", "20", "--out", str(out))
    assert solved.returncode == 0, solved.stderr
    return out


def test_view_writes_one_page_and_refuses_a_bad_path(result_file, tmp_path):
    page = tmp_path / "plan.html"
    done = run_cli("view", str(result_file), "--html", str(page))
    assert done.returncode == 0, done.stderr
    assert f"3-D view: {page}" in done.stdout and len(_commands(page.read_text(encoding="utf-8"))) > 4
    refused = run_cli("view", str(result_file), "--html", str(tmp_path / "plan.png"))
    assert refused.returncode == 2 and "--html: must end in .html" in refused.stderr
    refused = run_cli("view", str(result_file), "--for", "-1")
    assert refused.returncode == 2 and "--for:" in refused.stderr


def test_view_serves_the_scene_from_meshcat_and_stops_on_sigterm(result_file):
    process = subprocess.Popen([sys.executable, "-m", "viapoint.cli", "view", str(result_file), "--for", "120"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = process.stdout.readline()
        url = re.search(r"http://127\.0\.0\.1:\d+/static/", line).group(0)
        assert "MeshCat.Viewer" in httpx.get(url, timeout=10).text
        assert httpx.get(url + "main.min.js", timeout=10).status_code == 200
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=20) == 0
        with pytest.raises(httpx.ConnectError):  # the server went with it
            httpx.get(url, timeout=5)
    finally:
        process.kill()
        process.wait()


def test_the_server_holds_every_object_sent():
    from viapoint.viewer import served

    problem = Problem("paper-two-link", variant="test1")
    try:
        sent = scene_commands(problem, problem.initial_x)
    finally:
        problem.close()
    with served(sent) as visualizer:
        url = visualizer.url()
        scene = visualizer.static_html()  # the scene as the server holds it
    objects = sum(c.lower()["type"] == "set_object" for c in sent)
    assert scene.count("fetch(\"data:application/octet-binary") >= objects + 1  # each object, the animation
    with pytest.raises(httpx.ConnectError):  # stopped with the block
        httpx.get(url, timeout=5)
