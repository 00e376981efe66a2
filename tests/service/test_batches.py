"""Batches, restarts, dying workers and Dask, against real servers."""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import statistics
import subprocess
import sys

import pytest
import yaml

from tests.service.conftest import batch_finished, wait_for
from tests.test_cli import run_cli

TWELVE = {
    "name": "twelve",
    "scenarios": ["paper-two-link", "paper-elbow"],
    "variants": [{"name": "test1"}, {"name": "test2"}],
    "optimizers": [{"name": "cmaes", "options": {"popsize": 6}}],
    "seeds": 3,
    "budget": 120,
}


def _results(client, batch: dict) -> list[dict]:
    return [client.get(f"/jobs/{row['id']}").json()["result"] for row in batch["jobs"]]


def test_batch_of_twelve_and_its_comparison_table(server_factory):
    server = server_factory("--workers", "2")
    with server.client() as client:
        response = client.post("/batches", json=TWELVE)
        assert response.status_code == 202 and response.json()["jobs"] == 12
        batch = wait_for(lambda: batch_finished(client, response.json()["id"]))
        assert batch["counts"]["succeeded"] == 12
        results = _results(client, batch)
        listed = client.get("/jobs", params={"batch": batch["id"], "limit": 200}).json()
        exported = client.get(f"/batches/{batch['id']}/jobs.csv")
        assert exported.headers["content-type"].startswith("text/csv")
        assert client.get("/batches/nothing-here/jobs.csv").status_code == 404
    csv_rows = list(csv.reader(io.StringIO(exported.text)))
    assert listed["total"] == 12
    # the comparison counted again here from the jobs' own results, not by the report's code:
    # a row per problem (scenario, variant), none pooled
    problems = sorted({(r["scenario"], r["variant"]) for r in results})
    assert sorted((row["scenario"], row["variant"]) for row in batch["comparison"]) == problems
    for row in batch["comparison"]:
        mine = [r for r in results if (r["scenario"], r["variant"]) == (row["scenario"], row["variant"])]
        assert row["optimizer"] == "cmaes" and row["jobs"] == len(mine) == 3
        assert row["success_rate"] == sum(r["status"] == "succeeded" and r["feasible"] for r in mine) / 3
        for column, key in (("median_objective", "objective"), ("median_evaluations", "evaluations"),
                            ("median_wall_time_s", "wall_time_s")):
            assert row[column] == pytest.approx(statistics.median(r[key] for r in mine), rel=1e-12), column
        best = min(r["objective"] for r in mine)
        assert row["median_excess"] == pytest.approx(statistics.median((r["objective"] - best) / best for r in mine))
        # evaluations until the best cost came within 1 % of the final one (costs are >= 0)
        reached = [next(e for e, cost in r["history"] if cost <= r["history"][-1][1] * 1.01) for r in mine]
        assert row["median_evaluations_to_1pct"] == statistics.median(reached)
    (ranked,) = batch["ranking"]
    assert ranked["optimizer"] == "cmaes" and ranked["problems"] == 4 and ranked["mean_rank"] == 1
    # the CSV: a row per job, the JSON's values, and each run's excess over its problem's best
    assert csv_rows[0] == ["id", "scenario", "variant", "optimizer", "seed", "status", "feasible", "objective",
                           "excess_over_problem_best", "evaluations", "wall_time_s", "duration_s",
                           "power_sq_integral", "attempts", "error"]
    table = [dict(zip(csv_rows[0], row, strict=True)) for row in csv_rows[1:]]
    assert [r["id"] for r in table] == [j["id"] for j in batch["jobs"]]
    for row, job in zip(table, batch["jobs"], strict=True):
        assert float(row["objective"]) == job["objective"] and row["variant"] == job["variant"]
        best = min(j["objective"] for j in batch["jobs"] if (j["scenario"], j["variant"]) ==
                   (job["scenario"], job["variant"]))
        assert float(row["excess_over_problem_best"]) == pytest.approx((job["objective"] - best) / best)
    assert [r["objective"] for r in results] == [row["objective"] for row in batch["jobs"]]


def test_the_csv_keeps_a_formula_in_a_variant_name_as_text(server_factory):
    """A variant named like a spreadsheet formula stays text in the batch's CSV."""
    server = server_factory("--workers", "1")
    formula = '=HYPERLINK("http://example.invalid","x")'
    config = {"name": "formula", "scenarios": ["paper-two-link"], "optimizers": [{"name": "random"}],
              "variants": [{"name": formula, "weights": {"time": 1, "power": 1}}], "budget": 20}
    with server.client() as client:
        response = client.post("/batches", json=config)
        assert response.status_code == 202, response.text
        batch = wait_for(lambda: batch_finished(client, response.json()["id"]))
        (row,) = list(csv.DictReader(io.StringIO(client.get(f"/batches/{batch['id']}/jobs.csv").text)))
    assert batch["jobs"][0]["variant"] == formula
    assert row["variant"] == "'" + formula


def test_bad_batches_are_rejected(server_factory):
    server = server_factory("--workers", "1")
    with server.client() as client:
        for change, field in (({"seeds": 0}, "seeds"), ({"optimizers": [{"name": "x"}]}, "optimizers"),
                              ({"scenarios": ["atlantis"]}, "scenarios")):
            response = client.post("/batches", json=TWELVE | change)
            assert response.status_code == 422 and field in str(response.json()["detail"])
        too_many = TWELVE | {"seeds": 100, "variants": [{"name": "test1"}, {"name": "test2"}, {"name": "test3"}]}
        assert client.post("/batches", json=too_many).status_code == 422
        assert client.get("/jobs").json()["total"] == 0


def test_a_batch_mixes_scenarios_whose_variants_differ_and_names_them_while_queued(server_factory):
    server = server_factory("--workers", "1")
    mixed = {"name": "mixed", "scenarios": ["paper-two-link", "iiwa-reach"],
             "variants": [{"name": "test1", "scenarios": ["paper-two-link"]},
                          {"name": "avoid", "scenarios": ["iiwa-reach"]}],
             "optimizers": [{"name": "random"}], "seeds": 2, "budget": 3}
    with server.client() as client:
        accepted = client.post("/batches", json=mixed)
        assert accepted.status_code == 202 and accepted.json()["jobs"] == 4
        rows = client.get(f"/batches/{accepted.json()['id']}").json()["jobs"]
        # each row names its problem and seed from the request, before any result exists
        assert sorted((r["scenario"], r["variant"], r["seed"]) for r in rows) == [
            ("iiwa-reach", "avoid", 0), ("iiwa-reach", "avoid", 1),
            ("paper-two-link", "test1", 0), ("paper-two-link", "test1", 1)]
        batch = wait_for(lambda: batch_finished(client, accepted.json()["id"]))
    assert {(r["scenario"], r["variant"]) for r in batch["comparison"]} == {("paper-two-link", "test1"),
                                                                              ("iiwa-reach", "avoid")}


@pytest.mark.parametrize("sig", [pytest.param(signal.SIGTERM, marks=pytest.mark.slow, id="SIGTERM"),
                                 pytest.param(signal.SIGKILL, id="SIGKILL")])
def test_restart_mid_batch_loses_nothing_and_runs_nothing_twice(server_factory, sig):
    server = server_factory("--workers", "2")
    config = TWELVE | {"seeds": 2, "budget": 1500, "optimizers": [{"name": "cmaes"}]}  # 8 jobs of ~1.5 s
    with server.client() as client:
        batch_id = client.post("/batches", json=config).json()["id"]
        wait_for(lambda: (c := client.get(f"/batches/{batch_id}").json()["counts"])["succeeded"] >= 1
                 and c["running"] >= 1, interval=0.05)
    server.restart(sig)
    with server.client() as client:
        batch = wait_for(lambda: batch_finished(client, batch_id))
        jobs = [client.get(f"/jobs/{row['id']}").json() for row in batch["jobs"]]
    print(f"restart after {signal.Signals(sig).name}: {len(jobs)} jobs, "
          f"{sum(j['status'] == 'succeeded' for j in jobs)} succeeded, completions "
          f"{[j['completions'] for j in jobs]}, attempts {[j['attempts'] for j in jobs]}")
    assert len(jobs) == 8
    assert all(job["status"] == "succeeded" for job in jobs)
    assert all(job["completions"] == 1 for job in jobs)  # one outcome taken for each
    # and each ran to its end once, as its workers report: an interrupted run never ends
    assert [job["executions"] for job in jobs] == [1] * len(jobs)
    assert any(job["attempts"] >= 2 for job in jobs)  # the interrupted ones were queued again


def test_a_killed_worker_retries_its_job_and_the_service_keeps_serving(server_factory):
    server = server_factory("--workers", "1")
    body = {"scenario": "paper-elbow", "variant": "test3", "optimizer": {"name": "cmaes"}, "budget": 500_000}
    with server.client() as client:
        job_id = client.post("/jobs", json=body).json()["id"]
        worker = wait_for(lambda: client.get(f"/jobs/{job_id}").json()["worker"])
        os.kill(worker["pid"], signal.SIGKILL)
        retried = wait_for(lambda: (j := client.get(f"/jobs/{job_id}").json())["attempts"] >= 2
                           and j["status"] == "running" and j["worker"] and j)
        assert retried["worker_deaths"] == 1 and retried["worker"]["pid"] != worker["pid"]
        assert client.get("/health").status_code == 200
        client.post(f"/jobs/{job_id}/cancel")
        small = client.post("/jobs", json={"scenario": "paper-two-link", "optimizer": {"name": "random"},
                                           "budget": 20}).json()["id"]
        done = wait_for(lambda: client.get(f"/jobs/{small}").json()["status"] == "succeeded", 120)
        assert done


@pytest.mark.slow  # ~13 s; the killed-worker retry stays in make test
def test_a_job_that_keeps_killing_its_worker_fails_with_the_reason(server_factory):
    """Two jobs on two workers; only one job's worker is killed, three times: that job fails with
    exactly three deaths, the other is never blamed (the pool breaks for both each time)."""
    server = server_factory("--workers", "2")
    body = {"scenario": "paper-elbow", "optimizer": {"name": "cmaes"}, "budget": 500_000}
    with server.client() as client:
        job_id = client.post("/jobs", json=body).json()["id"]
        other = client.post("/jobs", json=body | {"seed": 1}).json()["id"]
        for attempt in range(1, 4):
            worker = wait_for(lambda a=attempt: (j := client.get(f"/jobs/{job_id}").json())["attempts"] == a
                              and j["status"] == "running" and j["worker"])
            wait_for(lambda: client.get(f"/jobs/{other}").json()["worker"])  # both are running
            os.kill(worker["pid"], signal.SIGKILL)
        job = wait_for(lambda: (j := client.get(f"/jobs/{job_id}").json())["status"] == "failed" and j)
        assert "died 3 times" in job["error"] and job["worker_deaths"] == 3
        assert client.get(f"/jobs/{other}").json()["worker_deaths"] == 0
        client.post(f"/jobs/{other}/cancel")


@pytest.mark.slow  # ~10 s; likewise
def test_a_job_whose_worker_is_stopped_every_time_fails_after_the_attempt_cap(server_factory):
    """Issue 29, finding 8: a SIGTERM is not counted as a death (a broken pool sends it to the
    innocent workers), so a job whose worker was stopped each time was tried for ever."""
    server = server_factory("--workers", "1", env={"VIAPOINT_MAX_ATTEMPTS": "3"})
    body = {"scenario": "paper-elbow", "optimizer": {"name": "cmaes"}, "budget": 500_000}
    with server.client() as client:
        job_id = client.post("/jobs", json=body).json()["id"]
        for attempt in range(1, 4):
            worker = wait_for(lambda a=attempt: (j := client.get(f"/jobs/{job_id}").json())["attempts"] == a
                              and j["status"] == "running" and j["worker"])
            os.kill(worker["pid"], signal.SIGTERM)
        job = wait_for(lambda: (j := client.get(f"/jobs/{job_id}").json())["status"] == "failed" and j, 120)
        assert "lost on each of 3 attempts" in job["error"] and job["attempts"] == 3
        assert job["worker_deaths"] == 0


@pytest.mark.slow  # ~17 s; test_cluster.py keeps Dask in make test
def test_dask_cluster_gives_the_same_results(server_factory, tmp_path):
    config = TWELVE | {"scenarios": ["paper-elbow"], "seeds": 2}  # 4 jobs
    local = server_factory("--workers", "2")
    scheduler = subprocess.Popen(
        [sys.executable, "-c", _CLUSTER], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
    )
    try:
        address = scheduler.stdout.readline().strip()
        assert address.startswith("tcp://127.0.0.1:"), address
        remote = server_factory("--dask", address)
        outcomes = []
        for server in (local, remote):
            with server.client() as client:
                batch_id = client.post("/batches", json=config).json()["id"]
                batch = wait_for(lambda c=client, b=batch_id: batch_finished(c, b))
                assert batch["counts"]["succeeded"] == 4
                outcomes.append([r["design_vector"] for r in _results(client, batch)])
        with remote.client() as client:
            assert client.get("/health").json()["slots"] == 2
    finally:
        scheduler.terminate()
        scheduler.wait(timeout=30)
    assert outcomes[0] == outcomes[1]


_CLUSTER = """
import time
from distributed import LocalCluster
cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                       dashboard_address=None)
print(cluster.scheduler_address, flush=True)
try:
    while True:
        time.sleep(1)
finally:
    cluster.close()
"""


@pytest.mark.slow  # ~20 s; make test stays under ten minutes
def test_sweep_through_the_service_writes_the_same_outputs(server_factory, tmp_path):
    server = server_factory("--workers", "2")
    config = tmp_path / "remote.yaml"
    config.write_text(yaml.safe_dump(TWELVE | {"scenarios": ["paper-two-link"], "seeds": 1}))
    remote, local = tmp_path / "remote", tmp_path / "local"
    assert run_cli("sweep", str(config), "--service", server.url, "--out", str(remote)).returncode == 0
    assert run_cli("sweep", str(config), "--out", str(local), "--workers", "1").returncode == 0
    for out in (remote, local):
        assert (out / "report.md").is_file() and (out / "results.csv").is_file()
    names = sorted(p.name for p in (remote / "jobs").glob("*.json"))
    assert names == sorted(p.name for p in (local / "jobs").glob("*.json")) and len(names) == 2
    for name in names:
        a, b = (json.loads((out / "jobs" / name).read_text()) for out in (remote, local))
        assert a["design_vector"] == b["design_vector"]


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["pool", "dask"])
def test_a_benchmark_through_the_service_equals_the_local_one_and_resumes(server_factory, tmp_path, engine):
    cluster = None
    if engine == "dask":
        cluster = subprocess.Popen([sys.executable, "-c", _CLUSTER], stdout=subprocess.PIPE,
                                   stderr=subprocess.DEVNULL, text=True)
    try:
        server = server_factory(*(("--dask", cluster.stdout.readline().strip()) if cluster else ("--workers", "2")))
        _benchmark_through(server, tmp_path)
    finally:
        if cluster is not None:
            cluster.terminate()
            cluster.wait(timeout=30)


def _benchmark_through(server, tmp_path):
    suite = tmp_path / "tiny.yaml"
    suite.write_text(yaml.safe_dump({"name": "tiny", "families": [
        {"name": "moved", "scenarios": ["paper-two-link"], "variants": ["test2"], "goal_spread": 0.05,
         "seeds": 2}]}))
    arguments = ["benchmark", str(suite), "--optimizers", "bfgs,ng:TwoPointsDE", "--budget", "300"]
    remote, local = tmp_path / "remote", tmp_path / "local"
    assert run_cli(*arguments, "--service", server.url, "--out", str(remote)).returncode == 0
    assert run_cli(*arguments, "--out", str(local), "--workers", "1").returncode == 0
    names = sorted(p.name for p in (remote / "jobs").glob("*.json"))
    assert names == sorted(p.name for p in (local / "jobs").glob("*.json")) and len(names) == 4
    for name in names:  # inline (perturbed) scenarios, seeded: the same plans on both
        a, b = (json.loads((out / "jobs" / name).read_text()) for out in (remote, local))
        assert a["design_vector"] == b["design_vector"] and a["scenario"] == b["scenario"]
    assert (remote / "report.md").is_file() and (remote / "runs.csv").is_file()
    with server.client() as client:
        total = client.get("/jobs").json()["total"]
        (remote / "jobs" / names[0]).unlink()  # one result lost locally: fetched again, not run again
        assert run_cli(*arguments, "--service", server.url, "--out", str(remote)).returncode == 0
        assert client.get("/jobs").json()["total"] == total == 4
    assert (remote / "jobs" / names[0]).is_file()
