"""Benchmarks: targets, ECDFs and profiles from hand-made results; a real run end to end."""

from __future__ import annotations

import csv
import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from viapoint.experiments.benchmark import (
    EPSILONS,
    Run,
    motion_of,
    performance_profile,
    runs_of,
)
from viapoint.experiments.benchmark_report import _motions, ecdf, median_to_target
from viapoint.experiments.references import best_known, load_references, update_references
from viapoint.experiments.suite import load_suite


def _result(instance, optimizer, history, feasible=True, seed=0, first=None, evaluations=None):
    return {"variant": instance, "optimizer": {"name": optimizer, "options": {}}, "seed": seed,
            "feasible": feasible, "objective": history[-1][1], "history": history,
            "history_seconds": [0.01 * e for e, _ in history], "wall_time_s": 1.0,
            "evaluations": evaluations or history[-1][0], "first_feasible": first,
            "request": {"optimizer": {"name": optimizer, "options": {}}, "seed": seed, "budget": 100},
            "versions": {"viapoint": "test"}, "design_vector": [0.0]}


def test_a_target_is_reached_at_the_first_improvement_below_it_and_never_by_an_infeasible_plan():
    results = [_result("a", "x", [[1, 10.0], [40, 1.05], [90, 1.0]]),
               _result("a", "y", [[1, 10.0], [5, 0.5]], feasible=False)]
    best = best_known({}, results)
    assert best == {"a": 1.0}  # the infeasible 0.5 is no reference
    x, y = runs_of(results, {}, best)
    assert x.to_target[1e-1] == (40, pytest.approx(0.4)) and x.to_target[1e-2] == (90, pytest.approx(0.9))
    assert all(t is None for t in y.to_target.values()) and y.excess == np.inf and x.excess == 0
    assert x.family == "a" and x.to_feasible == (90, 1.0)  # feasible, never checked: counted at its end


def test_the_ecdf_counts_run_target_pairs():
    results = [_result("a", "x", [[1, 10.0], [40, 1.05], [90, 1.0]]), _result("b", "x", [[1, 2.0]])]
    runs = runs_of(results, {}, {"a": 1.0, "b": 1.0})  # b never gets within 10 %
    share = ecdf(runs, 0, np.array([1.0, 50.0, 100.0]))["x"]
    assert share.tolist() == [0.0, 1 / 8, 4 / 8]


def _run(instance, optimizer, objective, feasible=True, seconds=1.0):
    return Run(instance, "f", optimizer, 0, feasible, objective, 1.0, 10, seconds, (5, seconds) if feasible else None,
               dict.fromkeys(EPSILONS))


def test_the_performance_profile_is_dolan_and_mores():
    runs = [_run("a", "x", 1.0), _run("a", "y", 2.0), _run("b", "x", 3.0), _run("b", "y", 1.5),
            _run("c", "x", 1.0, feasible=False), _run("c", "y", 4.0)]
    profile = performance_profile(runs, lambda r: r.objective if r.feasible else np.inf, np.array([1.0, 2.0, 10.0]))
    # ratios: x (1, 2, inf), y (2, 1, 1)
    assert profile["x"].tolist() == [1 / 3, 2 / 3, 2 / 3]
    assert profile["y"].tolist() == [2 / 3, 1.0, 1.0]


def test_references_keep_the_lowest_feasible_objective(tmp_path):
    suite = load_suite("default")
    path = tmp_path / "refs.json"
    assert update_references(path, suite, [_result("a", "x", [[1, 2.0]]), _result("b", "x", [[1, 1.0]], False)]) == 1
    assert update_references(path, suite, [_result("a", "y", [[1, 3.0]])]) == 0
    assert update_references(path, suite, [_result("a", "w", [[1, 1.8]]), _result("a", "z", [[1, 1.5]], seed=4)]) == 1
    references = load_references(path)
    assert set(references) == {"a"} and references["a"]["objective"] == 1.5
    assert references["a"]["run"]["optimizer"]["name"] == "z" and references["a"]["run"]["seed"] == 4


@pytest.mark.slow  # ~15 s; make test stays under ten minutes
def test_a_benchmark_runs_resumes_and_reports(tmp_path):
    suite = tmp_path / "tiny.yaml"
    suite.write_text(yaml.safe_dump({"name": "tiny", "families": [
        {"name": "study", "scenarios": ["paper-two-link"], "variants": ["test2"]},
        {"name": "moved", "scenarios": ["paper-elbow"], "variants": ["test2"], "obstacle_spread": 0.05,
         "seeds": 2}]}))
    out = tmp_path / "out"
    command = [sys.executable, "-m", "viapoint.cli", "benchmark", str(suite), "--optimizers",
               "bfgs,random,ng:TwoPointsDE", "--budget", "400", "--seeds", "2", "--out", str(out),
               "--workers", "2", "--update-references"]
    first = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    jobs = sorted((out / "jobs").glob("*.json"))
    assert len(jobs) == 3 * (1 + 2 + 2)  # 3 instances x (bfgs once, random and ng twice)
    stamps = [p.stat().st_mtime_ns for p in jobs]
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert len(rows) == len(jobs) and {r["family"] for r in rows} == {"study", "moved"}
    assert all(float(r["path_length_rad"]) > 0 for r in rows)  # the motion columns
    durations = sorted(float(r["duration_s"]) for r in rows)
    assert durations == sorted(json.loads(p.read_text())["metrics"]["duration_s"] for p in jobs)
    references = json.loads((tmp_path / "tiny.references.json").read_text())["instances"]
    feasible = [r for r in rows if r["feasible"] == "True"]
    for name, entry in references.items():  # the reference is the best feasible run of its instance
        own = [float(r["objective"]) for r in feasible if r["instance"] == name]
        assert entry["objective"] == pytest.approx(min(own))
    for row in feasible:
        if float(row["objective"]) == references[row["instance"]]["objective"]:
            assert row["eps_0.0001_evaluations"]  # the best run reaches every target
    report = (out / "report.md").read_text()
    assert "Load average (1, 5, 15 min) before the runs:" in report  # wall times beside the machine's load
    assert "e+0" not in report  # counts as 2,000, never 2e+03
    assert "Over 2 seed(s) per instance" in report
    for figure in ("ecdf.png", "profiles.png", "families.png"):
        assert f"]({figure})" in report and (out / figure).stat().st_size > 10_000
    second = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert second.returncode == 0, second.stderr
    assert [p.stat().st_mtime_ns for p in jobs] == stamps  # resumed: nothing ran again


def test_the_median_to_a_target_counts_every_run():
    """Runs that miss a target count as never reaching it: the median is over all of them, so a
    harder target's median cannot come out below an easier one's (over the runs that reach each
    it did: 551 evaluations for eps = 0.1 but 175 for eps = 0.01)."""
    easy = [100, 300, 551, 600, 900]
    hard = [175, None, None, 200, 800]  # the fast runs reach it, the slow ones never do
    assert median_to_target(easy) == 551
    assert median_to_target(hard) == 800  # not 200, the median of the three that reach it
    assert median_to_target(hard) >= median_to_target(easy)
    assert median_to_target([None, None, 5]) is None  # fewer than half reach it
    assert median_to_target([]) is None


def test_a_runs_motion_is_its_metrics_and_the_chord_length_of_its_joint_path():
    result = _result("i", "a", [[1, 2.0]]) | {
        "metrics": {"duration_s": 2.0, "energy_J": 5.0, "clearance_m": 0.004, "power_sq_integral": float("nan")},
        "samples": {"q": [[0.0, 0.0], [3.0, 4.0], [3.0, 4.0], [0.0, 0.0]]}}
    motion = motion_of(result)
    assert motion == {"duration_s": 2.0, "energy_J": 5.0, "clearance_m": 0.004, "path_length_rad": 10.0}  # 5 + 0 + 5


def test_head_to_head_compares_only_what_both_solve():
    def run(instance, optimizer, feasible, duration, energy):
        return dataclasses.replace(_run(instance, optimizer, 1.0, feasible),
                                   motion={"duration_s": duration, "energy_J": energy})

    runs = [run("p", "a", True, 2.0, 10.0), run("p", "b", True, 1.0, 20.0),
            run("q", "a", True, 4.0, 10.0), run("q", "b", True, 1.0, 40.0),
            run("r", "a", True, 9.0, 9.0), run("r", "b", False, 1.0, 1.0)]  # r: only a solves it
    row = [line for line in _motions(runs) if line.startswith("| a | b |")][-1]  # under the header
    # duration ratios 2 and 4 (median 3), energy 0.5 and 0.25 (median 0.375); r left out
    assert row == "| a | b | 2 | 3 | 0.375 | – | – |"
