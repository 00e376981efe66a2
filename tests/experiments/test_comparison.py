"""Optimisers compared per problem, and ranked over problems by scale-free measures only."""

from __future__ import annotations

import pytest

from viapoint.experiments.comparison import comparison_rows, ranking_rows


def _run(scenario: str, optimizer: str, objective: float, feasible: bool = True) -> dict:
    return {"scenario": scenario, "variant": "v", "optimizer": {"name": optimizer}, "objective": objective,
            "status": "succeeded", "feasible": feasible, "evaluations": 10, "wall_time_s": 1.0,
            "history": [[1, 2 * objective], [10, objective]]}


# "a" is better on the small-cost problem, "b" on the large one: a pooled median would
# crown whoever wins the large problem; the ranks and excesses say they tie
RUNS = [_run("small", "a", 1.0), _run("small", "a", 1.2), _run("small", "b", 2.0), _run("small", "b", 2.2),
        _run("large", "a", 6000.0), _run("large", "a", 6600.0, False), _run("large", "b", 5000.0),
        _run("large", "b", 5500.0)]


def test_a_row_per_problem_and_optimiser_with_its_excess_over_the_problem_best():
    rows = {(r["scenario"], r["optimizer"]): r for r in comparison_rows(RUNS)}
    assert list(rows) == [("small", "a"), ("small", "b"), ("large", "a"), ("large", "b")]
    assert rows["small", "a"]["median_objective"] == pytest.approx(1.1)
    assert rows["small", "b"]["median_excess"] == pytest.approx(((2.0 - 1) + (2.2 - 1)) / 2)  # best 1.0
    assert rows["large", "a"]["median_excess"] == pytest.approx((0.2 + 0.32) / 2)  # best 5000
    assert rows["large", "a"]["success_rate"] == 0.5


def test_the_ranking_uses_ranks_and_excesses_never_pooled_costs():
    ranking = {r["optimizer"]: r for r in ranking_rows(RUNS)}
    assert ranking["a"]["mean_rank"] == ranking["b"]["mean_rank"] == 1.5  # first once, second once
    assert ranking["a"]["problems"] == 2 and ranking["a"]["jobs"] == 4
    # a: 0, 0.2 on small; 0.2, 0.32 on large -> median 0.2; b: 1.0, 1.2, 0, 0.1 -> median 0.55
    assert ranking["a"]["median_excess"] == pytest.approx(0.2)
    assert ranking["b"]["median_excess"] == pytest.approx(0.55)


def test_ties_share_their_ranks():
    runs = [_run("p", "a", 1.0), _run("p", "b", 1.0), _run("p", "c", 3.0)]
    assert [(r["optimizer"], r["mean_rank"]) for r in ranking_rows(runs)] == [("a", 1.5), ("b", 1.5), ("c", 3.0)]
