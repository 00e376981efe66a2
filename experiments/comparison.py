"""Optimisers compared without mixing problems: a row per (problem, optimiser), and an overall
ranking by scale-free measures only.

A problem is a (scenario, variant) pair.  Costs of different problems are not comparable (an
elbow plan's f3 is about 37, a two-link plan's about 5000), so a median over problems means
nothing; the overall ranking uses each run's excess over its problem's best, (f - f_best) /
|f_best|, and each optimiser's rank by median cost within each problem, as the benchmark does.
"""

from __future__ import annotations

import numpy as np

__all__ = ["comparison_rows", "excess_over_best", "problem_of", "ranking_rows", "success"]

#: |f_best| below this counts as this much: an excess over a zero cost stays finite.
TINY_COST = 1e-12


def success(result: dict) -> bool:
    """A run that finished with a feasible plan: the result's verdict (docs/problem.md), nothing else."""
    return result["status"] == "succeeded" and result["feasible"]


def problem_of(result: dict) -> tuple[str, str]:
    return result["scenario"], result["variant"]


def _evaluations_to_reach(result: dict, fraction: float = 0.01) -> int:
    """Evaluations until the best cost was within ``fraction`` of the final best."""
    final = result["history"][-1][1]
    for evaluations, cost in result["history"]:
        if cost <= final + fraction * abs(final):
            return int(evaluations)
    return int(result["evaluations"])


def _ordered(values) -> list:
    return list(dict.fromkeys(values))


def excess_over_best(results: list[dict]) -> dict[int, float]:
    """Each run's (f - f_best) / |f_best| against the best run of its problem, keyed by ``id``
    of the run (any mapping with scenario, variant and objective)."""
    best: dict[tuple[str, str], float] = {}
    for r in results:
        best[problem_of(r)] = min(best.get(problem_of(r), np.inf), r["objective"])
    return {id(r): (r["objective"] - best[problem_of(r)]) / max(abs(best[problem_of(r)]), TINY_COST)
            for r in results}


def comparison_rows(results: list[dict]) -> list[dict]:
    """Per problem and optimiser: jobs, success rate, median cost, median excess over the
    problem's best run, evaluations (to 1 % of the final cost and in all), wall time."""
    excess = excess_over_best(results)
    rows = []
    for problem in _ordered(map(problem_of, results)):
        mine = [r for r in results if problem_of(r) == problem]
        for o in _ordered(r["optimizer"]["name"] for r in mine):
            runs = [r for r in mine if r["optimizer"]["name"] == o]
            rows.append({
                "scenario": problem[0], "variant": problem[1], "optimizer": o, "jobs": len(runs),
                "success_rate": sum(map(success, runs)) / len(runs),
                "median_objective": float(np.median([r["objective"] for r in runs])),
                "median_excess": float(np.median([excess[id(r)] for r in runs])),
                "median_evaluations_to_1pct": float(np.median([_evaluations_to_reach(r) for r in runs])),
                "median_evaluations": float(np.median([r["evaluations"] for r in runs])),
                "median_wall_time_s": float(np.median([r["wall_time_s"] for r in runs])),
            })
    return rows


def ranking_rows(results: list[dict]) -> list[dict]:
    """Per optimiser over every problem: problems, jobs, success rate, the median of its runs'
    excess over their problem's best, and its mean rank by median cost within each problem
    (1 the best; ties share the mean of their ranks), best mean rank first."""
    excess, per_problem = excess_over_best(results), comparison_rows(results)
    ranks: dict[str, list[float]] = {}
    for problem in _ordered((row["scenario"], row["variant"]) for row in per_problem):
        rows = [row for row in per_problem if (row["scenario"], row["variant"]) == problem]
        medians = np.array([row["median_objective"] for row in rows])
        for row, value in zip(rows, medians, strict=True):
            rank = 1 + np.sum(medians < value) + (np.sum(medians == value) - 1) / 2
            ranks.setdefault(row["optimizer"], []).append(float(rank))
    out = []
    for o, mine in ranks.items():
        runs = [r for r in results if r["optimizer"]["name"] == o]
        out.append({"optimizer": o, "problems": len(mine), "jobs": len(runs),
                    "success_rate": sum(map(success, runs)) / len(runs),
                    "median_excess": float(np.median([excess[id(r)] for r in runs])),
                    "mean_rank": float(np.mean(mine))})
    return sorted(out, key=lambda row: row["mean_rank"])
