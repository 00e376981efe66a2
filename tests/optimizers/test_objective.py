"""The objective every optimiser sees: failures are scored, never raised; budgets hold."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from viapoint.env import INFEASIBLE_COST, Problem
from viapoint.optimizers import Objective, Stop, minimize, safe_costs, validate_options
from viapoint.optimizers.objective import MAIN_STAGE
from viapoint.optimizers.registry import WARM_STAGE


class FlakyProblem(Problem):
    """A real problem with injected faults: of every three batch calls one raises and
    one gives NaN for its first candidate."""

    calls = 0

    def evaluate_batch(self, X, *args, **kwargs):
        type(self).calls += 1
        if self.calls % 3 == 1:
            raise RuntimeError("injected fault")
        batch = super().evaluate_batch(X, *args, **kwargs)
        if self.calls % 3 == 2:
            batch.objective[0] = np.nan
        return batch


@pytest.fixture(scope="module")
def flaky():
    with FlakyProblem("paper-two-link", variant="test2") as problem:
        yield problem


def test_nan_candidates_are_infeasible_and_logged(two_link, caplog):
    objective = Objective(two_link, budget=10)
    z = np.zeros(two_link.layout.size)
    z[0] = np.nan
    with caplog.at_level(logging.WARNING, logger="viapoint.optimizers"):
        assert objective(z) == INFEASIBLE_COST
    assert objective.failures == 1
    assert "scored infeasible" in caplog.text


@pytest.mark.parametrize("name", ["bfgs", "cmaes", "nelder-mead", "random", "lbfgsb"])
def test_faulty_evaluations_never_end_a_run(flaky, name):
    result = minimize(flaky, name, budget=150, seed=1)
    # it ends by the budget (a gradient where the point failed needs 2 D central differences: a method stops when fewer
    # are left) or by its own test, never by a fault
    spent = 150 - (2 * flaky.layout.size + 1) < result.evaluations <= 150
    assert (result.status == "budget" and spent) or (result.status == "converged" and result.evaluations <= 150)
    assert result.failures > 0
    assert np.isfinite(result.objective) and result.objective < INFEASIBLE_COST


def test_budget_is_a_hard_limit(two_link):
    objective = Objective(two_link, budget=5)
    with pytest.raises(Stop, match="budget"):
        objective.batch(np.zeros((8, two_link.layout.size)))
    assert objective.evaluations == 5


def test_callback_can_cancel(two_link):
    seen = []

    def callback(progress):
        seen.append(progress)
        return progress.iteration >= 3

    result = minimize(two_link, "cmaes", budget=5000, seed=0, callback=callback, options={"warm_start": False})
    assert result.status == "cancelled"
    assert [p.iteration for p in seen] == [1, 2, 3]
    assert seen[-1].evaluations == result.evaluations
    assert seen[-1].best_objective == pytest.approx(result.objective)
    assert "duration_s" in seen[-1].best_metrics


def test_a_run_cancelled_in_its_warm_start_keeps_the_stages_plan(two_link):
    """The initial two-link trajectory runs through an obstacle (cost 780); a run cancelled in its
    obstacle-free stage ends with that stage's plan, scored on the full cost, not with the start."""
    seen = []

    def callback(progress):
        seen.append(progress)
        return len(seen) >= 3

    result = minimize(two_link, "cmaes", budget=5000, seed=0, callback=callback, options={"workers": 1})
    assert result.status == "cancelled"
    assert {p.stage for p in seen} == {WARM_STAGE}
    assert [p.stage_share for p in seen] == [0.4] * 3  # the warm share of the budget
    stage_best = [p.stage_best for p in seen]
    assert stage_best == sorted(stage_best, reverse=True)
    initial = seen[0].best_objective  # the run's best is still the start while the stage runs
    assert all(p.best_objective == initial for p in seen)
    assert result.evaluations == seen[-1].evaluations + 1  # the stage's plan scored once on the full weights
    assert result.objective < initial / 100
    assert result.objective == pytest.approx(float(safe_costs(two_link, result.z[None])[0][0]), rel=1e-12)


def test_progress_names_the_main_stage_and_its_share(two_link):
    seen = []
    minimize(two_link, "bfgs", budget=3000, seed=0, callback=seen.append)
    warm = [p for p in seen if p.stage == WARM_STAGE]
    main = [p for p in seen if p.stage == MAIN_STAGE]
    assert warm and main and seen.index(main[0]) == len(warm)  # the warm stage first, then the main one
    assert all(p.stage_best is None for p in main)
    main_from = 3000 * (1 - main[0].stage_share)  # evaluations spent before the main stage
    assert warm[-1].evaluations <= main_from < main[0].evaluations


def test_the_warm_start_measures_no_obstacle_and_ends_where_measuring_them_would(two_link, monkeypatch):
    """The obstacle-free stage prices the obstacles at nothing, so its evaluations skip the
    distances; the main stage measures them; the run is the one with every distance computed."""
    from viapoint.optimizers import scoring

    measured = []
    evaluate = Problem.evaluate_batch

    def recording(self, X, *args, measure_obstacles=True, **kwargs):
        measured.append(measure_obstacles)
        return evaluate(self, X, *args, measure_obstacles=measure_obstacles, **kwargs)

    monkeypatch.setattr(Problem, "evaluate_batch", recording)
    stages = []
    skipped = minimize(two_link, "bfgs", budget=1500, seed=0, callback=lambda p: stages.append(p.stage))
    assert stages[0] == WARM_STAGE and measured.count(False) > 10 and measured[-1]
    monkeypatch.setattr(scoring, "measures_obstacles", lambda weights: True)
    measured.clear()
    full = minimize(two_link, "bfgs", budget=1500, seed=0)
    assert all(measured)
    assert full.objective == skipped.objective and np.array_equal(full.z, skipped.z)


def test_history_is_monotone_and_ends_at_the_result(two_link):
    result = minimize(two_link, "random", budget=200, seed=3)
    costs = [c for _, c in result.history]
    assert costs == sorted(costs, reverse=True)
    assert costs[-1] == result.objective
    assert result.history[0][0] == 1  # the initial trajectory is evaluated first


@pytest.mark.parametrize(
    ("name", "options", "message"),
    [("cmaes", {"popsize": 1}, "cmaes.popsize"), ("bfgs", {"eps": -1}, "bfgs.eps"),
     ("cmaes", {"colour": 1}, "cmaes.colour"), ("simulated-annealing", {}, "unknown")],
)
def test_bad_options_name_the_option(name, options, message):
    with pytest.raises(ValueError, match=message):
        validate_options(name, options)


def test_a_cost_grid_too_coarse_for_its_optimum_is_said_so_and_the_advice_works():
    """With 4 samples the optimiser's cost is far from the dense grid's: the result warns, names
    both numbers and the samples that close the gap; solving again with them, it does not warn."""
    import re

    from viapoint.optimizers import SolveRequest, solve

    coarse = solve(SolveRequest(scenario="paper-two-link", variant="test2", samples=4, budget=400,
                                optimizer={"name": "bfgs"}))
    gap = abs(coarse["metrics"]["dense_objective"] - coarse["objective"]) / coarse["metrics"]["dense_objective"]
    assert gap > 0.05 and len(coarse["warnings"]) == 1
    assert coarse["warnings"][0].startswith("the cost grid (4 samples)")
    advised = int(re.search(r"--samples (\d+)", coarse["warnings"][0]).group(1))
    assert advised > 4
    again = solve(SolveRequest(scenario="paper-two-link", variant="test2", samples=advised, budget=400,
                               optimizer={"name": "bfgs"}))
    assert again["warnings"] == []


def test_a_collision_of_the_hulls_the_meshes_clear_is_said_to_be_geometry():
    """A sphere 1.5 mm from the Panda's base mesh (PyBullet), inside the base's fitted hull: the
    verdict says collision on the cost's shapes and names the mesh clearance; the warning says
    it is geometry, not sampling, and more samples leave the verdict as it is."""
    from viapoint.env import Problem
    from viapoint.env.problem.scenario import load_scenario, parse_scenario
    from viapoint.optimizers.solve import grid_warnings

    def scenario(x: float) -> dict:
        base = load_scenario("panda-shelf").model_dump(exclude_none=True)
        return base | {"obstacles": [{"type": "sphere", "position": [x, 0.0, 0.06], "radius": 0.03}]}

    with Problem(parse_scenario(scenario(-0.3))) as probe:  # PyBullet's mesh distance along -x
        def mesh(x: float) -> float:
            probe.scene.move_obstacle(0, (x, 0.0, 0.06))
            return float(probe.scene.distances(probe.start)[0, 0])

        low, high = -0.3, -0.05
        assert mesh(low) > 0.0015 > mesh(high)
        for _ in range(60):
            middle = 0.5 * (low + high)
            low, high = (middle, high) if mesh(middle) > 0.0015 else (low, middle)
    for samples in (None, 200):
        with Problem(parse_scenario(scenario(low)), samples=samples) as problem:
            x = problem.initial_x
            dense, cost_grid = problem.report(x), problem.evaluate(x)
            assert 0.0014 < dense.metrics["mesh_clearance_m"] < 0.0016
            assert dense.metrics["clearance_m"] < 0
            verdict = problem.judge(dense, cost_grid)
            assert verdict.violations == ["collision"]
            assert "PyBullet's meshes: 0.0015 m" in verdict.reasons[0]
            warnings = grid_warnings(problem, x, cost_grid, dense)
            assert any("this is geometry, not sampling" in w for w in warnings)


def test_a_quasi_newton_start_that_meets_its_gradient_test_is_not_restarted():
    with Problem("paper-two-link", variant="test3") as problem:
        default = minimize(problem, "bfgs")
        once = minimize(problem, "bfgs", options={"restarts": 0})
        assert default.message == once.message == "Optimization terminated successfully."
        assert default.evaluations == once.evaluations and default.objective == once.objective
        # the budget is not what ended it, and the obstacle-free warm start did not polish
        assert default.status == "converged" and default.evaluations < 0.5 * 10000


def test_an_exact_gradient_is_the_problems_and_counts_three_evaluations(two_link):
    objective = Objective(two_link, budget=100)
    z = 0.5 * two_link.layout.encode(two_link.initial_x)
    value, gradient = objective.value_and_gradient(z)
    assert (objective.evaluations, objective.gradients) == (3, 1)
    expected_value, expected = two_link.gradient_normalized(z)
    assert value == expected_value
    np.testing.assert_allclose(gradient, expected, rtol=1e-12, atol=0)
    beyond = z.copy()
    beyond[0] = 1.5  # past the extension the design map is held: no slope there
    assert objective.value_and_gradient(beyond)[1][0] == 0.0


def test_the_adjoint_of_a_scored_row_pays_for_itself_alone(two_link):
    """A method that scores points in its own batches (``scored_rows``, as many as the budget has
    room for) and asks the gradient at one of them pays only for the adjoint there."""
    objective = Objective(two_link, budget=6)
    z = 0.5 * two_link.layout.encode(two_link.initial_x)
    expected_value, expected = two_link.gradient_normalized(z)
    scores, sources = objective.scored_rows(np.vstack([0.9 * z, z]))
    assert scores[1] == expected_value and (objective.evaluations, objective.gradients) == (2, 0)
    np.testing.assert_allclose(objective.adjoint(z, scores[1], sources[1]), expected, rtol=1e-12, atol=0)
    assert (objective.evaluations, objective.gradients) == (4, 1)
    scores, _ = objective.scored_rows(np.vstack([z, z, z, z]))
    assert len(scores) == 2 and objective.evaluations == 6  # the budget's room, the first ones
    assert len(objective.scored_rows(z[None])[0]) == 0


def test_a_stalled_quasi_newton_run_ends_when_its_window_fell_by_less_than_the_tolerance(monkeypatch):
    """The stall test: the run ends at the first gradient evaluation whose best cost is less
    than ``stall_tolerance`` of itself below the best ``stall_window`` gradient evaluations
    earlier, having spent fewer evaluations than the same run without it.  Both start from a
    good plan, as the Pareto fronts' runs do: from the initial design BFGS crosses a plateau
    (the cost falls by under 1e-6 over 30 gradient evaluations near 1.0657, then on to 0.32),
    which the test cannot tell from a minimum (README)."""
    tolerance, window = 1e-6, 30
    with Problem("paper-two-link", variant="test1") as problem:
        good = minimize(problem, "bfgs", budget=360, options={"warm_start": False}).x
        full = minimize(problem, "bfgs", x0=good, options={"warm_start": False})
        bests = []
        gradient = Objective.value_and_gradient

        def recorded(self, z):
            bests.append(self.best_objective)  # the best before each gradient evaluation
            return gradient(self, z)

        monkeypatch.setattr(Objective, "value_and_gradient", recorded)
        stalled = minimize(problem, "bfgs", x0=good, options={"warm_start": False, "stall_tolerance": tolerance,
                                                              "stall_window": window})
    assert stalled.message.startswith("stalled") and stalled.status == "converged"
    assert stalled.evaluations < full.evaluations
    bests.append(stalled.objective)  # what the test saw where it ended the run, before evaluating again
    fell = [(bests[k - window] - bests[k]) / bests[k - window] for k in range(window, len(bests))]
    assert fell[-1] < tolerance and min(fell[:-1]) >= tolerance  # it stopped on the test, at once ...
    assert stalled.objective < 1.01 * full.objective  # ... near the end


def test_a_stall_tolerance_must_be_a_share():
    for bad in (0, 1, float("inf"), -1e-3):
        with pytest.raises(ValueError, match=r"bfgs\.stall_tolerance"):
            validate_options("bfgs", {"stall_tolerance": bad})
