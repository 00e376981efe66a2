"""Non-finite numbers never reach the store: one such request once broke every listing
(issue: "one request breaks the listings for everyone"). Against a real server."""

from __future__ import annotations

import json

import pytest

POISON = [
    ({"scenario": "paper-two-link", "optimizer": {"name": "cmaes", "options": {"tolfun": 1e400}}, "budget": 20},
     "tolfun"),
    ({"scenario": "paper-two-link", "optimizer": {"name": "bfgs", "options": {"gtol": 1e400}}}, "gtol"),
    ({"scenario": "paper-two-link", "optimizer": {"name": "lbfgsb", "options": {"gtol": 1e400}}}, "gtol"),
    ({"scenario": "paper-two-link", "optimizer": {"name": "nelder-mead", "options": {"xatol": 1e400}}}, "xatol"),
    ({"scenario": "paper-two-link", "optimizer": {"name": "nelder-mead", "options": {"fatol": 1e400}}}, "fatol"),
]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    from tests.service.conftest import Server

    server = Server(tmp_path_factory.mktemp("poison") / "jobs.db", "--workers", "1")
    yield server
    server.stop()


@pytest.mark.parametrize(("body", "option"), POISON, ids=[f"{b['optimizer']['name']}-{o}" for b, o in POISON])
def test_an_infinite_option_is_refused_and_the_listings_keep_working(server, body, option):
    with server.client() as client:
        answer = client.post("/jobs", content=json.dumps(body), headers={"Content-Type": "application/json"})
        assert answer.status_code == 422, answer.text
        assert option in answer.text
        assert client.get("/jobs").status_code == 200


def test_infinity_in_a_batch_is_refused_and_the_batch_listing_keeps_working(server):
    batch = ('{"name": "poison", "scenarios": ["paper-two-link"], "variants": [{"name": "test1"}], '
             '"optimizers": [{"name": "cmaes", "options": {"tolfun": Infinity}}], "seeds": 1, "budget": 20}')
    with server.client() as client:
        answer = client.post("/batches", content=batch, headers={"Content-Type": "application/json"})
        assert answer.status_code == 422, answer.text
        assert "tolfun" in answer.text
        good = client.post("/jobs", json={"scenario": "paper-two-link", "optimizer": {"name": "random"}, "budget": 5})
        assert good.status_code == 202
        for path in ("/jobs", "/batches", f"/jobs/{good.json()['id']}"):
            assert client.get(path).status_code == 200, path


def test_the_store_itself_refuses_a_non_finite_request(tmp_path):
    """The last line of defence: whatever a route let through, no Infinity is written."""
    from viapoint.service.store import JobStore

    store = JobStore(str(tmp_path / "jobs.db"))
    try:
        with pytest.raises(ValueError):
            store.add_job({"scenario": "paper-two-link", "optimizer": {"name": "cmaes", "options": {"tolfun": 1e400}}})
        assert store.jobs() == ([], 0)
    finally:
        store.close()
