"""Jobs over HTTP against a real server: results, events, outputs, validation, access."""

from __future__ import annotations

import csv
import io

import imageio.v3 as iio
import numpy as np
import pytest

from tests.service.conftest import follow_events, wait_for
from viapoint.optimizers import SolveRequest, solve


@pytest.fixture
def server(server_factory):
    return server_factory("--workers", "2")


@pytest.mark.parametrize("scenario", ["paper-two-link", pytest.param("paper-elbow", marks=pytest.mark.slow)])
def test_job_result_equals_a_direct_solve(server, scenario):
    body = {"scenario": scenario, "variant": "test2", "optimizer": {"name": "cmaes"}, "seed": 3, "budget": 300}
    with server.client() as client:
        response = client.post("/jobs", json=body)
        assert response.status_code == 202
        job_id = response.json()["id"]
        events = follow_events(server, job_id)
        states = [data["status"] for name, data in events if name == "state"]
        assert states[-1] == "succeeded"
        job = client.get(f"/jobs/{job_id}").json()
        table = client.get(f"/jobs/{job_id}/trajectory.csv")
        figure = client.get(f"/jobs/{job_id}/figure.png")
        animation = client.get(f"/jobs/{job_id}/animation.gif")
        view = client.get(f"/jobs/{job_id}/view.html")
        simulation = client.post(f"/jobs/{job_id}/simulate")
    direct = solve(SolveRequest.model_validate(body))
    assert job["status"] == "succeeded" and job["completions"] == 1
    assert job["result"]["design_vector"] == direct["design_vector"]
    assert job["result"]["objective"] == direct["objective"]
    assert job["result"]["evaluations"] == 300
    rows = list(csv.reader(io.StringIO(table.text)))
    assert table.headers["content-type"].startswith("text/csv")
    assert rows[0][:3] == ["t", "q1", "q2"] and len(rows) == 51
    assert figure.headers["content-type"] == "image/png" and figure.content[:8] == b"\x89PNG\r\n\x1a\n"
    assert animation.headers["content-type"] == "image/gif" and animation.content[:6] == b"GIF89a"
    assert view.headers["content-type"].startswith("text/html") and "MeshCat.Viewer" in view.text
    # the page's scripts run, but never as the service's origin, even opened on its own
    assert view.headers["content-security-policy"].startswith("sandbox allow-scripts;")
    assert simulation.status_code == 200
    tracked = simulation.json()["feed_forward_and_pd"]
    assert max(tracked["max_error_rad"]) < 1e-3 and "first_contact_s" in tracked  # the README's claim
    frames = iio.imread(animation.content, index=None, extension=".gif")
    assert frames.shape[0] == 48 and frames[0].std() > 1 and np.abs(frames[0] - frames[-1]).mean() > 0.1  # it moves


def test_a_job_exports_its_trajectory_as_the_cli_does(server, tmp_path):
    """GET /jobs/{id}/export equals ``viapoint export`` of the same result, byte for byte, in
    both formats and both timings; a rate out of range or too many numbers is 422 naming it."""
    import json

    from tests.test_cli import run_cli

    body = {"scenario": "paper-two-link", "variant": "test1-limits", "optimizer": {"name": "bfgs"}, "budget": 200}
    with server.client() as client:
        job_id = client.post("/jobs", json=body).json()["id"]
        assert [d["status"] for n, d in follow_events(server, job_id) if n == "state"][-1] == "succeeded"
        result = tmp_path / "result.json"
        result.write_text(json.dumps(client.get(f"/jobs/{job_id}").json()["result"]))
        for kind, timing in (("csv", "planned"), ("json", "retimed")):
            served = client.get(f"/jobs/{job_id}/export", params={"rate": 200, "format": kind, "timing": timing})
            assert served.status_code == 200, served.text
            assert served.headers["content-type"].startswith("text/csv" if kind == "csv" else "application/json")
            out = tmp_path / f"cli.{kind}"
            done = run_cli("export", str(result), "--rate", "200", "--format", kind, "--timing", timing,
                           "--out", str(out))
            assert done.returncode == 0, done.stderr
            assert served.content == out.read_bytes()
        for params, field in (({"rate": 0}, "rate"), ({"rate": "nan"}, "rate"), ({"format": "xml"}, "format"),
                              ({"rate": 20000}, "rate")):  # 20 kHz over ~11 s of two joints: too many numbers
            refused = client.get(f"/jobs/{job_id}/export", params=params)
            assert refused.status_code == 422 and field in refused.text, refused.text
        robot = client.get(f"/jobs/{job_id}/robot.urdf")
    # the model the result was planned with, as its provenance names it, and PyBullet loads it
    import hashlib

    import pybullet

    assert robot.status_code == 200 and robot.headers["content-type"].startswith("application/xml")
    assert hashlib.sha256(robot.content).hexdigest() == json.loads(result.read_text())["provenance"]["robot"][
        "urdf_sha256"]
    urdf = tmp_path / "robot.urdf"
    urdf.write_bytes(robot.content)
    client_id = pybullet.connect(pybullet.DIRECT)
    try:
        body_id = pybullet.loadURDF(str(urdf), physicsClientId=client_id)
        assert pybullet.getNumJoints(body_id, physicsClientId=client_id) >= 2
    finally:
        pybullet.disconnect(client_id)


def test_a_running_job_deleted_is_gone_at_once(server):
    """DELETE on a running job answers ``deleting`` (its worker lets go at its next report),
    and from then on the job is not there to read: 404, as for any deleted resource."""
    body = {"scenario": "paper-two-link", "variant": "test2", "optimizer": {"name": "random"}, "budget": 1_000_000,
            "samples": 1000}
    with server.client() as client:
        job_id = client.post("/jobs", json=body).json()["id"]
        wait_for(lambda: client.get(f"/jobs/{job_id}").json()["status"] == "running", timeout=60)
        assert client.delete(f"/jobs/{job_id}").json()["status"] == "deleting"
        assert client.get(f"/jobs/{job_id}").status_code == 404
        assert client.get(f"/jobs/{job_id}/trajectory.csv").status_code == 404
        listed = client.get("/jobs", params={"optimizer": "random", "status": "running"}).json()["items"]
        assert job_id not in [item["id"] for item in listed]


def test_progress_events_while_running(server):
    body = {"scenario": "paper-elbow", "variant": "test3", "optimizer": {"name": "cmaes"}, "budget": 2500}
    with server.client() as client:
        job_id = client.post("/jobs", json=body).json()["id"]
    events = follow_events(server, job_id)
    progress = [data for name, data in events if name == "progress"]
    assert [d["status"] for n, d in events if n == "state"][-1] == "succeeded"
    assert len(progress) >= 2
    evaluations = [p["evaluations"] for p in progress]
    assert evaluations == sorted(evaluations) and evaluations[-1] > 0
    reported = [p for p in progress if p["iteration"] > 0]  # the attempt's first report precedes any stage
    assert reported and {p["stage"] for p in reported} <= {"warm start (obstacle-free)", "main"}
    assert all(0 < p["stage_share"] <= 1 for p in reported)


def test_a_warm_worker_gives_the_result_a_cold_one_gives(server_factory):
    """One worker: the second of two equal jobs runs on the problem the first built; its result is the same."""
    server = server_factory("--workers", "1")
    body = {"scenario": "paper-elbow", "variant": "test2", "optimizer": {"name": "bfgs"}}
    results = []
    with server.client() as client:
        for _ in range(2):
            job_id = client.post("/jobs", json=body).json()["id"]
            job = wait_for(lambda job_id=job_id: (j := client.get(f"/jobs/{job_id}").json())["status"] == "succeeded"
                           and j, 120)
            results.append(job["result"])
    cold, warm = results
    assert warm["design_vector"] == cold["design_vector"] and warm["history"] == cold["history"]
    assert warm["metrics"] == cold["metrics"]


def test_cancel_a_running_job(server):
    body = {"scenario": "paper-elbow", "variant": "test3", "optimizer": {"name": "cmaes"}, "budget": 500_000}
    with server.client() as client:
        job_id = client.post("/jobs", json=body).json()["id"]
        # a few generations in: before the stage has a plan the full cost likes better, a cancel
        # keeps the start (on a loaded machine the first reports come a generation or two in)
        progress = wait_for(lambda: (p := client.get(f"/jobs/{job_id}").json()["progress"] or {})
                            .get("evaluations", 0) >= 500 and p)
        assert client.post(f"/jobs/{job_id}/cancel").status_code == 202
        job = wait_for(lambda: (j := client.get(f"/jobs/{job_id}").json())["status"] == "cancelled" and j, 60)
    # 200,000 evaluations of obstacle-free warm start: the cancel lands in it
    assert progress["stage"] == "warm start (obstacle-free)" and progress["stage_share"] == 0.4
    assert progress["stage_best"] < progress["best_objective"]  # the stage's own score, free of the collision
    assert job["error"] == "cancelled while running"
    result = job["result"]
    assert result["status"] == "cancelled"
    # the stage's plan is kept, not the colliding start (cost 1450)
    assert result["objective"] < result["initial_objective"] / 100


def test_time_limit(server_factory):
    server = server_factory("--workers", "1", env={"VIAPOINT_JOB_TIME_LIMIT": "1.5"})
    body = {"scenario": "paper-two-link", "optimizer": {"name": "cmaes"}, "budget": 500_000}
    with server.client() as client:
        job_id = client.post("/jobs", json=body).json()["id"]
        job = wait_for(lambda: (j := client.get(f"/jobs/{job_id}").json())["status"] == "failed" and j, 60)
    assert "time limit" in job["error"]


def test_listing_filters_and_paginates(server):
    with server.client() as client:
        for seed in range(3):
            client.post("/jobs", json={"scenario": "paper-two-link", "optimizer": {"name": "random"},
                                       "seed": seed, "budget": 20})
        client.post("/jobs", json={"scenario": "paper-elbow", "optimizer": {"name": "random"}, "budget": 20})
        page = client.get("/jobs", params={"scenario": "paper-two-link", "limit": 2}).json()
        rest = client.get("/jobs", params={"scenario": "paper-two-link", "limit": 2, "offset": 2}).json()
        assert page["total"] == 3 and len(page["items"]) == 2 and len(rest["items"]) == 1
        # oldest first by default; newest first on request (the dashboard's order), the same jobs
        assert [j["seed"] for j in page["items"] + rest["items"]] == [0, 1, 2]
        newest = client.get("/jobs", params={"scenario": "paper-two-link", "order": "newest"}).json()
        assert [j["seed"] for j in newest["items"]] == [2, 1, 0]
        assert client.get("/jobs", params={"order": "sideways"}).status_code == 422
        # a finished job's row carries its result's evaluation count (its progress is its last report)
        done = wait_for(lambda: (rows := client.get("/jobs", params={"scenario": "paper-elbow"}).json()["items"])
                        and rows[0]["status"] == "succeeded" and rows[0], 60)
        assert done["evaluations"] == client.get(f"/jobs/{done['id']}").json()["result"]["evaluations"] == 20
        assert client.get("/jobs", params={"optimizer": "bfgs"}).json()["total"] == 0
        assert client.get("/jobs", params={"status": "exploded"}).status_code == 422


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"scenario": "atlantis"}, "scenario"),
        ({"scenario": "../../etc/passwd"}, "scenario"),
        ({"scenario": "paper-two-link", "variant": "test9"}, "variant"),
        ({"scenario": "paper-two-link", "via_points": 50}, "via_points"),
        ({"scenario": "paper-two-link", "samples": 2}, "samples"),
        ({"scenario": "paper-two-link", "weights": {"comfort": 1}}, "weights"),
        ({"scenario": "paper-two-link", "optimizer": {"name": "annealing"}}, "optimizer"),
        ({"scenario": "paper-two-link", "optimizer": {"name": "cmaes", "options": {"popsize": 0}}}, "optimizer"),
        ({"scenario": "paper-two-link", "seed": -1}, "seed"),
        ({"scenario": {"name": "x"}}, "scenario"),
        ({"scenario": "paper-two-link", "budget": 0}, "budget"),
    ],
)
def test_bad_requests_get_422_naming_the_field(refusing_server, body, field):
    with refusing_server.client() as client:
        response = client.post("/jobs", json=body)
        assert response.status_code == 422, response.text
        assert field in str(response.json()["detail"])
        assert client.get("/jobs").json()["total"] == 0  # nothing stored


def test_unknown_ids_are_404_and_oversized_bodies_413(refusing_server):
    with refusing_server.client() as client:
        for path in ("/jobs/nope", "/jobs/nope/events", "/jobs/nope/trajectory.csv", "/batches/nope"):
            assert client.get(path).status_code == 404, path
        assert client.post("/jobs/nope/cancel").status_code == 404
        huge = {"scenario": "paper-two-link", "label": "x" * 100, "weights": {"time": 1.0}}
        response = client.post("/jobs", content=b" " * 2_000_000 + str(huge).encode(),
                               headers={"content-type": "application/json"})
        assert response.status_code == 413


def test_idempotency_key_gives_one_job(server):
    body = {"scenario": "paper-two-link", "optimizer": {"name": "random"}, "budget": 10}
    with server.client() as client:
        first = client.post("/jobs", json=body, headers={"Idempotency-Key": "abc-1"})
        again = client.post("/jobs", json=body, headers={"Idempotency-Key": "abc-1"})
        other = client.post("/jobs", json=body, headers={"Idempotency-Key": "abc-2"})
        assert first.status_code == 202 and again.status_code == 200
        assert first.json()["id"] == again.json()["id"] != other.json()["id"]
        changed = client.post("/jobs", json=body | {"seed": 9}, headers={"Idempotency-Key": "abc-1"})
        assert changed.status_code == 409  # the same key with another body
        assert client.post("/jobs", json=body, headers={"Idempotency-Key": ""}).status_code == 422
        assert client.get("/jobs").json()["total"] == 2


def test_concurrent_submissions_each_stored_once(server):
    """Submissions arriving together are committed in groups: every 202 is its own job, and
    one Idempotency-Key sent many times at once still gives one job."""
    from concurrent.futures import ThreadPoolExecutor

    body = {"scenario": "paper-two-link", "optimizer": {"name": "random"}, "budget": 5}

    def post(keyed: bool):
        with server.client() as client:
            return client.post("/jobs", json=body, headers={"Idempotency-Key": "same"} if keyed else {})

    with ThreadPoolExecutor(16) as pool:
        responses = list(pool.map(post, [i % 4 == 0 for i in range(48)]))
    keyed = [r for i, r in enumerate(responses) if i % 4 == 0]
    plain = [r for i, r in enumerate(responses) if i % 4]
    assert all(r.status_code == 202 for r in plain) and len({r.json()["id"] for r in plain}) == len(plain)
    assert sorted(r.status_code for r in keyed) == [200] * (len(keyed) - 1) + [202]
    assert len({r.json()["id"] for r in keyed}) == 1
    with server.client() as client:
        assert client.get("/jobs").json()["total"] == len(plain) + 1


def test_api_key_guards_every_route_but_health(server_factory):
    server = server_factory("--workers", "1", env={"VIAPOINT_API_KEY": "s3cret"})
    body = {"scenario": "paper-two-link", "optimizer": {"name": "random"}, "budget": 10}
    with server.client() as anonymous, server.client(**{"X-API-Key": "s3cret"}) as trusted:
        assert anonymous.post("/jobs", json=body).status_code == 401
        assert anonymous.post("/batches", json={}).status_code == 401
        assert server.client(**{"X-API-Key": "wrong"}).post("/jobs", json=body).status_code == 401
        job_id = trusted.post("/jobs", json=body).json()["id"]
        assert anonymous.post(f"/jobs/{job_id}/cancel").status_code == 401
        assert anonymous.get("/jobs").status_code == 401  # reads are guarded too
        assert anonymous.get(f"/jobs/{job_id}").status_code == 401
        assert trusted.get(f"/jobs/{job_id}").status_code == 200
        assert anonymous.get("/health").status_code == 200
