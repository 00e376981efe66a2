"""Real solutions of the study variants: collision-free, on target, cheaper in power.

Each (scenario, variant, optimizer) is solved once with the optimiser's default
budget and seed 0; the properties the issue names are asserted on the dense grid.
"""

from __future__ import annotations

import itertools
import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import pytest

from viapoint.optimizers import SolveRequest, solve

SCENARIOS = ["paper-two-link", "paper-elbow"]
VARIANTS = ["test1", "test2", "test3"]
OPTIMIZERS = ["bfgs", "cmaes"]


def _solve(case: tuple[str, str, str]) -> dict:
    scenario, variant, optimizer = case
    return solve(SolveRequest(scenario=scenario, variant=variant, optimizer={"name": optimizer}, seed=0))


@pytest.fixture(scope="module")
def results() -> dict:
    cases = list(itertools.product(SCENARIOS, VARIANTS, OPTIMIZERS))
    with ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("spawn")) as pool:
        return dict(zip(cases, pool.map(_solve, cases), strict=True))


CASES = list(itertools.product(SCENARIOS, VARIANTS, OPTIMIZERS))


@pytest.mark.parametrize(("scenario", "variant", "optimizer"), CASES)
def test_collision_free_and_on_target(results, scenario, variant, optimizer):
    metrics = results[scenario, variant, optimizer]["metrics"]
    assert metrics["clearance_m"] >= 0, "the dense grid shows a collision"
    assert metrics["collision"] is False
    assert metrics["ee_error_m"] < 1e-3
    assert metrics["joint_limit_violation_rad"] < 1e-5  # a quadratic penalty leaves ~1e-6 rad at a limit


@pytest.mark.parametrize(("scenario", "optimizer"), list(itertools.product(SCENARIOS, OPTIMIZERS)))
def test_power_variants_lower_the_power_criterion(results, scenario, optimizer):
    for variant in ("test2", "test3"):
        result = results[scenario, variant, optimizer]
        assert result["metrics"]["power_sq_integral"] < result["initial_metrics"]["power_sq_integral"]


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_two_via_points_are_no_worse_than_one_with_bfgs(results, scenario):
    # Two via points can represent every one-via-point spline (a knot placed on it
    # changes nothing), so the optimum cannot be worse. CMA-ES at its default budget
    # does not always get there in 12 dimensions: see the closing note.
    test2 = results[scenario, "test2", "bfgs"]["objective"]
    test3 = results[scenario, "test3", "bfgs"]["objective"]
    assert test3 <= test2 * (1 + 1e-3)


def test_results_improve_on_the_initial_trajectory(results):
    for result in results.values():
        assert result["objective"] < result["initial_objective"] and result["feasible"]


def test_same_seed_same_solution(results):
    again = solve(SolveRequest(scenario="paper-elbow", variant="test2", optimizer={"name": "cmaes"}, seed=0))
    first = results["paper-elbow", "test2", "cmaes"]
    assert again["design_vector"] == first["design_vector"]
    assert again["objective"] == first["objective"]
