"""How far the spline family is from the best any smooth motion does, by via-point count (issue 32).

Reads a pareto sweep's results (``make run`` writes results/pareto; docs/pareto is a copy):
at every duration of its fronts, the optimal-control optimum of f3 the sweep computed
beside them (``experiments/pareto.yaml``'s ``optimal_control``), and each via-point
count's best feasible f3 over its fronts.  Then times the design size: one BFGS solve per
count and duration from the two-via-point front's plan, its spline resampled at
Chebyshev-placed knots (``front.resampled``), as the fronts' seeds are.

    .venv/bin/python -m bench.optimal_control [RESULTS_DIR [OUT_STEM]]

writes OUT_STEM.json and OUT_STEM.md (default docs/pareto/optimal-control).
"""

from __future__ import annotations

import csv
import json
import os
import sys
import time
from pathlib import Path

from viapoint.env import Problem
from viapoint.optimizers.front import resampled
from viapoint.optimizers.registry import minimize

ROOT = Path(__file__).resolve().parents[1]
#: The fronts' weights: power, on the goal, the obstacle barrier only keeping plans clear.
WEIGHTS = {"obstacle": 0.001, "time": 0.0, "power": 1.0, "position": 1.0}
#: The study's one and two via points: the others are timed from the two-via-point plan.
SEED_VIA_POINTS = 2


def _fronts(results: Path) -> tuple[list[dict], list[dict]]:
    rows = list(csv.DictReader((results / "fronts.csv").open()))
    documents = [json.loads(line) for line in (results / "results.jsonl").open()]
    return rows, [d for d in documents if d.get("kind") == "front"]


def _same(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-9 * b


def _bfgs_front(documents: list[dict], scenario: str, via_points: int) -> dict | None:
    """The sweep's BFGS front document of ``scenario`` with ``via_points``."""
    return next((d for d in documents if d["scenario"] == scenario and d["via_points"] == via_points
                 and d["optimizer"]["name"] == "bfgs"), None)


def _seed_design(documents: list[dict], scenario: str, duration: float) -> list[float] | None:
    """The two-via-point BFGS front's plan at ``duration``."""
    front = _bfgs_front(documents, scenario, SEED_VIA_POINTS)
    points = [] if front is None else front["points"]
    return next((p["design_vector"] for p in points if _same(p["duration_s"], duration) and p["feasible"]), None)


def _front_options(documents: list[dict], scenario: str, via_points: int) -> dict:
    """The options the sweep's BFGS front with ``via_points`` ran with (the stall test, no warm start)."""
    front = _bfgs_front(documents, scenario, via_points)
    return {} if front is None else front["optimizer"]["options"]


def _timed_solve(scenario: str, via_points: int, duration: float, seed: list[float], options: dict) -> dict:
    with Problem(scenario, weights=WEIGHTS, via_points=SEED_VIA_POINTS) as lower, \
            Problem(scenario, weights=WEIGHTS, via_points=via_points) as problem:
        problem.hold_duration(duration)
        x0 = resampled(lower, seed, problem, duration)
        started = time.perf_counter()
        outcome = minimize(problem, "bfgs", seed=0, x0=x0, options=options)
        seconds = time.perf_counter() - started
        report = problem.report(outcome.x)
        feasible = problem.judge(report, problem.evaluate(outcome.x)).feasible
        return {"f3": float(report.criteria["power"]), "feasible": feasible, "seconds": seconds,
                "evaluations": outcome.evaluations, "samples": problem.samples, "options": options}


def measure(results: Path) -> dict:
    rows, documents = _fronts(results)
    out = {"when": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "results": str(results), "arms": {},
           "load_average_before": list(os.getloadavg())}
    for scenario in dict.fromkeys(r["scenario"] for r in rows):
        mine = [r for r in rows if r["scenario"] == scenario and r.get("f3_optimal_control")]
        counts = sorted({int(r["via_points"]) for r in mine})
        points = []
        for duration in sorted({float(r["duration_s"]) for r in mine}):
            here = [r for r in mine if _same(float(r["duration_s"]), duration)]
            best = {m: min((float(r["power_sq_integral"]) for r in here if int(r["via_points"]) == m
                            and r["feasible"] == "True"), default=None) for m in counts}
            seed = _seed_design(documents, scenario, duration)
            timed = {m: _timed_solve(scenario, m, duration, seed, _front_options(documents, scenario, m))
                     for m in counts
                     if m > SEED_VIA_POINTS and seed is not None}
            points.append({"duration_s": duration, "f3_optimal_control": float(here[0]["f3_optimal_control"]),
                           "front_best": best, "timed_bfgs": timed})
            print(scenario, f"{duration:.3f}", {m: None if v is None else round(v / points[-1]["f3_optimal_control"], 4)
                                                 for m, v in best.items()}, flush=True)
        out["arms"][scenario] = {"via_points": counts, "points": points}
    out["load_average_after"] = list(os.getloadavg())  # the machine is shared: what ran beside the timings
    return out


def _ratio(value: float | None, optimum: float) -> str:
    return "–" if value is None else f"{value / optimum:.4f}"


def table(data: dict) -> str:
    lines = ["# The fronts against the optimal-control optimum, by via points", "",
             f"`python -m bench.optimal_control` on {data['when']}, from the sweep in `{data['results']}`. Per "
             "duration: the optimum of f3 (the sweep's collocation, extrapolated from N/2 and N intervals), then "
             "f3 / optimum of each via-point count's best feasible front point (BFGS and CMA-ES for 1 and 2, BFGS "
             "for more), and for the larger counts one BFGS solve from the 2-via plan resampled at Chebyshev "
             "knots, with that front's options: its f3 / optimum and wall time on this machine (load average "
             f"{data['load_average_before'][0]:.2f} before, {data['load_average_after'][0]:.2f} after; 2 cores). "
             "– : no feasible plan.", ""]
    for scenario, arm in data["arms"].items():
        counts = arm["via_points"]
        timed = [m for m in counts if m > SEED_VIA_POINTS]
        lines += [f"## {scenario}", "",
                  "| T (s) | optimum f3 | " + " | ".join(f"{m} via" for m in counts) + " | "
                  + " | ".join(f"one solve, {m} via (s)" for m in timed) + " |",
                  "|---" * (2 + len(counts) + len(timed)) + "|"]
        for p in arm["points"]:
            optimum = p["f3_optimal_control"]
            solves = [p["timed_bfgs"].get(str(m)) for m in timed]
            lines.append(f"| {p['duration_s']:.2f} | {optimum:.5g} | "
                         + " | ".join(_ratio(p["front_best"][str(m)], optimum) for m in counts) + " | "
                         + " | ".join("–" if s is None else f"{s['f3'] / optimum:.4f} in {s['seconds']:.2f}"
                                      for s in solves) + " |")
        worst = {m: max(p["front_best"][str(m)] / p["f3_optimal_control"] for p in arm["points"]
                        if p["front_best"].get(str(m)) is not None) for m in counts}
        lines += ["", "Most above the optimum across the front: "
                  + ", ".join(f"{m} via {100 * (v - 1):.2f} %" for m, v in worst.items()) + ".", ""]
        for m in timed:
            solves = [p["timed_bfgs"][str(m)] for p in arm["points"] if str(m) in p["timed_bfgs"]]
            seconds = sorted(s["seconds"] for s in solves)
            lines += [f"One {m}-via solve (options {solves[0]['options'] or 'the defaults'}): "
                      f"{seconds[0]:.2f}–{seconds[-1]:.2f} s, median {seconds[len(seconds) // 2]:.2f} s, "
                      f"{sum(t > 1.0 for t in seconds)} of {len(seconds)} over a second.", ""]
    return "\n".join(lines)


def main() -> int:
    results = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "pareto"
    stem = Path(sys.argv[2]) if len(sys.argv) > 2 else ROOT / "docs" / "pareto" / "optimal-control"
    data = measure(results)
    # through JSON once, so the table reads what the file holds (its keys are strings)
    stem.with_suffix(".json").write_text(json.dumps(data, indent=1, default=float))
    stem.with_suffix(".md").write_text(table(json.loads(stem.with_suffix(".json").read_text())))
    print(f"written: {stem.with_suffix('.json')}, {stem.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
