"""The service's edge against a real server (issue 29, findings 3, 4 and 10): cross-site
requests, rebound Host names, slow bodies, and bodies that are not JSON text."""

from __future__ import annotations

import socket
import time

import pytest

BATCH = {"name": "x", "scenarios": ["paper-two-link"], "variants": [{"name": "test2"}],
         "optimizers": [{"name": "random"}], "seeds": 3, "budget": 20}


@pytest.fixture
def server(server_factory):
    return server_factory(env={"VIAPOINT_BODY_TIMEOUT": "2"})


def test_a_cross_site_text_body_creates_nothing(server):
    """What a page on another origin can send without a CORS preflight: text/plain, a form."""
    import json

    with server.client() as client:
        for content_type in ("text/plain", "application/x-www-form-urlencoded", "multipart/form-data; boundary=x"):
            for path in ("/batches", "/jobs"):
                response = client.post(path, content=json.dumps(BATCH if path == "/batches" else
                                                                {"scenario": "paper-two-link"}),
                                       headers={"Content-Type": content_type})
                assert response.status_code == 415, (path, content_type, response.text)
        assert client.get("/batches").json()["total"] == 0
        assert client.get("/jobs").json()["total"] == 0
        assert client.post("/batches", json=BATCH).status_code == 202  # JSON as JSON still works


def test_a_rebound_host_name_is_refused(server):
    with server.client() as client:
        assert client.get("/jobs", headers={"Host": "attacker.example:18108"}).status_code == 400
        assert client.get("/jobs", headers={"Host": f"localhost:{server.port}"}).status_code == 200
        assert client.get("/jobs", headers={"Host": f"[::1]:{server.port}"}).status_code == 200


def test_a_named_host_is_allowed(server_factory):
    server = server_factory(env={"VIAPOINT_ALLOWED_HOSTS": "planner.lab.example"})
    with server.client() as client:
        assert client.get("/jobs", headers={"Host": "planner.lab.example:80"}).status_code == 200
        assert client.get("/jobs", headers={"Host": "other.example"}).status_code == 400


def _raw(server, head: bytes, body: bytes, pause: float = 0.0) -> bytes:
    with socket.create_connection(("127.0.0.1", server.port), timeout=30) as connection:
        connection.sendall(head + body)
        time.sleep(pause)
        return connection.recv(65536)


def test_a_trickled_body_is_cut_off(server):
    """950 bytes of a declared 999,999, then nothing: a 408 after the body timeout (2 s here), not
    a buffer held for as long as the client likes."""
    head = (f"POST /jobs HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nContent-Type: application/json\r\n"
            "Content-Length: 999999\r\n\r\n").encode()
    started = time.monotonic()
    answer = _raw(server, head, b" " * 950)
    assert answer.startswith(b"HTTP/1.1 408"), answer[:200]
    assert 1.5 < time.monotonic() - started < 20


@pytest.mark.parametrize(("body", "reason"), [
    (b'{"scenario": "paper-two-link", "label": "ab', "not valid JSON"),
    (b'{"scenario": "paper-two-\xff\xfelink"}', "not UTF-8"),
    (b"[" * 100_000, "nested too deeply"),
    (b'{"scenario": "paper-two-link", "label": "\\ud800"}', "lone UTF-16 surrogate"),
    (b'{"scenario": "paper-two-link", "weights": {"\\udfff": 1}}', "lone UTF-16 surrogate"),
])
def test_bodies_that_are_not_json_text_are_400_on_every_route(server, body, reason):
    with server.client() as client:
        for path in ("/jobs", "/batches"):
            response = client.post(path, content=body, headers={"Content-Type": "application/json"})
            assert response.status_code == 400, (path, response.text)
            assert reason in response.json()["detail"]


def test_long_names_are_refused_at_submission(server):
    """Issue 29, finding 6: a 100,000-character scenario name went into every listing and a
    30 s figure title."""
    scenario = {"name": "n" * 100_000, "robot": "two-link-planar", "start": {"configuration": [0.0, 0.5]},
                "goal": [0.0, 1.99, 0.0], "reference_duration": 5.0}
    with server.client() as client:
        response = client.post("/jobs", json={"scenario": scenario})
        assert response.status_code == 422 and "at most 100 characters" in response.text
        assert client.get("/jobs").json()["total"] == 0


@pytest.mark.parametrize("label", ["$\\undefinedmacro$", "$" + "x^{" * 48 + "y" + "}" * 48 + "$"])
def test_labels_are_text_in_figures_never_mathtext(server, label):
    """Issue 29, finding 9: a label between dollar signs went through matplotlib's mathtext (500)."""
    from tests.service.conftest import wait_for

    body = {"scenario": "paper-two-link", "optimizer": {"name": "random"}, "budget": 10, "label": label}
    with server.client() as client:
        job = client.post("/jobs", json=body).json()["id"]
        wait_for(lambda: client.get(f"/jobs/{job}").json()["status"] == "succeeded", timeout=120)
        figure = client.get(f"/jobs/{job}/figure.png")
        assert figure.status_code == 200 and figure.content.startswith(b"\x89PNG")


def test_an_inline_scenario_too_big_to_plan_at_submission_is_refused(server):
    """Issue 29, finding 5: a 5 KB job (a 12-joint DH arm, 5,000 samples, dense factor 100,
    oversampling 50, 64 obstacles, 20 via points) took the API process 30 s and 200 MB to plan."""
    dh = [[0.3, 0.0, 0.0]] * 12
    scenario = {"name": "heavy", "robot": {"dh": dh, "masses": [1.0] * 12, "inertia_radius": 0.05,
                                           "joint_limits": [[-3.0, 3.0]] * 12},
                "start": {"configuration": [0.1] * 12}, "goal": [2.0, 1.0, 0.0], "reference_duration": 5.0,
                "samples": 5000, "dense_factor": 100, "collision_oversampling": 50,
                "obstacles": [{"type": "point", "position": [0.5 + 0.01 * i, 3.0, 0.0]} for i in range(64)]}
    with server.client() as client:
        started = time.monotonic()
        response = client.post("/jobs", json={"scenario": scenario, "via_points": 20})
        assert response.status_code == 422, response.text
        assert response.json()["detail"][0]["loc"] == ["body", "scenario", "dense_factor"]
        assert "an inline scenario may have 20001" in response.text
        assert time.monotonic() - started < 20  # refused by counting, not after planning (30 s before)
        assert client.get("/jobs").json()["total"] == 0
