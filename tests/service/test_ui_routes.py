"""What the dashboard reads: its own files, the batch list and one event stream for many jobs."""

from __future__ import annotations

import json

import httpx
import pytest

from tests.service.conftest import batch_finished, wait_for


@pytest.fixture
def server(server_factory):
    return server_factory("--workers", "2")


def test_the_page_and_its_files_load_without_the_key(server_factory):
    server = server_factory("--workers", "1", "--api-key", "ui-test-key")
    with server.client() as client:
        root = client.get("/", follow_redirects=False)
        assert root.status_code == 307 and root.headers["location"] == "/ui"
        page = client.get("/ui")
        assert page.status_code == 200 and "<script src=\"/ui/app.js\"></script>" in page.text
        assert client.get("/ui/app.js").headers["content-type"].startswith("text/javascript")
        assert client.get("/ui/style.css").headers["content-type"].startswith("text/css")
        for name in ("index.html", "..%2Fapp.py", "secret.txt"):
            assert client.get(f"/ui/{name}").status_code == 404
        assert client.get("/jobs").status_code == 401  # the data still needs the key
        assert client.get("/health").json()["api_key_required"] is True


def test_batches_are_listed_newest_first_with_their_counts(server):
    body = {"name": "listed", "scenarios": ["paper-two-link"], "variants": [{"name": "test2"}],
            "optimizers": [{"name": "random"}], "seeds": 2, "budget": 50}
    with server.client() as client:
        first = client.post("/batches", json=body).json()["id"]
        second = client.post("/batches", json=body | {"name": "second"}).json()["id"]
        wait_for(lambda: batch_finished(client, second) and batch_finished(client, first), timeout=120)
        listing = client.get("/batches", params={"limit": 2}).json()
        batch = client.get(f"/batches/{second}").json()
    assert [b["id"] for b in listing["items"]] == [second, first] and listing["total"] >= 2
    assert listing["items"][0]["name"] == "second" and listing["items"][0]["counts"]["succeeded"] == 2
    row = batch["jobs"][0]
    with server.client() as client:
        result = client.get(f"/jobs/{row['id']}").json()["result"]
    # the batch's row is its job's result, read back independently
    assert row["feasible"] is result["feasible"] and row["objective"] == result["objective"]
    assert row["duration_s"] == result["metrics"]["duration_s"] > 0
    assert row["power_sq_integral"] == result["metrics"]["power_sq_integral"] > 0
    assert row["history"] and row["history"][-1][0] <= row["evaluations"]


def test_one_stream_follows_several_jobs_until_all_have_ended(server):
    body = {"scenario": "paper-two-link", "variant": "test2", "optimizer": {"name": "random"}, "budget": 400}
    with server.client() as client:
        ids = [client.post("/jobs", json=body | {"seed": s}).json()["id"] for s in range(2)]
    events = []
    with httpx.stream("GET", f"{server.url}/events", params={"jobs": ",".join([*ids, "0" * 32])},
                      timeout=120) as response:
        assert response.status_code == 200
        for line in response.iter_lines():
            if line.startswith("data: "):
                events.append(json.loads(line.removeprefix("data: ")))
    last = {event["id"]: event["status"] for event in events}
    assert last == {ids[0]: "succeeded", ids[1]: "succeeded", "0" * 32: "gone"}
    for bad in (",", "", "../x", ",".join(["ab"] * 201)):
        assert httpx.get(f"{server.url}/events", params={"jobs": bad}).status_code == 422
